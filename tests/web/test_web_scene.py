"""What the viewer draws, without a browser: view hints evaluated on real solutions (solved
here), phase expressions in order, phase spaces, attitude, layout and the 2D panels."""

from __future__ import annotations

import math

import numpy as np
import pytest

from problems import library, validate
from web.attitude import quaternion, rotate
from web.layout import Layout, format_length, nice_step
from web.panels import build_panels, with_cursor
from web.scene import build_track


@pytest.fixture(scope="module")
def brach():
    from solvers import solve

    spec = library.get("brachistochrone")
    sol = solve(spec)
    assert sol.solved, sol.message
    return spec, sol


def _doc(spec):
    return spec.model_dump(mode="json", by_alias=True, exclude_none=True)


def test_position_hint_on_nodes_and_dense_samples(brach):
    spec, sol = brach
    tr = build_track(sol, spec)
    assert tr.mode == "position" and tr.axes == ["x", "0", "-y"]
    ph, doc = tr.phases[0], sol.phases[0]
    np.testing.assert_allclose(ph.node_points[:, 0], doc.states["x"])
    np.testing.assert_allclose(ph.node_points[:, 1], 0.0)
    np.testing.assert_allclose(ph.node_points[:, 2], -np.asarray(doc.states["y"]))
    # Dense output: many more samples, on the collocation polynomials, ends included.
    assert len(ph.times) > 5 * len(ph.node_times)
    assert ph.times[0] == pytest.approx(doc.t0) and ph.times[-1] == pytest.approx(doc.tf)
    dense = sol.sample(ph.times)
    np.testing.assert_allclose(ph.points[:, 0], dense["states"]["x"], atol=1e-12)
    assert tr.axis_units == ["m", "", "m"]
    p, a, name = tr.state_at(0.5 * doc.tf)
    assert name == "descent" and a is None and p[2] < 0  # below the start: y points down
    assert tr.summary["objective"] == pytest.approx(sol.objective)


def test_phase_expressions_are_evaluated_in_order_for_hints(brach):
    spec, sol = brach
    doc = _doc(spec)
    doc["phases"][0]["expressions"] = {"depth": "y", "height": "-depth", "far": "2*x"}
    doc["view"] = {"position": ["far", "t", "height"], "labels": {"x": "horizontal"}}
    tr = build_track(sol, validate(doc))
    assert tr.warnings == []
    ph, d = tr.phases[0], sol.phases[0]
    np.testing.assert_allclose(ph.node_points[:, 0], 2 * np.asarray(d.states["x"]))
    np.testing.assert_allclose(ph.node_points[:, 1], d.time)
    np.testing.assert_allclose(ph.node_points[:, 2], -np.asarray(d.states["y"]))
    assert tr.labels == {"x": "horizontal"}


def test_phase_space_and_fallbacks(brach):
    spec, sol = brach
    doc = _doc(spec)
    doc["view"] = {"phase_space": ["x", "y", "v"]}
    tr = build_track(sol, validate(doc))
    assert tr.mode == "phase_space" and tr.axes == ["x", "y", "v"]
    L = Layout.fit([tr])
    lo, hi = L.world_lo, L.world_hi
    np.testing.assert_allclose(hi - lo, 10.0)  # each axis scaled into the same cube
    # No spec at all: the first three states.
    bare = build_track(sol, None)
    assert bare.mode == "phase_space" and bare.axes == ["x", "y", "v"] and bare.phases


def test_panels_with_bounds_and_time_cursor(brach):
    spec, sol = brach
    tr = build_track(sol, spec)
    panels = build_panels([tr], [[(31, 119, 180)]], ["brachistochrone"])
    titles = [(p.group, p.name) for p in panels]
    assert titles == [("states", "x"), ("states", "y"), ("states", "v"), ("controls", "theta"),
                      ("costates", "x"), ("costates", "y"), ("costates", "v")]
    theta = panels[3]
    labels = [s["label"] for s in theta.series]
    assert labels == ["descent", "lower (descent)", "upper (descent)"]  # 0 <= theta <= pi
    # Bounds near the data are in view (0); far ones (pi, more than half the data's span away) would
    # flatten the curve and are left out of the range (their dashed line is still drawn).
    assert theta.y_range[0] < 0 < max(theta.ys[0][np.isfinite(theta.ys[0])]) < theta.y_range[1] < math.pi
    data, series = with_cursor(theta, 0.3)
    assert len(data) == 1 + len(theta.ys) + 1 and len(series) == len(data)
    x, cursor = data[0], data[-1]
    i = int(np.nanargmin(np.abs(np.where(np.isfinite(cursor), x - 0.3, np.nan))))
    assert x[i] == x[i + 1] == 0.3 and (cursor[i], cursor[i + 1]) == theta.y_range
    assert np.all(np.diff(x) >= 0) and np.isfinite(cursor).sum() == 2


def test_overlay_layout_and_panels(brach):
    from solvers import solve

    spec, sol = brach
    far = solve(spec, parameters={"xf": 4.0})
    tracks = [build_track(sol, spec), build_track(far, spec, {"xf": 4.0})]
    L = Layout.fit(tracks)
    assert L.hi[0] == pytest.approx(4.0, abs=1e-6)  # the box holds both
    assert L.covers(tracks[0]) and L.covers(tracks[1])
    panels = build_panels(tracks, [[(1, 2, 3)], [(4, 5, 6)]], ["a", "b"])
    assert [s["label"] for s in panels[0].series if not s["label"].startswith(("lower", "upper"))] == \
        ["a descent", "b descent"]


def test_attitude_points_the_body_axis_along_the_flight_path():
    rng = np.random.default_rng(7)
    for yaw, pitch, roll in rng.uniform(-1.5, 1.5, size=(20, 3)):
        q = quaternion(yaw, pitch, roll)
        assert np.linalg.norm(q) == pytest.approx(1.0)
        body_x = rotate(q, [1.0, 0.0, 0.0])
        want = [math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)]
        np.testing.assert_allclose(body_x, want, atol=1e-12)


def test_bunt_hints_use_the_models_expressions():
    """The bunt's hints (x, y, -z; attitude psi, gamma + alpha) on its own guess, no solve needed."""
    from problems.solution import PhaseSolution, Solution, SolutionMesh

    spec = library.get("bunt")
    phases = []
    for p in spec.phases:
        g = p.guess
        t = np.asarray(g.time, float)
        phases.append(PhaseSolution(
            name=p.name, t0=t[0], tf=t[-1], time=list(t), states={k: list(v) for k, v in g.states.items()},
            controls={k: list(v) for k, v in g.controls.items()},
            mesh=SolutionMesh(breaks=list(t), points=[1] * (len(t) - 1))))
    tr = build_track(Solution(status="optimal", phases=phases), spec)
    assert tr.has_attitude and [p.name for p in tr.phases] == ["cruise", "bunt"]
    np.testing.assert_allclose(tr.phases[1].node_points[:, 2], [170, 10000, 0])
    L = Layout.fit([tr])
    assert L.extent == pytest.approx(10.0) and L.line_thickness > 0.01  # scaled to the scene
    assert L.grid()["real_cell"] in (1000, 2000, 5000)


def test_round_numbers():
    assert nice_step(30_000, 10) == 5000 and nice_step(1.0, 10) == 0.1 and nice_step(0.0) == 1.0
    assert format_length(5000, "m") == "5 km" and format_length(20, "m") == "20 m"


def test_a_ringing_control_becomes_a_note(brach):
    spec, sol = brach
    # the robust search's summary is a note of its own
    assert build_track(sol, spec).notes == [sol.search.summary()]
    assert build_track(sol, spec).notes[0].startswith("search: ")
    bare = sol.model_copy(update={"search": None})
    assert build_track(bare, spec).notes == []
    noted = bare.model_copy(update={"diagnostics": [
        {"kind": "ringing", "phase": "descent", "item": "controls.theta", "message": "control theta zigzags"},
        {"kind": "on_bound", "item": "controls.theta", "fraction": 0.6}]})
    assert build_track(noted, spec).notes == ["control theta zigzags"]


def _stacv_flight(name: str, duration: float):
    from problems.closed_loop import validate_case
    from solvers import run_closed_loop

    doc = library.closed_loop_case(name)
    doc["closed_loop"] = {**doc["closed_loop"], "duration": duration}
    case, spec, loop = validate_case(doc)
    return spec, run_closed_loop(spec, loop, case.parameters)


def test_a_stacv_flight_draws_its_attitude_outputs_and_reference():
    """The STACV document (no open-loop plan): the flown path with the body's attitude, the states
    (roll, pitch, bounce) and chamber pressures as panels, and its recorded outputs (load ratio, fan
    speed, the driver's command) in their own group, labelled, with units; two controllers overlay."""
    spec, mpc = _stacv_flight("stacv-joint-road", 1.0)
    _, opt = _stacv_flight("stacv-joint-road-opt", 1.0)
    tr = build_track(mpc, spec)
    assert tr.mode == "position" and tr.phases[0].angles is not None
    assert {"phi", "theta", "zb", "X", "Y"} <= set(tr.names["states"])
    assert {"P1", "P2", "P3", "P4"} <= set(tr.names["controls"])
    assert tr.names["outputs"][:2] == ["load_ratio", "fan"] and {"Nc", "u_ref"} <= set(tr.names["outputs"])
    t, fan = tr.phases[0].series["outputs"]["fan"]
    np.testing.assert_allclose(t, mpc.phases[0].time)
    np.testing.assert_allclose(fan, mpc.closed_loop["outputs"]["fan"])
    # The held controls between the period boundaries: constant over each period.
    tt, p1 = tr.phases[0].series["controls"]["P1"]
    inside = (tt > 0.5 + 1e-9) & (tt < 0.55 - 1e-9)
    assert inside.any() and np.ptp(p1[inside]) < 1e-12
    panels = build_panels([tr, build_track(opt, spec)], [[(255, 0, 0)], [(0, 0, 255)]], ["hierarchy", "optimal-power"])
    by = {(p.group, p.name): p for p in panels}
    fan_panel = by[("outputs", "fan")]
    assert fan_panel.title == "fan · fan speed (fan curve, eq. 4) [rad/s]"
    assert [s["label"] for s in fan_panel.series] == ["hierarchy run", "optimal-power run"]
    assert by[("outputs", "load_ratio")].title.startswith("load_ratio · load distribution ratio")
    assert ("states", "theta") in by and ("controls", "P4") in by
