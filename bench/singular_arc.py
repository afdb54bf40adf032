"""A singular arc with and without the control regularization (``options.nlp.control_regularization``).

    python bench/singular_arc.py [--repeat 3]                  # prints the table
    python bench/singular_arc.py --update BENCHMARKS.md        # also rewrites its '## Singular arcs' section

flight-level-climb (PROBLEMS.md A4, Case II) at the library's options (mesh tolerance 1e-6), its
weight replaced by each of WEIGHTS (0: none), in one process, ``solvers.cache.clear()`` before
each solve; the repetitions are interleaved and each figure is the median over them.  The speedup
is taken within a repetition against the unregularised solve.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from datetime import datetime
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from problems import library  # noqa: E402
from solvers import cache, solve  # noqa: E402


from sections import machine, write_section  # noqa: E402

SECTION = "## Singular arcs"
PROBLEM = "flight-level-climb"
WEIGHTS = [0.0, 1e-7, 1e-6, 1e-5]
#: the last row: no weight, and the robust search, which repairs the ringing (solvers.search.singular_arc)
REPAIRED = "0, robust search"


def measure(weight: float | str) -> dict:
    cache.clear()
    spec = library.get(PROBLEM)
    t0 = time.perf_counter()
    if weight == REPAIRED:
        sol = solve(spec, options={"nlp.control_regularization": 0.0})
    else:  # one start: the weight alone makes the difference
        sol = solve(spec, options={"nlp.control_regularization": weight, "search.strategy": "local"})
    wall = time.perf_counter() - t0
    ring = [d for d in sol.diagnostics if d.get("kind") == "ringing"]
    hist = sol.mesh_history
    return {"weight": weight, "wall": wall, "status": sol.status, "tf": sol.objective,
            "points": hist[-1].points, "meshes": len(hist), "iterations": sum(h.nlp_iterations for h in hist),
            "ringing": ", ".join(f"{d['item']} {d['amplitude']:.2g} on [{d['from']:.3g}, {d['to']:.3g}] s"
                                 for d in ring) or "none",
            "terminal": sol.verification.resimulated_terminal_error}


def table(runs: list[list[dict]]) -> str:
    out = ["| weight | wall [s] | unregularised / this | tf [s] | tf - unregularised [s] | points | meshes "
           "| IPOPT iterations | zigzag diagnostic (amplitude [rad]) | re-simulated terminal error | status |",
           "|" + "---|" * 11]
    for k, w in enumerate(WEIGHTS + [REPAIRED]):
        rows = [run[k] for run in runs]
        r = rows[0]
        wall = statistics.median(x["wall"] for x in rows)
        speed = statistics.median(run[0]["wall"] / run[k]["wall"] for run in runs)
        out.append(f"| {w if isinstance(w, str) else f'{w:g}'} | {wall:.2f} | {speed:.1f} | {r['tf']:.5f} | {r['tf'] - runs[0][0]['tf']:+.1e} "
                   f"| {r['points']} | {r['meshes']} | {r['iterations']} | {r['ringing']} | {r['terminal']:.1e} "
                   f"| {r['status']} |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--update", type=Path, help="BENCHMARKS.md to rewrite the section of")
    args = ap.parse_args()
    load = os.getloadavg()
    runs = [[measure(w) for w in WEIGHTS + [REPAIRED]] for _ in range(args.repeat)]
    cmd = f"python bench/singular_arc.py --repeat {args.repeat}"
    body = (f"`{cmd}` on {datetime.now().date()}: {machine()}; load average {load[0]:.1f} / {load[1]:.1f} / "
            f"{load[2]:.1f} (1/5/15 min) when the run started. {PROBLEM} (PROBLEMS.md A4 Case II, theta singular "
            f"between its bounds) at the library's options but the weight of `nlp.control_regularization` "
            f"(the library sets 1e-6), cold (`solvers.cache.clear()`), medians of {args.repeat} interleaved "
            f"repetitions; the speedup is taken within a repetition. The zigzag diagnostic is the solution's "
            f"`kind: ringing` entry (`solvers/ringing.py`). The weights' rows are single starts (`search.strategy` "
            f"local); the last row is the default robust search without a weight, which re-solves the ringing "
            f"arc with 1e-6 and confirms it with 1e-7 (its tf is the confirmation's).\n\n" + table(runs))
    print(body)
    if args.update:
        write_section(args.update, f"{SECTION}\n\n{body}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
