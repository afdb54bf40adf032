"""A STACV closed loop (``hierarchy``, ``pid``, ``optimal-power``) as the closed-loop document.

The generic document (:mod:`.loop`) records an open-loop plan and the plan of every step; these
controllers make neither (they track the driver's command from the measured state), so the
document says so instead of faking them: ``open_loop`` is ``null``, ``plans`` is empty, and the
optional fields below carry what they do produce.

- ``phases``: the flown trajectory sampled at the period boundaries (one node per period, the
  held control; ``mesh.points`` are 1), so JSON, CSV, ``sample`` and the viewer work on it.
- ``closed_loop.steps``: per period the measured state, the control, the controller's status and
  its time; ``real_time_factor`` the period over the median of those times.
- ``closed_loop.reference``: the driver's speed command at the nodes (``tracking`` is against it,
  not against a plan: ``tracking_reference: "driver"``).
- ``closed_loop.outputs``: load distribution ratio, fan speed, terrain, powers, track loads at the
  nodes (``output_labels``, ``output_units`` say what they are); ``closed_loop.metrics``: energy, RMS speed error, attitude, load ratio and fan on each
  terrain, the speed dip, the bounds the flight leaves (``bounds_violated``, named).
"""

from __future__ import annotations

import math
import time
import traceback
from typing import Any, Callable, Mapping

import numpy as np

from problems.closed_loop import ClosedLoop
from problems.solution import PhaseSolution, ProblemInfo, Solution, SolutionMesh
from problems.spec import Spec

from .. import cache
from ..bounds import magnitude
from ..model import parameter_vector
from . import stacv

#: Outputs of the spec recorded at the nodes (the viewer's 2D panels read them): name -> (what, unit).
RECORDED = {"load_ratio": ("load distribution ratio: the cushion's share of the weight", ""),
            "fan": ("fan speed (fan curve, eq. 4)", "rad/s"),
            "soft": ("terrain under the vehicle (0 hard, 1 soft)", ""),
            "Nc": ("air-cushion power (eq. 25)", "W"), "Nq": ("track power (eq. 26)", "W"),
            "Fz1": ("guide-wheel load", "N"), "Fz2": ("left semi-track load", "N"),
            "Fz3": ("right semi-track load", "N"), "Fcz": ("cushion lift", "N")}
#: The driver's command, drawn beside them (``closed_loop.reference``).
REFERENCE = {"u_ref": ("the driver's speed command", "m/s")}
#: A step event carries the flight so far at most this often (as the generic loop's).
LIVE_SECONDS = 1.0


def fly(spec: Spec, loop: ClosedLoop, parameters: Mapping[str, float] | None = None,
        progress: Callable[[dict[str, Any]], None] | None = None) -> Solution:
    """Fly ``loop`` on ``spec``; numerical trouble ends as a failed document, never raises."""
    started = time.perf_counter()
    params = dict(parameters or {})
    last = [-math.inf]

    def report(k: int, n: int, so_far: Callable[[], stacv.Run]) -> None:
        if progress is None:
            return
        event: dict[str, Any] = {"kind": "step", "step": k, "steps": n, "t": k * loop.period}
        if time.perf_counter() - last[0] >= LIVE_SECONDS:
            event["solution"] = document(spec, loop, params, so_far(), started,
                                         f"in flight: {k + 1} of {n} steps flown").model_dump(mode="json")
            last[0] = time.perf_counter()
        progress(event)

    try:
        r = stacv.run(spec, loop, params, progress=report)
    except Exception as err:  # numerical trouble of any kind ends as a failed document
        return Solution(status="failed", message=f"{type(err).__name__}: {err}",
                        diagnostics=[{"kind": "exception", "traceback": traceback.format_exc(limit=8)}],
                        timing={"total": time.perf_counter() - started},
                        closed_loop={"period": loop.period, "steps": [], "plans": [], "open_loop": None,
                                     "controller": loop.controller.kind})
    return document(spec, loop, params, r, started)


def document(spec: Spec, loop: ClosedLoop, params: dict[str, float], r: stacv.Run, started: float,
             message: str = "") -> Solution:
    ph = spec.resolved_phase(0)
    n = len(r.step_seconds)
    steps = [{"step": k, "t": float(r.time[k]), "measured": {s: float(v[k]) for s, v in r.states.items()},
              "control": {c: float(v[k]) for c, v in r.controls.items()}, "status": r.statuses[k],
              "solve_seconds": r.step_seconds[k], "nlp_iterations": None, "objective": None,
              "max_violation": 0.0} for k in range(n)]
    violations, relative = {}, {}
    for s, v in r.states.items():
        lo = -np.inf if ph.states[s].lower is None else float(ph.states[s].lower)
        hi = np.inf if ph.states[s].upper is None else float(ph.states[s].upper)
        over = np.maximum(v - hi, 0) + np.maximum(lo - v, 0)
        key = f"{ph.name}.bounds.{s}"
        violations[key] = float(over.max())
        relative[key] = float(over.max() / magnitude(lo, hi))
        for k in range(n):  # a period's violation: at its end node
            steps[k]["max_violation"] = max(steps[k]["max_violation"], float(over[k + 1] / magnitude(lo, hi)))
    m = r.metrics
    bad = [s for s in r.statuses if s != "optimal"]
    parts = [message] if message else []
    if bad:
        parts.append(f"{len(bad)} of {n} steps ended '{bad[0]}'")
    if m["bounds_violated"]:
        parts.append("the flight leaves the bounds of " + ", ".join(m["bounds_violated"]))
    status = "optimal" if not parts else "limit"
    solve = list(r.step_seconds)
    median = float(np.median(solve)) if solve else float("nan")
    doc = {
        "period": loop.period,
        "steps": steps,
        "plans": [],
        "open_loop": None,  # these controllers track the driver, not a plan
        "tracking": {"u": m["rms_speed_error"]},
        "tracking_reference": "driver",
        "violations": violations,
        "relative_violations": relative,
        "auxiliary_constraints": [],
        "soft_output_violations": {},
        "real_time_factor": loop.period / median if median > 0 else None,
        "controller": loop.controller.kind,
        "driver": loop.driver.model_dump(mode="json") if loop.driver else None,
        "reference": {"time": r.time.tolist(), "states": {"u": r.reference.tolist()}},
        "outputs": {k: r.outputs[k].tolist() for k in RECORDED if k in r.outputs},
        "output_labels": {k: what for k, (what, _) in {**RECORDED, **REFERENCE}.items()},
        "output_units": {k: unit for k, (_, unit) in {**RECORDED, **REFERENCE}.items() if unit},
        "metrics": m,
    }
    times = r.time.tolist()
    phase = PhaseSolution(name=ph.name, t0=times[0], tf=times[-1], time=times,
                          states={s: v.tolist() for s, v in r.states.items()},
                          controls={c: v.tolist() for c, v in r.controls.items()},
                          mesh=SolutionMesh(breaks=times, points=[1] * (len(times) - 1)))
    _, env = parameter_vector(spec, params)
    return Solution(status=status, message="; ".join(parts), phases=[phase],
                    timing={"steps": float(sum(solve)), "total": time.perf_counter() - started},
                    problem=ProblemInfo(name=spec.name, spec_hash=cache.spec_hash(spec),
                                        parameters={k: env[k] for k in spec.parameters}),
                    closed_loop=doc)
