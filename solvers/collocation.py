"""The hp-adaptive LGR collocation solve: mesh loop, warm starts, costates, the document.

:func:`solve_collocation` is the engine behind :func:`solvers.solve` for
problems without discrete controls (and for the relaxations of those that have
them).  Built models and NLPs are cached per structure (see :mod:`.cache`), so
a second solve of the same problem with other parameter values skips the
derivative generation that dominates a first solve.
"""

from __future__ import annotations

import time
from typing import Any, Callable

import casadi as ca
import numpy as np

from problems.options import Options
from problems.solution import MeshIteration, NLPState, ProblemInfo, Solution
from problems import radau
from problems.spec import Spec

from . import cache, diagnostics, guess as guesses, ringing, sensitivity, verify
from .bounds import Bounds, numeric_bounds
from .document import document
from .mesh import IntervalErrors, PhaseSnapshot, RefineState, initial_mesh, phase_errors, refine
from .model import Model, Relaxation, parameter_vector
from .packing import pack, statics
from .scaling import default_scales, scales_of, scales_record
from .transcription import NLPResult, PhaseMesh, Scales, Transcription

Progress = Callable[[dict[str, Any]], None]

COLD = {"mu_strategy": "adaptive"}
#: Later meshes start near the previous optimum: a small barrier parameter and
#: tight bound pushes keep IPOPT from wandering to another local optimum.
#: (Measured on F-8, the bunt and Lotka-Volterra: IPOPT's warm_start_init_point
#: without good multipliers stalled F-8's second mesh for 3000 iterations.)
WARM = {"mu_init": 1e-6, "bound_push": 1e-9, "bound_frac": 1e-9, "mu_strategy": "monotone"}
#: A refined mesh from the previous mesh's point, its multipliers carried over
#: (:func:`transfer_duals`): IPOPT's warm_start_init_point, multipliers kept off their bounds as
#: little as possible.
REFINE = {**WARM, "warm_start_init_point": "yes", "warm_start_bound_push": 1e-9, "warm_start_bound_frac": 1e-9,
          "warm_start_slack_bound_push": 1e-9, "warm_start_slack_bound_frac": 1e-9,
          "warm_start_mult_bound_push": 1e-9}
#: A start from an earlier solve's own NLP point on the same mesh (its primal and dual values,
#: same scaling): as close to the optimum as IPOPT can start.  (A smaller barrier parameter than
#: 1e-9 did not cut Goddard's or F-8's iterations further.)
DUAL = {**REFINE, "mu_init": 1e-9}
#: A refinement whose previous mesh had dynamics errors within this many times the tolerance starts with
#: DUAL's barrier parameter (the bunt's last refinements 10-14 -> 2-7 IPOPT iterations); earlier,
#: farther ones with REFINE's (1e-9 there doubled flight-level-climb's iterations on its first meshes), but in
#: a solve restarted from another solve's point, whose meshes are all near that solve's final one.
NEAR = 10.0
#: A restart from another solve whose point is far from stationary at this solve's parameters (dual
#: infeasibility above FAR: the objective's weights changed) starts with a larger barrier parameter, so
#: that the multipliers can move: the bunt W 0.5 -> 0.75 or 0.25 (dual infeasibility 1.8) took 45 and 57
#: IPOPT iterations with 1e-9, 21 and 18 with 1e-6; where the change is to bounds or initial states
#: (Goddard's thrust bound, F-8's x1(0): dual infeasibility < 1e-3) 1e-9 is better (5 against 16).
FAR = 0.1
MOVED = {**DUAL, "mu_init": 1e-6}
STARTS = {"cold": COLD, "warm": WARM, "refine": REFINE, "dual": DUAL, "moved": MOVED}
#: What a solution says when a caller switched the error estimate or the verification off
#: (a closed-loop re-solve: its plan is flown on a fixed mesh and checked against the plant).
UNESTIMATED = "fixed mesh, its error not estimated (mesh.estimate = false)"
SKIPPED = "not verified (verification.mode = off): no re-simulation, no between-node checks"


def ipopt_options(opts: Options, start: str) -> dict[str, Any]:
    """IPOPT's options for a ``start``: "cold", "warm" (a primal guess near the optimum), "refine",
    "dual" (primal and dual values of a solved mesh) or "moved" (those of another solve, far from
    stationary here)."""
    o: dict[str, Any] = {
        "tol": opts.nlp.tolerance,
        "acceptable_tol": opts.nlp.acceptable_tolerance,
        "max_iter": opts.nlp.max_iterations,
        "linear_solver": opts.nlp.linear_solver,
        "print_level": opts.nlp.print_level,
        "sb": "yes",
        "hessian_approximation": "exact" if opts.nlp.hessian == "exact" else "limited-memory",
    }
    o.update(STARTS[start])
    return o


def solve_collocation(spec: Spec, parameters: dict[str, float] | None, opts: Options,
                      progress: Progress | None = None, warm_start: Solution | None = None,
                      relaxation: Relaxation = "convexified", deadline: float | None = None,
                      stage: str = "") -> Solution:
    t_start = time.perf_counter()
    P, env = parameter_vector(spec, parameters)
    report = progress or (lambda e: None)
    model = cache.model(spec, relaxation)
    bounds = numeric_bounds(spec, model, env)
    meshes = initial_meshes(spec, opts)
    structure = structure_of(spec, relaxation)
    restart = warm_start.nlp if warm_start is not None and warm_start.nlp is not None \
        and warm_start.nlp.structure == structure else None
    if warm_start is not None:
        meshes = meshes_of(warm_start, meshes)
        guess = guesses.from_solution(warm_start, spec, model, bounds, meshes)
    else:
        guess = guesses.from_spec(spec, model, bounds, meshes)
    # A restart keeps the scaling its NLP point is expressed in.
    scales = scales_of(restart) if restart is not None else default_scales(spec, model, bounds, guess, P)
    kept: tuple[Transcription, NLPResult, list[PhaseMesh]] | None = None
    deadline = deadline or (time.perf_counter() + opts.limits.wall_time)
    memos = [RefineState() for _ in spec.phases]
    history: list[MeshIteration] = []
    timing = {"build": 0.0, "nlp": 0.0, "mesh": 0.0}
    best: Solution | None = None
    kept_errors: list[IntervalErrors] | None = None  # the estimate of best's mesh
    stop = "mesh iteration limit"
    limited = False  # a time or iteration limit ended the run
    near = False  # the last mesh's dynamics errors were within NEAR times the tolerance
    report({"kind": "stage", "stage": stage or "collocation", "mesh_max_iterations": opts.mesh.max_iterations})
    for it in range(opts.mesh.max_iterations + 1):
        remaining = deadline - time.perf_counter()
        if remaining <= 0:
            stop = "wall-time limit"
            limited = True
            break
        tr = cache.transcription(model, [m.points for m in meshes], opts.nlp.control_regularization)
        w0, lbw, ubw, lbg, ubg = pack(tr, model, bounds, guess, scales)
        p = tr.parameters(P, meshes, scales)
        sign = -1.0 if spec.objective.sense == "maximize" else 1.0
        duals, start = None, "warm" if it > 0 or warm_start is not None else "cold"
        if it == 0 and restart is not None and _fits(restart, tr, meshes):
            w0 = np.clip(np.asarray(restart.w), lbw, ubw)
            duals, start = (np.asarray(restart.lam_w), np.asarray(restart.lam_g)), "dual"
        elif it > 0 and kept is not None:
            # Near the tolerance the refined mesh's optimum is close: start as from a solved point.
            # So it is in a solve restarted from another's point: its meshes are refinements of that
            # solve's final one (F-8 x1(0) 0.466 -> 0.45: refinements 14+13+16+13+16+2 -> 9+7+6+4+3+2
            # IPOPT iterations, the same meshes and optimum).
            duals, start = transfer_duals(*kept, tr, meshes), "dual" if near or restart is not None else "refine"

        def nlp_report(e: dict[str, Any], it: int = it) -> None:
            report({**e, "mesh_iteration": it})

        built = tr.prepare(ipopt_options(opts, start))
        if it == 0 and start == "dual" and _dual_infeasibility(tr.solver, w0, *duals, p) > FAR:
            built += tr.prepare(ipopt_options(opts, "moved"))
        res = tr.solve(w0, lbw, ubw, lbg, ubg, p, scales.J, sign, deadline, report=nlp_report, duals=duals)
        if duals is not None and res.status not in ("optimal", "acceptable"):
            # The earlier point's multipliers misled IPOPT: the same mesh from its primal point alone.
            built += tr.prepare(ipopt_options(opts, "warm"))
            res0 = res
            res = tr.solve(w0, lbw, ubw, lbg, ubg, p, scales.J, sign, deadline, report=nlp_report)
            res.seconds += res0.seconds
            res.iterations += res0.iterations
        timing["build"] += built
        timing["nlp"] += res.seconds
        if not np.all(np.isfinite(res.w)):
            res.status = "failed"
        t_mesh = time.perf_counter()
        sol = document(spec, model, tr, res, meshes, scales, P, env, bounds)
        max_err: float | None = None
        if opts.mesh.estimate:
            snaps = _snapshots(spec, model, tr, res, scales, bounds, opts, sol)
            errs = [phase_errors(pm.node, meshes[i], snaps[i], statics(tr, res, scales), np.asarray(P),
                                 classify=it < opts.mesh.max_iterations, memo=memos[i], kinks=pm.kinks)
                    for i, pm in enumerate(model.phases)]
            broken = _not_finite(sol, model, errs) if sol.solved else None
            if broken is not None:
                # the estimate is meaningless where a function is not finite: the mesh's trajectory,
                # said to be unrefined, and where the model left its domain
                sol.diagnostics.append(broken)
                history.append(MeshIteration(
                    iteration=it, intervals=sum(m.intervals for m in meshes), points=sum(m.nodes for m in meshes),
                    nlp_variables=tr.nw, nlp_iterations=res.iterations, max_error=None, objective=sol.objective,
                    seconds=built + res.seconds + time.perf_counter() - t_mesh, status=res.return_status))
                timing["mesh"] += time.perf_counter() - t_mesh
                best, kept, kept_errors, limited = sol, (tr, res, meshes), None, False
                stop = f"mesh {it} not refined: {broken['message']}"
                break
            max_err = max(float(e.dynamics.max()) for e in errs)
            max_ratio = max(float(e.ratio.max()) for e in errs)
            # (a violation between nodes asks for a split there, which moves the optimum little)
            near = max(float(np.max(e.ratio[~e.by_path], initial=0.0)) for e in errs) <= NEAR
            sol.verification.max_relative_error = max_err
            sol.verification.max_path_violation = max(float(e.path.max()) for e in errs)
        timing["mesh"] += time.perf_counter() - t_mesh
        entry = MeshIteration(
            iteration=it, intervals=sum(m.intervals for m in meshes), points=sum(m.nodes for m in meshes),
            nlp_variables=tr.nw, nlp_iterations=res.iterations, max_error=max_err,
            objective=sol.objective, seconds=built + res.seconds + time.perf_counter() - t_mesh,
            status=res.return_status)
        history.append(entry)
        if progress is not None:  # (the document of every mesh costs a dump: only for a listener)
            event = {"kind": "mesh", "mesh_iteration": it, "objective": sol.objective, "points": entry.points,
                     "intervals": entry.intervals, "status": res.status, "solution": sol.model_dump(mode="json")}
            report(event if max_err is None else {**event, "max_error": max_err})
        if not sol.solved:
            limited = res.status == "limit"
            if best is None:
                best = sol
                if res.status == "failed" or res.status == "infeasible":
                    best.diagnostics = diagnostics.explain(spec, model, tr, res, bounds, scales, P, guess, meshes)
            stop = f"NLP {res.return_status} on mesh {it}"
            first = next((d["message"] for d in best.diagnostics if "message" in d), None)
            if first:
                stop += f"; {first}"
            break
        best = sol
        kept = (tr, res, meshes)
        kept_errors = errs if opts.mesh.estimate else None
        limited = False
        if not opts.mesh.estimate:
            stop = UNESTIMATED
            break
        if max_ratio <= 1.0:
            stop = "mesh tolerance met"
            break
        if it == opts.mesh.max_iterations:
            break
        new_meshes = [refine(meshes[i], errs[i], opts.mesh, memos[i]) for i in range(len(meshes))]
        if sum(m.nodes for m in new_meshes) > opts.mesh.max_total_points:
            stop = f"mesh point limit ({opts.mesh.max_total_points})"
            break
        guess = guesses.from_solution(sol, spec, model, bounds, new_meshes)
        meshes = new_meshes
    if best is None:  # the time ran out before the first mesh was solved
        best = Solution(status="limit", message=stop)
    best.mesh_history = history
    if best.solved:
        # The trajectory of the last mesh that solved; its status says how far it got.
        best.message = stop if not limited else f"{stop}; the solution is that of the last solved mesh"
        if stop != "mesh tolerance met":
            best.status = "limit" if limited else "acceptable"
        if opts.verification.mode == "full":
            t_v = time.perf_counter()
            best.verification = verify.verify(spec, model, best, P, env, bounds, opts, best.verification)
            timing["verification"] = time.perf_counter() - t_v
            missed = verify.shortfall(best.verification, opts)
            if missed and best.status == "optimal":
                best.status, best.message = "acceptable", f"{stop}, but {missed}"
        else:
            best.verification.phases = [{"phase": ph.name, "skipped": SKIPPED} for ph in best.phases]
        best.diagnostics += ringing.find(best, opts.nlp.control_regularization)
        if kept_errors is not None:
            best.diagnostics += _overshoots(best, kept_errors)
        if kept is not None:
            best.active_bounds = sensitivity.active_bounds(model, kept[0], kept[1], kept[2], scales, bounds, best)
            best.diagnostics += sensitivity.diagnostics(model, best, statics(kept[0], kept[1], scales), np.asarray(P))
        if kept is not None:
            best.nlp = _nlp_state(structure, *kept, scales)
    else:
        best.message = stop
    timing["total"] = time.perf_counter() - t_start
    best.timing = timing
    best.problem = ProblemInfo(name=spec.name, spec_hash=cache.spec_hash(spec), parameters=env_params(spec, env),
                               options=opts.model_dump(mode="json"))
    return best


def _not_finite(sol: Solution, model: Model, errors: list[IntervalErrors]) -> dict[str, Any] | None:
    """A diagnostic for the first interval where a function of the model is not finite between the
    nodes (the solve's values at the nodes are finite: an expression leaves its domain in between), or
    None."""
    for ph, pm, e in zip(sol.phases, model.phases, errors):
        if not e.nonfinite:
            continue
        k, (what, row) = next(iter(e.nonfinite.items()))
        names = {"dynamics": [f"dynamics.{x}" for x in pm.states], "path": [f"path.{n}" for n in pm.spec_path]}
        item = names.get(what, [])[row] if row < len(names.get(what, [])) else what
        a, b = ph.mesh.breaks[k], ph.mesh.breaks[k + 1]
        return {"kind": "not_finite", "phase": ph.name, "item": item, "interval": [a, b],
                "intervals": len(e.nonfinite),
                "message": f"in phase {ph.name} {item} is not finite between the nodes of [{a:.6g}, {b:.6g}]"
                           f"{f' (and in {len(e.nonfinite) - 1} more intervals)' if len(e.nonfinite) > 1 else ''}: "
                           f"an expression leaves its domain there (a square root or logarithm of a negative, "
                           f"a division by zero); bound its argument with a path constraint or guard it"}
    return None


def _overshoots(sol: Solution, errors: list[IntervalErrors]) -> list[dict[str, Any]]:
    """A diagnostic per phase with intervals where a constraint on controls is violated between nodes
    by the control polynomial's overshoot at a jump (which no refinement relieves)."""
    out = []
    for ph, e in zip(sol.phases, errors):
        ks = np.flatnonzero(e.overshoot)
        if ks.size:
            br = ph.mesh.breaks
            spans = ", ".join(f"[{br[k]:.6g}, {br[k + 1]:.6g}]" for k in ks[:5]) + (" ..." if ks.size > 5 else "")
            out.append({"kind": "control_overshoot", "phase": ph.name, "intervals": [[br[k], br[k + 1]] for k in ks],
                        "message": f"in phase {ph.name} a path constraint on controls is violated between nodes "
                                   f"on {spans}: the control polynomial overshoots at a jump there, which halving "
                                   f"does not relieve; at the collocation points it holds"})
    return out


def initial_meshes(spec: Spec, opts: Options) -> list[PhaseMesh]:
    """Every phase's first mesh: the phase's own ``mesh`` entry, else ``options.mesh``."""
    return [initial_mesh(
        (ph.mesh.intervals if ph.mesh and ph.mesh.intervals else opts.mesh.initial_intervals),
        (ph.mesh.points if ph.mesh and ph.mesh.points else opts.mesh.initial_points)) for ph in spec.phases]


def structure_of(spec: Spec, relaxation: Relaxation) -> str:
    """The key an NLP point records (:class:`~problems.solution.NLPState`): a solve of the same key
    may start from it exactly."""
    return f"{cache.structure_key(spec)}:{relaxation}"


def nlp_state(spec: Spec, relaxation: Relaxation, tr: Transcription, res: NLPResult, meshes: list[PhaseMesh],
              sc: Scales) -> NLPState:
    return _nlp_state(structure_of(spec, relaxation), tr, res, meshes, sc)


def env_params(spec: Spec, env: dict[str, float]) -> dict[str, float]:
    return {n: env[n] for n in spec.parameters}


def meshes_of(sol: Solution, default: list[PhaseMesh]) -> list[PhaseMesh]:
    """A solution's final mesh per phase (``default`` where it has none)."""
    out = []
    for i, m in enumerate(default):
        try:
            ps = sol.phases[i]
            br = np.asarray(ps.mesh.breaks)
            out.append(PhaseMesh((br - br[0]) / (br[-1] - br[0]), list(ps.mesh.points)))
        except (IndexError, ZeroDivisionError):
            out.append(m)
    return out


def transfer_duals(old: Transcription, res: NLPResult, old_meshes: list[PhaseMesh], new: Transcription,
                   meshes: list[PhaseMesh]) -> tuple[np.ndarray, np.ndarray]:
    """The multipliers of a solved mesh carried to another mesh of the same phases (same scaling).

    A node's multiplier is a quadrature weight times a function of time (the costate for the
    defects; for bounds and path constraints also times the interval length), so it is the
    function, interpolated in phase fraction, that carries over; the multipliers of the phase's
    first and last state nodes, of its times and of links, events and static parameters are
    point quantities and carry over as they are."""
    lam_w = np.zeros(new.nw)
    lam_g = np.zeros(new.ng)
    for lo, ln, mo, mn in zip(old.layouts, new.layouts, old_meshes, meshes):
        so, sn = mo.node_fractions()[:-1], mn.node_fractions()[:-1]
        wo, wn = _node_weights(mo), _node_weights(mn)
        ho, hn = wo * _node_halfwidths(mo), wn * _node_halfwidths(mn)

        def carry(values: np.ndarray, wo: np.ndarray, wn: np.ndarray) -> np.ndarray:
            return np.array([np.interp(sn, so, row / wo) for row in values]).reshape(-1, len(sn)) * wn

        lam_g[ln.defect] = carry(res.lam_g[lo.defect], wo, wn)
        if ln.ng:
            lam_g[ln.path] = carry(res.lam_g[lo.path], ho, hn)
        X = carry(res.lam_w[lo.x][:, :lo.N], ho, hn)
        X[:, 0] = res.lam_w[lo.x][:, 0]
        lam_w[ln.x[:, :ln.N]] = X
        lam_w[ln.x[:, ln.N]] = res.lam_w[lo.x[:, lo.N]]
        if ln.nu:
            lam_w[ln.u] = carry(res.lam_w[lo.u], ho, hn)
        for a, b in ((lo.t0, ln.t0), (lo.tf, ln.tf)):
            lam_w[b] = res.lam_w[a]
        lam_g[ln.duration] = res.lam_g[lo.duration]
    lam_w[new.s_index] = res.lam_w[old.s_index]
    lam_g[new.event_index] = res.lam_g[old.event_index]
    for (_, a), (_, b) in zip(old.link_index, new.link_index):
        lam_g[b] = res.lam_g[a]
    return lam_w, lam_g


def _node_weights(mesh: PhaseMesh) -> np.ndarray:
    return np.concatenate([radau.lgr(n)[1] for n in mesh.points])


def _node_halfwidths(mesh: PhaseMesh) -> np.ndarray:
    return np.concatenate([np.full(n, (mesh.fractions[k + 1] - mesh.fractions[k]) / 2)
                           for k, n in enumerate(mesh.points)])


def _dual_infeasibility(solver: ca.Function, w: np.ndarray, lam_w: np.ndarray, lam_g: np.ndarray,
                        p: np.ndarray) -> float:
    """max |grad f + J' lam_g + lam_w| at (w, p): how far a primal-dual point is from stationary."""
    _, grad = solver.get_function("nlp_grad_f")(w, p)
    _, jac = solver.get_function("nlp_jac_g")(w, p)
    stat = np.asarray(grad).ravel() + np.asarray(ca.mtimes(jac.T, lam_g)).ravel() + lam_w
    return float(np.max(np.abs(stat), initial=0.0))


def _fits(state: NLPState, tr: Transcription, meshes: list[PhaseMesh]) -> bool:
    return (state.degrees == [list(m.points) for m in meshes] and len(state.w) == tr.nw
            and len(state.lam_w) == tr.nw and len(state.lam_g) == tr.ng)


def _nlp_state(structure: str, tr: Transcription, res: NLPResult, meshes: list[PhaseMesh],
               sc: Scales) -> NLPState:
    return NLPState(structure=structure, degrees=[list(m.points) for m in meshes], scales=scales_record(sc),
                    w=res.w.tolist(), lam_w=res.lam_w.tolist(), lam_g=res.lam_g.tolist())


def _snapshots(spec: Spec, model: Model, tr: Transcription, res: NLPResult, sc: Scales, bounds: Bounds,
               opts: Options, sol: Solution) -> list[PhaseSnapshot]:
    out = []
    for i, (pm, lay) in enumerate(zip(model.phases, tr.layouts)):
        b = bounds.phases[i]
        ph = spec.resolved_phase(i)
        tol = np.array([ph.states[s].tolerance or opts.mesh.tolerance for s in pm.states])
        out.append(PhaseSnapshot(
            X=res.w[lay.x] * sc.x[i][:, None],
            U=res.w[lay.u] * sc.u[i][:, None] if lay.nu else np.zeros((0, lay.N)),
            t0=float(res.w[lay.t0] * sc.t[i]), tf=float(res.w[lay.tf] * sc.t[i]),
            x_lo=b.x_lo, x_hi=b.x_hi, g_lo=b.g_lo, g_hi=b.g_hi, g_scale=sc.g[i],
            g_control=~np.array(pm.path_state_only, dtype=bool),
            integrals=np.array([sol.phases[i].integrals[n] for n in pm.integral_names]), tolerances=tol,
            path_tolerance=opts.mesh.path_tolerance))
    return out
