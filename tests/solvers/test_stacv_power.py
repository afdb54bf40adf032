"""The STACV optimal-power module (paper section 3.2) as a static NLP on the spec's equations:
no cushion on the hard road, the cushion carrying most of the weight on the soft terrain (where
without it the vehicle cannot hold its speed at all), and the balance it was asked for."""

from __future__ import annotations

import numpy as np
import pytest

from problems import library
from solvers.closed_loop import stacv_model
from solvers.closed_loop.stacv_power import OptimalPower

SPEC = library.get("stacv")
M = stacv_model.build(SPEC)
OP = OptimalPower(M)
HARD = M.p({"x_soft": 100.0})
SOFT = M.p()


def test_hard_road_the_least_power_uses_no_cushion():
    wp = OP.solve(HARD, 1.0)
    assert wp.status == "optimal"
    assert wp.outputs["load_ratio"] < 1e-3 and np.all(wp.u[2:] < 1e-3)
    # It is the no-cushion optimum.
    off = OP.solve(HARD, 1.0, cushion=False)
    assert off.status == "optimal" and wp.power == pytest.approx(off.power, rel=1e-4)


def test_soft_terrain_the_cushion_takes_part_of_the_load():
    wp = OP.solve(SOFT, 1.0)
    assert wp.status == "optimal"
    assert 0.5 < wp.outputs["load_ratio"] < 0.95
    assert wp.outputs["Nc"] > 0 and wp.outputs["Nq"] > 0 and wp.outputs["fan"] > 100
    # Without the cushion IPOPT declares a quasi-steady 1 m/s locally infeasible from every start (as
    # at 0.2 and 0.5 m/s): the guide wheel sinks some
    # 35 cm and the resistance exceeds what the tracks can pull (the paper: no motion at low lift).
    assert OP.solve(SOFT, 1.0, cushion=False).status == "failed"


@pytest.mark.parametrize("speed, ax", [(1.0, 0.0), (2.5, 0.0), (1.25, 0.5)])
def test_the_working_point_is_the_requested_quasi_steady_balance(speed, ax):
    wp = OP.solve(SOFT, speed, ax)
    assert wp.status == "optimal"
    f = M.rate(wp.x, wp.u, SOFT)
    assert f[M.index("u")] == pytest.approx(ax, abs=1e-6)
    for s in ("v", "r", "p", "q", "w"):
        assert abs(f[M.index(s)]) < 1e-6
    assert wp.outputs["Fx"] == pytest.approx(SPEC.constants["m"] * ax, abs=1e-3)
    # A warm start from it finds it again.
    again = OP.solve(SOFT, speed, ax, warm=wp)
    assert again.power == pytest.approx(wp.power, rel=1e-6)
