"""A closed-loop job's document, ready to draw (NumPy only, no viser).

The document's phases are the flown trajectory (drawn like any solution); its ``closed_loop``
field holds the rest: the open-loop plan (a solution document of its own, drawn as a track
beside the flown path), the plans kept from the re-solves (each a short table of states and
controls from the state measured at its step) and the per-step records and figures.  A plan
has no phase of its own: it is evaluated in the phase the flight was in at its start.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from problems.solution import Solution
from problems.spec import Spec

from .scene import Hints, Track, build_track

#: Step statuses of a re-solve that gave the controller its control ('held': it flew on with the
#: last plan, as its horizon asked).
SOLVED = (None, "optimal", "acceptable", "held")


@dataclass
class Plan:
    step: int
    t: float
    points: np.ndarray                   # (n, 3) hint values along the plan
    measured: np.ndarray | None          # (3,) hint value of the state measured at its step
    record: dict[str, Any]               # the step's record (status, solve_seconds, objective, ...)


@dataclass
class LoopView:
    controller: str
    period: float | None
    open_loop: Track | None
    plans: list[Plan]
    figures: dict[str, Any]


def loop_of(solution: Solution | None) -> dict[str, Any] | None:
    """The ``closed_loop`` field of a document, if it has one."""
    loop = (solution.model_extra or {}).get("closed_loop") if solution is not None else None
    return loop if isinstance(loop, dict) else None


def figures_of(loop: Mapping[str, Any]) -> dict[str, Any]:
    """Steps, median re-solve time, real-time factor, tracking error and violations."""
    steps = [s for s in loop.get("steps") or [] if isinstance(s, dict)]
    times = [float(s["solve_seconds"]) for s in steps if isinstance(s.get("solve_seconds"), (int, float))]
    bad = [s for s in steps if s.get("status") not in SOLVED]
    auxiliary = set(loop.get("auxiliary_constraints") or [])  # on controls the plant never sees
    violations = dict(loop.get("violations") or {})
    return {"steps": len(steps), "median_solve_seconds": statistics.median(times) if times else None,
            "real_time_factor": loop.get("real_time_factor"), "tracking": dict(loop.get("tracking") or {}),
            "violations": {k: v for k, v in violations.items() if k not in auxiliary},
            "auxiliary": {k: v for k, v in violations.items() if k in auxiliary},
            "soft_outputs": dict(loop.get("soft_output_violations") or {}), "unsolved_steps": len(bad),
            "tracking_reference": str(loop.get("tracking_reference") or "open-loop plan"),
            "metrics": {k: v for k, v in (loop.get("metrics") or {}).items() if isinstance(v, (int, float))},
            "first_unsolved": (bad[0].get("step"), bad[0].get("status")) if bad else None}


def build_loop_view(solution: Solution, spec: Spec | None, parameters: Mapping[str, Any] | None,
                    track: Track, dense_samples: int) -> LoopView | None:
    """Everything the viewer draws of a closed loop beyond the flown path; ``None`` for a document
    without a ``closed_loop`` field (an open-loop solve, or a running loop's live document)."""
    loop = loop_of(solution)
    if loop is None:
        return None
    open_loop = None
    if isinstance(loop.get("open_loop"), dict):
        plan_doc = Solution.model_validate(loop["open_loop"])
        if plan_doc.phases:
            open_loop = build_track(plan_doc, spec, parameters, dense_samples=dense_samples)
    hints = Hints(track, solution, spec, parameters)
    records = {s.get("step"): s for s in loop.get("steps") or [] if isinstance(s, dict)}
    plans = []
    for p in loop.get("plans") or []:
        if not isinstance(p, dict) or not p.get("time"):
            continue
        t = float(p.get("t", p["time"][0]))
        phase = p.get("phase") or track.phases[track.phase_at(t)].name
        record = records.get(p.get("step"), {})
        measured = None
        if isinstance(record.get("measured"), dict):
            controls = {k: [v] for k, v in (record.get("control") or {}).items()}
            measured = hints.points(phase, [t], {k: [v] for k, v in record["measured"].items()}, controls)[0]
        plans.append(Plan(step=int(p.get("step", len(plans))), t=t, record=record, measured=measured,
                          points=hints.points(phase, p["time"], p.get("states") or {}, p.get("controls") or {})))
    period = loop.get("period")
    return LoopView(controller=str(loop.get("controller", "")), open_loop=open_loop, plans=plans,
                    period=float(period) if isinstance(period, (int, float)) and math.isfinite(period) else None,
                    figures=figures_of(loop))
