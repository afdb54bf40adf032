"""Closed-loop jobs: a plant, a controller, a sampling period, checked against a spec.

A closed loop flies a spec's optimal plan against a *plant* (the spec's own dynamics with
optional parameter mismatch, additive disturbances on the state rates, an initial
perturbation and measurement noise) under a *controller* that re-plans every sampling
period: the spec itself as a receding- or shrinking-horizon OCP, or a linear MPC of the
spec linearised about a trim point.  These models hold the description; the solvers'
``solvers.closed_loop`` runs it.

:func:`validate_closed_loop` checks a ``closed_loop`` mapping against the spec it will run
on and reports every problem at its JSON path (``closed_loop.plant.disturbance.gamma``),
with the column for expressions.  Expressions are parsed by :mod:`problems.expressions`
and checked for the names they use; nothing is evaluated here.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal, Mapping

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from . import expressions as ex
from . import tables as tb
from .environment import RULE_PHASE, Scope, constant_environment, describe_names, global_kinds
from .issues import SpecError, SpecIssue, format_path
from .options import resolve
from .schema_issues import unknown_field
from .spec import Spec

ROOT = "closed_loop"
MAX_STEPS = 5000

#: Controller kinds of the STACV hierarchy: driven by ``driver``, no open-loop plan.
STACV_KINDS = ("hierarchy", "pid", "optimal-power")
#: What those controllers read from the spec's single phase: states, controls (slips and chamber
#: pressures, the paper's u_c of eq. 43, in this order) and phase expressions.
STACV_STATES = ("X", "Y", "psi", "u", "v", "r", "phi", "p", "theta", "q", "zb", "w")
STACV_CONTROLS = ("sL", "sR", "P1", "P2", "P3", "P4")
STACV_EXPRESSIONS = ("Fx", "Fy", "Mz", "Mxc", "Myc", "Fcz", "Fz1", "Fz2", "Fz3", "Ft2", "Ft3", "Nc", "Nq",
                     "fan", "load_ratio", "soft", "z1", "z2", "z3", "Q1", "Q2", "Q3", "Q4")

NonNegative = Annotated[float, Field(ge=0)]
Positive = Annotated[float, Field(gt=0)]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Noise(_Strict):
    """Gaussian measurement noise, reproducible from its seed."""

    std: dict[str, NonNegative] = Field(
        {}, description="State -> standard deviation of the noise added to its measurement.")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="Seed of numpy's random Generator.")


class Plant(_Strict):
    """How the plant differs from the controller's model."""

    parameters: dict[str, float] = Field(
        {}, description="Problem-parameter values the plant uses (the controller keeps the job's): mismatch.")
    disturbance: dict[str, str] = Field(
        {}, description="State -> expression added to its rate; may use t and the phase's names, "
                        "e.g. '0.05*exp(-((t-10)/2)^2)'.")
    perturbation: dict[str, float] = Field(
        {}, description="State -> offset added to the plant's state when the loop starts.")
    noise: Noise = Noise()


class Horizon(_Strict):
    """The OCP controller's prediction horizon."""

    kind: Literal["receding", "shrinking"] = Field(
        "shrinking", description="receding: [t, t + length]; shrinking: [t, the spec's final time].")
    length: Positive | None = Field(None, description="Receding horizon length [s]; ignored when shrinking.")
    min_length: NonNegative = Field(
        0.0, description="Shrinking: once less than this remains [s], the last plan is flown without "
                         "re-solving (terminal conditions on a very short horizon are easily infeasible).")


class SoftOutput(_Strict):
    """An output kept in [lower, upper] by the linear MPC, with a penalised slack."""

    expression: str = Field(description="Expression of the phase's states and controls.")
    lower: float | None = None
    upper: float | None = None
    weight: Positive = Field(1e3, description="Penalty on the squared slack (and linear term).")


class LinearMPC(_Strict):
    """A QP on the spec linearised about ``trim`` and discretised exactly over the period."""

    trim: dict[str, float] = Field(
        {}, description="States and controls of the linearisation point; missing ones take the spec's "
                        "initial value or guess.")
    steps: int = Field(20, ge=1, le=500, description="Prediction steps N (the horizon is N periods).")
    Q: dict[str, NonNegative] = Field({}, description="State -> weight on its squared deviation from trim.")
    R: dict[str, NonNegative] = Field({}, description="Control -> weight on its squared deviation from trim.")
    terminal: dict[str, NonNegative] = Field(
        {}, description="State -> weight at the end of the horizon (default: the LQR's Riccati solution "
                        "when empty).")
    rate_limit: dict[str, Positive] = Field(
        {}, description="Control -> largest change per period.")
    soft_outputs: list[SoftOutput] = Field([], max_length=50)
    solver: Literal["qpoases", "osqp"] = "qpoases"


class OutputWeights(_Strict):
    """Eq. 36's weights on the output errors (squared in the cost) against eq. 35's reference."""

    u: NonNegative = Field(1e5, description="Longitudinal speed error [per (m/s)^2].")
    v: NonNegative = Field(300.0, description="Lateral speed [per (m/s)^2].")
    phi: NonNegative = Field(3e4, description="Roll [per rad^2].")
    theta: NonNegative = Field(3e4, description="Pitch [per rad^2].")
    r: NonNegative = Field(300.0, description="Yaw-rate error [per (rad/s)^2].")


class Forces(_Strict):
    """A value per generalized-force correction u^FB = [Fx, Mz, Mx,c, My,c] (eq. 32, F_y,FB = F_z,FB,c = 0)."""

    Fx: NonNegative
    Mz: NonNegative
    Mxc: NonNegative
    Myc: NonNegative


class Hierarchy(_Strict):
    """The paper's feedback module: a condensed QP (qpOASES) over ``steps`` periods, made offset-free
    by a constant state disturbance estimated from the one-step prediction error."""

    steps: int = Field(15, ge=1, le=100, description="Prediction steps N.")
    outputs: OutputWeights = OutputWeights()
    increments: Forces = Field(Forces(Fx=1e-5, Mz=1e-3, Mxc=1e-3, Myc=1e-4),
                               description="Weights on the increments of u^FB.")
    controls: Forces = Field(Forces(Fx=1e-6, Mz=1e-4, Mxc=1e-4, Myc=1e-5), description="Weights on u^FB.")
    estimator_gain: Annotated[float, Field(gt=0, le=1)] = Field(
        0.5, description="Share of the one-step prediction error added to the disturbance estimate.")


class Gains(_Strict):
    kp: float = 0.0
    ki: float = 0.0
    kd: float = Field(0.0, description="On the measured rate (roll and pitch rates; none for u and r).")


class PID(_Strict):
    """PIDs in place of the MPC: error -> generalized-force correction.  The defaults are the ones
    documented with the STACV cases (``problems/library/closed_loop/stacv-*-pid.yaml``)."""

    u: Gains = Field(Gains(kp=2400.0, ki=1200.0), description="Speed error [m/s] -> Fx [N].")
    r: Gains = Field(Gains(kp=1300.0), description="Yaw-rate error [rad/s] -> Mz [N m].")
    phi: Gains = Field(Gains(kp=12000.0, ki=2000.0, kd=3000.0), description="Roll error [rad] -> Mx,c [N m].")
    theta: Gains = Field(Gains(kp=40000.0, ki=8000.0, kd=12000.0),
                         description="Pitch error [rad] -> My,c [N m].")


class Driver(_Strict):
    """The driver's command the STACV controllers track (eq. 35: u_0 + a_x,d t, then held), with
    zero lateral speed, yaw rate, roll and pitch."""

    initial_speed: NonNegative = Field(0.0, description="Speed at t = 0 [m/s]; the vehicle starts in "
                                                        "equilibrium at it.")
    speed: NonNegative = Field(description="Speed after the ramp [m/s].")
    ramp: NonNegative = Field(0.0, description="Duration of the linear ramp from initial_speed to speed [s] "
                                               "(0: speed from the start).")


class Controller(_Strict):
    kind: Literal["ocp", "linear-mpc", "hierarchy", "pid", "optimal-power"] = "ocp"
    horizon: Horizon = Horizon()
    linear_mpc: LinearMPC | None = None
    hierarchy: Hierarchy | None = Field(None, description="kind 'hierarchy': the MPC's weights (defaults "
                                                          "when omitted).")
    pid: PID | None = Field(None, description="kind 'pid': the gains (defaults when omitted).")
    force_bounds: Forces = Field(Forces(Fx=4000.0, Mz=2000.0, Mxc=4000.0, Myc=8000.0),
                                 description="hierarchy and pid: bounds |u^FB| <= these [N, N m].")
    options: dict[str, Any] = Field(
        {}, description="Solver options of the re-solves, dotted keys as elsewhere (mesh.max_iterations=2).")


class ClosedLoop(_Strict):
    period: Positive = Field(description="Sampling period [s]: the control is held over each one.")
    duration: Positive | None = Field(None, description="Length of the flight [s]; default: to the plan's end.")
    start: float | None = Field(
        None, description="Time on the open-loop plan at which the loop starts; default the plan's t0.")
    plant: Plant = Plant()
    controller: Controller = Controller()
    max_steps: int = Field(1000, ge=1, le=MAX_STEPS, description="Hard cap on the number of periods.")
    driver: Driver | None = Field(None, description="The speed command of the STACV controller kinds.")


def validate_closed_loop(data: Mapping[str, Any], spec: Spec) -> ClosedLoop:
    """The closed loop described by ``data``, checked against ``spec``; raises
    :class:`~problems.validate.SpecError` listing every problem at its path."""
    if not isinstance(data, Mapping):
        raise SpecError([SpecIssue(ROOT, f"expected a mapping, got {type(data).__name__}")])
    try:
        loop = ClosedLoop.model_validate(data)
    except ValidationError as err:
        raise SpecError(_structural(err)) from None
    issues = _Checker(spec, loop).run()
    if issues:
        raise SpecError(issues)
    return loop


def _structural(err: ValidationError) -> list[SpecIssue]:
    out = []
    for e in err.errors(include_url=False):
        loc = [p for p in e["loc"] if not (isinstance(p, str) and p.startswith("function-"))]
        if loc and loc[-1] == "[key]":
            loc = loc[:-1]
        path = ".".join(filter(None, (ROOT, format_path(loc))))
        msg = e["msg"]
        if e["type"] == "extra_forbidden":
            msg = unknown_field(tuple(e["loc"]), ClosedLoop)
        elif e["type"] == "finite_number":
            msg = "must be a finite number (not NaN or infinity)"
        elif e["type"].endswith("_type") or e["type"].endswith("_parsing"):
            msg = f"{msg}, got {type(e.get('input')).__name__}"
        out.append(SpecIssue(path, msg))
    return out


class _Checker:
    """The semantic checks: names resolve against the spec, expressions parse in scope."""

    def __init__(self, spec: Spec, loop: ClosedLoop):
        self.spec, self.loop = spec, loop
        self.issues: list[SpecIssue] = []
        self.states = {s for p in spec.phases for s in p.states}

    def add(self, path: str, message: str) -> None:
        self.issues.append(SpecIssue(f"{ROOT}.{path}", message))

    def run(self) -> list[SpecIssue]:
        loop = self.loop
        plant = loop.plant
        self.plant_parameters(plant.parameters)
        for name in plant.perturbation:
            self.name(f"plant.perturbation.{name}", name, self.states, "state")
        for name in plant.noise.std:
            self.name(f"plant.noise.std.{name}", name, self.states, "state")
        for name, text in plant.disturbance.items():
            path = f"plant.disturbance.{name}"
            if self.name(path, name, self.states, "state"):
                for i, ph in enumerate(self.spec.phases):
                    if name in ph.states:
                        self.expression(path, text, i)
        if loop.controller.kind in STACV_KINDS:
            self.stacv(loop)
        elif loop.driver is not None:
            self.add("driver", f"only used by the controller kinds {', '.join(STACV_KINDS)}")
        if loop.duration is not None and math.ceil(loop.duration / loop.period - 1e-9) > loop.max_steps:
            self.add("duration", f"{loop.duration:g} s at a period of {loop.period:g} s takes more than "
                                 f"max_steps = {loop.max_steps} periods")
        self.controller(loop.controller)
        return self.issues

    def name(self, path: str, name: str, pool: set[str], what: str) -> bool:
        if name in pool:
            return True
        self.add(path, f"unknown {what} '{name}'{ex.suggest(name, sorted(pool))}")
        return False

    def expression(self, path: str, text: str, index: int) -> None:
        """``text`` parses and uses only names a phase equation of phase ``index`` may use."""
        try:
            tree = ex.parse(text, tb.arities(self.spec))
        except ex.ExpressionError as err:
            self.add(path, err.describe())
            return
        ph = self.spec.phases[index]
        kinds = global_kinds(self.spec) | {"t": "time", "t0": "time", "tf": "time"}
        kinds |= {n: "state" for n in ph.states} | {n: "control" for n in ph.controls}
        kinds |= {n: "expression" for n in self.spec.sources(index, "expressions")}
        where = f" (in phase '{ph.name}')" if len(self.spec.phases) > 1 else ""
        for err in Scope(kinds, rule=RULE_PHASE, elsewhere=describe_names(self.spec)).check(tree):
            self.add(path, err.describe() + where)

    def plant_parameters(self, values: Mapping[str, float]) -> None:
        try:
            constant_environment(self.spec, values)
        except SpecError as err:
            for issue in err.issues:
                self.add(f"plant.{issue.path}", issue.message)

    def stacv(self, loop: ClosedLoop) -> None:
        """The STACV kinds: the spec has the vehicle's names, the loop a driver and a duration, the
        plant differs by parameters only."""
        kind = loop.controller.kind
        if loop.driver is None:
            self.add("driver", f"required when controller.kind is '{kind}'")
        if loop.duration is None:
            self.add("duration", f"required when controller.kind is '{kind}' (there is no plan to end with)")
        if loop.start is not None:
            self.add("start", f"not used by controller.kind '{kind}': there is no open-loop plan")
        plant = loop.plant
        for name in ("disturbance", "perturbation"):
            if getattr(plant, name):
                self.add(f"plant.{name}", f"not supported by controller.kind '{kind}' (plant.parameters is)")
        if plant.noise.std:
            self.add("plant.noise", f"not supported by controller.kind '{kind}'")
        c = loop.controller
        for name, owner in (("linear_mpc", "linear-mpc"), ("hierarchy", "hierarchy"), ("pid", "pid")):
            if getattr(c, name) is not None and kind != owner:
                self.add(f"controller.{name}", f"only used when controller.kind is '{owner}'")
        if len(self.spec.phases) != 1:
            self.add("controller.kind", f"'{kind}' needs a single-phase spec (this one has "
                                        f"{len(self.spec.phases)} phases)")
            return
        ph = self.spec.phases[0]
        missing = []
        states = [n for n in STACV_STATES if n not in ph.states]
        if states:
            missing.append(f"the states {', '.join(states)}")
        if tuple(ph.controls) != STACV_CONTROLS:
            missing.append(f"the controls {', '.join(STACV_CONTROLS)} (in this order)")
        expressions = [n for n in STACV_EXPRESSIONS if n not in ph.expressions]
        if expressions:
            missing.append(f"the phase expressions {', '.join(expressions)}")
        if missing:
            self.add("controller.kind", f"'{kind}' flies the semi-track air-cushion vehicle (library 'stacv'); "
                                        f"this spec lacks {'; '.join(missing)}")

    def controller(self, c: Controller) -> None:
        if self.spec.discrete_controls:
            self.add("controller", "closed loops need continuous controls: this spec has discrete ones "
                                   f"({', '.join(f'{p}.{c}' for p, c in self.spec.discrete_controls)})")
        if c.kind in STACV_KINDS:
            pass  # checked by stacv()
        elif c.kind == "ocp":
            if c.horizon.kind == "receding" and c.horizon.length is None:
                self.add("controller.horizon.length", "a receding horizon needs its length in seconds")
            if c.horizon.kind == "receding" and len(self.spec.phases) > 1:
                self.add("controller.horizon.kind", "a receding horizon needs a single-phase spec "
                                                    f"(this one has {len(self.spec.phases)} phases): use shrinking")
            if c.linear_mpc is not None:
                self.add("controller.linear_mpc", "only used when controller.kind is 'linear-mpc'")
            self.no_stacv_sections(c)
        else:
            self.no_stacv_sections(c)
            if c.linear_mpc is None:
                self.add("controller.linear_mpc", "required when controller.kind is 'linear-mpc'")
            else:
                self.linear_mpc(c.linear_mpc)
        self.options(c.options)

    def no_stacv_sections(self, c: Controller) -> None:
        for name in ("hierarchy", "pid"):
            if getattr(c, name) is not None:
                self.add(f"controller.{name}", f"only used when controller.kind is '{name}'")

    def linear_mpc(self, m: LinearMPC) -> None:
        if len(self.spec.phases) != 1:
            self.add("controller.kind", "a linear MPC needs a single-phase spec "
                                        f"(this one has {len(self.spec.phases)} phases)")
            return
        ph = self.spec.phases[0]
        states, controls = set(ph.states), set(ph.controls)
        if not controls:
            self.add("controller.kind", "a linear MPC needs a phase with controls")
        if any(ctl.discrete for ctl in ph.controls.values()):
            self.add("controller.kind", "a linear MPC cannot drive discrete controls")
        for name in m.trim:
            self.name(f"controller.linear_mpc.trim.{name}", name, states | controls, "state or control")
        for group, pool, what in (("Q", states, "state"), ("terminal", states, "state"),
                                  ("R", controls, "control"), ("rate_limit", controls, "control")):
            for name in getattr(m, group):
                self.name(f"controller.linear_mpc.{group}.{name}", name, pool, what)
        for k, out in enumerate(m.soft_outputs):
            path = f"controller.linear_mpc.soft_outputs[{k}]"
            self.expression(f"{path}.expression", out.expression, 0)
            if out.lower is None and out.upper is None:
                self.add(path, "give lower, upper or both")
            elif out.lower is not None and out.upper is not None and out.lower > out.upper:
                self.add(f"{path}.upper", f"upper ({out.upper:g}) is below lower ({out.lower:g})")

    def options(self, options: Mapping[str, Any]) -> None:
        try:
            resolve(self.spec, options)
        except SpecError as err:
            for issue in err.issues:
                self.add(f"controller.{issue.path}", issue.message)


class Case(BaseModel):
    """A closed-loop case document: a library problem, its parameters and options, and the loop."""

    model_config = ConfigDict(extra="forbid")

    title: str = ""
    description: str = ""
    problem: str = Field(description="Name of a library problem.")
    parameters: dict[str, float] = {}
    options: dict[str, Any] = {}
    closed_loop: dict[str, Any]


def validate_case(data: Mapping[str, Any]) -> tuple[Case, Spec, ClosedLoop]:
    """A case document checked whole: the problem exists, parameters and options are the
    problem's, the loop is valid for it; raises :class:`SpecError` with every issue's path."""
    from . import library

    try:
        case = Case.model_validate(data)
    except ValidationError as err:
        raise SpecError([SpecIssue(format_path([p for p in e["loc"] if p != "[key]"]),
                                   unknown_field(tuple(e["loc"]), Case) if e["type"] == "extra_forbidden"
                                   else e["msg"])
                         for e in err.errors(include_url=False)]) from None
    try:
        spec = library.get(case.problem)
    except KeyError:
        raise SpecError([SpecIssue("problem", f"unknown library problem '{case.problem}'"
                                              f"{ex.suggest(case.problem, library.names())}")]) from None
    issues: list[SpecIssue] = []
    try:
        constant_environment(spec, case.parameters)
    except SpecError as err:
        issues += err.issues
    try:
        resolve(spec, case.options)
    except SpecError as err:
        issues += err.issues
    try:
        loop = validate_closed_loop(case.closed_loop, spec)
    except SpecError as err:
        issues += err.issues
    if issues:
        raise SpecError(issues)
    return case, spec, loop
