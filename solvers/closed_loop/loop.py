"""The closed loop: solve the open-loop plan, then measure, re-plan, hold, integrate, period by period.

The returned document is an ordinary :class:`~problems.solution.Solution` whose
phases hold the *flown* trajectory: each period is one mesh interval whose
nodes are its LGR points, with the plant's states there and the held control,
so JSON, CSV, ``sample`` and the viewer work on it unchanged.  Its extra field
``closed_loop`` holds the steps, the plans, the open-loop plan, tracking errors
and constraint violations.
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import casadi as ca
import numpy as np

from problems import radau
from problems.closed_loop import STACV_KINDS, ClosedLoop
from problems.options import Options
from problems.solution import PhaseSolution, ProblemInfo, Solution, SolutionMesh, sample_phase
from problems.spec import Spec

from .. import cache
from ..bounds import magnitude, numeric_bounds
from ..model import parameter_vector
from ..solve import solve
from .horizon import Past
from .ocp import OCPController, Step
from .plant import POINTS, Period, Plant

Progress = Callable[[dict[str, Any]], None]

#: Largest relative violation (of the bound's magnitude) of a bound or path constraint that
#: still counts as met, and of a terminal condition (a held control cannot hit it exactly).
PATH_TOLERANCE = 1e-3
TERMINAL_TOLERANCE = 1e-2
#: Step statuses that count as solved ("held": the last plan flown on, as the horizon asked).
SUCCESS = ("optimal", "acceptable", "held")
PLAN_POINTS = 60
#: A phase whose plan ends within this fraction of a period is ended there.
PHASE_REMNANT = 0.05
MAX_PLANS = 200
#: A step event carries the flight so far (a document shaped like the final one) at most this
#: often, and only to a listener: the service shows it as the job's live document.
LIVE_SECONDS = 1.0


@dataclass
class Flown:
    """The periods flown in one phase."""

    phase: int
    periods: list[Period] = field(default_factory=list)


def run_closed_loop(spec: Spec, loop: ClosedLoop, parameters: Mapping[str, float] | None = None,
                    options: Options | Mapping[str, Any] | None = None,
                    progress: Progress | None = None) -> Solution:
    """Fly ``loop`` on ``spec``; never raises for numerical trouble (see :func:`solvers.solve`).
    The STACV controller kinds, which track a driver's command and make no plan, fly in
    :mod:`.stacv_flight`."""
    if loop.controller.kind in STACV_KINDS:
        from .stacv_flight import fly

        return fly(spec, loop, parameters, progress)
    started = time.perf_counter()
    report = progress or (lambda e: None)
    params = dict(parameters or {})
    if isinstance(options, Options):
        options = options.model_dump()
    opts = dict(options or {})
    report({"kind": "stage", "stage": "open-loop"})
    open_loop = solve(spec, params, opts, progress=report)
    if not open_loop.solved:
        return failed(f"the open-loop solve failed: {open_loop.message}", loop, open_loop, started,
                      open_loop.diagnostics)
    try:
        return _Flight(spec, loop, params, opts, open_loop, report, started, live=progress is not None).run()
    except Exception as err:  # numerical trouble of any kind ends as a failed document
        return failed(f"{type(err).__name__}: {err}", loop, open_loop, started,
                      [{"kind": "exception", "traceback": traceback.format_exc(limit=8)}])


def failed(message: str, loop: ClosedLoop, open_loop: Solution, started: float,
           diagnostics: list[dict[str, Any]] | None = None) -> Solution:
    """A closed loop that did not fly: no phases, the open-loop plan kept for the record."""
    return Solution(status="failed", message=message, diagnostics=diagnostics or [],
                    timing={"total": time.perf_counter() - started},
                    closed_loop={"period": loop.period, "steps": [], "plans": [],
                                 "open_loop": _plan_document(open_loop), "controller": loop.controller.kind})


def _plan_document(sol: Solution) -> dict[str, Any]:
    """The open-loop plan as it goes into the document: without its NLP point (solver state, the
    bulk of its size)."""
    return sol.model_dump(mode="json", exclude={"nlp"})


def _past(ps: PhaseSolution) -> Past:
    return Past(t0=ps.t0, tf=ps.tf, x0={k: v[0] for k, v in ps.states.items()},
                xf={k: v[-1] for k, v in ps.states.items()}, integrals=dict(ps.integrals))


def _controller(spec: Spec, loop: ClosedLoop, open_loop: Solution, params: dict[str, float],
                opts: dict[str, Any]):
    if loop.controller.kind == "linear-mpc":
        from .linear_mpc import LinearMPCController

        return LinearMPCController(spec, loop, open_loop, params)
    return OCPController(spec, loop, open_loop, params, opts)


class _Flight:
    def __init__(self, spec: Spec, loop: ClosedLoop, params: dict[str, float], opts: dict[str, Any],
                 open_loop: Solution, report: Progress, started: float, live: bool = False):
        self.spec, self.loop, self.params, self.open_loop = spec, loop, params, open_loop
        self.report, self.started = report, started
        self.live = live  # whether step events carry the flight so far
        self.last_live = -math.inf
        self.model = cache.model(spec, "continuous")
        P, self.env = parameter_vector(spec, params)
        self.P = np.asarray(P, float)
        self.S = np.array([open_loop.parameters.get(n, 0.0) for n in self.model.static_names])
        self.bounds = numeric_bounds(spec, self.model, self.env)
        self.plant = Plant(spec, loop, params, open_loop.parameters)
        self.controller = _controller(spec, loop, open_loop, params, opts)
        self.steps: list[dict[str, Any]] = []
        self.plans: list[dict[str, Any]] = []
        self.flown: list[Flown] = []
        self.failures: list[str] = []
        # Each phase's t0 and (planned) tf, for equations that use them.
        self.inputs: dict[int, list[bool]] = {}
        self.aux: dict[int, list[bool]] = {}
        self.auxiliary: set[str] = set()  # path constraints on controls that do not reach the plant
        self.t0: dict[int, float] = {}
        self.tf: dict[int, float] = {}

    # ------------------------------------------------------------------ the loop
    def run(self) -> Solution:
        loop, ol = self.loop, self.open_loop
        start = ol.phases[0].t0 if loop.start is None else loop.start
        if not ol.phases[0].t0 <= start < ol.phases[-1].tf:
            return failed(f"closed_loop.start = {start:g} lies outside the open-loop plan "
                          f"[{ol.phases[0].t0:g}, {ol.phases[-1].tf:g}]", loop, ol, self.started)
        p = next((i for i, ps in enumerate(ol.phases) if start < ps.tf), len(ol.phases) - 1)
        past = {self.spec.phases[i].name: _past(ol.phases[i]) for i in range(p)}
        self.controller.enter(p, past)
        s0, _ = sample_phase(ol.phases[p], np.array([start]))
        x = self.plant.start(p, {k: float(v[0]) for k, v in s0.items()})
        self.t0[p], self.tf[p] = ol.phases[p].t0, ol.phases[p].tf
        t, k = start, 0
        fixed_end = start + loop.duration if loop.duration is not None else None
        self.flown.append(Flown(p))
        message = ""
        while True:
            end = fixed_end if fixed_end is not None else self._plan_end()
            if end - t <= 1e-9 * max(1.0, abs(end)):
                break
            if k >= loop.max_steps:
                message = f"stopped at max_steps = {loop.max_steps} (t = {t:.6g}, the flight ends at {end:.6g})"
                break
            last_phase = p == len(self.spec.phases) - 1
            stop = end if last_phase else min(end, self.controller.phase_end())
            if not last_phase and stop - t < PHASE_REMNANT * loop.period and self.flown[-1].periods:
                # The plan ends this phase within a sliver of a period: switch now.
                p, x = self._advance(p, t, x, past)
                continue
            h = loop.period if stop - t >= 1.5 * loop.period else max(stop - t, 1e-3 * loop.period)
            measured = self.plant.measure(p, x)
            step = self.controller.step(t, measured, h)
            if step.plan is not None or step.preview is not None:
                self.plans.append({"step": k, "t": t, **self._plan(step)})
            try:
                self.tf[p] = self.controller.phase_end()
                period = self.plant.fly(p, x, step.control, t, h, self.t0[p], self.tf[p])
            except RuntimeError as err:
                self.failures.append(f"step {k} (t = {t:.6g}): the plant integration failed: {err}")
                self._record(k, t, measured, step, None)
                message = self.failures[-1]
                break
            self._planned_controls(p, period)
            self.flown[-1].periods.append(period)
            violation = self._record(k, t, measured, step, period)
            total = self._total(t, end)
            event = {"kind": "step", "step": k, "steps": total, "t": t, "status": step.status,
                     "solve_seconds": step.solve_seconds, "nlp_iterations": step.nlp_iterations,
                     "objective": step.objective, "max_violation": violation}
            if self.live and time.perf_counter() - self.last_live >= LIVE_SECONDS:
                event["solution"] = self._document(
                    f"in flight: {k + 1} of {total} steps flown (t = {t + h:.6g})").model_dump(mode="json")
                self.last_live = time.perf_counter()
            self.report(event)
            x = period.X[:, -1]
            t += h
            k += 1
            if not last_phase and t >= self.controller.phase_end() - 1e-9 * max(1.0, abs(t)):
                p, x = self._advance(p, t, x, past)
        return self._document(message)

    def _advance(self, p: int, t: float, x: np.ndarray, past: dict[str, Past]) -> tuple[int, np.ndarray]:
        """End phase ``p`` at ``t``: the controller flies the next one from the plant's state."""
        past[self.spec.phases[p].name] = self._flown_past(self.flown[-1], p)
        self.controller.enter(p + 1, past)
        self.t0[p + 1], self.tf[p + 1] = t, self.controller.phase_end()
        self.flown.append(Flown(p + 1))
        return p + 1, self._carry(p, p + 1, x)

    def _planned_controls(self, p: int, period: Period) -> None:
        """Controls that do not reach the plant (slacks) take the plan's values at the nodes."""
        plan = getattr(self.controller, "plan", None)
        if plan is None:
            return
        names = self.model.phases[p].controls
        _, c = sample_phase(plan.phase(self.spec.phases[p].name), period.times)
        for k, held in enumerate(self._inputs(p)):
            if not held and names[k] in c:
                period.U[k] = c[names[k]]

    def _inputs(self, p: int) -> list[bool]:
        if p not in self.inputs:
            self.inputs[p] = self.plant.inputs(p)
        return self.inputs[p]

    def _auxiliary(self, p: int) -> list[bool]:
        """Per path constraint of phase ``p``: whether it involves a control that never reaches the
        plant.  Such a constraint (the bunt's s >= |h - h_max1|) binds the plan's auxiliary
        variables, not the flight: it is reported, not held against the flight."""
        pm = self.model.phases[p]
        x, u = ca.SX.sym("x", pm.nx), ca.SX.sym("u", pm.nu)
        rest = [ca.SX.sym(n, pm.node.size1_in(i)) for i, n in ((2, "t"), (3, "t0"), (4, "tf"), (5, "S"), (6, "P"))]
        g = pm.node(x, u, *rest)[1]
        aux = [k for k, held in enumerate(self._inputs(p)) if not held]
        return [any(ca.depends_on(g[r], u[k]) for k in aux) for r in range(g.shape[0])]

    def _plan_end(self) -> float:
        plan = getattr(self.controller, "plan", None) or self.open_loop
        return plan.phases[-1].tf if self.loop.controller.horizon.kind == "shrinking" or \
            self.loop.controller.kind == "linear-mpc" else self.open_loop.phases[-1].tf

    def _total(self, t: float, end: float) -> int:
        return min(self.loop.max_steps, len(self.steps) + max(0, math.ceil((end - t) / self.loop.period - 1e-9) - 1))

    def _carry(self, a: int, b: int, x: np.ndarray) -> np.ndarray:
        """The plant's state across a phase boundary, by state name (links carry states by name)."""
        old = dict(zip(self.plant.model.phases[a].states, x))
        prev = self.open_loop.phases[b]
        return np.array([old.get(s, prev.states[s][0]) for s in self.plant.model.phases[b].states])

    def _flown_past(self, f: Flown, p: int) -> Past:
        pm = self.model.phases[p]
        ps = self._phase_document(f)
        return Past(t0=ps.t0, tf=ps.tf, x0={s: ps.states[s][0] for s in pm.states},
                    xf={s: ps.states[s][-1] for s in pm.states}, integrals=dict(ps.integrals))

    # --------------------------------------------------------------- recording
    def _plan(self, step: Step) -> dict[str, Any]:
        if step.preview is not None:
            return step.preview
        plan = step.plan
        assert plan is not None
        t = np.linspace(plan.phases[0].t0, plan.phases[-1].tf, PLAN_POINTS)
        s = plan.sample(t)
        return {"time": t.tolist(), "states": s["states"], "controls": s["controls"]}

    def _record(self, k: int, t: float, measured: dict[str, float], step: Step, period: Period | None) -> float:
        violation = 0.0
        if period is not None:
            violation = max([v for v, _ in self._period_violations(self.flown[-1].phase, period).values()] or [0.0])
        if step.status not in SUCCESS and not self.failures:
            self.failures.append(f"step {k} (t = {t:.6g}): the re-solve ended '{step.status}'"
                                 + (f": {step.message}" if step.message else ""))
        self.steps.append({"step": k, "t": t, "measured": measured, "control": step.control,
                           "status": step.status, "solve_seconds": step.solve_seconds,
                           "nlp_iterations": step.nlp_iterations, "objective": step.objective,
                           "max_violation": violation})
        return violation

    def _period_violations(self, phase: int, period: Period) -> dict[str, tuple[float, float]]:
        """Item -> (relative, absolute) violation of state bounds and path constraints at the period's nodes."""
        pm = self.model.phases[phase]
        b = self.bounds.phases[phase]
        X, T = period.X, period.times
        out: dict[str, tuple[float, float]] = {}
        for j, s in enumerate(pm.states):
            over = np.maximum(X[j] - b.x_hi[j], 0) + np.maximum(b.x_lo[j] - X[j], 0)
            out[f"{pm.name}.bounds.{s}"] = (float(over.max() / magnitude(b.x_lo[j], b.x_hi[j])), float(over.max()))
        if b.g_lo.size:
            # Constraints with controls see the held control: what the plant was given.
            U = period.U
            _, G, _ = pm.node.map(X.shape[1])(X, U, T[None, :], self.t0[phase], self.tf[phase], self.S, self.P)
            G = np.asarray(G)
            path = self.spec.resolved_phase(phase).path
            specs = [path[n] for n in pm.spec_path]
            if phase not in self.aux:
                self.aux[phase] = self._auxiliary(phase)
            for r, name in enumerate(pm.path_names):
                over = np.maximum(G[r] - b.g_hi[r], 0) + np.maximum(b.g_lo[r] - G[r], 0)
                scale = (specs[r].scale if r < len(specs) else None) or magnitude(b.g_lo[r], b.g_hi[r])
                key = f"{pm.name}.path.{name}"
                out[key] = (float(over.max() / scale), float(over.max()))
                if self.aux[phase][r]:
                    self.auxiliary.add(key)
        return out

    # ---------------------------------------------------------------- document
    def _phase_document(self, f: Flown) -> PhaseSolution:
        pm = self.model.phases[f.phase]
        times = np.concatenate([p.times[:-1] for p in f.periods] + [f.periods[-1].times[-1:]])
        X = np.column_stack([p.X[:, :-1] for p in f.periods] + [f.periods[-1].X[:, -1:]])
        U = np.column_stack([p.U[:, :-1] for p in f.periods])
        breaks = [float(f.periods[0].times[0])] + [float(p.times[-1]) for p in f.periods]
        weights = radau.lgr(POINTS)[1]
        integrals: dict[str, float] = {}
        if pm.integral_names:
            N = U.shape[1]
            _, _, Q = pm.node.map(N)(X[:, :N], U, times[None, :N], self.t0[f.phase], self.tf[f.phase], self.S, self.P)
            Q = np.asarray(Q)
            half = np.repeat(np.diff(breaks) / 2, POINTS)
            wq = np.tile(weights, len(f.periods)) * half
            integrals = {n: float(Q[r] @ wq) for r, n in enumerate(pm.integral_names)}
        U = np.column_stack([U, f.periods[-1].U[:, -1:]])
        return PhaseSolution(name=pm.name, t0=float(times[0]), tf=float(times[-1]), time=times.tolist(),
                             states={s: X[j].tolist() for j, s in enumerate(pm.states)},
                             controls={c: U[k].tolist() for k, c in enumerate(pm.controls)},
                             integrals=integrals, mesh=SolutionMesh(breaks=breaks, points=[POINTS] * len(f.periods)))

    def _document(self, message: str) -> Solution:
        phases = [self._phase_document(f) for f in self.flown if f.periods]
        violations = self._violations(phases)
        worst = [(k, v) for k, v in violations.items() if k not in self.auxiliary and
                 v[0] > (TERMINAL_TOLERANCE if ".final." in k else PATH_TOLERANCE)]
        failed_steps = [s for s in self.steps if s["status"] not in SUCCESS]
        if not phases:
            status, message = "failed", message or "no period was flown"
        elif self.failures and len(failed_steps) == len(self.steps):
            status, message = "failed", self.failures[0]
        elif self.failures or worst or message:
            status = "limit"
            parts = [message] if message else []
            if self.failures and self.failures[0] not in parts:
                parts.append(self.failures[0])
            if worst:
                k, (rel, ab) = max(worst, key=lambda kv: kv[1][0])
                parts.append(f"the flight violates {k} by {ab:.4g} ({rel:.2e} of its magnitude)")
            message = "; ".join(parts)
        else:
            status = "optimal"
        solve_times = [s["solve_seconds"] for s in self.steps]
        solved = [s["solve_seconds"] for s in self.steps if s["status"] != "held"]
        median = float(np.median(solved)) if solved else float("nan")
        tracking = self._tracking(phases)
        keep = sorted(set(np.linspace(0, len(self.plans) - 1, MAX_PLANS).round().astype(int).tolist())) \
            if len(self.plans) > MAX_PLANS else range(len(self.plans))
        soft = {}
        if hasattr(self.controller, "soft_violations") and phases:
            ps = phases[0]
            pm = self.model.phases[0]
            soft = self.controller.soft_violations(np.array([ps.states[s] for s in pm.states]),
                                                   np.array([ps.controls[c] for c in pm.controls]))
        doc = {
            "period": self.loop.period,
            "steps": self.steps,
            "plans": [self.plans[i] for i in keep],
            "open_loop": _plan_document(self.open_loop),
            "tracking": tracking,
            "violations": {k: v[1] for k, v in violations.items()},
            "relative_violations": {k: v[0] for k, v in violations.items()},
            # Constraints on controls that never reach the plant (slacks): shown, not held against the flight.
            "auxiliary_constraints": sorted(self.auxiliary),
            # Soft outputs of a linear MPC may be exceeded by design: reported, not held against the flight.
            "soft_output_violations": soft,
            "real_time_factor": self.loop.period / median if median > 0 else None,
            "controller": self.loop.controller.kind,
        }
        timing = {"open_loop": float(self.open_loop.timing.get("total", 0.0)),
                  "steps": float(sum(solve_times)), "total": time.perf_counter() - self.started}
        return Solution(status=status, message=message, objective=self._objective(phases), phases=phases,
                        parameters=dict(self.open_loop.parameters), timing=timing,
                        problem=ProblemInfo(name=self.spec.name, spec_hash=cache.spec_hash(self.spec),
                                            parameters={n: self.env[n] for n in self.spec.parameters}),
                        closed_loop=doc)

    def _violations(self, phases: list[PhaseSolution]) -> dict[str, tuple[float, float]]:
        out: dict[str, tuple[float, float]] = {}
        for f in self.flown:
            for period in f.periods:
                for k, v in self._period_violations(f.phase, period).items():
                    if k not in out or v[0] > out[k][0]:
                        out[k] = v
        # Terminal conditions, when the flight reached the end of a shrinking-horizon plan.
        reached = self.loop.duration is None and self.loop.controller.kind == "ocp" and \
            self.loop.controller.horizon.kind == "shrinking"
        if reached and phases and self.flown[-1].phase == len(self.spec.phases) - 1:
            b = self.bounds.phases[-1]
            pm = self.model.phases[-1]
            last = phases[-1]
            for j, s in enumerate(pm.states):
                if np.isfinite(b.xf_lo[j]) or np.isfinite(b.xf_hi[j]):
                    v = last.states[s][-1]
                    over = float(max(b.xf_lo[j] - v, v - b.xf_hi[j], 0.0))
                    typical = float(np.max(np.abs(self.open_loop.phases[-1].states[s])))
                    out[f"{pm.name}.final.{s}"] = (over / magnitude(b.x_lo[j], b.x_hi[j], typical), over)
        return out

    def _tracking(self, phases: list[PhaseSolution]) -> dict[str, float]:
        """RMS over the flown nodes of the flown state minus the open-loop plan's."""
        sums: dict[str, list[float]] = {}
        for ps in phases:
            planned = self.open_loop.sample(ps.time)["states"]
            for s, v in ps.states.items():
                if s in planned:
                    d = np.asarray(v) - np.asarray(planned[s])
                    sums.setdefault(s, []).extend((d * d).tolist())
        return {s: float(np.sqrt(np.mean(v))) for s, v in sums.items()}

    def _objective(self, phases: list[PhaseSolution]) -> float | None:
        """The spec's objective of the flown trajectory, when the flight covers every phase."""
        if len(phases) != len(self.spec.phases) or \
                abs(phases[0].t0 - self.open_loop.phases[0].t0) > 1e-9 * max(1.0, abs(phases[0].t0)):
            return None
        args: list[Any] = []
        for pm, ps in zip(self.model.phases, phases):
            args += [np.array([ps.states[s][0] for s in pm.states]), np.array([ps.states[s][-1] for s in pm.states]),
                     ps.t0, ps.tf, np.array([ps.integrals[n] for n in pm.integral_names])]
        J = float(self.model.endpoint(*args, self.S, self.P)[0])
        return -J if self.spec.objective.sense == "maximize" else J
