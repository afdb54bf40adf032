"""The STACV experiments of the paper (section 4) under its three controllers, on the full
nonlinear plant: the paper's findings as measured assertions.

Case 1 (acceleration, soft terrain 0 -> 2.5 m/s in 5 s, then hold): the hierarchy (MPC) tracks
the speed best, the optimal-power module alone (OPT) uses the least energy but does not follow
the reference, roll and pitch stay near zero under MPC.  Case 2 (joint road, 1 m/s, hard road
then soft terrain from x = 3 m, i.e. t = 3 s): on the hard road the cushion carries almost no
load, after the change the fan runs and the cushion takes part of the load, and MPC keeps the
speed with a smaller dip than PID.

The six flights are the library's closed-loop cases ``stacv-acceleration[-pid|-opt]`` and
``stacv-joint-road[-pid|-opt]``, flown by ``run_closed_loop`` as a job or ``costate closed-loop``
would; the figures are the document's ``closed_loop.metrics``."""

from __future__ import annotations

import pytest

from problems import library
from problems.closed_loop import validate_case
from solvers import run_closed_loop

SPEC = library.get("stacv")
#: Controller -> the suffix of its case name.
CONTROLLERS = {"mpc": "", "pid": "-pid", "opt": "-opt"}


class Flown:
    """A case's closed-loop document, its metrics at hand."""

    def __init__(self, name: str):
        case, spec, loop = validate_case(library.closed_loop_case(name))
        self.solution = run_closed_loop(spec, loop, case.parameters, case.options)
        self.metrics = self.solution.closed_loop["metrics"]


def fly(experiment: str) -> dict[str, Flown]:
    return {c: Flown(f"stacv-{experiment}{suffix}") for c, suffix in CONTROLLERS.items()}


@pytest.fixture(scope="module")
def case1():
    return fly("acceleration")


@pytest.fixture(scope="module")
def case2():
    return fly("joint-road")


@pytest.mark.parametrize("experiment", ["acceleration", "joint-road"])
def test_the_three_cases_of_an_experiment_differ_in_the_controller_only(experiment):
    """The comparison is fair: the same problem, parameters, driver, period and duration."""
    cases = [dict(library.closed_loop_case(f"stacv-{experiment}{s}")) for s in CONTROLLERS.values()]
    kinds = []
    for c in cases:
        c.pop("title"), c.pop("description")
        kinds.append(c["closed_loop"].pop("controller")["kind"])
    assert kinds == ["hierarchy", "pid", "optimal-power"]
    assert cases[0] == cases[1] == cases[2]


def test_case1_mpc_tracks_the_speed_best(case1):
    rms = {c: r.metrics["rms_speed_error"] for c, r in case1.items()}
    assert rms["mpc"] < rms["pid"] and rms["mpc"] < rms["opt"], rms
    assert case1["mpc"].metrics["final_speed"] == pytest.approx(2.5, abs=0.01)


def test_case1_opt_uses_the_least_energy_and_does_not_follow(case1):
    energy = {c: r.metrics["energy"] for c, r in case1.items()}
    assert energy["opt"] < energy["mpc"] and energy["opt"] < energy["pid"], energy
    assert case1["opt"].metrics["rms_speed_error"] > 0.5
    assert case1["opt"].metrics["final_speed"] < 2.0


def test_case1_mpc_keeps_roll_and_pitch_near_zero(case1):
    m = case1["mpc"].metrics
    # The run starts at rest nose-down in the snow (pitch 0.078 rad); the cushion levels it.  After
    # 2 s: roll within 0.3 deg, pitch within 1.7 deg (its largest, some 1.1 deg, where the ramp ends).
    assert m["max_abs_roll_after_2s"] < 0.005 and m["max_abs_pitch_after_2s"] < 0.03, m


@pytest.mark.parametrize("name", ["case1", "case2"])
def test_every_flight_holds_the_spec_bounds(name, request):
    for c, r in request.getfixturevalue(name).items():
        assert r.metrics["bounds_violated"] == [], (c, r.metrics["bounds_violated"])
        assert r.solution.status == "optimal", (c, r.solution.message)
        assert r.solution.closed_loop["real_time_factor"] > 0, c  # (how fast: BENCHMARKS.md, not a test)


def test_the_document_of_a_flight(case2):
    """The closed-loop document without plans: steps with the generic loop's keys, the held control
    constant over each period and equal to the step's, the figures of the run."""
    sol = case2["pid"].solution
    cl = sol.closed_loop
    assert cl["open_loop"] is None and cl["plans"] == [] and cl["controller"] == "pid"
    keys = {"step", "t", "measured", "control", "status", "solve_seconds", "nlp_iterations", "objective",
            "max_violation"}
    assert all(keys <= set(s) for s in cl["steps"]) and len(cl["steps"]) == 160
    ph = sol.phases[0]
    assert ph.time == pytest.approx([0.05 * k for k in range(161)])
    for k in (0, 60, 159):
        step = cl["steps"][k]
        t = ph.time[k]
        sampled = sol.sample([t + 0.01, t + 0.04])
        for c, v in step["control"].items():
            assert sampled["controls"][c] == pytest.approx([v, v], abs=1e-12), (k, c)
        assert step["measured"] == {s: pytest.approx(ph.states[s][k]) for s in ph.states}
    assert cl["reference"]["states"]["u"] == pytest.approx([1.0] * 161)
    assert cl["tracking"]["u"] == pytest.approx(case2["pid"].metrics["rms_speed_error"])
    assert set(cl["violations"]) == {f"run.bounds.{s}" for s in ph.states}


def test_case2_hard_road_no_cushion_then_the_fan_starts(case2):
    for c, r in case2.items():
        m = r.metrics
        assert m["load_ratio_hard"] < 0.02, (c, m)
        assert 0.5 < m["load_ratio_soft"] < 0.95, (c, m)
        assert m["fan_soft"] > 100, (c, m)
    # The hierarchy and OPT leave the fan (nearly) off on the hard road.  PID does not: its integral
    # pitch loop asks the chambers for a few pascals against the hard road's huge leak (mean fan
    # speed there above the soft terrain's), though they carry only ~1 % of the load.
    for c in ("mpc", "opt"):
        m = case2[c].metrics
        assert m["fan_hard"] < 0.25 * m["fan_soft"], (c, m)


def test_case2_mpc_keeps_the_speed_with_a_smaller_dip_than_pid(case2):
    dip = {c: r.metrics["speed_dip"] for c, r in case2.items()}
    assert dip["mpc"] < dip["pid"], dip
    assert case2["mpc"].metrics["rms_speed_error"] < case2["pid"].metrics["rms_speed_error"]
    assert case2["mpc"].metrics["final_speed"] == pytest.approx(1.0, abs=0.01)


def test_the_spec_solves_a_short_open_loop_problem():
    """The library spec as an ordinary OCP: from rest in the snow to 0.2 m/s in 0.5 s with the least
    energy and level attitude, one mesh (the refinement of this stiff model is slow: left out)."""
    from solvers import solve

    sol = solve(SPEC, {"horizon": 0.5, "u_final": 0.2}, {"search.strategy": "local", "mesh.max_iterations": 1})
    assert sol.status in ("optimal", "acceptable"), sol.message
    ps = sol.phases[0]
    assert ps.states["u"][-1] == pytest.approx(0.2, abs=1e-6)
    # The collocated flight agrees with its CVODES re-simulation.
    assert sol.verification.resimulated_terminal_error < 0.02
    # It lifts the nose with the front chambers (the vehicle starts nose-down, pitch 0.078 rad).
    assert max(ps.controls["P1"]) > 1.0 and ps.states["theta"][-1] < 0.05
