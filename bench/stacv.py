"""The STACV experiments (Ma et al., section 4) under MPC (the hierarchy), PID and OPT: the figures of
merit and each run's real-time factor, in one command.

    python bench/stacv.py                          # prints the table
    python bench/stacv.py --update BENCHMARKS.md   # also rewrites its '## Closed loop: STACV' section

Each of the six runs is a library closed-loop case (``problems/library/closed_loop/stacv-*.yaml``, the
one source of the experiments) flown by ``solvers.run_closed_loop`` as ``costate closed-loop`` and a
job would, on the full nonlinear plant (``problems/library/stacv.yaml``, CVODES over each 0.05 s
period).  The real-time factor is the
period over the median time the controller took for one step (the plant's integration left out:
it stands for the real vehicle); > 1 is faster than real time.  The findings' figures are the same
the tests assert (tests/solvers/test_stacv.py); the times depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

# The controllers' matrices are 6x6 to 60x60: BLAS threads only contend (on the shared 2-core machine
# scipy's expm of the 14x14 discretisation took 15 ms threaded, 0.25 ms on one thread).  Set before
# NumPy loads.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from problems import library  # noqa: E402
from problems.closed_loop import validate_case  # noqa: E402
from solvers import run_closed_loop  # noqa: E402

from sections import load_average, machine, write_section  # noqa: E402

SECTION = "## Closed loop: STACV"




def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--update", type=Path, help="rewrite this file's '## Closed loop: STACV' section")
    args = ap.parse_args()
    header = f"{machine()}; load average {load_average()} when the run started"
    rows = []
    for exp in ("acceleration", "joint-road"):
        for c, suffix in (("mpc", ""), ("pid", "-pid"), ("opt", "-opt")):
            case, spec, loop = validate_case(library.closed_loop_case(f"stacv-{exp}{suffix}"))
            started = time.perf_counter()
            r = run_closed_loop(spec, loop, case.parameters, case.options)
            wall = time.perf_counter() - started
            m = r.closed_loop["metrics"]
            rows.append((exp, c, r, m, wall))
            print(exp, c, f"{wall:.1f} s", {k: v for k, v in m.items()}, flush=True)
    lines = [
        SECTION, "",
        f"`python bench/stacv.py` on {datetime.now(timezone.utc):%Y-%m-%d %H:%M} UTC: {header}.",
        "",
        "The paper's two experiments (Ma, He, Xie, Yu & Luo, section 4) on the reduced STACV model "
        "(`problems/library/stacv.yaml`, assumed prototype parameters, Wong's snow as the soft terrain) "
        "under the hierarchy (MPC), PID feedback on the same feedforward and distribution, and the "
        "optimal-power module alone (OPT); `solvers/closed_loop/stacv.py`, the cases "
        "`problems/library/closed_loop/stacv-{acceleration,joint-road}[-pid,-opt].yaml`.  Case 1 *acceleration*: soft "
        "terrain, 0 to 2.5 m/s in 5 s, held to 10 s.  Case 2 *joint road*: 1 m/s, hard road until "
        "x = 3 m (t = 3 s), then soft, to 8 s.  Period 0.05 s.  *dip*: largest speed shortfall on the soft "
        "part; *load hard/soft*: cushion share of the weight on the hard road (max) and from 1 s after "
        "the change (mean); *fan hard/soft*: mean fan speed there [rad/s]; *RTF*: real-time factor, the "
        "period over the controller's median step (plant integration not counted); *wall*: the whole "
        "run with the plant.  BLAS on one thread (`OPENBLAS_NUM_THREADS=1`, set by the script: the "
        "matrices are small, threads only contend on a loaded machine).",
        "",
        "| case | controller | RMS speed error [m/s] | energy [kJ] | max roll / pitch after 2 s [rad] "
        "| dip [m/s] | load hard / soft | fan hard / soft | bounds | RTF | wall [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for exp, c, r, m, wall in rows:
        dip = f"{m['speed_dip']:.4f}" if "speed_dip" in m else "-"
        load = f"{m['load_ratio_hard']:.3f} / {m['load_ratio_soft']:.3f}" if "load_ratio_hard" in m else "-"
        fan = f"{m['fan_hard']:.0f} / {m['fan_soft']:.0f}" if "fan_hard" in m else "-"
        bounds = "held" if not m["bounds_violated"] else ", ".join(m["bounds_violated"])
        lines.append(f"| {exp} | {c.upper()} | {m['rms_speed_error']:.4f} | {m['energy'] / 1000:.1f} | "
                     f"{m['max_abs_roll_after_2s']:.4f} / {m['max_abs_pitch_after_2s']:.4f} | {dip} | {load} | "
                     f"{fan} | {bounds} | {m['real_time_factor']:.1f} | {wall:.1f} |")
    by = {(exp, c): m for exp, c, _r, m, _w in rows}
    a, j = (lambda c: by[("acceleration", c)]), (lambda c: by[("joint-road", c)])
    lines += [
        "",
        "Against the paper's findings (the same comparisons tests/solvers/test_stacv.py asserts): Case 1, "
        f"MPC's RMS speed error is {a('mpc')['rms_speed_error'] / a('pid')['rms_speed_error']:.2f} of PID's and "
        f"{a('mpc')['rms_speed_error'] / a('opt')['rms_speed_error']:.3f} of OPT's; OPT uses "
        f"{a('opt')['energy'] / a('mpc')['energy']:.2f} of MPC's energy and ends at "
        f"{a('opt')['final_speed']:.2f} m/s instead of 2.5; after 2 s MPC holds roll within "
        f"{a('mpc')['max_abs_roll_after_2s']:.4f} rad and pitch within {a('mpc')['max_abs_pitch_after_2s']:.4f} rad "
        f"(PID: {a('pid')['max_abs_pitch_after_2s']:.4f} rad in pitch, so here "
        f"{'PID' if a('pid')['max_abs_pitch_after_2s'] < a('mpc')['max_abs_pitch_after_2s'] else 'MPC'} "
        "holds pitch better). "
        f"Case 2, on the hard road the cushion carries at most {max(j(c)['load_ratio_hard'] for c in ('mpc', 'pid', 'opt')):.3f} "
        f"of the weight, on the soft terrain {j('mpc')['load_ratio_soft']:.3f}; MPC's largest speed shortfall is "
        f"{j('mpc')['speed_dip']:.4f} m/s against PID's {j('pid')['speed_dip']:.4f} m/s.  Mean fan speed on the "
        "hard road over that on the soft terrain: "
        + ", ".join(f"{c.upper()} {j(c)['fan_hard'] / j(c)['fan_soft']:.2f}" for c in ("mpc", "pid", "opt"))
        + " (a PID above 1: its integral pitch loop asks the chambers for a few pascals against the open "
        "skirt's leak).  OPT, without feedback, does not hold the speed in Case 2 either (final "
        f"{j('opt')['final_speed']:.2f} m/s), hence its larger energy there.",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.update:
        write_section(args.update, text)


if __name__ == "__main__":
    main()
