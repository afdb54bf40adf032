"""Valid specs that are numerically hostile end as failed solutions with a diagnostic naming the
cause, in bounded time; the caller never sees an exception or a hang (issue 3, "Bad input")."""

from __future__ import annotations

import pytest


def _diag(sol, kind):
    return [d for d in sol.diagnostics if d.get("kind") == kind]


def test_nan_at_the_guess_names_the_expression(solve_cli, spec_file):
    sol = solve_cli(spec_file("hostile-nan"), "--option", "limits.wall_time=60", expect=1)
    assert sol.status == "failed"
    (d,) = _diag(sol, "not_finite")
    assert d["item"] == "expressions.r" and d["phase"] == "main" and d["time"] == 0.0
    assert "expressions.r" in sol.message


def test_division_by_zero_names_the_dynamics(solve_cli, spec_file):
    sol = solve_cli(spec_file("hostile-divzero"), "--option", "limits.wall_time=60", expect=1)
    assert sol.status == "failed"
    assert _diag(sol, "not_finite")[0]["item"] == "dynamics.x"


def test_unbounded_free_time_is_reported_as_such(solve_cli, spec_file):
    sol = solve_cli(spec_file("hostile-unbounded"), "--option", "limits.wall_time=60", expect=1)
    assert not sol.solved
    (d,) = _diag(sol, "diverging")
    assert d["item"] == "time.tf"
    assert "unbounded" in sol.message


def test_inconsistent_boundary_values_are_infeasible_with_the_culprit(solve_cli, spec_file):
    sol = solve_cli(spec_file("hostile-inconsistent"), "--option", "limits.wall_time=60", expect=1)
    assert sol.status == "infeasible"
    summary = _diag(sol, "summary")[0]["message"]
    assert "dynamics.x" in summary and "main" in summary
    assert any(d["item"] == "controls.u" for d in _diag(sol, "on_bound"))


@pytest.mark.parametrize("limit", ["0.5"])
def test_wall_time_limit_stops_a_long_solve(solve_cli, limit):
    sol = solve_cli("bunt", "--option", f"limits.wall_time={limit}", "--option", "mesh.tolerance=1e-9", expect=1)
    assert sol.status == "limit"
    assert sol.timing["total"] < 10


def test_a_function_not_finite_between_nodes_is_named_not_a_crash(solve_cli, spec_file):
    """sqrt(u) with u in [0, 1] jumping inside an interval: the control polynomial dips below zero
    between the nodes, so the mesh error there is NaN.  The mesh's solution comes back, said to be
    unrefined, with the function and the interval named (it once raised from math.ceil(NaN))."""
    sol = solve_cli(spec_file("sqrt-of-a-jumping-control"), "--option", "limits.wall_time=60")
    assert sol.status == "acceptable" and sol.objective < -1.0
    (d,) = [x for x in _diag(sol, "not_finite") if "interval" in x]
    assert d["item"] == "dynamics.x" and d["phase"] == "main" and d["interval"][0] <= 1.07 <= d["interval"][1]
    assert "not refined" in sol.message and "dynamics.x" in sol.message
