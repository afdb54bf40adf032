"""Settings precedence, exposure rules, request checks and output formats (no server)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest

from service.errors import InvalidRequest, InvalidSpec, NotFound, TooLarge
from problems.options import dotted as flatten_options
from service.solution_formats import parse_times, solution_csv
from service.submission import prepare
from service.settings import Settings, hash_key


def test_settings_precedence_flags_env_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch):
    f = tmp_path / "costate.toml"
    f.write_text('port = 7001\nworkers = 3\njob_memory_mb = 1000\n')
    monkeypatch.setenv("COSTATE_SETTINGS_FILE", str(f))
    monkeypatch.setenv("COSTATE_WORKERS", "5")
    s = Settings()
    assert (s.port, s.workers, s.job_memory_mb) == (7001, 5, 1000)  # env beats the file
    s = Settings(workers=1)
    assert s.workers == 1  # flags beat env
    assert s.database_url.endswith("data/costate.sqlite") and s.database_url.startswith("sqlite:///")


def test_settings_file_formats_and_errors(tmp_path: Path):
    y = tmp_path / "s.yaml"
    y.write_text("host: 127.0.0.1\napi_keys: ['alice=0123456789']\n")
    s = Settings(settings_file=y)
    assert s.auth_enabled and s.key_table() == {hash_key("0123456789"): "alice"}
    with pytest.raises(FileNotFoundError):
        Settings(settings_file=tmp_path / "missing.toml")
    with pytest.raises(ValueError):
        Settings(api_keys=["short"])


def test_exposure_needs_keys_or_insecure():
    Settings(host="127.0.0.1").check_exposure()
    Settings(host="::1").check_exposure()
    Settings(host="localhost").check_exposure()
    with pytest.raises(PermissionError):
        Settings(host="0.0.0.0").check_exposure()
    Settings(host="0.0.0.0", insecure=True).check_exposure()
    Settings(host="0.0.0.0", api_keys=["t=abcdefgh12"]).check_exposure()
    digest = hash_key("abcdefgh12")
    Settings(host="10.1.2.3", api_key_hashes=[f"t={digest}"]).check_exposure()


def test_flatten_options_nested_and_dotted():
    assert flatten_options({"mesh": {"tolerance": 1e-7, "max_iterations": 3}, "nlp.tolerance": 1e-9}) == {
        "mesh.tolerance": 1e-7, "mesh.max_iterations": 3, "nlp.tolerance": 1e-9}


def _prepare(body):
    return prepare(body, max_spec_bytes=2_000_000, max_wall_time=600)


def test_prepare_library_problem_merges_options():
    p = _prepare({"problem": "bunt", "parameters": {"W": 0.75}, "options": {"mesh.tolerance": 1e-7,
                                                                          "nlp": {"max_iterations": 500}}})
    assert p.problem == "bunt" and p.source == "library" and p.parameters == {"W": 0.75}
    assert p.options["mesh"]["tolerance"] == 1e-7 and p.options["nlp"]["max_iterations"] == 500
    assert p.options["mesh"]["max_iterations"] == 12  # the rest from the spec's options


def test_prepare_reports_every_problem_with_its_path():
    with pytest.raises(InvalidSpec) as info:
        _prepare({"problem": "brachistochrone", "parameters": {"xf": -1.0, "nope": 1.0},
                  "options": {"mesh": {"tolerance": 0}, "bogus.key": 1, "limits.wall_time": 10_000}})
    paths = {e["path"] for e in info.value.errors}
    assert {"parameters.xf", "parameters.nope", "options.mesh.tolerance", "options.bogus"} <= paths
    with pytest.raises(InvalidSpec) as info:
        _prepare({"problem": "brachistochrone", "options": {"limits.wall_time": 10_000}})
    assert [e["path"] for e in info.value.errors] == ["options.limits.wall_time"]
    # Not asked for: the default wall time is cut to the service's limit.
    p = prepare({"problem": "brachistochrone"}, max_spec_bytes=10**6, max_wall_time=30)
    assert p.options["limits"]["wall_time"] == 30


def test_prepare_invalid_spec_paths_point_into_the_body():
    from problems import library

    spec = library.get("brachistochrone").model_dump(mode="json", by_alias=True, exclude_none=True)
    spec["phases"][0]["dynamics"]["v"] = "gg*cos(theta)"
    spec["phases"][0]["states"]["x"]["lower"] = 5
    spec["phases"][0]["states"]["x"]["upper"] = 1
    with pytest.raises(InvalidSpec) as info:
        _prepare({"spec": spec})
    paths = [e["path"] for e in info.value.errors]
    assert "spec.phases[0].dynamics.v" in paths
    assert any(p.startswith("spec.phases[0].states.x") for p in paths)
    assert info.value.status == 422 and info.value.body()["type"].endswith("invalid-spec")


def test_prepare_unknown_problem_and_oversize_spec():
    with pytest.raises(NotFound):
        _prepare({"problem": "no-such-problem"})
    with pytest.raises(TooLarge):
        prepare({"spec": {"name": "x", "pad": "y" * 5000}}, max_spec_bytes=1000, max_wall_time=600)


@pytest.mark.parametrize("text, expected", [("0,1,2.5", [0.0, 1.0, 2.5]), ("0:1:3", [0.0, 0.5, 1.0]),
                                            ("2:2:1", [2.0])])
def test_parse_times(text, expected):
    assert parse_times(text) == expected


@pytest.mark.parametrize("text", ["", "a,b", "0:1", "0:1:0", "0:1:1000001", "nan", "0,inf"])
def test_parse_times_rejects(text):
    with pytest.raises(InvalidRequest) as info:
        parse_times(text)
    assert info.value.errors[0]["path"] == "query.t"


def test_solution_csv_one_tidy_table_or_a_block_per_phase():
    doc = {"status": "optimal", "phases": [
        {"name": "a", "t0": 0, "tf": 1, "time": [0, 1], "states": {"x": [1.0, 2.0]}, "controls": {"u": [0.5, 0.25]},
         "costates": {"x": [3.0, 4.0]}, "mesh": {"breaks": [0, 1], "points": [1]}},
        {"name": "b", "t0": 1, "tf": 2, "time": [1, 2], "states": {"x": [2.0, 3.0]},
         "mesh": {"breaks": [1, 2], "points": [1]}}]}
    assert solution_csv(json.dumps(doc)).splitlines() == [
        "phase,time,x,u,lambda_x", "a,0,1.0,0.5,3.0", "a,1,2.0,0.25,4.0", "b,1,2.0,,", "b,2,3.0,,"]
    assert solution_csv(json.dumps(doc), phase="b").splitlines() == ["phase,time,x", "b,1,2.0", "b,2,3.0"]
    text = solution_csv(json.dumps(doc), layout="blocks")
    first, second = text.split("\n\n")
    assert first.splitlines() == ["# phase: a", "time,x,u,lambda_x", "0,1.0,0.5,3.0", "1,2.0,0.25,4.0"]
    assert second.splitlines()[:2] == ["# phase: b", "time,x"]
    assert solution_csv(json.dumps(doc), phase="b", layout="blocks").startswith("# phase: b")
    with pytest.raises(InvalidRequest) as info:
        solution_csv(json.dumps(doc), layout="wide")
    assert info.value.errors[0]["path"] == "query.layout"


def test_api_keys_from_the_environment_as_text_or_json(monkeypatch):
    from service.settings import Settings

    monkeypatch.setenv("COSTATE_API_KEYS", "alice=alice-key-123,bob=bob-key-4567")
    assert Settings().api_keys == ["alice=alice-key-123", "bob=bob-key-4567"]
    monkeypatch.setenv("COSTATE_API_KEYS", '["alice=alice-key-123"]')
    assert Settings().api_keys == ["alice=alice-key-123"]


def test_submit_open_prints_the_viewer_address(monkeypatch, capsys):
    import webbrowser

    from service.cli.remote import open_viewer as _open_viewer

    opened = []
    monkeypatch.setattr(webbrowser, "open", lambda url: opened.append(url) or True)
    _open_viewer("http://127.0.0.1:8000/", "/jobs/abc/viewer/")
    assert opened == ["http://127.0.0.1:8000/jobs/abc/viewer/"]
    assert "viewer: http://127.0.0.1:8000/jobs/abc/viewer/" in capsys.readouterr().err


def test_a_solves_share_of_processes_divides_the_cores_among_the_workers(monkeypatch: pytest.MonkeyPatch):
    # (the robust search and the MINLP run their starts side by side within this share only)
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: set(range(8)))
    assert Settings(workers=8).solve_process_share() == 1
    assert Settings(workers=2).solve_process_share() == 4
    assert Settings(workers=16).solve_process_share() == 1
    assert Settings(workers=2, solve_processes=3).solve_process_share() == 3


def test_a_sweeps_progress_line_counts_its_members_by_state():
    # (it printed the first four letters of every member's state: "succ runn runn")
    from service.cli.sweep import member_summary

    members = [{"status": s} for s in ("succeeded", "running", "queued", "succeeded", "failed")]
    assert member_summary(members) == "1 failed, 2 succeeded, 1 running, 1 queued of 5"
    assert member_summary([{"status": "queued"}] * 3) == "3 queued of 3"
