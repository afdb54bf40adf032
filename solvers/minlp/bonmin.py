"""A direct MINLP: the convexified transcription on a fixed LGR grid, solved by Bonmin.

The phase with discrete controls gets ``minlp.bonmin_intervals`` equal
intervals (fractions of its free duration); on each interval the outer
convexification's weights are one binary per admissible value (the model's
``sum = 1`` path constraint makes them a one-hot choice) and are held equal on
all the interval's collocation nodes, so the control is constant per interval.
The NLP is the collocation's own (the IPOPT solver's oracle of a
:class:`~solvers.transcription.Transcription`: same scaling, bounds, guess and
document), with those equalities appended and the interval weights declared
discrete.  Bonmin's NLP branch and bound (``B-BB``: the model is not convex,
so this is a heuristic) runs within the job's remaining wall time and a node
limit; its integer solution is a switching structure on the grid, which the
pipeline then polishes by switching-time optimisation.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from problems.options import Options
from problems.solution import DiscreteControl, Solution
from problems.spec import Spec

from .. import cache, guess as guesses, verify
from ..bounds import numeric_bounds
from ..collocation import _document, _pack, _scales, ipopt_options
from ..mesh import initial_mesh
from ..model import Model, parameter_vector
from ..transcription import NLPResult, PhaseMesh, Transcription
from .arcs import Arc

#: Part of the remaining wall time Bonmin may use; the rest is for the polish and the report.
#: (Bonmin's time_limit is checked between nodes and counts CPU seconds: on a loaded machine the
#: wall time it takes may be twice the limit.)
TIME_SHARE = 0.5
#: Bonmin's objective when it has no integer solution (Cbc's infinity).
NO_SOLUTION = 1e40
#: Largest violation of a scaled constraint accepted in Bonmin's point.
FEASIBLE = 1e-6
#: Bonmin statuses that come with an integer feasible point.
WITH_SOLUTION = {"SUCCESS", "LIMIT_EXCEEDED", "USER_INTERRUPT"}
#: (Bonmin still prints its NLP0014I line per node NLP: to the job's log, like IPOPT's output.)
QUIET = {f"{k}_log_level": 0 for k in ("bb", "nlp", "lp", "milp", "oa", "fp")}


@dataclass
class GridResult:
    solution: Solution  # on the grid, the convexified model's document with ``discrete`` filled
    arcs: dict[int, list[Arc]]  # the grid's switching structure, per phase with discrete controls
    status: str  # Bonmin's return status
    seconds: float
    intervals: int


def solve_grid(spec: Spec, parameters: dict[str, float], opts: Options, reference: Solution | None,
               deadline: float) -> GridResult:
    """Bonmin on the grid, from ``reference`` (a relaxation) as the starting point where given."""
    t_start = time.perf_counter()
    m = opts.minlp
    P, env = parameter_vector(spec, parameters)
    model = cache.model(spec, "convexified")
    bounds = numeric_bounds(spec, model, env)
    meshes = []
    for i, ph in enumerate(spec.phases):
        points = ph.mesh.points if ph.mesh and ph.mesh.points else opts.mesh.initial_points
        if model.phases[i].convexified:
            meshes.append(initial_mesh(m.bonmin_intervals, points))
        else:
            meshes.append(initial_mesh(ph.mesh.intervals if ph.mesh and ph.mesh.intervals
                                       else opts.mesh.initial_intervals, points))
    guess = (guesses.from_solution(reference, spec, model, bounds, meshes) if reference is not None
             else guesses.from_spec(spec, model, bounds, meshes))
    scales = _scales(spec, model, bounds, guess, P)
    # Binary weights must stay binary in the NLP's variables: no scaling of the weights.
    us = [u.copy() for u in scales.u]
    for i, pm in enumerate(model.phases):
        for idx, _ in pm.convexified.values():
            us[i][idx] = 1.0
    scales = replace(scales, u=us)
    tr = cache.transcription(model, [mm.points for mm in meshes])
    tr.prepare(ipopt_options(opts, "cold"))  # its IPOPT instance's oracle is the NLP handed to Bonmin
    w0, lbw, ubw, lbg, ubg = _pack(tr, model, bounds, guess, scales)
    p = tr.parameters(P, meshes, scales)

    rows, cols, vals, discrete = _interval_weights(tr, model, meshes)
    discrete_mask = np.zeros(tr.nw, dtype=bool)
    discrete_mask[discrete] = True
    w0[discrete_mask] = np.round(w0[discrete_mask])  # an integer start (its sum-one rows may still be off)
    remaining = max(deadline - time.perf_counter(), 1.0)
    solver = _solver(tr, rows, cols, vals, discrete_mask, opts, remaining * TIME_SHARE)
    n_eq = len(rows) // 2
    out = solver(x0=w0, lbx=lbw, ubx=ubw, lbg=np.concatenate([lbg, np.zeros(n_eq)]),
                 ubg=np.concatenate([ubg, np.zeros(n_eq)]), p=p)
    status = str(solver.stats().get("return_status", "unknown"))
    w = np.asarray(out["x"]).ravel()
    # (The Bonmin interface returns no constraint values: the collocation NLP's own, at Bonmin's point.)
    g_all = np.asarray(tr.solver.oracle()(x=w, p=p)["g"]).ravel() if np.all(np.isfinite(w)) \
        else np.full(tr.ng, np.nan)
    violation = _violation(g_all, lbg, ubg)
    found = (status in WITH_SOLUTION and np.all(np.isfinite(w)) and abs(float(out["f"])) < NO_SOLUTION
             and violation < FEASIBLE)
    if found:
        w[discrete_mask] = np.round(w[discrete_mask])
    res = NLPResult(w=w, lam_w=np.zeros(tr.nw), lam_g=np.zeros(tr.ng),
                    g=g_all, f=float(out["f"]),
                    status=("optimal" if status == "SUCCESS" else "acceptable") if found else "failed",
                    return_status=status, iterations=0, seconds=time.perf_counter() - t_start, success=found)
    sol = _document(spec, model, tr, res, meshes, scales, P, env, bounds)
    for ps in sol.phases:  # the Bonmin interface returns no multipliers: no costates to report
        ps.costates, ps.path_multipliers = {}, {}
    sol.message = f"Bonmin {status} on {m.bonmin_intervals} intervals"
    if not found:
        sol.objective = None
        sol.message += ": no integer solution"
        return GridResult(sol, {}, status, time.perf_counter() - t_start, m.bonmin_intervals)
    arcs = grid_arcs(spec, sol, model)
    single = len(spec.phases) == 1
    sol.discrete = {(c if single else f"{spec.phases[i].name}.{c}"): _discrete(spec.phases[i].name, seq, c)
                    for i, seq in arcs.items() for c in seq[0].values}
    sol.verification = verify.verify(spec, model, sol, P, env, bounds, opts, sol.verification)
    sol.timing = {"total": time.perf_counter() - t_start}
    return GridResult(sol, arcs, status, time.perf_counter() - t_start, m.bonmin_intervals)


def _violation(g: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    below = np.where(np.isfinite(lo), lo - g, 0.0)
    above = np.where(np.isfinite(hi), g - hi, 0.0)
    v = np.maximum(np.maximum(below, above), 0.0)
    return float(np.max(v, initial=0.0)) if np.all(np.isfinite(v)) else float("inf")


def _interval_weights(tr: Transcription, model: Model, meshes: list[PhaseMesh]) -> tuple[list[int], list[int], list[float], list[int]]:
    """Rows of ``A w = 0`` holding weights equal over their interval's nodes (two entries a row),
    and the decision-vector indices of the weights declared discrete (one per interval and value).
    The last weight of each control is left out of both: the model's per-node ``sum = 1`` makes it
    equal over the interval and integral already (repeating that would make the equalities dependent)."""
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    discrete: list[int] = []
    r = 0
    for i, pm in enumerate(model.phases):
        lay = tr.layouts[i]
        offsets = meshes[i].offsets()
        for idx, _ in pm.convexified.values():
            for j in idx[:-1]:
                for k in range(meshes[i].intervals):
                    first = int(lay.u[j, offsets[k]])
                    discrete.append(first)
                    for node in range(offsets[k] + 1, offsets[k + 1]):
                        rows += [r, r]
                        cols += [int(lay.u[j, node]), first]
                        vals += [1.0, -1.0]
                        r += 1
    return rows, cols, vals, discrete


def _solver(tr: Transcription, rows: list[int], cols: list[int], vals: list[float], discrete: np.ndarray,
            opts: Options, seconds: float) -> ca.Function:
    oracle = tr.solver.oracle()
    x = ca.MX.sym("w", tr.nw)
    p = ca.MX.sym("p", tr.np)
    nlp_out = oracle(x=x, p=p)
    n_eq = len(rows) // 2
    A = ca.DM.triplet(rows, cols, ca.DM(vals), n_eq, tr.nw)
    g = ca.vertcat(nlp_out["g"], ca.mtimes(A, x))
    bonmin = {"algorithm": "B-BB", "time_limit": float(seconds), "node_limit": opts.minlp.node_limit,
              "integer_tolerance": 1e-6, "number_strong_branch": 0,
              "tol": opts.nlp.tolerance, "print_level": 0, "sb": "yes", **QUIET}
    return ca.nlpsol("bonmin_grid", "bonmin", {"x": x, "p": p, "f": nlp_out["f"], "g": g},
                     {"discrete": discrete.tolist(), "bonmin": bonmin, "print_time": False,
                      "error_on_fail": False})


def grid_arcs(spec: Spec, sol: Solution, model: Model) -> dict[int, list[Arc]]:
    """The integer solution's structure: each interval's value, neighbours with equal values merged."""
    out: dict[int, list[Arc]] = {}
    for i, pm in enumerate(model.phases):
        if not pm.convexified:
            continue
        ps = sol.phases[i]
        offsets = np.concatenate([[0], np.cumsum(ps.mesh.points)]).astype(int)
        seq: list[Arc] = []
        for k in range(len(ps.mesh.points)):
            values = {c: float(np.asarray(vals)[int(np.argmax([ps.controls[f"w_{c}_{j}"][offsets[k]]
                                                                  for j in range(len(vals))]))])
                      for c, (_, vals) in pm.convexified.items()}
            a, b = ps.mesh.breaks[k], ps.mesh.breaks[k + 1]
            if seq and seq[-1].values == values:
                seq[-1].tf = b
            else:
                seq.append(Arc(values, a, b))
        out[i] = seq
    return out


def _discrete(phase: str, seq: list[Arc], control: str) -> DiscreteControl:
    values: list[float] = []
    times: list[float] = []
    for arc in seq:
        v = arc.values[control]
        if values and values[-1] == v:
            continue
        if values:
            times.append(arc.t0)
        values.append(v)
    return DiscreteControl(phase=phase, values=values, switching_times=times, switches=len(times))
