"""``minlp.strategy=bonmin``: a direct MINLP (CasADi + Bonmin) on a fixed grid, then polished.

F-8 is not here: on a fixed grid its terminal equalities leave Bonmin no integer feasible point
within minutes (bench/minlp_speed.py shows the figures)."""

from __future__ import annotations

import math

import pytest

BONMIN = ("--option", "minlp.strategy=bonmin")


def test_rocket_car_by_bonmin(solve_cli, spec_file):
    # Pontryagin et al. (1962): tf* = 2, the switch at t = 1, which the 20-interval grid holds exactly.
    sol = solve_cli(spec_file("rocket-car"), *BONMIN)
    assert sol.objective == pytest.approx(2.0, abs=1e-8)
    u = sol.discrete["u"]
    assert u.values == [-1.0, 1.0] and u.switching_times == pytest.approx([1.0], abs=1e-6)
    assert sol.verification.resimulated_terminal_error <= 1e-8
    report = sol.minlp
    assert report["strategy"] == "bonmin"
    assert report["bonmin"]["status"] == "SUCCESS" and report["bonmin"]["intervals"] == 20
    assert report["bonmin"]["objective"] == pytest.approx(2.0, abs=1e-6)
    assert report["gap"] == pytest.approx(sol.objective - report["relaxed_objective"], abs=1e-12)


def test_rocket_car_by_bonmin_unpolished_is_the_grid_solution(solve_cli, spec_file):
    sol = solve_cli(spec_file("rocket-car"), *BONMIN, "--option", "minlp.polish=false",
                    "--option", "minlp.bonmin_intervals=8")
    assert [c["structure"] for c in sol.minlp["candidates"]] == ["Bonmin on 8 intervals"]
    assert sol.objective == pytest.approx(2.0, abs=1e-6)
    assert sol.discrete["u"].switching_times == pytest.approx([1.0], abs=1e-6)
    assert sol.verification.resimulated_terminal_error <= 1e-6


def test_moon_lander_by_bonmin_reaches_the_analytic_optimum(solve_cli, spec_file):
    # Meditch (1964): J* = 2 sqrt(17). The switch (s = 1.4154) is off the grid's points, so
    # Bonmin's grid optimum is worse and has more switches; the switching-time stage then removes them.
    sol = solve_cli(spec_file("moon-lander-discrete"), *BONMIN)
    assert sol.objective == pytest.approx(2 * math.sqrt(17), rel=1e-8)
    T = sol.discrete["T"]
    assert T.values == [0.0, 3.0]
    assert T.switching_times == pytest.approx([(-12 + math.sqrt(612)) / 9], abs=1e-6)
    assert sol.verification.resimulated_terminal_error <= 1e-7
    grid = sol.minlp["bonmin"]
    assert grid["objective"] >= sol.objective - 1e-8  # the grid's point is feasible for the polish
    assert grid["switches"] >= 1
