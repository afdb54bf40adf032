"""Closed-loop speed: per-step warm re-solves against the first cold solve, and the real-time factor.

    python bench/closed_loop_speed.py [--repeat 2]                 # prints the table
    python bench/closed_loop_speed.py --update BENCHMARKS.md       # also rewrites its '## Closed loop' section

For each library closed-loop case, in one process, with the caches cleared before each run
(``solvers.cache.clear()``) so the first solve builds its derivatives:

* cold: the first solve a step could otherwise make, the open-loop OCP from the spec's guess
  with mesh refinement, derivatives generated (for the linear MPC: the same OCP, its plan);
* first step: step 0's re-solve (its transcription, or for the linear MPC the QP, is new);
* warm: the median of the later steps' solves (OCP: fixed mesh, warm start from the shifted plan;
  linear MPC: the QP warm-started from the shifted solution); steps that only held the last plan
  are left out;
* real-time factor: the period over the median warm step time (> 1: faster than real time);
* checked: the OCP cases flown again with each plan error-estimated and verified as the solver
  does by default (controller options ``mesh.estimate = true``, ``verification.mode = full``), what
  the re-solves skip; its warm step over the unchecked one.

Ratios are within one run on one machine; the medians over ``--repeat`` runs are reported.
"""

from __future__ import annotations

import argparse
import copy
import os
import statistics
import sys
import time
from datetime import datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from problems import library  # noqa: E402
from problems.closed_loop import validate_case  # noqa: E402
from solvers import cache, run_closed_loop  # noqa: E402

from sections import machine, write_section  # noqa: E402

SECTION = "## Closed loop"
#: Controller options that check every plan, as a solve does by default.
CHECKED = {"mesh.estimate": True, "verification.mode": "full"}


def measure(name: str, checked: bool = False) -> dict[str, float | str | int]:
    cache.clear()
    data = copy.deepcopy(library.closed_loop_case(name))
    if checked:
        controller = data["closed_loop"]["controller"]
        controller["options"] = {**controller.get("options", {}), **CHECKED}
    case, spec, loop = validate_case(data)
    started = time.perf_counter()
    sol = run_closed_loop(spec, loop, case.parameters, case.options)
    wall = time.perf_counter() - started
    cl = sol.closed_loop
    steps = [s for s in cl["steps"] if s["status"] != "held"]
    warm = [s["solve_seconds"] for s in steps[1:]]
    cold = float(cl["open_loop"]["timing"]["total"])
    med = statistics.median(warm)
    return {"case": name, "controller": cl["controller"], "steps": len(cl["steps"]), "status": sol.status,
            "period": loop.period, "cold": cold, "first": steps[0]["solve_seconds"], "warm": med,
            "warm_max": max(warm), "ratio": cold / med, "rtf": loop.period / med, "wall": wall,
            "iterations": statistics.median(s["nlp_iterations"] for s in steps[1:])}


def with_checked(name: str) -> dict[str, float | str | int]:
    """``measure(name)``, and for an OCP controller the same flight with its plans checked right after."""
    row = measure(name)
    if row["controller"] == "ocp":
        checked = measure(name, checked=True)
        row["checked"] = checked["warm"]
        row["checked_ratio"] = checked["warm"] / row["warm"]
    return row




def table(rows: list[dict]) -> str:
    head = ("| case | controller | steps | period | cold first solve | first step | warm step, median (max) "
            "| cold / warm | real-time factor | status | warm step, plans checked | checked / unchecked |")
    out = [head, "|" + "---|" * 12]
    for r in rows:
        checks = (f"{r['checked']:.4f} s | {r['checked_ratio']:.2f}" if "checked" in r else "- | -")
        out.append(f"| {r['case']} | {r['controller']} | {r['steps']} | {r['period']:g} s | {r['cold']:.3f} s "
                   f"| {r['first']:.4f} s | {r['warm']:.4f} s ({r['warm_max']:.3f} s) | **{r['ratio']:.0f}x** "
                   f"| {r['rtf']:.1f} | {r['status']} | {checks} |")
    return "\n".join(out)


def median_rows(runs: list[list[dict]]) -> list[dict]:
    out = []
    for per_case in zip(*runs):
        row = dict(per_case[-1])
        for key in ("cold", "first", "warm", "warm_max", "ratio", "rtf", "wall", "checked", "checked_ratio"):
            if key in row:
                row[key] = statistics.median(r[key] for r in per_case)
        out.append(row)
    return out


def verdict(rows: list[dict]) -> str:
    met = [r["case"] for r in rows if r["ratio"] >= 10]
    missed = [f"{r['case']} ({r['ratio']:.1f}x)" for r in rows if r["ratio"] < 10]
    out = f"met by {', '.join(met)}" if met else "met by no case"
    return out + (f"; **not met by {', '.join(missed)}**." if missed else ".")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--case", action="append", help="only these cases (default: all)")
    ap.add_argument("--update", metavar="BENCHMARKS.md", help="rewrite the 'Closed loop' section of this file")
    args = ap.parse_args()
    load = os.getloadavg()
    names = args.case or library.closed_loop_cases()
    runs = [[with_checked(n) for n in names] for _ in range(args.repeat)]
    rows = median_rows(runs)
    t = table(rows)
    print(t)
    if args.update:
        cmd = "python bench/closed_loop_speed.py" + (f" --repeat {args.repeat}" if args.repeat != 1 else "")
        body = (f"`{cmd}` on {datetime.now().date()}: {machine()}; load average {load[0]:.1f} / {load[1]:.1f} / "
                f"{load[2]:.1f} (1/5/15 min) when the run started (the machine is shared). Medians of "
                f"{args.repeat} run(s), each case in one process after `solvers.cache.clear()`.\n\n"
                "*cold first solve*: the open-loop OCP from the spec's guess, derivatives generated, mesh "
                "refined (what each step would cost without reuse); *first step*: step 0's re-solve (a new "
                "transcription on the fixed mesh, or a new model when phases were dropped; for the linear MPC the "
                "first QP); *warm step*: the median of the other steps' solves (OCP: the open-loop's final mesh, "
                "no refinement, IPOPT started from the previous plan's NLP point (primal and dual) with the plan "
                "shifted in time as the guess, the plan neither error-estimated nor verified: `mesh.estimate = "
                "false`, `verification.mode = off`, since the loop checks the flight against the plant; linear "
                "MPC: the QP built once, "
                "warm-started from the shifted solution), steps that only held the last plan left out; "
                "*real-time factor*: period / median warm step (> 1: faster than real time); *plans checked*: "
                "the same flight, right after, with each re-solve's plan error-estimated and verified as a solve "
                "is by default (controller options `mesh.estimate: true`, `verification.mode: full`; the re-solves' "
                "light verification, `rtol` 1e-6 and 2 samples per interval, as before these options), and its "
                "warm step over the unchecked one, within each run.\n\n"
                f"{t}\n\n"
                "Issue 10 asks for warm re-solves at least 10x faster than the first cold solve (*cold / warm*): "
                + verdict(rows))
        write_section(Path(args.update), f"{SECTION}\n\n{body}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
