"""mesh.estimate and verification.mode: a solve that skips them says so in its document (no
numbers stand in for checks that did not run), gives the same trajectory as a checked one, and
refinement cannot be asked for without the estimate."""

from __future__ import annotations

import pytest

from problems import SpecError, library
from solvers import solve

FIXED = {"mesh.max_iterations": 0, "mesh.initial_intervals": 10, "mesh.initial_points": 4}


def test_unestimated_unverified_solve_says_so_and_matches_the_checked_one():
    spec = library.get("brachistochrone")
    checked = solve(spec, options=FIXED)
    bare = solve(spec, options={**FIXED, "mesh.estimate": False, "verification.mode": "off"})
    assert checked.solved and bare.solved
    assert bare.objective == pytest.approx(checked.objective, rel=1e-10)
    assert bare.phases[0].states["x"] == pytest.approx(checked.phases[0].states["x"], abs=1e-9)
    v = bare.verification
    assert v.max_relative_error is None and v.max_path_violation is None
    assert v.resimulated_terminal_error is None
    assert [p["phase"] for p in v.phases] == [p.name for p in bare.phases]
    assert all("verification.mode = off" in p["skipped"] for p in v.phases)
    assert bare.mesh_history[-1].max_error is None
    assert bare.status == "acceptable" and "mesh.estimate = false" in bare.message
    assert "verification" not in bare.timing
    # The checked solve's numbers are real.
    assert checked.verification.max_relative_error > 0
    assert checked.verification.resimulated_terminal_error is not None
    assert all("skipped" not in p for p in checked.verification.phases)


def test_estimate_without_verification_keeps_the_estimate():
    spec = library.get("brachistochrone")
    sol = solve(spec, options={**FIXED, "verification.mode": "off"})
    checked = solve(spec, options=FIXED)
    assert sol.verification.max_relative_error == pytest.approx(checked.verification.max_relative_error)
    assert sol.verification.resimulated_terminal_error is None
    assert all("skipped" in p for p in sol.verification.phases)


def test_verification_without_estimate_still_verifies():
    sol = solve(library.get("brachistochrone"), options={**FIXED, "mesh.estimate": False})
    assert sol.verification.max_relative_error is None
    assert sol.verification.resimulated_terminal_error is not None
    assert sol.verification.resimulated_terminal_error < 1e-3


def test_refinement_needs_the_estimate():
    with pytest.raises(SpecError) as err:
        solve(library.get("brachistochrone"), options={"mesh.estimate": False, "mesh.max_iterations": 3})
    (issue,) = err.value.issues
    assert issue.path == "options.mesh.estimate"
    assert "mesh.max_iterations = 0" in issue.message


def test_unknown_verification_mode_is_refused():
    with pytest.raises(SpecError) as err:
        solve(library.get("brachistochrone"), options={"verification.mode": "light"})
    assert [i.path for i in err.value.issues] == ["options.verification.mode"]
