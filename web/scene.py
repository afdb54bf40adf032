"""What the viewer draws, computed from a spec and a solution document (NumPy only, no viser).

:func:`build_track` turns one solution into a :class:`Track`: per phase, dense samples of
the collocation polynomials (``Solution.sample``) and the nodes themselves, the view hints
evaluated on both (``position`` as world x, y, z with z up, or a ``phase_space`` of three
states), the vehicle's attitude where hinted, the phase boundaries and the switching times
of discrete controls, and every state, control and costate against time with its bounds.

Hint expressions are parsed and evaluated by :mod:`problems.expressions` (a small safe
evaluator over NumPy arrays): nothing a client sent is ever given to ``eval``.  A phase's
named expressions are evaluated first, in order, so that hints can use them (the bunt's
``h``).  A hint that cannot be evaluated does not stop the viewer: the track says why in
``warnings`` and falls back to the states.

Where the tracks sit in the world is :mod:`web.layout`'s; the 2D panels are :mod:`web.panels`'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from problems import expressions as ex
from problems import tables as tb
from problems.environment import evaluate, on_samples, resolve_value, solution_environment, values_on_samples
from problems.solution import PhaseSolution, Solution, sample_phase
from problems.spec import Spec

#: Dense samples per solution (all phases together), for the 3D path and the marker.
DENSE_SAMPLES = 1500


@dataclass
class PhaseTrack:
    name: str
    t0: float
    tf: float
    times: np.ndarray                    # dense sample times
    points: np.ndarray                   # (n, 3) hint values at the dense times
    angles: np.ndarray | None            # (n, 3) yaw, pitch, roll [rad] at the dense times
    node_times: np.ndarray
    node_points: np.ndarray              # (m, 3) hint values at the collocation nodes
    series: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]  # group -> name -> (t, values)
    bounds: dict[str, tuple[float | None, float | None]]          # state/control -> (lower, upper)


@dataclass
class Track:
    """One solution, ready to draw."""

    mode: str                            # "position" or "phase_space"
    axes: list[str]                      # the three hint expressions
    axis_labels: list[str]               # what to print on each axis
    axis_units: list[str]
    phases: list[PhaseTrack]
    switches: list[tuple[float, str]]    # (time, "u: 0.05 -> -0.05")
    has_attitude: bool
    status: str
    objective: float | None
    summary: dict[str, Any]
    names: dict[str, list[str]]          # group -> variable names in spec order
    units: dict[str, str]
    labels: dict[str, str]
    warnings: list[str] = field(default_factory=list)
    #: what the solver noticed in a solution that solved (a control zigzagging on a singular arc)
    notes: list[str] = field(default_factory=list)

    @property
    def t0(self) -> float:
        return self.phases[0].t0 if self.phases else 0.0

    @property
    def tf(self) -> float:
        return self.phases[-1].tf if self.phases else 0.0

    @property
    def empty(self) -> bool:
        return not self.phases

    def all_points(self) -> np.ndarray:
        pts = [p.points for p in self.phases] + [p.node_points for p in self.phases]
        pts = [p for p in pts if len(p)]
        return np.concatenate(pts) if pts else np.zeros((0, 3))

    def phase_at(self, t: float) -> int:
        for k, ph in enumerate(self.phases):
            if t <= ph.tf or k == len(self.phases) - 1:
                return k
        return 0

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray | None, str]:
        """Hint position, attitude angles and phase name at time ``t`` (linear between dense samples)."""
        ph = self.phases[self.phase_at(t)]
        t = float(np.clip(t, ph.times[0], ph.times[-1]))
        p = np.array([np.interp(t, ph.times, ph.points[:, i]) for i in range(3)])
        a = None
        if ph.angles is not None:
            a = np.array([np.interp(t, ph.times, np.unwrap(ph.angles[:, i])) for i in range(3)])
        return p, a, ph.name

    def values_at(self, t: float) -> dict[str, float]:
        """States and controls at ``t`` (from the dense samples of the phase holding ``t``)."""
        ph = self.phases[self.phase_at(t)]
        out = {}
        for group in ("states", "controls"):
            for name, (tt, vv) in ph.series.get(group, {}).items():
                out[name] = float(np.interp(t, tt, vv)) if len(tt) else float("nan")
        return out


def table_arguments(spec: Spec | None, index: int) -> list[tuple[str, ex.Node, float, float, str]]:
    """The arguments of phase ``index``'s table calls, each once per grid range: (panel name such
    as ``M in CD0, eta``, the argument's tree, the grid's first and last breakpoints, its unit)."""
    if spec is None or not spec.tables or index >= len(spec.phases):
        return []
    data = tb.data(spec)
    ph = spec.resolved_phase(index)
    texts = list(ph.expressions.values()) + list(ph.dynamics.values()) + \
        [pc.expr for pc in ph.path.values()] + [it.expr for it in ph.integrals.values()]
    found: dict[tuple[str, float, float], tuple[ex.Node, list[str], str]] = {}
    for text in texts:
        try:
            tree = ex.parse(text, tb.arities(spec))
        except ex.ExpressionError:
            continue
        for node in ex.walk(tree):
            if not isinstance(node, ex.Call) or node.func not in data:
                continue
            d = data[node.func]
            for k, arg in enumerate(node.args):
                if isinstance(arg, ex.Num):
                    continue
                key = (ex.to_text(arg), d.lower[k], d.upper[k])
                axis = spec.tables[node.func].axes[k]  # type: ignore[index]
                tables = found.setdefault(key, (arg, [], axis.unit))[1]
                if node.func not in tables:
                    tables.append(node.func)
    return [(f"{text} in {', '.join(tables)}", tree, lo, hi, unit)
            for (text, lo, hi), (tree, tables, unit) in found.items()]


def _unit_of(spec: Spec | None, text: str) -> str:
    """The unit of a hint that is a bare (or negated) state or control name."""
    if spec is None:
        return ""
    try:
        tree = ex.parse(text, tb.arities(spec))
    except ex.ExpressionError:
        return ""
    if isinstance(tree, ex.Unary) and tree.op == "-":
        tree = tree.operand
    if isinstance(tree, ex.Name):
        for ph in spec.phases:
            if tree.name in ph.states:
                return ph.states[tree.name].unit
            if tree.name in ph.controls:
                return ph.controls[tree.name].unit
    return ""


def _label_of(labels: Mapping[str, str], text: str) -> str:
    text = text.strip()
    if text in labels:
        return f"{text} ({labels[text]})"
    if text.startswith("-") and text[1:].strip() in labels:
        return f"{text} (-{labels[text[1:].strip()]})"
    return text


def _global_environment(spec: Spec | None, solution: Solution, parameters: Mapping[str, Any] | None,
                        warnings: list[str]) -> dict[str, Any]:
    """The names every phase's hints may use (:func:`problems.environment.solution_environment`)."""
    if spec is None:
        return dict(ex.BUILTIN_CONSTANTS)
    return solution_environment(spec, solution, parameters, warnings)


def _dense_times(ph: PhaseSolution, per_interval: int) -> np.ndarray:
    breaks = np.asarray(ph.mesh.breaks, dtype=float)
    if len(breaks) < 2:
        return np.asarray(ph.time, dtype=float)
    parts = [np.linspace(a, b, per_interval, endpoint=False) for a, b in zip(breaks[:-1], breaks[1:]) if b > a]
    parts.append(np.array([breaks[-1]]))
    out = np.concatenate(parts)
    node_t = np.asarray(ph.time, dtype=float)
    if len(node_t) <= 4 * len(out):
        out = np.union1d(out, node_t)
    return out


def _bound(value: Any, env: Mapping[str, Any]) -> float | None:
    if value is None:
        return None
    try:
        v = resolve_value(value, env)
    except Exception:  # noqa: BLE001
        return None
    return v if math.isfinite(v) else None


def _hint_axes(spec: Spec | None, solution: Solution) -> tuple[str, list[str], list[str]]:
    """(mode, expressions, warnings) of the 3D view."""
    view = spec.view if spec is not None else None
    if view is not None and view.position:
        return "position", list(view.position), []
    if view is not None and view.phase_space:
        return "phase_space", list(view.phase_space), []
    names: list[str] = []
    for ph in solution.phases:
        for n in ph.states:
            if n not in names:
                names.append(n)
    if len(names) >= 3:
        return "phase_space", names[:3], []
    return "phase_space", ["t", *names, *["0"] * (2 - len(names))][:3], []


def _loop_outputs(solution: Solution, phase: str) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """A closed-loop document's ``closed_loop.outputs`` (values at the flown phase's nodes; single-phase
    flights only), and its driver's reference as ``NAME_ref``: drawn as 2D panels beside the states."""
    loop = (solution.model_extra or {}).get("closed_loop")
    if not isinstance(loop, dict) or len(solution.phases) != 1 or solution.phases[0].name != phase:
        return {}
    t = np.asarray(solution.phases[0].time, float)
    out = {}
    ref = loop.get("reference") if isinstance(loop.get("reference"), dict) else {}
    items = list((loop.get("outputs") or {}).items()) if isinstance(loop.get("outputs"), dict) else []
    states = ref.get("states") if isinstance(ref.get("states"), dict) else {}
    items += [(f"{k}_ref", v) for k, v in states.items()]
    for name, values in items:
        try:
            v = np.asarray(values, float)
        except (TypeError, ValueError):
            continue
        if v.shape == t.shape:
            out[str(name)] = (t, v)
    return out


def build_track(solution: Solution, spec: Spec | None = None, parameters: Mapping[str, Any] | None = None,
                dense_samples: int = DENSE_SAMPLES) -> Track:
    """Everything the viewer draws for one solution."""
    warnings: list[str] = []
    env = _global_environment(spec, solution, parameters, warnings)
    mode, axes, _ = _hint_axes(spec, solution)
    view = spec.view if spec is not None else None
    labels = dict(view.labels) if view is not None else {}
    attitude = view.attitude if (view is not None and mode == "position") else None

    total_intervals = sum(max(1, len(p.mesh.points)) for p in solution.phases) or 1
    per_interval = int(np.clip(math.ceil(dense_samples / total_intervals), 3, 40))
    parsed_axes = []
    for text in axes:
        try:
            parsed_axes.append(ex.parse(text, tb.arities(spec)))
        except ex.ExpressionError as err:
            warnings.append(f"view hint '{text}': {err.describe()}")
            parsed_axes.append(None)
    parsed_att = None
    if attitude is not None:
        try:
            parsed_att = [ex.parse(a, tb.arities(spec)) for a in (attitude.yaw, attitude.pitch, attitude.roll)]
        except ex.ExpressionError as err:
            warnings.append(f"view attitude: {err.describe()}")

    phases: list[PhaseTrack] = []
    table_units: dict[str, str] = {}
    warned: set[str] = set()
    for index, ph in enumerate(solution.phases):
        if not ph.time or not ph.states:
            continue
        spec_index = index
        if spec is not None:
            names_in_spec = [p.name for p in spec.phases]
            spec_index = names_in_spec.index(ph.name) if ph.name in names_in_spec else len(spec.phases)
        dense_t = _dense_times(ph, per_interval)
        node_t = np.asarray(ph.time, dtype=float)
        try:
            s_dense, c_dense = sample_phase(ph, dense_t)
        except Exception as err:  # noqa: BLE001 - a malformed mesh: draw the nodes
            warnings.append(f"phase '{ph.name}': dense output failed ({err}); drawing the nodes")
            dense_t = node_t
            s_dense = {n: np.asarray(v, float) for n, v in ph.states.items()}
            c_dense = {n: np.asarray(v, float) for n, v in ph.controls.items()}
        s_nodes = {n: np.asarray(v, float) for n, v in ph.states.items()}
        c_nodes = {n: np.asarray(v, float) for n, v in ph.controls.items()}
        failed: dict[str, str] = {}  # a phase expression that fails is said once
        v_dense = values_on_samples(spec, solution, ph.name, dense_t, environment=env, states=s_dense,
                                    controls=c_dense, issues=failed)
        v_nodes = values_on_samples(spec, solution, ph.name, node_t, environment=env, states=s_nodes,
                                    controls=c_nodes, issues=failed)
        for key, message in failed.items():
            if key not in warned:
                warned.add(key)
                warnings.append(message)

        def hint(values: Mapping[str, Any], n: int) -> np.ndarray:
            cols = []
            for text, tree in zip(axes, parsed_axes):
                col = np.zeros(n)
                if tree is not None:
                    try:
                        col = on_samples(evaluate(tree, values), n)
                    except Exception as err:  # noqa: BLE001
                        key = f"{ph.name}:{text}"
                        if key not in warned:
                            warned.add(key)
                            warnings.append(f"view hint '{text}' in phase '{ph.name}': {err}")
                cols.append(col)
            return np.column_stack(cols)

        points = hint(v_dense, len(dense_t))
        node_points = hint(v_nodes, len(node_t))
        angles = None
        if parsed_att is not None:
            try:
                angles = np.column_stack([on_samples(evaluate(tr, v_dense), len(dense_t)) for tr in parsed_att])
            except Exception as err:  # noqa: BLE001
                key = f"{ph.name}:attitude"
                if key not in warned:
                    warned.add(key)
                    warnings.append(f"view attitude in phase '{ph.name}': {err}")

        series: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {"states": {}, "controls": {}, "costates": {},
                                                                      "tables": {}}
        table_bounds: dict[str, tuple[float | None, float | None]] = {}
        for key, tree, lo, hi, unit in table_arguments(spec, spec_index):
            try:  # a table's argument against its grid's range
                series["tables"][key] = (dense_t, on_samples(evaluate(tree, v_dense), len(dense_t)))
                table_bounds[key] = (lo, hi)
                table_units[key] = unit
            except Exception as err:  # noqa: BLE001
                warnings.append(f"table argument '{key}' in phase '{ph.name}': {err}")
        for n, v in s_dense.items():
            series["states"][n] = (dense_t, np.asarray(v, float))
        for n, v in c_dense.items():
            series["controls"][n] = (dense_t, np.asarray(v, float))
        for n, v in ph.costates.items():
            arr = np.asarray(v, float)
            tt = node_t[:len(arr)]
            series["costates"][n] = (tt, arr[:len(tt)])
        for n, (tt, vv) in _loop_outputs(solution, ph.name).items():
            series.setdefault("outputs", {})[n] = (tt, vv)

        bounds: dict[str, tuple[float | None, float | None]] = {}
        if spec is not None and spec_index < len(spec.phases):
            sp = spec.phases[spec_index]
            for n, st in sp.states.items():
                bounds[n] = (_bound(st.lower, env), _bound(st.upper, env))
            for n, ct in sp.controls.items():
                bounds[n] = (_bound(ct.lower, env), _bound(ct.upper, env))
        bounds.update(table_bounds)

        phases.append(PhaseTrack(name=ph.name, t0=float(ph.t0), tf=float(ph.tf), times=dense_t,
                                 points=np.nan_to_num(points), angles=angles, node_times=node_t,
                                 node_points=np.nan_to_num(node_points), series=series, bounds=bounds))

    switches: list[tuple[float, str]] = []
    for cname, dc in solution.discrete.items():
        for k, ts in enumerate(dc.switching_times):
            a = dc.values[k] if k < len(dc.values) else None
            b = dc.values[k + 1] if k + 1 < len(dc.values) else None
            what = f"{cname}: {a:g} -> {b:g}" if a is not None and b is not None else cname
            switches.append((float(ts), what))
    switches.sort()

    names: dict[str, list[str]] = {"states": [], "controls": [], "costates": [], "tables": []}
    units: dict[str, str] = {k: u for k, u in table_units.items() if u}
    for ph in solution.phases:
        for group, src in (("states", ph.states), ("controls", ph.controls), ("costates", ph.costates)):
            for n in src:
                if n not in names[group]:
                    names[group].append(n)
    for pt in phases:
        for n in pt.series.get("tables", {}):
            if n not in names["tables"]:
                names["tables"].append(n)
    outputs = [n for pt in phases for n in pt.series.get("outputs", {})]
    if outputs:  # a closed loop's recorded outputs (the STACV controllers' load ratio, fan speed, ...)
        names["outputs"] = list(dict.fromkeys(outputs))
        loop = (solution.model_extra or {}).get("closed_loop") or {}
        labels.update({k: str(v) for k, v in (loop.get("output_labels") or {}).items() if k not in labels})
        units.update({k: str(v) for k, v in (loop.get("output_units") or {}).items()})
    if spec is not None:
        for sp in spec.phases:
            units.update({n: st.unit for n, st in sp.states.items() if st.unit})
            units.update({n: ct.unit for n, ct in sp.controls.items() if ct.unit})

    last = solution.mesh_history[-1] if solution.mesh_history else None
    summary = {
        "status": solution.status,
        "objective": solution.objective,
        "tf": phases[-1].tf if phases else None,
        "mesh_iterations": len(solution.mesh_history),
        "max_error": last.max_error if last is not None else solution.verification.max_relative_error,
        "points": sum(sum(p.mesh.points) for p in solution.phases),
        "switches": sum(dc.switches or len(dc.switching_times) for dc in solution.discrete.values()),
    }
    return Track(mode=mode, axes=axes, axis_labels=[_label_of(labels, a) for a in axes],
                 axis_units=[_unit_of(spec, a) for a in axes], phases=phases, switches=switches,
                 has_attitude=parsed_att is not None and all(p.angles is not None for p in phases),
                 status=solution.status, objective=solution.objective, summary=summary, names=names,
                 units=units, labels=labels, warnings=warnings,
                 notes=solution.notes())


class Hints:
    """The view hints of ``track`` evaluated on samples a solution does not hold as phases (a
    closed loop's plans and measured states), in one of ``solution``'s phases."""

    def __init__(self, track: Track, solution: Solution, spec: Spec | None, parameters: Mapping[str, Any] | None):
        self.spec, self.track, self.solution = spec, track, solution
        self.phases = {ph.name: ph for ph in solution.phases}
        self.env = _global_environment(spec, solution, parameters, [])
        self.trees = []
        for text in track.axes:
            try:
                self.trees.append(ex.parse(text, tb.arities(spec)))
            except ex.ExpressionError:
                self.trees.append(None)

    def points(self, phase: str, times: Sequence[float], states: Mapping[str, Sequence[float]],
               controls: Mapping[str, Sequence[float]]) -> np.ndarray:
        """(n, 3) hint values; 0 on an axis that cannot be evaluated (the track has said why)."""
        ph = self.phases.get(phase) or next(iter(self.phases.values()))
        t = np.asarray(times, dtype=float)
        values = values_on_samples(self.spec, self.solution, ph.name, t, environment=self.env, states=states,
                                   controls=controls)
        cols = []
        for tree in self.trees:
            try:
                cols.append(on_samples(evaluate(tree, values), len(t)) if tree is not None else np.zeros(len(t)))
            except Exception:  # noqa: BLE001 - a name the plan lacks: that axis stays at 0
                cols.append(np.zeros(len(t)))
        return np.nan_to_num(np.column_stack(cols)) if len(t) else np.zeros((0, 3))
