"""The library's min-time-to-climb (Bryson's interceptor, tabulated aerodynamics, thrust and
atmosphere) through ``costate solve``, from the straight-line guess in h and v the spec gives."""

from __future__ import annotations

import numpy as np
import pytest

from problems import library


def _assert_verified(spec, sol) -> None:
    """The verification block clean: the mesh tolerance met, the path held between nodes, the
    re-simulation at the end, no diagnostic but ringing."""
    v = sol.verification
    assert v.max_relative_error <= spec.options.mesh.tolerance
    assert v.max_path_violation <= 1e-6
    assert v.resimulated_terminal_error < 1e-5
    assert not [d for d in sol.diagnostics if d.get("kind") not in ("ringing",)]


def test_min_time_to_climb_through_the_cli(solve_cli):
    spec = library.get("min-time-to-climb")
    assert spec.phases[0].guess is None  # no hand-made guess: straight lines between the boundary values
    assert all(s.scale is None for s in spec.phases[0].states.values())  # no hand scaling
    sol = solve_cli("min-time-to-climb")
    assert sol.status == "optimal" and sol.message == "mesh tolerance met"
    # this spec's value (its notes: GPOPS-II's tables and equations, the aerodynamic fits aside)
    assert sol.objective == pytest.approx(319.48, abs=0.05)
    for ref in spec.metadata.references:  # GPOPS-II 324.9 s, dymos 321.0 s: within their 2 %
        assert sol.objective == pytest.approx(ref.value, rel=ref.tolerance)
    _assert_verified(spec, sol)
    ph = sol.phases[0]
    assert ph.states["h"][-1] == pytest.approx(19994.88, abs=1e-3)
    assert ph.states["v"][-1] == pytest.approx(295.092, abs=1e-4)


def test_min_time_to_climb_dymos_model_through_the_cli(solve_cli):
    """dymos's model (flat Earth, tanh aerodynamic fits, its thrust table and atmosphere): the value
    it converges to, dymos's asserted 321.0 s within dymos's own 2 %, and the gap to 321.0 the
    spec's notes explain (321.0 within 0.3 % is not this model's optimum)."""
    spec = library.get("min-time-to-climb-dymos")
    assert spec.phases[0].guess is None
    assert all(s.scale is None for s in spec.phases[0].states.values())
    # the thrust table is dymos's 10 x 10 grid with every interval halved: its numbers verbatim
    thrust = spec.tables["thrust"]
    assert thrust.axes[0].breakpoints[::2] == pytest.approx([0.2 * i for i in range(10)])
    assert thrust.values[0][::2][:3] == [30210, 28391.175, 24464.8] and thrust.values[18][-1] == 2481.122992
    sol = solve_cli("min-time-to-climb-dymos")
    assert sol.status == "optimal" and sol.message == "mesh tolerance met"
    assert sol.objective == pytest.approx(324.631, abs=0.05)
    (dymos,) = spec.metadata.references
    assert dymos.value == 321.0 and sol.objective == pytest.approx(dymos.value, rel=dymos.tolerance)
    assert 1.0 < 100 * (sol.objective / 321.0 - 1) < 1.3  # the measured gap the notes give
    _assert_verified(spec, sol)
    ph = sol.phases[0]
    assert ph.states["h"][-1] == pytest.approx(20000.0, abs=1e-3)
    assert ph.states["v"][-1] == pytest.approx(295.0719, abs=1e-3)  # Mach 1 at 20 km (dymos: 295.0719)
    alpha = np.array(ph.controls["alpha"])
    assert np.all(np.abs(alpha) <= np.deg2rad(8) + 1e-9)


def test_min_time_to_climb_dymos_tables_are_dymos_interpolants():
    """The dymos climb's tables hold dymos's numbers verbatim at dymos's own breakpoints and, between
    them, dymos's interpolants of those numbers: OpenMDAO's natural cubic spline in each axis for the
    thrust (which the not-a-knot spline of method cubic through the halved grid reproduces exactly),
    SciPy's Akima for the atmosphere (as atmos_1976.py builds it)."""
    from scipy.interpolate import Akima1DInterpolator, CubicSpline

    spec = library.get("min-time-to-climb-dymos")
    t = spec.tables["thrust"]
    M, h = (np.array(a.breakpoints, float) for a in t.axes)
    V = np.array(t.values, float)
    raw = V[::2, ::2]  # dymos's 10 x 10 (Mach 0..1.8 by 0.2, h 0..70,000 ft)
    assert raw.shape == (10, 10) and h[::2].tolist() == [0, 5e3, 10e3, 15e3, 20e3, 25e3, 30e3, 40e3, 50e3, 70e3]
    natural = CubicSpline(h[::2], CubicSpline(M[::2], raw, axis=0, bc_type="natural")(M), axis=1,
                          bc_type="natural")(h)
    assert np.max(np.abs(natural - V)) < 1e-5  # lbf; the table keeps 6 decimals
    for name in ("T_atm", "rho_atm"):
        a = spec.tables[name]
        z, y = np.array(a.axes[0].breakpoints, float), np.array(a.values, float)
        own = z % 1000 == 0  # dymos's 112 points: every 1000 ft to 100,000 ft, then every 5000 ft
        assert own.sum() == 112 and z[0] == -1000 and z[-1] == 150_000
        assert np.allclose(Akima1DInterpolator(z[own], y[own])(z), y, rtol=1e-9, atol=0)
