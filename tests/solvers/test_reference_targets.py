"""The continuous problems of PROBLEMS.md's "Targets" table, solved through ``costate solve``.

(The relaxed Lotka-Volterra and F-8 values are checked in test_minlp.py, from the same solves.)
"""

from __future__ import annotations

import numpy as np
import pytest


def test_brachistochrone(solve_cli):
    sol = solve_cli("brachistochrone")
    assert sol.status == "optimal"
    assert sol.objective == pytest.approx(0.8243387, abs=1e-7)
    assert sol.verification.resimulated_terminal_error < 1e-6


def test_bryson_denham_value_costates_and_multipliers(solve_cli):
    sol = solve_cli("bryson-denham")
    assert sol.objective == pytest.approx(4.0, abs=1e-6)
    ph = sol.phases[0]
    t = np.array(ph.time)
    u, lam_v, lam_x = (np.array(ph.controls["u"]), np.array(ph.costates["v"]), np.array(ph.costates["x"]))
    free = (t < 0.3) | (t > 0.7)  # off the boundary arc [1/3, 2/3]
    # Stationarity of H = u^2/2 + lam_x v + lam_v u: lam_v = -u; lam_x = 2/(9 l^2) = 18 on the first arc.
    assert np.max(np.abs(lam_v[free] + u[free])) < 1e-6
    assert np.allclose(lam_x[t < 0.3], 18.0, atol=1e-3)
    # The state bound x <= l is active on the boundary arc [1/3, 2/3].  It is a second-order state
    # constraint: its multiplier is a point mass at each junction, where lam_x jumps 18 -> 0 -> -18,
    # and zero between (Bryson & Ho, sec. 3.11).  Returned as a density at the nodes, it is a spike
    # at each junction whose integral is the jump.
    mult = np.array(ph.path_multipliers["bounds.x"])
    assert np.all(mult[(t > 0.3) & (t < 0.7)] >= -1e-8)
    assert np.allclose(lam_x[(t > 0.36) & (t < 0.64)], 0.0, atol=1e-2)
    assert np.allclose(lam_x[t > 0.7], -18.0, atol=1e-3)
    for junction in (1 / 3, 2 / 3):
        at = (t > junction - 0.03) & (t < junction + 0.03)
        assert np.trapezoid(mult[at], t[at]) == pytest.approx(18.0, rel=0.2)
    inner = free & (t > 0.01) & (t < 0.99)  # the ends carry the boundary conditions' multipliers
    assert np.allclose(mult[inner], 0.0, atol=1e-4)


def test_goddard(solve_cli):
    sol = solve_cli("goddard")
    assert sol.objective == pytest.approx(1.01284, abs=1e-5)
    assert sol.phases[0].tf == pytest.approx(0.198853, abs=2e-4)


def test_flight_level_climb_case_ii(solve_cli):
    sol = solve_cli("flight-level-climb")
    assert sol.solved
    assert sol.objective == pytest.approx(74.01, abs=0.05)
    ph = sol.phases[0]
    assert ph.states["h"][-1] == pytest.approx(500.0, abs=1e-6)
    assert min(ph.states["V"]) >= 92 - 1e-6


def test_flight_level_tracking_case_i(solve_cli):
    sol = solve_cli("flight-level-tracking")
    assert sol.status == "optimal"
    ph = sol.phases[0]
    # The tracking drives the aircraft from (100 m/s, 20 deg, -120 m) towards the flight level
    # (150 m/s, 0, 0): thrust-limited, it gets there slowly.
    V, gamma, h = (np.array(ph.states[k]) for k in ("V", "gamma", "h"))
    assert abs(h[-1]) < 0.5 * 120 and V[-1] > 115 and abs(gamma[-1]) < 0.05
    assert np.all(np.abs(h) <= 150 + 1e-6)
    assert sol.verification.max_path_violation < 1e-5


def test_bunt_base_case(solve_cli):
    sol = solve_cli("bunt")
    assert sol.solved
    cruise, bunt = sol.phases
    assert sol.objective == pytest.approx(4.0217e5, rel=1e-3)
    assert bunt.tf - bunt.t0 == pytest.approx(46.82, abs=0.1)
    assert bunt.tf == pytest.approx(120.0, abs=0.3)
    assert -min(bunt.states["z"]) == pytest.approx(9988, abs=10)
    # Linked phases: continuous time and states.
    assert cruise.tf == pytest.approx(bunt.t0, abs=1e-9)
    for s in cruise.states:
        assert cruise.states[s][-1] == pytest.approx(bunt.states[s][0], rel=1e-9, abs=1e-9)
    # Thrust at its bound throughout (PROBLEMS.md B3).
    assert min(bunt.controls["T"][:-1]) > 8900 - 1.0
    # Mesh history and verification are part of every solution.
    assert sol.mesh_history and sol.mesh_history[-1].max_error <= 1e-5
    assert sol.verification.max_path_violation < 1e-3


def test_dense_output_matches_nodes_and_interpolates(solve_cli):
    sol = solve_cli("brachistochrone")
    ph = sol.phases[0]
    at_nodes = sol.sample(ph.time)
    assert np.allclose(at_nodes["states"]["x"], ph.states["x"], atol=1e-12)
    mid = 0.5 * (np.array(ph.time[:-1]) + np.array(ph.time[1:]))
    dense = sol.sample(mid)
    # The analytic cycloid: x = R (phi - sin phi), y = R (1 - cos phi), phi = t sqrt(g/R).
    phi_star = _phi(2.0, 2.0)
    R = 2.0 / (1 - np.cos(phi_star))
    phi = mid * np.sqrt(9.81 / R)
    assert np.allclose(dense["states"]["x"], R * (phi - np.sin(phi)), atol=1e-5)
    assert np.allclose(dense["states"]["y"], R * (1 - np.cos(phi)), atol=1e-5)


def _phi(xf: float, yf: float) -> float:
    from scipy.optimize import brentq

    return brentq(lambda p: (p - np.sin(p)) / (1 - np.cos(p)) - xf / yf, 1e-6, 2 * np.pi - 1e-6)
