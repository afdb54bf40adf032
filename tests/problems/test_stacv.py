"""The semi-track air-cushion vehicle spec (problems/library/stacv.yaml): it evaluates, its default
initial state is the static equilibrium at rest, its terrain switches with the position, and on the
hard road at rest the tracks and guide wheel carry the weight with no cushion.

The model is read through the solvers' lowering of the spec (solvers.closed_loop.stacv_model), the
same the plant and the controllers use; NumPy and SciPy do the rest."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.optimize

from problems import library
from solvers.closed_loop import stacv_model

SPEC = library.get("stacv")
M = stacv_model.build(SPEC)
G = 9.81 * SPEC.constants["m"]


def state(**values: float) -> np.ndarray:
    x = np.zeros(len(M.states))
    for k, v in values.items():
        x[M.index(k)] = v
    return x


def at_rest(P: np.ndarray, start: float = -0.005) -> np.ndarray:
    """Bounce, pitch and roll where the bounce, pitch and roll rates vanish, no cushion, no slip."""
    u = np.zeros(len(M.controls))

    def residual(z):
        f = M.rate(state(zb=z[0], theta=z[1], phi=z[2]), u, P)
        return [f[M.index("w")], f[M.index("q")], f[M.index("p")]]

    z, info, ok, msg = scipy.optimize.fsolve(residual, [start, 0.0, 0.0], xtol=1e-13, full_output=True)
    assert ok == 1, msg
    return state(zb=z[0], theta=z[1], phi=z[2])


def test_the_model_evaluates_finite_at_the_initial_state_with_the_guess():
    ph = SPEC.resolved_phase(0)
    x = state(zb=-0.21, theta=0.078, phi=-0.008, u=1.0)
    u = np.array([float(ph.controls[c].guess) for c in M.controls])
    f = M.rate(x, u, M.p())
    y = M.output(x, u, M.p())
    assert np.all(np.isfinite(f)) and all(np.isfinite(v) for v in y.values())
    assert y["Nc"] > 0 and y["fan"] > 0 and y["Fcz"] == pytest.approx(4 * 500 * SPEC.constants["Sc"])


def test_hard_road_at_rest_the_tracks_and_wheel_carry_the_weight():
    P = M.p({"x_soft": 100.0})
    x = at_rest(P)
    y = M.output(x, np.zeros(len(M.controls)), P)
    assert y["soft"] < 1e-6
    assert y["Fcz"] == 0 and y["load_ratio"] == 0
    assert y["Fz1"] + y["Fz2"] + y["Fz3"] == pytest.approx(G, rel=1e-9)
    # The rear semi-tracks carry most of it (CG 0.5 m ahead of them, 1.8 m behind the wheel).
    assert (y["Fz2"] + y["Fz3"]) / G == pytest.approx(1.8 / 2.3, abs=0.02)
    # Hard road: sub-millimetre track sinkage, the rest of the rates zero too.
    assert 0 < y["z2"] < 1e-3 and 0 < y["z3"] < 1e-3
    assert np.max(np.abs(M.rate(x, np.zeros(len(M.controls)), P))) < 1e-9


def test_the_default_initial_state_is_the_soft_terrain_equilibrium():
    P = M.p()
    x = at_rest(P, start=-0.2)
    env = {n: SPEC.parameters[n].default for n in ("zb0", "theta0", "phi0")}
    assert x[M.index("zb")] == pytest.approx(env["zb0"], abs=1e-4)
    assert x[M.index("theta")] == pytest.approx(env["theta0"], abs=1e-5)
    assert x[M.index("phi")] == pytest.approx(env["phi0"], abs=1e-5)
    y = M.output(x, np.zeros(len(M.controls)), P)
    assert y["soft"] == pytest.approx(1.0)
    # Soft terrain (Wong's snow): the tracks sink some 16-18 cm, the guide wheel 35 cm (nose down).
    assert 0.1 < y["z2"] < 0.25 and 0.1 < y["z3"] < 0.25 and y["z1"] > 0.3


def test_the_terrain_switches_with_the_position():
    P = M.p({"x_soft": 3.0})
    u = np.zeros(len(M.controls))
    before = M.output(state(X=2.8, zb=-0.01), u, P)
    after = M.output(state(X=3.2, zb=-0.01), u, P)
    assert before["soft"] < 1e-3 and after["soft"] > 1 - 1e-3
    # The same sinkage bears far less on the soft terrain.
    assert after["Fz2"] < 0.05 * before["Fz2"]


def test_traction_follows_the_slip_and_the_step_of_eq_12_bounds_the_lateral_force():
    P = M.p({"x_soft": 100.0})
    x = at_rest(P)
    x[M.index("u")] = 1.0
    forces = []
    for s in (-0.2, -0.02, 0.0, 0.02, 0.2, 0.8):
        u = np.array([s, s, 0, 0, 0, 0])
        forces.append(M.output(x, u, P)["Ft2"])
    assert forces == sorted(forces) and forces[2] == pytest.approx(0.0, abs=1e-6)
    # Eq. 17's limit: (A c + F_z tan phi) (c = 0 on the hard road), approached at large slip.
    fz = M.output(x, np.zeros(6), P)["Fz2"]
    assert forces[-1] < fz * np.tan(0.6109) and forces[-1] > 0.9 * fz * np.tan(0.6109)
