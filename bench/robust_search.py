"""The robust search (``search.strategy`` robust, the default) against a single start (local), in one run.

    python bench/robust_search.py [--repeat 3]              # prints the tables
    python bench/robust_search.py --update BENCHMARKS.md    # also rewrites its '## Robust search' section

Every solve runs in a fresh Python process (a cold process: nothing built, nothing cached), the two
strategies interleaved case by case and repetition by repetition; a case's ratio is taken within a
repetition, then the median over repetitions.  Cases: every continuous problem of the library at its
defaults, and the bunt's Table 3 rows (Dennis & Rao, PROBLEMS.md B3) by a single solve each.  Times:
the solve (``solvers.solve``) and the whole process (Python start, imports, solve), wall clock.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "bench"))


from sections import machine, write_section  # noqa: E402

SECTION = "## Robust search"
#: Table 3 (W -> J, bunt phase duration, tf2), PROBLEMS.md B3
TABLE3 = {0.0: (2.32e5, 60.92, 62.46), 0.25: (3.31e5, 48.04, 111.87), 0.5: (4.02e5, 46.85, 119.89),
          0.75: (4.71e5, 46.15, 125.91), 1.0: (5.37e5, 45.67, 130.96)}

CHILD = """
import json, resource, sys, time
def cpu():
    return sum(getattr(resource.getrusage(who), f) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
               for f in ("ru_utime", "ru_stime"))
t0 = time.perf_counter()
from problems import library
from solvers import solve
name, params, strategy = sys.argv[1], json.loads(sys.argv[2]), sys.argv[3]
t1, c1 = time.perf_counter(), cpu()
sol = solve(library.get(name), parameters=params, options={"search.strategy": strategy})
t2, c2 = time.perf_counter(), cpu()
s = sol.search
ph = sol.phases
print("RESULT " + json.dumps({"solve": t2 - t1, "cpu": c2 - c1, "imports": t1 - t0, "status": sol.status, "objective": sol.objective,
      "points": sol.mesh_history[-1].points if sol.mesh_history else None,
      "durations": [p.tf - p.t0 for p in ph], "tf": ph[-1].tf if ph else None,
      "starts": s.starts if s else 1, "stopped": sum(t.stopped_early for t in s.tried) if s else 0,
      "refined": sum(o.refined for o in s.optima) if s else 1, "optima": s.distinct_optima if s else 1,
      "confirmed": s.confirmed if s else None}))
"""


def run_case(name: str, params: dict, strategy: str) -> dict:
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", CHILD, name, json.dumps(params), strategy], cwd=ROOT,
                         capture_output=True, text=True, timeout=900)
    wall = time.perf_counter() - t0
    line = next((x for x in out.stdout.splitlines() if x.startswith("RESULT ")), None)
    if line is None:
        raise RuntimeError(f"{name} {params} {strategy}: {out.stderr[-2000:]}")
    return {**json.loads(line[7:]), "process": wall}


def cases() -> list[tuple[str, str, dict]]:
    from problems import library

    out = [(n, n, {}) for n in library.names() if not library.get(n).discrete_controls]
    out += [(f"bunt W={w:g}", "bunt", {"W": w}) for w in TABLE3 if w != 0.5]
    return out


def measure(repeat: int) -> list[dict]:
    rows = {label: {"label": label, "name": name, "params": params, "local": [], "robust": []}
            for label, name, params in cases()}
    for _ in range(repeat):
        for row in rows.values():
            for strategy in ("local", "robust"):
                row[strategy].append(run_case(row["name"], row["params"], strategy))
                print(f"  {row['label']:24s} {strategy:6s} {row[strategy][-1]['solve']:.2f} s "
                      f"J={row[strategy][-1]['objective']}", flush=True)
    return list(rows.values())


def _table3(row: dict, r: dict) -> str:
    if row["name"] != "bunt":
        return ""
    J, d, tf2 = TABLE3[row["params"].get("W", 0.5)]
    # the tolerances of tests/solvers/test_search.py (tf2 restated to +-0.25 s there: the converged values
    # lie 0.03-0.14 s from the printed ones and scatter +-0.06 s with the mesh)
    ok = abs(r["objective"] - J) <= (0.01e5 if J < 2.5e5 else 0.005e5) and abs(r["durations"][1] - d) <= 0.15 \
        and abs(r["tf"] - tf2) <= 0.25
    return "yes" if ok else f"no (bunt {r['durations'][1]:.2f} s, tf2 {r['tf']:.2f} s)"


def report(rows: list[dict]) -> str:
    out = ["| case | local: solve [s] | robust: solve [s] | robust / local (wall) | robust / local (CPU, all its "
           "processes) | robust, cold process [s] | local J | robust J | starts (stopped early) | refined "
           "| distinct optima | confirmed | Table 3 (local, robust) |",
           "|" + "---|" * 13]
    ratios, cpu_ratios = [], []
    for row in rows:
        loc, rob = row["local"], row["robust"]
        ratio = statistics.median(b["solve"] / a["solve"] for a, b in zip(loc, rob))
        cpu_ratio = statistics.median(b["cpu"] / a["cpu"] for a, b in zip(loc, rob))
        if row["name"] != "bunt" or not row["params"]:
            ratios.append(ratio)
            cpu_ratios.append(cpu_ratio)
        r = rob[-1]
        out.append(f"| {row['label']} | {statistics.median(x['solve'] for x in loc):.2f} "
                   f"| {statistics.median(x['solve'] for x in rob):.2f} | {ratio:.2f} | {cpu_ratio:.2f} "
                   f"| {statistics.median(x['process'] for x in rob):.2f} | {loc[-1]['objective']:.7g} "
                   f"| {r['objective']:.7g} | {r['starts']} ({r['stopped']}) | {r['refined']} | {r['optima']} "
                   f"| {r['confirmed']} | {_table3(row, loc[-1]) or '-'}, {_table3(row, r) or '-'} |")
    return "\n".join(out), statistics.median(ratios), statistics.median(cpu_ratios)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--update", type=Path, help="rewrite this file's '## Robust search' section")
    args = ap.parse_args()
    started = datetime.now()
    rows = measure(args.repeat)
    table, median, median_cpu = report(rows)
    load = os.getloadavg()
    text = (f"{SECTION}\n\n`python bench/robust_search.py --repeat {args.repeat}` on {started:%Y-%m-%d %H:%M}, "
            f"{machine()}, load average {load[0]:.1f} at the end. Each solve in a fresh process, the strategies "
            f"interleaved; the ratio is taken within a repetition (median over {args.repeat}).\n\n{table}\n\n"
            f"Median robust / local over the library's continuous problems at their defaults: **{median:.2f}** "
            f"wall, {median_cpu:.2f} CPU (the search's processes included).\n")
    print(text)
    if args.update:
        write_section(args.update, text)


if __name__ == "__main__":
    main()
