"""Closed loops: the library's cases fly to the end and meet their constraints (or say where
they do not); without disturbances the loop reproduces the open-loop optimum; a linear MPC
of a linear plant with no active constraint is the discrete LQR."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import scipy.linalg

from problems import SpecError, library, validate
from problems.closed_loop import STACV_KINDS, validate_case, validate_closed_loop
from problems.solution import Solution
from solvers import run_closed_loop

STEP_KEYS = {"step", "t", "measured", "control", "status", "solve_seconds", "nlp_iterations", "objective",
             "max_violation"}


def fly(case: dict, events: list | None = None):
    case_, spec, loop = validate_case(case)
    return run_closed_loop(spec, loop, case_.parameters, case_.options,
                           progress=events.append if events is not None else None), spec, loop


#: The cases flying a plan (the STACV kinds track a driver and make none: tests/solvers/test_stacv.py).
PLANNED = [n for n in library.closed_loop_cases()
           if library.closed_loop_case(n)["closed_loop"].get("controller", {}).get("kind") not in STACV_KINDS]


@pytest.mark.parametrize("name", PLANNED)
def test_library_case_flies_to_the_end(name):
    events: list = []
    sol, spec, loop = fly(library.closed_loop_case(name), events)
    cl = sol.closed_loop
    steps = cl["steps"]
    assert steps and all(STEP_KEYS <= set(s) for s in steps)
    assert [s["step"] for s in steps] == list(range(len(steps)))
    # Runs to the end: the flown trajectory reaches the end of the flight.
    start = cl["open_loop"]["phases"][0]["t0"] if loop.start is None else loop.start
    flown_end = sol.phases[-1].tf
    assert sol.phases[0].t0 == pytest.approx(start)
    if loop.duration is not None:
        assert flown_end == pytest.approx(start + loop.duration, abs=1e-9)
    elif loop.controller.horizon.kind == "receding":  # to the open-loop plan's end
        assert flown_end == pytest.approx(cl["open_loop"]["phases"][-1]["tf"], abs=1e-9)
    else:  # a shrinking horizon ends where the last plan did (free final time)
        last_plan_end = cl["plans"][-1]["time"][-1]
        assert flown_end == pytest.approx(last_plan_end, rel=1e-6)
    # The flown document: one interval per period, the held control constant over it (the
    # bunt's slack control s never reaches the plant: it shows the plan's values).
    ph = sol.phases[0]
    assert len(ph.mesh.points) == len([s for s in steps if s["t"] < ph.tf])
    assert len(ph.time) == sum(ph.mesh.points) + 1
    mid = 0.5 * (ph.mesh.breaks[0] + ph.mesh.breaks[1])
    sampled = sol.sample([ph.mesh.breaks[0], mid])
    for c, v in steps[0]["control"].items():
        if name == "bunt-replan" and c == "s":
            continue
        assert sampled["controls"][c][0] == pytest.approx(v, abs=1e-9 * max(1, abs(v)))
        assert sampled["controls"][c][0] == pytest.approx(sampled["controls"][c][1], abs=1e-9 * max(1, abs(v)))
    # Its constraints: met, or the message names the item and the document holds its size.
    # (Constraints on controls that never reach the plant, the bunt's slack, are shown apart.)
    assert set(cl["auxiliary_constraints"]) <= set(cl["violations"])
    worst = {k: v for k, v in cl["relative_violations"].items()
             if k not in cl["auxiliary_constraints"] and v > (1e-2 if ".final." in k else 1e-3)}
    if sol.status == "optimal":
        assert not worst
        assert all(s["status"] in ("optimal", "acceptable", "held") for s in steps)
    else:
        assert sol.status == "limit" and sol.message
        assert any(k in sol.message for k in worst) or "step" in sol.message
    if name == "bunt-replan":
        assert cl["auxiliary_constraints"] == ["bunt.path.slack_above", "bunt.path.slack_below"]
    # Plans, tracking, speed figures.
    assert 1 <= len(cl["plans"]) <= 200 and all(len(p["time"]) <= 60 for p in cl["plans"])
    assert set(cl["tracking"]) == set(ph.states)
    assert cl["real_time_factor"] > 0
    assert cl["open_loop"]["status"] in ("optimal", "acceptable")
    # The document round-trips through JSON as any solution does.
    again = Solution.model_validate_json(sol.model_dump_json())
    assert again.closed_loop["violations"] == cl["violations"] and again.phases == sol.phases
    # Progress: the open-loop stage first, then one event per step in order.
    assert events[0] == {"kind": "stage", "stage": "open-loop"}
    step_events = [e for e in events if e["kind"] == "step"]
    assert [e["step"] for e in step_events] == [s["step"] for s in steps]
    assert all(e["steps"] >= e["step"] + 1 for e in step_events)


def test_flight_level_gust_is_rejected_and_recovered():
    """The gust lifts the flight-path angle; the receding-horizon loop keeps tracking."""
    case = library.closed_loop_case("flight-level-gust")
    sol, _, _ = fly(case)
    assert sol.status == "optimal"
    calm = copy.deepcopy(case)
    calm["closed_loop"]["plant"] = {}
    quiet, _, _ = fly(calm)
    # The gust costs tracking, and the loop stays close to its plan even with it.
    assert sol.closed_loop["tracking"]["h"] > quiet.closed_loop["tracking"]["h"]
    assert sol.closed_loop["tracking"]["h"] < 30.0  # a tenth of the altitude envelope's half-width
    assert sol.objective == pytest.approx(quiet.objective, rel=0.05)


def test_linear_mpc_case_keeps_rate_limits_and_reports_soft_outputs():
    case = library.closed_loop_case("attitude-mpc")
    sol, spec, loop = fly(case)
    m = loop.controller.linear_mpc
    U = {c: np.array([s["control"][c] for s in sol.closed_loop["steps"]]) for c in spec.phases[0].controls}
    for c, limit in m.rate_limit.items():
        assert np.max(np.abs(np.diff(U[c]))) <= limit * (1 + 1e-6)
    for c, ctl in spec.phases[0].controls.items():
        assert ctl.lower - 1e-9 <= U[c].min() and U[c].max() <= ctl.upper + 1e-9
    assert set(sol.closed_loop["soft_output_violations"]) == {
        f"soft_outputs[{k}] ({o.expression})" for k, o in enumerate(m.soft_outputs)}
    # The same seed gives the same flight; the noise is on the measurements only.
    again, _, _ = fly(case)
    assert [s["measured"] for s in again.closed_loop["steps"]] == [s["measured"] for s in sol.closed_loop["steps"]]
    other = copy.deepcopy(case)
    other["closed_loop"]["plant"]["noise"]["seed"] = 12
    third, _, _ = fly(other)
    assert third.closed_loop["steps"][3]["measured"] != sol.closed_loop["steps"][3]["measured"]


def shrinking(problem: str, period: float, parameters: dict | None = None):
    spec = library.get(problem)
    loop = validate_closed_loop({"period": period, "controller": {"horizon": {"kind": "shrinking"}}}, spec)
    return run_closed_loop(spec, loop, parameters or {})


def test_without_disturbance_the_closed_loop_reproduces_the_open_loop_optimum():
    sol = shrinking("flight-level-tracking", 1.0, {"horizon": 20})
    plan = sol.closed_loop["open_loop"]
    assert sol.status == "optimal"
    assert sol.objective == pytest.approx(plan["objective"], rel=1e-3)
    for s, v in sol.phases[0].states.items():
        lo, hi = {"V": (92, 170), "gamma": (-0.35, 0.44), "h": (-150, 150)}[s]
        assert abs(v[-1] - plan["phases"][0]["states"][s][-1]) < 5e-3 * (hi - lo)
        assert sol.closed_loop["tracking"][s] < 5e-3 * (hi - lo)


def test_held_control_error_shrinks_with_the_period():
    """Bryson-Denham flown with a shrinking horizon: the only difference from the plan is the
    zero-order hold, so halving the period brings the flown cost closer to J* = 4."""
    coarse = shrinking("bryson-denham", 0.1)
    fine = shrinking("bryson-denham", 0.05)
    J = coarse.closed_loop["open_loop"]["objective"]
    assert J == pytest.approx(4.0, rel=1e-6)
    e_coarse, e_fine = abs(coarse.objective - J), abs(fine.objective - J)
    assert e_fine < 0.6 * e_coarse
    assert e_fine / J < 5e-3
    # The terminal conditions x(1) = 0, v(1) = -1, met better with the shorter period.
    miss = [abs(sol.phases[0].states["x"][-1]) + abs(sol.phases[0].states["v"][-1] + 1) for sol in (coarse, fine)]
    assert miss[1] < miss[0] < 5e-3


def double_integrator() -> dict:
    return {"name": "double-integrator",
            "phases": [{"name": "main", "time": {"t0": 0, "tf": 5},
                        "states": {"x": {"initial": 1.0}, "v": {"initial": 0.0}},
                        "controls": {"u": {"lower": -1e3, "upper": 1e3}},
                        "dynamics": {"x": "v", "v": "u"}, "integrals": {"cost": "x^2 + 0.1*v^2 + 0.5*u^2"}}],
            "objective": {"minimize": "cost"}}


@pytest.mark.parametrize("solver", ["qpoases", "osqp"])
def test_linear_mpc_on_a_linear_plant_is_the_discrete_lqr(solver):
    spec = validate(double_integrator())
    h = 0.1
    loop = validate_closed_loop({"period": h, "duration": 2.0, "controller": {"kind": "linear-mpc", "linear_mpc": {
        "trim": {"x": 0, "v": 0, "u": 0}, "steps": 15, "Q": {"x": 1.0, "v": 0.1}, "R": {"u": 0.5},
        "solver": solver}}}, spec)
    sol = run_closed_loop(spec, loop)
    assert sol.status == "optimal", sol.message
    # The reference: exact ZOH discretisation and the infinite-horizon discrete LQR.
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    Ad = scipy.linalg.expm(A * h)
    Bd = np.array([[h * h / 2], [h]])  # int_0^h expm(A s) ds (0, 1)^T for the double integrator
    Q, R = np.diag([1.0, 0.1]), np.array([[0.5]])
    P = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    K = np.linalg.solve(R + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    x = np.array([1.0, 0.0])
    tol = 1e-6 if solver == "qpoases" else 1e-4
    for s in sol.closed_loop["steps"]:
        assert [s["measured"]["x"], s["measured"]["v"]] == pytest.approx(x.tolist(), abs=tol)
        u = float(-(K @ x)[0])
        assert s["control"]["u"] == pytest.approx(u, abs=tol)
        x = Ad @ x + Bd.ravel() * u
    assert sol.phases[0].states["x"][-1] == pytest.approx(x[0], abs=tol)


def test_a_bad_disturbance_fails_validation_with_its_path_and_column():
    case = library.closed_loop_case("flight-level-gust")
    case["closed_loop"]["plant"]["disturbance"]["gamma"] = "0.02*exp(-((t - 10)/2)^^2)"
    with pytest.raises(SpecError) as err:
        validate_case(case)
    (issue,) = err.value.issues
    assert issue.path == "closed_loop.plant.disturbance.gamma"
    assert "column 24" in issue.message  # the second ^
    case["closed_loop"]["plant"]["disturbance"] = {"gamma": "0.02*gust(t)"}
    with pytest.raises(SpecError) as err:
        validate_case(case)
    assert err.value.issues[0].path == "closed_loop.plant.disturbance.gamma"
    assert "column" in err.value.issues[0].message


def test_plant_mismatch_changes_the_flight_but_not_the_plan():
    base = {"period": 0.25, "duration": 1.0, "controller": {"horizon": {"kind": "shrinking"}}}
    data = double_integrator()
    data["parameters"] = {"k": {"default": 1.0}}
    data["phases"][0]["dynamics"]["v"] = "k*u"
    spec = validate(data)
    same = run_closed_loop(spec, validate_closed_loop(base, spec))
    mismatched = run_closed_loop(spec, validate_closed_loop({**base, "plant": {"parameters": {"k": 1.2}}}, spec))
    assert mismatched.closed_loop["open_loop"]["objective"] == pytest.approx(
        same.closed_loop["open_loop"]["objective"], rel=1e-9)
    assert mismatched.closed_loop["steps"][0]["control"]["u"] == pytest.approx(
        same.closed_loop["steps"][0]["control"]["u"], rel=1e-6)  # same measurement, same plan
    # The plant responds 20 % more strongly to the same first control.
    dv_same = same.closed_loop["steps"][1]["measured"]["v"]
    dv_more = mismatched.closed_loop["steps"][1]["measured"]["v"]
    assert dv_more == pytest.approx(1.2 * dv_same, rel=1e-6)
    assert math.isfinite(mismatched.objective)


def test_a_two_phase_loop_flies_through_the_phase_switch(spec_file):
    """Rest-to-rest transfer split at t = 1 into two linked phases (J* = 0.75, x(1) = 0.5): after
    the switch the re-solve drops the flown phase, whose energy enters the objective as a number."""
    from pathlib import Path

    import yaml

    doc = yaml.safe_load(Path(spec_file("two-phase-transfer")).read_text())
    doc["phases"][0]["time"]["tf"] = 1.0
    doc["phases"][1]["time"]["t0"] = 1.0
    del doc["events"]
    spec = validate(doc)
    errors = []
    for period in (0.1, 0.05):
        sol = run_closed_loop(spec, validate_closed_loop({"period": period}, spec))
        assert sol.status == "optimal", sol.message
        first, second = sol.phases
        assert (first.name, first.t0, first.tf, second.tf) == ("first", 0.0, 1.0, 2.0)
        assert len(first.mesh.points) == len(second.mesh.points) == round(1 / period)
        assert first.states["x"][-1] == pytest.approx(0.5, abs=2e-3)
        assert second.states["x"][-1] == pytest.approx(1.0, abs=1e-3)
        assert second.states["v"][-1] == pytest.approx(0.0, abs=1e-9)
        errors.append(sol.objective - 0.75)
    assert 0 < errors[1] < 0.5 * errors[0] < 1e-3  # the held control's cost, shrinking with the period


def test_a_start_outside_the_plan_fails_with_a_message():
    spec = library.get("bryson-denham")
    sol = run_closed_loop(spec, validate_closed_loop({"period": 0.1, "start": 1.5}, spec))
    assert sol.status == "failed" and "closed_loop.start = 1.5 lies outside the open-loop plan [0, 1]" in sol.message
    assert sol.phases == [] and sol.closed_loop["open_loop"]["status"] == "optimal"
