"""Closed-loop descriptions: valid ones load, every bad one is rejected at its JSON path
(and column, for expressions); the library's cases are valid against their problems."""

from __future__ import annotations

import pytest

from problems import SpecError, library
from problems.closed_loop import ClosedLoop, validate_closed_loop


def flight() -> dict:
    return {"period": 1.0, "duration": 20.0,
            "plant": {"disturbance": {"gamma": "0.05*exp(-((t-10)/2)^2)"},
                      "parameters": {"effort": 0.02},
                      "perturbation": {"h": 5.0},
                      "noise": {"std": {"V": 0.1}, "seed": 3}},
            "controller": {"kind": "ocp", "horizon": {"kind": "receding", "length": 15},
                           "options": {"mesh.max_iterations": 0}}}


def issues(data: dict, problem: str = "flight-level-tracking") -> list[str]:
    with pytest.raises(SpecError) as err:
        validate_closed_loop(data, library.get(problem))
    out = [str(i) for i in err.value.issues]
    assert out and all(i.path.startswith("closed_loop") for i in err.value.issues)
    return out


def test_a_valid_loop_loads():
    loop = validate_closed_loop(flight(), library.get("flight-level-tracking"))
    assert isinstance(loop, ClosedLoop)
    assert loop.plant.disturbance == {"gamma": "0.05*exp(-((t-10)/2)^2)"}
    assert loop.controller.horizon.length == 15
    assert loop.plant.noise.seed == 3


def test_disturbance_with_a_misspelt_name_names_path_and_column():
    data = flight()
    data["plant"]["disturbance"]["gamma"] = "0.05*gama"
    assert issues(data) == ["closed_loop.plant.disturbance.gamma: unknown name 'gama' at column 6 "
                            "(did you mean 'gamma'?)"]


def test_disturbance_syntax_error_has_a_column():
    data = flight()
    data["plant"]["disturbance"]["gamma"] = "0.05*(t - 1"
    (msg,) = issues(data)
    assert msg.startswith("closed_loop.plant.disturbance.gamma: ") and "column" in msg


def test_disturbance_is_parsed_not_evaluated():
    data = flight()
    data["plant"]["disturbance"]["V"] = "__import__('os').system('true')"
    (msg,) = issues(data)
    assert msg.startswith("closed_loop.plant.disturbance.V: ")


def test_endpoint_values_are_not_allowed_in_a_disturbance():
    data = flight()
    data["plant"]["disturbance"]["V"] = "V(tf)"
    (msg,) = issues(data)
    assert msg.startswith("closed_loop.plant.disturbance.V: endpoint value")


@pytest.mark.parametrize("where, key, path", [
    (("plant", "disturbance"), "gama", "closed_loop.plant.disturbance.gama"),
    (("plant", "perturbation"), "hh", "closed_loop.plant.perturbation.hh"),
])
def test_unknown_state_names(where, key, path):
    data = flight()
    data[where[0]][where[1]][key] = "1" if where[1] == "disturbance" else 1.0
    (msg,) = issues(data)
    assert msg.startswith(f"{path}: unknown state '{key}'")


def test_noise_on_an_unknown_state_and_negative_std():
    data = flight()
    data["plant"]["noise"]["std"] = {"Vx": 0.1, "h": -1.0}
    out = issues(data)
    assert out == ["closed_loop.plant.noise.std.h: Input should be greater than or equal to 0"]
    data["plant"]["noise"]["std"] = {"Vx": 0.1}
    assert issues(data) == ["closed_loop.plant.noise.std.Vx: unknown state 'Vx' (did you mean 'V'?)"]


def test_plant_parameters_must_be_the_specs_and_admissible():
    data = flight()
    data["plant"]["parameters"] = {"efort": 0.1, "horizon": 0.5}
    out = issues(data)
    assert "closed_loop.plant.parameters.efort: unknown parameter (did you mean 'effort'?)" in out
    assert any(m.startswith("closed_loop.plant.parameters.horizon: 0.5 is below") for m in out)


def test_structural_errors_have_paths():
    data = flight()
    data["period"] = 0
    data["controller"]["horizon"]["kind"] = "sliding"
    data["plant"]["nosie"] = {}
    out = issues(data)
    assert any(m.startswith("closed_loop.period: ") for m in out)
    assert any(m.startswith("closed_loop.controller.horizon.kind: ") for m in out)
    assert "closed_loop.plant.nosie: unknown field (did you mean 'noise'?)" in out


def test_a_receding_horizon_needs_its_length():
    data = flight()
    del data["controller"]["horizon"]["length"]
    assert issues(data) == ["closed_loop.controller.horizon.length: a receding horizon needs its length in seconds"]


def test_duration_beyond_max_steps():
    data = flight()
    data["max_steps"] = 10
    (msg,) = issues(data)
    assert msg.startswith("closed_loop.duration: ")


def test_bad_controller_options_name_their_key():
    data = flight()
    data["controller"]["options"] = {"mesh.max_iterations": -1, "nlp.tolerence": 1e-6}
    out = issues(data)
    assert any(m.startswith("closed_loop.controller.options.mesh.max_iterations: ") for m in out)
    assert "closed_loop.controller.options.nlp.tolerence: unknown option (did you mean 'tolerance'?)" in out


def test_unknown_loop_fields_get_a_hint():
    data = flight()
    data["perod"] = data.pop("period")
    assert "closed_loop.perod: unknown field (did you mean 'period'?)" in issues(data)


def test_a_case_documents_unknown_top_level_key_gets_a_hint():
    from problems.closed_loop import validate_case
    case = {"problm": "bunt", "closed_loop": {"period": 1.0, "duration": 10.0}}
    with pytest.raises(SpecError) as err:
        validate_case(case)
    assert "problm: unknown field (did you mean 'problem'?)" in [str(i) for i in err.value.issues]


def mpc() -> dict:
    return {"period": 0.1, "duration": 2.0,
            "controller": {"kind": "linear-mpc", "linear_mpc": {
                "steps": 10, "Q": {"h": 1.0}, "R": {"T": 1e-3}, "rate_limit": {"theta": 0.01},
                "trim": {"V": 150, "gamma": 0, "h": 0, "T": 90e3, "theta": 0},
                "soft_outputs": [{"expression": "V*sin(gamma)", "lower": -5, "upper": 5}]}}}


def test_linear_mpc_loads_and_checks_its_names():
    spec = library.get("flight-level-tracking")
    assert validate_closed_loop(mpc(), spec).controller.linear_mpc.steps == 10
    data = mpc()
    m = data["controller"]["linear_mpc"]
    m["Q"]["T"] = 1.0
    m["R"]["gamma"] = 1.0
    m["rate_limit"]["x"] = 1.0
    m["trim"]["hh"] = 0.0
    m["soft_outputs"].append({"expression": "V*sin(gamm)", "lower": 1, "upper": 0})
    out = issues(data)
    for prefix in ("closed_loop.controller.linear_mpc.Q.T: unknown state 'T'",
                   "closed_loop.controller.linear_mpc.R.gamma: unknown control",
                   "closed_loop.controller.linear_mpc.rate_limit.x: unknown control",
                   "closed_loop.controller.linear_mpc.trim.hh: unknown state or control",
                   "closed_loop.controller.linear_mpc.soft_outputs[1].expression: unknown name 'gamm' at column 7",
                   "closed_loop.controller.linear_mpc.soft_outputs[1].upper: "):
        assert any(o.startswith(prefix) for o in out), (prefix, out)


def test_linear_mpc_needs_its_block_and_one_phase():
    data = mpc()
    del data["controller"]["linear_mpc"]
    assert issues(data) == ["closed_loop.controller.linear_mpc: required when controller.kind is 'linear-mpc'"]
    data = mpc()
    data["controller"]["linear_mpc"] = {"Q": {"x": 1.0}}
    (msg,) = issues(data, "bunt")
    assert msg.startswith("closed_loop.controller.kind: a linear MPC needs a single-phase spec")


def test_multi_phase_disturbance_is_checked_in_each_phase():
    # 's' is a control of the bunt phase only: the cruise phase cannot use it.
    data = {"period": 1.0, "plant": {"disturbance": {"v": "0.1*s"}}}
    (msg,) = issues(data, "bunt")
    assert msg.startswith("closed_loop.plant.disturbance.v: 's' is a control of phase 'bunt' at column 5")
    assert msg.endswith("(in phase 'cruise')")


def test_not_a_mapping():
    with pytest.raises(SpecError) as err:
        validate_closed_loop([1, 2], library.get("bryson-denham"))
    assert err.value.issues[0].path == "closed_loop"


@pytest.mark.parametrize("name", library.closed_loop_cases())
def test_library_cases_are_valid(name):
    case = library.closed_loop_case(name)
    assert set(case) <= {"title", "description", "problem", "parameters", "options", "closed_loop"}
    assert case["title"] and case["description"]
    spec = library.get(case["problem"])
    validate_closed_loop(case["closed_loop"], spec)


def test_library_has_its_cases():
    stacv = [f"stacv-{e}{c}" for e in ("acceleration", "joint-road") for c in ("", "-opt", "-pid")]
    assert library.closed_loop_cases() == ["attitude-mpc", "bunt-replan", "flight-level-gust", *stacv]
    with pytest.raises(KeyError):
        library.closed_loop_case("nope")


def test_hostile_values_end_as_issues():
    deep: dict = {}
    node = deep
    for _ in range(3000):
        node["a"] = {}
        node = node["a"]
    data = flight()
    data["controller"]["options"] = deep
    data["plant"]["disturbance"]["V"] = "x" * 30000
    data["plant"]["disturbance"]["h"] = "1" + "+1" * 5 + "\u202e"
    out = issues(data)
    assert "closed_loop.controller.options.a: unknown option" in out
    assert "closed_loop.plant.disturbance.V: expression longer than 20000 characters" in out
    assert any(o.startswith("closed_loop.plant.disturbance.h: ") and o.isprintable() for o in out)


# ------------------------------------------------------------------ the STACV controller kinds
def stacv(kind: str = "hierarchy") -> dict:
    return {"period": 0.05, "duration": 2.0, "driver": {"initial_speed": 0, "speed": 1.0, "ramp": 1.0},
            "controller": {"kind": kind}}


@pytest.mark.parametrize("kind", ["hierarchy", "pid", "optimal-power"])
def test_stacv_kinds_load_with_their_defaults(kind):
    loop = validate_closed_loop(stacv(kind), library.get("stacv"))
    assert loop.controller.kind == kind and loop.driver.speed == 1.0
    assert loop.controller.force_bounds.Myc == 8000


def test_stacv_pid_gains_and_mpc_weights_are_case_fields():
    data = stacv("pid")
    data["controller"]["pid"] = {"u": {"kp": 100, "ki": 10}}
    loop = validate_closed_loop(data, library.get("stacv"))
    assert (loop.controller.pid.u.kp, loop.controller.pid.u.ki, loop.controller.pid.u.kd) == (100, 10, 0)
    assert loop.controller.pid.theta.kp == 40000  # the documented default
    data["controller"]["pid"] = {"u": {"kp": 100, "kq": 1}, "yaw": {}}
    out = sorted(issues(data, "stacv"))
    assert len(out) == 2 and out[0].startswith("closed_loop.controller.pid.u.kq: unknown field")
    assert out[1].startswith("closed_loop.controller.pid.yaw: unknown field")
    data = stacv()
    data["controller"]["hierarchy"] = {"steps": 0, "outputs": {"u": -1}}
    out = issues(data, "stacv")
    assert [o.split(":")[0] for o in sorted(out)] == ["closed_loop.controller.hierarchy.outputs.u",
                                                      "closed_loop.controller.hierarchy.steps"]


def test_stacv_kinds_need_a_driver_a_duration_and_the_vehicle():
    data = stacv("pid")
    del data["driver"], data["duration"]
    data["start"] = 0.0
    data["plant"] = {"perturbation": {"u": 0.1}, "noise": {"std": {"u": 0.01}}}
    data["controller"]["hierarchy"] = {}
    assert sorted(issues(data, "stacv")) == [
        "closed_loop.controller.hierarchy: only used when controller.kind is 'hierarchy'",
        "closed_loop.driver: required when controller.kind is 'pid'",
        "closed_loop.duration: required when controller.kind is 'pid' (there is no plan to end with)",
        "closed_loop.plant.noise: not supported by controller.kind 'pid'",
        "closed_loop.plant.perturbation: not supported by controller.kind 'pid' (plant.parameters is)",
        "closed_loop.start: not used by controller.kind 'pid': there is no open-loop plan"]
    (msg,) = issues(stacv(), "hover-attitude")
    assert msg.startswith("closed_loop.controller.kind: 'hierarchy' flies the semi-track air-cushion vehicle")
    assert "the states X, Y, u, v, zb, w;" in msg and "the phase expressions Fx, " in msg
    # A driver or the STACV sections on another kind are named.
    data = flight()
    data["driver"] = {"speed": 1}
    data["controller"]["pid"] = {}
    assert sorted(issues(data)) == ["closed_loop.controller.pid: only used when controller.kind is 'pid'",
                                    "closed_loop.driver: only used by the controller kinds hierarchy, pid, "
                                    "optimal-power"]


def test_stacv_plant_parameters_are_checked():
    data = stacv("optimal-power")
    data["plant"] = {"parameters": {"soft_kphi": 150000, "x_sft": 1}}
    (msg,) = issues(data, "stacv")
    assert msg.startswith("closed_loop.plant.parameters.x_sft: unknown parameter")
