"""Solver options: every knob a user may set, with the defaults costate uses.

Options travel in specs (``spec.options``), in job requests (nested, dotted keys, or both) and
on the CLI as dotted keys (``--option mesh.tolerance=1e-7``).  :func:`resolve` is the one place
where they meet: the spec's options with a caller's on top, validated - for the CLI, the API and
the solver alike.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal, Mapping, Sequence

from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator

from . import expressions as ex
from .issues import SpecError, SpecIssue, format_path

if TYPE_CHECKING:
    from .spec import Spec


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True, allow_inf_nan=False)


class MeshOptions(_Strict):
    tolerance: float = Field(1e-6, gt=0, lt=1, description="Relative error tolerance of the final mesh.")
    path_tolerance: float | None = Field(
        None, gt=0, lt=1, description="Largest violation of a path constraint or state bound between nodes (of its "
        "scale) the final mesh may keep; default the smallest state tolerance. The switching-time stage of "
        "minlp sets it to what verification accepts (10 x its NLP tolerance): its 1e-10 mesh tolerance is for "
        "the dynamics.")
    max_iterations: int = Field(12, ge=0, le=100, description="Mesh refinements after the first solve.")
    initial_intervals: int = Field(10, ge=1, le=1000, description="Intervals per phase on the first mesh.")
    initial_points: int = Field(4, ge=2, le=30, description="Collocation points per interval on the first mesh.")
    min_points: int = Field(3, ge=2, le=30)
    max_points: int = Field(12, ge=3, le=30)
    max_total_points: int = Field(20_000, ge=10, le=200_000,
                                  description="Upper limit on collocation points over all phases.")
    estimate: bool = Field(True, description="Estimate the error of every solved mesh (refinement works from "
                           "it); false: no estimate, the solution says so, and max_iterations must be 0.")

    @field_validator("estimate")
    @classmethod
    def _refinement_needs_estimate(cls, value: bool, info: ValidationInfo) -> bool:
        if not value and info.data.get("max_iterations", 0) > 0:
            raise ValueError(f"mesh.estimate = false needs mesh.max_iterations = 0 (got "
                             f"{info.data['max_iterations']}): refinement works from the error estimate")
        return value


class NLPOptions(_Strict):
    tolerance: float = Field(1e-8, gt=0, lt=1, description="IPOPT tol.")
    acceptable_tolerance: float = Field(1e-6, gt=0, lt=1)
    max_iterations: int = Field(3000, ge=1, le=100_000)
    linear_solver: Literal["mumps", "spral", "ma27", "ma57", "ma86", "ma97"] = "mumps"
    print_level: int = Field(0, ge=0, le=12)
    hessian: Literal["exact", "limited-memory"] = "exact"
    control_regularization: float = Field(
        0.0, ge=0, le=1, description="Weight of a penalty on each control's differences between neighbouring "
        "collocation points (scaled controls), added to the scaled objective that IPOPT minimises but not to the "
        "reported objective: damps the node-to-node ringing of a control on a singular arc. 0 = off; 1e-6 is a "
        "start. The NLP objective in progress events includes it; minlp.strategy bonmin does not apply it.")


class MINLPOptions(_Strict):
    strategy: Literal["global", "two-phase", "bonmin"] = "global"
    relaxation: Literal["convexified", "continuous"] = "convexified"
    max_switches: int = Field(30, ge=0, le=200, description="Most switches a rounded structure may have.")
    min_dwell: float = Field(0.0, ge=0, description="Minimum arc duration after rounding.")
    starts: int = Field(24, ge=1, le=512, description="Starting points of the global search.")
    time_limit: float = Field(120.0, gt=0, description="Wall-time budget of the search [s].")
    parallel: int = Field(0, ge=0, le=64, description="Processes for the independent switching-time solves: "
                          "0 = min(2, cores), 1 = serial (always serial inside a daemonic process).")
    bonmin_grid: Literal["fixed", "free"] = Field(
        "fixed", description="Strategy bonmin: fixed intervals, or arcs of free durations (time transformation).")
    bonmin_intervals: int = Field(20, ge=1, le=1000,
                                  description="Strategy bonmin: intervals (or arcs) of the grid, one value each.")
    node_limit: int = Field(2000, ge=1, le=10_000_000, description="Strategy bonmin: branch-and-bound nodes.")
    polish: bool = Field(True, description="Strategy bonmin: optimise the switching times of its structure.")


class SearchOptions(_Strict):
    """The search around a continuous solve for the best optimum it can find (``solvers.search``)."""

    strategy: Literal["robust", "local"] = Field(
        "robust", description="robust: several starts (the spec's guess, continuation from the default "
        "parameters, diversified guesses) screened on the first mesh, the distinct optima refined, the best "
        "verified one returned and every one met listed in the solution's search block; it also re-solves a "
        "singular arc with control regularization and a control stuck on a periodic angle bound across the "
        "bound. local: the spec's guess alone (the single start of costate before 0.2).")
    max_starts: int = Field(8, ge=1, le=64, description="Most starts screened on the first mesh.")
    time_limit: float = Field(120.0, gt=0, le=86_400,
                              description="Wall time after which the search starts nothing new [s].")
    parallel: int = Field(0, ge=0, le=64, description="Processes for the starts: 0 = min(2, cores), 1 = serial "
                          "(always serial inside a daemonic process).")


class VerificationOptions(_Strict):
    mode: Literal["full", "off"] = Field(
        "full", description="full: re-simulate the control and check path constraints between nodes; off: "
        "neither (their fields stay null and each phase says it was skipped).")
    rtol: float = Field(1e-10, gt=0, lt=1e-2, description="Integrator tolerance for re-simulation.")
    samples_per_interval: int = Field(12, ge=2, le=200,
                                      description="Points per interval where path constraints are checked.")
    terminal_tolerance: float | None = Field(
        None, gt=0, lt=1, description="Largest re-simulated final-state error, per state relative to its size, "
        "of an optimal solution (a solution that misses it is at best acceptable); default 100 x mesh.tolerance "
        "(or nlp.tolerance, if larger; the library's largest is 12 x: the bunt with y_max1 = 10 km).")


class LimitOptions(_Strict):
    wall_time: float = Field(600.0, gt=0, le=86_400, description="Wall-time limit of one solve [s].")


class Options(_Strict):
    method: Literal["lgr"] = "lgr"
    scaling: Literal["auto", "none"] = "auto"
    mesh: MeshOptions = MeshOptions()
    nlp: NLPOptions = NLPOptions()
    minlp: MINLPOptions = MINLPOptions()
    search: SearchOptions = SearchOptions()
    verification: VerificationOptions = VerificationOptions()
    limits: LimitOptions = LimitOptions()


def parse_scalar(text: str) -> Any:
    """CLI/query text to a JSON scalar: numbers, booleans, else the string."""
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def resolve(spec: "Spec | None", overrides: "Options | Mapping[str, Any] | None" = None) -> Options:
    """The options a solve runs with: ``spec``'s (the defaults without a spec), with ``overrides`` on
    top - nested (``{"mesh": {"tolerance": 1e-7}}``), dotted (``{"mesh.tolerance": 1e-7}``) or both.
    An :class:`Options` is taken as it is.  Raises :class:`~problems.issues.SpecError` with every
    problem at its path (``options.mesh.tolerance``)."""
    if isinstance(overrides, Options):
        return overrides
    base = (spec.options if spec is not None else Options()).model_dump()
    try:
        return Options.model_validate(apply_dotted(base, dotted(overrides or {})))
    except ValidationError as err:
        raise SpecError([SpecIssue(f"options.{format_path(e['loc'])}" if e["loc"] else "options",
                                   unknown_option(e["loc"]) if e["type"] == "extra_forbidden"
                                   else e["msg"].removeprefix("Value error, "))
                         for e in err.errors(include_url=False)]) from None


def unknown_option(loc: Sequence[Any]) -> str:
    """"unknown option" for the key at ``loc`` (``("mesh", "tolerence")``), with a "did you mean"
    among the keys of its group (``mesh.tolerance``)."""
    model: Any = Options
    for part in loc[:-1]:
        field = model.model_fields.get(part) if isinstance(part, str) else None
        model = field.annotation if field is not None else None
        if not (isinstance(model, type) and issubclass(model, BaseModel)):
            return "unknown option"
    return f"unknown option{ex.suggest(str(loc[-1]), model.model_fields)}" if loc else "unknown option"


def dotted(options: Mapping[str, Any], prefix: str = "", depth: int = 0) -> dict[str, Any]:
    """Nested and dotted option keys alike as dotted keys, leaves only (``{"mesh": {"tolerance": 1}}``
    -> ``{"mesh.tolerance": 1}``).  Options nest two levels; anything deeper stays a value (and
    fails validation as one)."""
    out: dict[str, Any] = {}
    for key, value in options.items():
        if isinstance(value, Mapping) and depth < 4:
            out.update(dotted(value, f"{prefix}{key}.", depth + 1))
        else:
            out[f"{prefix}{key}"] = value
    return out


def apply_dotted(base: dict[str, Any], keys: Mapping[str, Any]) -> dict[str, Any]:
    """Merge ``{"mesh.tolerance": 1e-7}`` style keys into a nested options dict."""
    out = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for key, value in keys.items():
        parts = key.split(".")
        node = out
        for part in parts[:-1]:
            child = node.get(part)
            if not isinstance(child, dict):
                child = {}
            else:
                child = dict(child)
            node[part] = child
            node = child
        node[parts[-1]] = value
    return out
