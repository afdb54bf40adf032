"""``minlp.strategy=bonmin``: a direct MINLP (CasADi + Bonmin) on a grid, then polished.

F-8 on the fixed grid is not here: its three terminal equalities with the switches on grid points
leave Bonmin no integer feasible point (none within 160 s; bench/minlp_speed.py has the figures).
On free arcs it gives an implementable solution, though not always the best known one."""

from __future__ import annotations

import math

import pytest

BONMIN = ("--option", "minlp.strategy=bonmin")
FREE_ARCS = (*BONMIN, "--option", "minlp.bonmin_grid=free", "--option", "minlp.bonmin_intervals=8")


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


def test_moon_lander_by_bonmin_on_free_arcs(solve_cli, spec_file):
    sol = solve_cli(spec_file("moon-lander-discrete"), *FREE_ARCS)
    assert sol.objective == pytest.approx(2 * math.sqrt(17), rel=1e-8)
    assert sol.discrete["T"].switching_times == pytest.approx([(-12 + math.sqrt(612)) / 9], abs=1e-6)
    grid = sol.minlp["bonmin"]
    assert grid["grid"] == "free" and grid["intervals"] == 8
    # On free arcs Bonmin's own solution already has the optimal switching time.
    assert grid["objective"] == pytest.approx(2 * math.sqrt(17), rel=1e-7) and grid["switches"] == 1


def test_f8_by_bonmin_on_eight_free_arcs_is_implementable(solve_cli):
    # Which of F-8's local optima Bonmin's branch and bound (a heuristic on this non-convex NLP) ends
    # in depends on its start, the relaxation: 3.7815166 at commit 7eeae6b, 6.0352556 once the
    # relaxation's mesh refinement changed (efe6bd7), 6.3269076 with later transcription changes,
    # 5.7420961 with the refinements' warm starts of the third session.
    # What holds is an implementable, verified answer,
    # which the fixed grid cannot give at all.
    sol = solve_cli("f8", *FREE_ARCS)
    assert sol.status == "optimal" and sol.objective >= 3.78152 - 1e-5
    u = sol.discrete["u"]
    assert set(u.values) == {0.05236, -0.05236} and u.switches == len(u.switching_times) >= 1
    # (2e-5, not the 1e-8 of the published optima: some of the other optima have very short arcs;
    # 5.7420961 with 5 switches, once refinements near the tolerance started with a smaller barrier
    # parameter, re-simulates to 9.7e-6.)
    assert sol.verification.resimulated_terminal_error <= 2e-5
    grid = sol.minlp["bonmin"]
    assert grid["status"] == "SUCCESS" and grid["grid"] == "free"
    # The polish starts from Bonmin's point (whose value is that of the arcs' unrefined mesh).
    assert grid["objective"] >= sol.objective * (1 - 1e-5)


def test_bonmin_log_stays_off_the_document_on_stdout(spec_file):
    # Bonmin prints a line per node NLP on file descriptor 1 whatever its log levels: through the
    # console script, `costate solve ... > out.json` must still be the document alone.
    import json
    import subprocess
    import sys
    from pathlib import Path

    exe = Path(sys.executable).with_name("costate")
    run = subprocess.run([str(exe), "solve", str(spec_file("rocket-car")), *BONMIN], capture_output=True,
                         text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["objective"] == pytest.approx(2.0, abs=1e-8)
    assert "NLP0014I" in run.stderr  # the log went to stderr, not nowhere
