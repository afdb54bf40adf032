"""The minimum time to climb with tabulated data: costate's spec against the same model written
by hand in CasADi (through rockit), with the same tables, side by side in one run; for both library
climbs, ``min-time-to-climb`` (GPOPS-II's model: spherical Earth, Bryson's tables) and
``min-time-to-climb-dymos`` (dymos's: flat Earth, tanh aerodynamic fits, its thrust and atmosphere).

    python bench/tables_climb.py                          # prints the table
    python bench/tables_climb.py --update BENCHMARKS.md   # also rewrites its '## Tables' section

Rows per problem, each in this process, cold (``solvers.cache.clear()`` before each costate solve):

- costate, refined: ``solvers.solve(library.get(PROBLEM))`` as the library has it
  (straight-line guess, automatic scaling, refined to mesh tolerance 1e-6, verified);
- costate, fixed grid: the same spec on K intervals of N_POINTS LGR points, no refinement, no estimate;
- rockit (hand-written CasADi): rockit-meco's DirectCollocation, Radau, degree N_POINTS, K intervals,
  the tables as ``casadi.interpolant('bspline')`` (linear solver csparse: the spline costate
  builds, to 1e-12) clamped as the spec clamps them, the same bounds, boundary values, straight-line
  guess and IPOPT options, scale factors written by hand (rockit has none of its own).
"""

from __future__ import annotations

import argparse
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from problems import library  # noqa: E402
from solvers import cache, solve  # noqa: E402

from closed_loop_speed import machine  # noqa: E402
from sections import write_section  # noqa: E402

SECTION = "## Tables"
PROBLEM = "min-time-to-climb"
DYMOS = "min-time-to-climb-dymos"
K = 20
N_POINTS = 4
IPOPT = {"tol": 1e-8, "acceptable_tol": 1e-6, "max_iter": 3000, "linear_solver": "mumps", "print_level": 0,
         "sb": "yes", "hessian_approximation": "exact", "mu_strategy": "adaptive"}


def costate_refined(problem: str = PROBLEM) -> dict:
    cache.clear()
    spec = library.get(problem)
    t0 = time.perf_counter()
    sol = solve(spec)
    wall = time.perf_counter() - t0
    return {"problem": problem, "tool": "costate, refined to 1e-6", "wall": wall, "tf": sol.objective,
            "status": sol.status,
            "points": sum(sum(p.mesh.points) for p in sol.phases), "meshes": len(sol.mesh_history),
            "iterations": sum(m.nlp_iterations for m in sol.mesh_history),
            "error": sol.verification.max_relative_error}


def costate_fixed(problem: str = PROBLEM) -> dict:
    cache.clear()
    spec = library.get(problem)
    t0 = time.perf_counter()
    sol = solve(spec, options={"mesh": {"initial_intervals": K, "initial_points": N_POINTS, "max_iterations": 0,
                                        "estimate": False}})
    wall = time.perf_counter() - t0
    return {"problem": problem, "tool": f"costate, fixed grid ({K} x {N_POINTS})", "wall": wall,
            "tf": sol.objective, "status": sol.status,
            "points": sum(sum(p.mesh.points) for p in sol.phases), "meshes": 1,
            "iterations": sum(m.nlp_iterations for m in sol.mesh_history), "error": None}


def _interp(spec, name: str):
    t = spec.tables[name]
    grids = [list(map(float, a.breakpoints)) for a in t.axes]
    V = np.asarray(t.values, float)
    f = ca.interpolant(name, "bspline", grids, V.ravel(order="F").tolist(), {"linear_solver": "csparse"})
    lo, hi = [g[0] for g in grids], [g[-1] for g in grids]

    def call(*args):
        clipped = [ca.fmin(ca.fmax(a, lo[k]), hi[k]) for k, a in enumerate(args)]
        return f(ca.vertcat(*clipped))

    return call


def rockit_hand_written() -> dict:
    import rockit

    spec = library.get(PROBLEM)
    c = spec.constants
    tab = {n: _interp(spec, n) for n in spec.tables}
    t0 = time.perf_counter()
    ocp = rockit.Ocp(t0=0, T=rockit.FreeTime(300.0), scale=300.0)
    h = ocp.state(scale=2e4)
    v = ocp.state(scale=500.0)
    fpa = ocp.state(scale=1.0)
    m = ocp.state(scale=2e4)
    alpha = ocp.control(scale=0.1)
    r = c["Re"] + h
    M = v / tab["sos"](h)
    q = 0.5 * tab["rho"](h) * v**2
    D = q * c["S"] * (tab["CD0"](M) + tab["eta"](M) * tab["CLalpha"](M) * alpha**2)
    L = q * c["S"] * tab["CLalpha"](M) * alpha
    T = c["lbf1000"] * tab["thrust"](M, h)
    ocp.set_der(h, v * ca.sin(fpa))
    ocp.set_der(v, (T * ca.cos(alpha) - D) / m - c["mu"] * ca.sin(fpa) / r**2)
    ocp.set_der(fpa, (T * ca.sin(alpha) + L) / (m * v) + ca.cos(fpa) * (v / r - c["mu"] / (v * r**2)))
    ocp.set_der(m, -T / (c["g0"] * c["Isp"]))
    deg = np.pi / 180
    for x, lo, hi, a, z in ((h, 0, 21031.2, 0.0, 19994.88), (v, 5, 1000, 129.314, 295.092),
                            (fpa, -40 * deg, 40 * deg, 0.0, 0.0), (m, 22, 20410, 19050.864, None)):
        ocp.subject_to(lo <= (x <= hi))
        ocp.subject_to(ocp.at_t0(x) == a)
        if z is not None:
            ocp.subject_to(ocp.at_tf(x) == z)
        ocp.set_initial(x, a + ((z if z is not None else a) - a) * ocp.t / 300.0)
    ocp.subject_to(-45 * deg <= (alpha <= 45 * deg))
    ocp.set_initial(alpha, 0.0)
    ocp.subject_to(100 <= (ocp.T <= 800))
    ocp.add_objective(ocp.T / 300.0)
    return _rockit_solve(ocp, rockit, PROBLEM, t0)


def rockit_dymos() -> dict:
    """dymos's model (the spec ``min-time-to-climb-dymos``) by hand: flat Earth, the aerodynamic fits
    as ``casadi.if_else`` at Mach 1.15 as dymos switches, the spec's atmosphere and thrust tables."""
    import rockit

    spec = library.get(DYMOS)
    c = spec.constants
    tab = {n: _interp(spec, n) for n in spec.tables}
    t0 = time.perf_counter()
    ocp = rockit.Ocp(t0=0, T=rockit.FreeTime(350.0), scale=350.0)
    r = ocp.state(scale=1e5)
    h = ocp.state(scale=2e4)
    v = ocp.state(scale=300.0)
    gam = ocp.state(scale=1.0)
    m = ocp.state(scale=2e4)
    alpha = ocp.control(scale=0.1)
    ft = c["m_per_ft"]

    def atmosphere(hh):
        z = hh * c["R0"] / (c["R0"] + hh)
        return ft * ca.sqrt(c["gamma_R"] * tab["T_atm"](z / ft)), c["kgm3_per_slugft3"] * tab["rho_atm"](z / ft)

    sos, rho = atmosphere(h)
    M = v / sos
    low = M < 1.15
    CLa = ca.if_else(low, 3.44 + 1 / ca.cosh((M - 1) / 0.06) ** 2,
                     3.44 + 1 / np.cosh(0.15 / 0.06) ** 2 - 0.96 / 0.63 * (M - 1.15))
    CD0 = ca.if_else(low, 0.013 + 0.0144 * (1 + ca.tanh((M - 0.98) / 0.06)),
                     0.013 + 0.0144 * (1 + np.tanh(0.17 / 0.06)) - 0.011 * (M - 1.15))
    kappa = ca.if_else(low, 0.54 + 0.15 * (1 + ca.tanh((M - 0.9) / 0.06)),
                       0.54 + 0.15 * (1 + np.tanh(0.25 / 0.06)) + 0.14 * (M - 1.15))
    q = 0.5 * rho * v**2
    L = q * c["S"] * CLa * alpha
    D = q * c["S"] * (CD0 + kappa * CLa * alpha**2)
    T = c["N_per_lbf"] * tab["thrust"](M, h / ft)
    g = c["g"]
    ocp.set_der(r, v * ca.cos(gam))
    ocp.set_der(h, v * ca.sin(gam))
    ocp.set_der(v, (T * ca.cos(alpha) - D) / m - g * ca.sin(gam))
    ocp.set_der(gam, (T * ca.sin(alpha) + L) / (m * v) - g * ca.cos(gam) / v)
    ocp.set_der(m, -T / (g * c["Isp"]))
    for x, lo, hi, a, z in ((r, 0, 1e6, 0.0, None), (h, 0, 20000, 100.0, 20000.0), (v, 10, None, 135.964, None),
                            (gam, -1.5, 1.5, 0.0, 0.0), (m, 10, 1e5, 19030.468, None)):
        ocp.subject_to(lo <= x if hi is None else lo <= (x <= hi))
        ocp.subject_to(ocp.at_t0(x) == a)
        if z is not None:
            ocp.subject_to(ocp.at_tf(x) == z)
    for x, a, z in ((r, 0.0, 0.0), (h, 100.0, 20000.0), (v, 135.964, 283.159), (gam, 0.0, 0.0),
                    (m, 19030.468, 19030.468)):  # the spec's straight lines
        ocp.set_initial(x, a + (z - a) * ocp.t / 350.0)
    ocp.subject_to(100 <= (h <= 20000))
    ocp.subject_to(0.1 <= (M <= 1.8))
    sos_f, _ = atmosphere(ocp.at_tf(h))
    ocp.subject_to(ocp.at_tf(v) / sos_f == 1)
    deg = np.pi / 180
    ocp.subject_to(-8 * deg <= (alpha <= 8 * deg))
    ocp.set_initial(alpha, 0.0)
    ocp.subject_to(50 <= (ocp.T <= 400))
    ocp.add_objective(ocp.T / 350.0)
    return _rockit_solve(ocp, rockit, DYMOS, t0)


def _rockit_solve(ocp, rockit, problem: str, t0: float) -> dict:
    """Solve a rockit climb on the fixed grid, IPOPT as costate sets it, and its row."""
    ocp.solver("ipopt", {"ipopt": dict(IPOPT), "print_time": False, "error_on_fail": False})
    ocp.method(rockit.DirectCollocation(N=K, M=1, degree=N_POINTS, scheme="radau"))
    try:
        sol = ocp.solve()
    except RuntimeError:  # IPOPT did not converge: report where it stopped
        sol = ocp.non_converged_solution
    wall = time.perf_counter() - t0
    st = sol.stats
    return {"problem": problem, "tool": f"rockit, hand-written CasADi ({K} x {N_POINTS})", "wall": wall,
            "tf": float(sol.value(ocp.T)), "status": st.get("return_status"), "points": N_POINTS * K,
            "meshes": 1, "iterations": int(st.get("iter_count", 0)), "error": None}


def table(rows: list[dict]) -> str:
    out = ["| problem | model | wall [s] | tf [s] | status | collocation points | meshes | IPOPT iterations | "
           "max relative error |", "|" + "---|" * 9]
    for r in rows:
        err = f"{r['error']:.1e}" if r["error"] is not None else "-"
        out.append(f"| `{r['problem']}` | {r['tool']} | {r['wall']:.2f} | {r['tf']:.3f} | {r['status']} | "
                   f"{r['points']} | {r['meshes']} | {r['iterations']} | {err} |")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--update", type=Path, help="rewrite this file's '## Tables' section")
    args = ap.parse_args()
    import os

    load = os.getloadavg()
    rows = [costate_refined(), costate_fixed(), rockit_hand_written(),
            costate_refined(DYMOS), costate_fixed(DYMOS), rockit_dymos()]
    when = datetime.now(timezone.utc).strftime("%Y-%m-%d")
    text = (f"{SECTION}\n\n`python bench/tables_climb.py` on {when}: {machine()}; load average "
            f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} (1/5/15 min) when the run started (the machine is "
            f"shared). One run of each, in one process, cold. The library's `{PROBLEM}` (six cubic tables: "
            f"atmosphere, aerodynamics, a 10 x 10 thrust table) and `{DYMOS}` (dymos's model: three cubic "
            "tables, atmosphere every 250 ft and a 19 x 19 thrust table, the aerodynamics as expressions) "
            "as costate solves them, and the same equations "
            "and tables written by hand in CasADi through rockit (`casadi.interpolant('bspline')`, "
            "hand-written scale factors, piecewise-constant controls); see the script's docstring.\n\n"
            + table(rows) + "\n")
    print(text)
    if args.update:
        write_section(args.update, text)


if __name__ == "__main__":
    main()
