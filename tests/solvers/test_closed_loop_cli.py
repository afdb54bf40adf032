"""``costate closed-loop``: a library case flown from the command line, bad input rejected."""

from __future__ import annotations

import json

import pytest

from problems.solution import Solution
from service.cli import main


def test_closed_loop_command_writes_the_document(tmp_path, capsys):
    out = tmp_path / "flight.json"
    assert main(["closed-loop", "attitude-mpc", "--json", str(out), "--quiet"]) == 0
    sol = Solution.model_validate(json.loads(out.read_text()))
    assert sol.status == "optimal" and sol.closed_loop["controller"] == "linear-mpc"
    assert len(sol.closed_loop["steps"]) == 50
    printed = capsys.readouterr().out
    assert "status      optimal" in printed and "real-time factor" in printed


def test_closed_loop_command_rejects_bad_input(tmp_path, capsys):
    assert main(["closed-loop", "no-such-case", "--quiet"]) == 2
    assert "neither a closed-loop case" in capsys.readouterr().err
    assert main(["closed-loop", "bunt-replan", "--set", "WW=1", "--quiet"]) == 2
    assert "parameters.WW: unknown parameter (did you mean 'W'?)" in capsys.readouterr().err
    case = tmp_path / "case.yaml"
    case.write_text("problem: flight-level-tracking\nclosed_loop:\n  period: 1\n"
                    "  plant: {disturbance: {gamma: '0.1*gama'}}\n")
    assert main(["closed-loop", str(case), "--quiet"]) == 2
    assert ("closed_loop.plant.disturbance.gamma: unknown name 'gama' at column 5 (did you mean 'gamma'?)"
            in capsys.readouterr().err)


def test_a_stacv_case_flies_through_the_command(tmp_path, capsys):
    """Case 2 under the hierarchy, by name: the document without plans, with the STACV figures."""
    out = tmp_path / "flight.json"
    assert main(["closed-loop", "stacv-joint-road", "--json", str(out), "--quiet"]) == 0
    doc = json.loads(out.read_text())
    sol = Solution.model_validate(doc)
    cl = sol.closed_loop
    assert sol.status == "optimal" and cl["controller"] == "hierarchy"
    assert cl["open_loop"] is None and cl["plans"] == [] and cl["tracking_reference"] == "driver"
    assert len(cl["steps"]) == 160 and len(sol.phases[0].time) == 161
    assert cl["real_time_factor"] > 0 and cl["metrics"]["bounds_violated"] == []
    m = cl["metrics"]
    assert m["load_ratio_hard"] < 0.02 and m["load_ratio_soft"] > 0.5 and m["energy"] > 0
    assert m["rms_speed_error"] == pytest.approx(cl["tracking"]["u"]) and m["rms_speed_error"] < 0.01
    assert set(cl["outputs"]) >= {"load_ratio", "fan", "soft"} and len(cl["outputs"]["fan"]) == 161
    printed = capsys.readouterr().out
    assert "controller  hierarchy, period 0.05 s, 160 steps" in printed and "real-time factor" in printed
    assert "figures     energy " in printed and "load_ratio_soft 0.7" in printed and "bounds      " not in printed
