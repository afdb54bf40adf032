"""The bunt's NLP derivatives, one commit against another, interleaved in one run.

    python bench/derivative_speed.py --before 0c55a20 --after 8d3c0b1 [--reps 3]

Each repetition runs, for each commit (its problems/ and solvers/ extracted under /tmp, as
``bench/run.py --tree`` does), one fresh process that: solves the bunt cold (``cache.clear()``,
refined to its mesh tolerance 1e-5 from the library's guess), times 30 evaluations each of its
IPOPT instance's ``nlp_hess_l`` and ``nlp_jac_g`` at the solution on the final mesh, then solves
W = 0.75 warm-started from the first solution (``bench/run.py``'s (d)).  Ratios before / after
are taken within a repetition; medians (and ranges) over the repetitions are printed as markdown.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from run import snapshot  # noqa: E402

CHILD = r"""
import json, sys, time
import numpy as np
from problems import library
from solvers import cache, solve
from solvers.collocation import meshes_of
from solvers.scaling import scales_of
from solvers.model import parameter_vector

spec = library.get("bunt")
cache.clear()
t = time.perf_counter()
first = solve(spec)
cold = time.perf_counter() - t
tr = cache.transcription(cache.model(spec, "convexified"), first.nlp.degrees)
P, _ = parameter_vector(spec, None)
values = {"x": np.asarray(first.nlp.w), "lam_f": 1.0, "lam_g": np.asarray(first.nlp.lam_g),
          "p": tr.parameters(P, meshes_of(first, [None] * len(spec.phases)), scales_of(first.nlp))}
ms = {}
for name in ("nlp_hess_l", "nlp_jac_g"):
    f = tr.solver.get_function(name)
    args = [values.get(n, 0) for n in f.name_in()]
    f(*args)
    t = time.perf_counter()
    for _ in range(30):
        f(*args)
    ms[name] = (time.perf_counter() - t) / 30 * 1e3
t = time.perf_counter()
second = solve(spec, {"W": 0.75}, warm_start=first)
warm = time.perf_counter() - t
print(json.dumps({"cold": cold, "cold_build": first.timing["build"], "cold_nlp": first.timing["nlp"],
                  "J": first.objective, "iterations": sum(m.nlp_iterations for m in first.mesh_history),
                  "nw": tr.nw, "hess_ms": ms["nlp_hess_l"], "jac_ms": ms["nlp_jac_g"], "second": warm,
                  "second_J": second.objective, "second_build": second.timing["build"],
                  "second_nlp": second.timing["nlp"]}))
"""

KEYS = ["cold", "cold_build", "cold_nlp", "hess_ms", "jac_ms", "second", "second_build", "second_nlp"]


def run(root: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(root)}
    out = subprocess.run([sys.executable, "-c", CHILD], env=env, cwd=str(root), capture_output=True,
                         text=True, timeout=900, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def fmt(values: list[float], digits: str = ".3g") -> str:
    return f"{statistics.median(values):{digits}} ({min(values):{digits}}-{max(values):{digits}})"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--before", required=True)
    ap.add_argument("--after", required=True)
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    (a_root, a), (b_root, b) = snapshot(args.before), snapshot(args.after)
    load = os.getloadavg()
    rows: dict[str, list[dict]] = {a: [], b: []}
    for _ in range(args.reps):
        rows[a].append(run(a_root))
        rows[b].append(run(b_root))
    print(f"load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f} at the start, "
          f"{' '.join(f'{v:.1f}' for v in os.getloadavg())} at the end; {args.reps} repetitions")
    print("| quantity | " + f"{a} (before) | {b} (after) | before / after |")
    print("|---|---|---|---|")
    for k in KEYS:
        ratios = [x[k] / y[k] for x, y in zip(rows[a], rows[b])]
        print(f"| {k} | {fmt([r[k] for r in rows[a]])} | {fmt([r[k] for r in rows[b]])} | {fmt(ratios, '.2f')} |")
    for c in (a, b):
        r = rows[c][0]
        print(f"{c}: J {r['J']:.1f}, IPOPT iterations {r['iterations']}, final mesh {r['nw']} variables, "
              f"second J {r['second_J']:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
