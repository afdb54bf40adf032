"""The problem spec: an optimal control problem written down as data.

Structure follows GPOPS-II (phases, events, integrals, static parameters) with
dymos-style explicit phase links.  These models check *shape* (types, required
fields, no unknown keys); :mod:`problems.validate` checks *meaning* (names
resolve, bounds are ordered, links are compatible) and reports every problem
with its JSON path.

Numbers in bounds and boundary values may be written as constant expressions
of constants and parameters (``"upper": "deg(6)"``, ``"final": "h_f"``).
"""

from __future__ import annotations

from typing import Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from .options import Options

SPEC_VERSION = 1
IDENTIFIER = r"^[A-Za-z][A-Za-z0-9_]{0,63}$"

#: A number, or a constant expression of constants and parameters.
Value = Union[float, str]


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True, allow_inf_nan=False)


class Range(_Strict):
    """A free quantity with optional bounds and a guess."""

    lower: Value | None = None
    upper: Value | None = None
    guess: Value | None = None


#: A fixed value or a :class:`Range`.
Boundary = Union[Value, Range]


class Parameter(_Strict):
    """A problem parameter: fixed during a solve, changed by users or sweeps."""

    default: Value = Field(description="Its value when a job gives none.", examples=[2.0])
    description: str = ""
    unit: str = Field("", description="Its unit (checked against the expressions it appears in).",
                      examples=["m"])
    lower: float | None = Field(None, description="Smallest admissible value, if any.")
    upper: float | None = Field(None, description="Largest admissible value, if any.")
    choices: list[float] | None = Field(None, description="Admissible values, if only a few make sense.")


class StaticParameter(_Strict):
    """A static decision variable, optimised with the trajectory."""

    lower: Value | None = None
    upper: Value | None = None
    guess: Value | None = None
    scale: float | None = Field(None, gt=0)
    unit: str = ""
    description: str = ""


class State(_Strict):
    """A state of the phase: its bounds, its boundary values and its scale."""

    lower: Value | None = Field(None, description="Lower bound over the whole phase (a number or a constant "
                                                  "expression).", examples=[0, "-deg(10)"])
    upper: Value | None = Field(None, description="Upper bound over the whole phase.", examples=[100])
    initial: Boundary | None = Field(None, description="Value at t0: fixed, or a range; omitted means free.")
    final: Boundary | None = Field(None, description="Value at tf: fixed, or a range; omitted means free.")
    scale: float | None = Field(None, gt=0, description="Typical magnitude; default from bounds and guess.")
    tolerance: float | None = Field(None, gt=0, lt=1, description="Mesh error tolerance for this state.")
    unit: str = ""
    description: str = ""


class Control(_Strict):
    """A control of the phase: continuous between its bounds, or discrete (``values``)."""

    lower: Value | None = Field(None, description="Lower bound (a number or a constant expression).",
                                examples=[0])
    upper: Value | None = Field(None, description="Upper bound.", examples=["pi"])
    values: list[Value] | None = Field(
        None, description="Discrete control: the finite set of admissible values.")
    min_dwell: float | None = Field(
        None, ge=0, description="Discrete control: shortest time it keeps a value (default options.minlp.min_dwell).")
    max_switches: int | None = Field(
        None, ge=0, le=200, description="Discrete control: most switches of a rounded structure (default "
        "options.minlp.max_switches).")
    guess: Value | None = None
    scale: float | None = Field(None, gt=0)
    unit: str = ""
    description: str = ""

    @property
    def discrete(self) -> bool:
        return self.values is not None


class PathConstraint(_Strict):
    """A constraint on an expression at every node of the phase: bounds, or ``equals``."""

    expr: str = Field(description="An expression of the phase's names.", examples=["x^2 + y^2"])
    lower: Value | None = None
    upper: Value | None = None
    equals: Value | None = None
    scale: float | None = Field(None, gt=0)
    unit: str = ""
    description: str = ""


class Integral(_Strict):
    """An integral over the phase: ``{"expr": "u^2"}``, or the integrand alone (``"u^2"``)."""

    expr: str = Field(description="The integrand, an expression of the phase's names.", examples=["0.5*u^2"])
    description: str = ""

    @model_validator(mode="before")
    @classmethod
    def _from_text(cls, data: Any) -> Any:
        return {"expr": data} if isinstance(data, str) else data

    @classmethod
    def __get_pydantic_json_schema__(cls, core_schema: Any, handler: Any) -> dict[str, Any]:
        # The JSON Schema says what _from_text accepts too: the integrand alone.
        schema = handler.resolve_ref_schema(handler(core_schema))
        return {"anyOf": [{"type": "string", "description": "The integrand alone."}, dict(schema)],
                "title": "Integral", "description": schema.get("description", "")}


class TimeDomain(_Strict):
    """The phase's initial and final times: each fixed, or free within a range."""

    t0: Boundary = Field(0.0, description="Initial time: a value, or {lower, upper, guess} when free.")
    tf: Boundary = Field(description="Final time: a value, or {lower, upper, guess} when free.",
                         examples=[{"lower": 0.01, "upper": 20, "guess": 1.0}, 10])


class Mesh(_Strict):
    """Initial mesh of a phase (overrides ``options.mesh`` for this phase)."""

    intervals: int | None = Field(None, ge=1, le=1000)
    points: int | None = Field(None, ge=2, le=30)


class Guess(_Strict):
    """An initial guess: values at time points, interpolated linearly."""

    time: list[float] = Field(min_length=2, max_length=100_000)
    states: dict[str, list[float]] = {}
    controls: dict[str, list[float]] = {}


class Model(_Strict):
    """Equations shared by several phases (a phase names it in ``model``)."""

    expressions: dict[str, str] = {}
    dynamics: dict[str, str] = {}
    path: dict[str, PathConstraint] = {}
    integrals: dict[str, Integral] = {}


class Phase(_Strict):
    """A stretch of the trajectory with its own states, controls, dynamics and constraints."""

    name: str = Field(pattern=IDENTIFIER, description="The phase's name (expressions of events and "
                                                      "outputs write PHASE.x(tf), PHASE.tf).",
                      examples=["descent"])
    description: str = ""
    model: str | None = Field(None, description="Name of a shared model in the spec's 'models'.")
    time: TimeDomain
    states: dict[str, State] = Field(min_length=1, description="State name -> its bounds and boundary values.",
                                     examples=[{"x": {"initial": 0, "final": 2, "lower": 0, "upper": 100,
                                                      "unit": "m"}}])
    controls: dict[str, Control] = Field({}, description="Control name -> its bounds.",
                                         examples=[{"theta": {"lower": 0, "upper": "pi", "guess": 1.0}}])
    expressions: dict[str, str] = Field(
        {}, description="Named intermediate expressions; each may use those before it.")
    dynamics: dict[str, str] = Field({}, description="State name -> its time derivative, an expression of "
                                                     "the phase's names (every state needs one, here or in "
                                                     "its model).", examples=[{"x": "v*sin(theta)"}])
    path: dict[str, PathConstraint] = Field({}, description="Named constraints at every node.")
    integrals: dict[str, Integral] = Field({}, description="Named integrals over the phase (usable in the "
                                                          "objective and events as PHASE.NAME).")
    mesh: Mesh | None = None
    guess: Guess | None = None


class Event(_Strict):
    """A constraint over endpoint values: ``p1.x(tf)``, ``p2.tf``, integrals, statics."""

    expr: str = Field(description="An expression of endpoint values.", examples=["climb.h(tf) - cruise.h(t0)"])
    lower: Value | None = None
    upper: Value | None = None
    equals: Value | None = None
    scale: float | None = Field(None, gt=0)
    description: str = ""


class Link(_Strict):
    """Continuity between the end of one phase and the start of the next."""

    from_: str = Field(alias="from")
    to: str
    time: bool = True
    states: Literal["all"] | list[str] = "all"


class Objective(_Strict):
    """What to optimise: exactly one of ``minimize`` or ``maximize``."""

    minimize: str | None = Field(None, description="An expression of endpoint values, integrals and statics.",
                                 examples=["tf", "p2.x(tf)", "burn.fuel"])
    maximize: str | None = None
    scale: float | None = Field(None, gt=0, description="Typical magnitude of the objective.")

    @model_validator(mode="after")
    def _one_sense(self) -> "Objective":
        if (self.minimize is None) == (self.maximize is None):
            raise ValueError("give exactly one of 'minimize' or 'maximize'")
        return self

    @property
    def expr(self) -> str:
        return self.minimize if self.minimize is not None else self.maximize  # type: ignore[return-value]

    @property
    def sense(self) -> str:
        return "minimize" if self.minimize is not None else "maximize"


class Attitude(_Strict):
    """Euler angles (radians) of the vehicle marker, as phase expressions."""

    yaw: str = "0"
    pitch: str = "0"
    roll: str = "0"


class View(_Strict):
    """Hints for the 3D viewer."""

    position: list[str] | None = Field(
        None, min_length=3, max_length=3,
        description="World x, y, z (z up) as phase expressions, e.g. ['x', 'y', '-z'].")
    attitude: Attitude | None = None
    phase_space: list[str] | None = Field(None, min_length=3, max_length=3,
                                          description="Three states to plot when there is no position.")
    scale: float | None = Field(None, gt=0, description="World units per unit of position.")
    labels: dict[str, str] = {}


class Reference(_Strict):
    """A published value this problem should reproduce."""

    quantity: str = Field(description="'objective', 'p2.tf', 'max(p2.h)', 'switches', ...")
    value: float | list[float]
    tolerance: float | None = None
    relative: bool = False
    setting: str = ""
    source: str = ""


class Metadata(_Strict):
    title: str = ""
    source: str = ""
    description: str = ""
    tags: list[str] = []
    references: list[Reference] = []
    notes: str = ""


class TableAxis(_Strict):
    """One axis of a table: its strictly increasing breakpoints."""

    name: str = Field("", description="What the argument is (for messages and plots), e.g. 'M'.")
    breakpoints: list[Any] | None = Field(
        None, description="Strictly increasing; at least 2 (linear) or 4 (cubic).")
    unit: str = Field("", description="Unit of the argument, checked like other units.")


class Table(_Strict):
    """Gridded data used in expressions as a function: ``CD0(M)``, ``thrust(M, h)``.

    ``values`` is nested with the first axis outermost: ``values[i][j]`` is at
    ``(axes[0].breakpoints[i], axes[1].breakpoints[j])``."""

    axes: list[TableAxis] | None = Field(None, min_length=1, max_length=4)
    values: list[Any] | None = None
    method: Literal["linear", "cubic"] = "linear"
    extrapolation: Literal["clamp", "linear", "error"] = "clamp"
    unit: str = Field("", description="Unit of the values.")
    description: str = ""
    source: str = ""
    file: str | None = Field(
        None, description="CLI only: a CSV file beside the spec holding the breakpoints and values.")


_EXAMPLE = {
    "spec_version": 1, "name": "brachistochrone", "constants": {"g": 9.81},
    "parameters": {"xf": {"default": 2.0, "unit": "m", "lower": 0.01}},
    "phases": [{"name": "descent", "time": {"t0": 0, "tf": {"lower": 0.01, "upper": 20, "guess": 1.0}},
                "states": {"x": {"initial": 0, "final": "xf", "lower": 0, "upper": 100},
                           "y": {"initial": 0, "final": 2, "lower": 0, "upper": 100},
                           "v": {"initial": 0, "lower": 0, "upper": 100}},
                "controls": {"theta": {"lower": 0, "upper": "pi", "guess": 1.0}},
                "dynamics": {"x": "v*sin(theta)", "y": "v*cos(theta)", "v": "g*cos(theta)"}}],
    "objective": {"minimize": "tf"}}


class Spec(_Strict):
    """An optimal control problem: phases (states, controls, dynamics, constraints), events,
    links and an objective; constants, parameters and tables they use; solver options.  This
    schema checks the shape; the service (and ``costate validate``) check the meaning too, every
    problem with its path (see docs/SPEC.md)."""

    model_config = ConfigDict(json_schema_extra={"examples": [_EXAMPLE]})

    spec_version: Literal[1] = Field(SPEC_VERSION, description="The spec format's version.")
    name: str = Field(pattern=r"^[a-z0-9][a-z0-9_-]{0,63}$", description="The problem's name.",
                      examples=["brachistochrone"])
    constants: dict[str, float] = Field({}, description="Named numbers used in expressions.",
                                        examples=[{"g": 9.81}])
    parameters: dict[str, Parameter] = Field({}, description="Named values a job or a sweep may set "
                                                             "(`parameters` of POST /jobs).")
    static_parameters: dict[str, StaticParameter] = Field({}, description="Decision variables constant in "
                                                                          "time, optimised with the trajectory.")
    tables: dict[str, Table] = Field({}, description="Tabulated data, called by name in expressions.")
    expressions: dict[str, str] = Field(
        {}, description="Named expressions of constants, parameters and static parameters.")
    models: dict[str, Model] = Field({}, description="Equations shared by phases (a phase's `model`).")
    phases: list[Phase] = Field(min_length=1, max_length=100, description="The phases, in time order.")
    links: list[Link] = Field([], description="Continuity of time and states between phases.")
    events: dict[str, Event] = Field({}, description="Named constraints over endpoint values.")
    objective: Objective
    view: View | None = Field(None, description="Hints for the 3D viewer.")
    options: Options = Field(Options(), description="Solver options (a job's `options` go on top).")
    metadata: Metadata = Field(Metadata(), description="Title, source, tags and published reference values.")

    @field_validator("constants")
    @classmethod
    def _finite(cls, v: dict[str, float]) -> dict[str, float]:
        import math

        for key, value in v.items():
            if not math.isfinite(value):
                raise ValueError(f"constant '{key}' must be finite")
        return v

    def phase(self, name: str) -> Phase:
        for p in self.phases:
            if p.name == name:
                return p
        raise KeyError(name)

    def sources(self, index: int, group: str) -> dict[str, tuple[str, Any]]:
        """A phase's entries of ``group`` (expressions, dynamics, path, integrals),
        its model's first, each with the JSON path it was written at."""
        ph = self.phases[index]
        out: dict[str, tuple[str, Any]] = {}
        if ph.model is not None and ph.model in self.models:
            for name, item in getattr(self.models[ph.model], group).items():
                out[name] = (f"models.{ph.model}.{group}.{name}", item)
        for name, item in getattr(ph, group).items():
            out[name] = (f"phases[{index}].{group}.{name}", item)
        return out

    def resolved_phase(self, index: int) -> Phase:
        """The phase with its model's equations merged in (phase entries win)."""
        ph = self.phases[index]
        if ph.model is None:
            return ph
        merged = {g: {k: v for k, (_, v) in self.sources(index, g).items()}
                  for g in ("expressions", "dynamics", "path", "integrals")}
        return ph.model_copy(update=merged)

    @property
    def discrete_controls(self) -> list[tuple[str, str]]:
        return [(p.name, c) for p in self.phases for c, ctl in p.controls.items() if ctl.discrete]
