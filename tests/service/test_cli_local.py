"""The local ``costate`` commands: problems, show, validate (in-process and as a real
subprocess of the installed console script)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from problems import library, load_document, validate
from service.cli import main

ROOT = Path(__file__).resolve().parents[2]


def broken_spec() -> dict:
    """Three problems at once: a misspelt name, a link to an unknown phase, a typo'd field."""
    return {
        "name": "broken",
        "constants": {"g": 9.81, "m": 2.0},
        "parameters": {"rho": {"default": 1.2}},
        "phases": [
            {"name": "up", "time": {"t0": 0, "tf": {"lower": 0.1, "upper": 10}},
             "states": {"h": {"initial": 0}, "v": {"initial": 1}},
             "controls": {"u": {"lower": 0, "upper": 20}},
             "dynamics": {"h": "v", "v": "-g + u"}},
            {"name": "down", "time": {"t0": {"lower": 0.1, "upper": 10}, "tf": {"lower": 0.2, "upper": 20}},
             "states": {"h": {"final": 0}, "v": {}},
             "dynamics": {"h": "v", "v": "-g + 0.5 * rh0*v^2/m"}},
        ],
        "links": [{"from": "up", "to": "dwn"}],
        "events": {"apex": {"expr": "up.v(tf)", "equals": 0}},
        "objective": {"maximize": "down.tf + h(tf)"},
    }


BROKEN_LINES = [
    "phases[1].dynamics.v: unknown name 'rh0' at column 12 (did you mean 'rho'?)",
    "links[0].to: unknown phase 'dwn' (did you mean 'down'?)",
    "objective.maximize: 'h(tf)' is ambiguous with several phases: write PHASE.h(tf), e.g. up.h(tf) at column 11",
]


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    good = library.get("brachistochrone").model_dump(mode="json", by_alias=True, exclude_none=True)
    out = {
        "good.json": json.dumps(good),
        "good.yaml": yaml.safe_dump(good),
        "broken.yaml": yaml.safe_dump(broken_spec()),
        "broken.json": json.dumps(broken_spec()),
    }
    paths = {}
    for name, text in out.items():
        paths[name] = tmp_path / name
        paths[name].write_text(text)
    paths["latin1.yaml"] = tmp_path / "latin1.yaml"
    paths["latin1.yaml"].write_bytes("name: caf\u00e9\n".encode("latin-1"))
    paths["typo.yaml"] = tmp_path / "typo.yaml"
    doc = broken_spec()
    doc["phases"][0]["dynamcis"] = doc["phases"][0].pop("dynamics")
    paths["typo.yaml"].write_text(yaml.safe_dump(doc))
    paths["nan.json"] = tmp_path / "nan.json"
    paths["nan.json"].write_text(json.dumps(good).replace('"g": 9.81', '"g": NaN'))
    paths["newline-key.json"] = tmp_path / "newline-key.json"
    bad_key = dict(good, constants={"g": 9.81, "a\nb": 1.0, "\u202eg": 2.0})
    paths["newline-key.json"].write_text(json.dumps(bad_key))
    return paths


# ---------------------------------------------------------------------- in-process
def test_problems_lists_the_library(capsys):
    assert main(["problems"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == library.names()
    for line, name in zip(lines, library.names()):
        assert library.get(name).metadata.title in line


def test_show_prints_the_yaml_file(capsys):
    assert main(["show", "goddard"]) == 0
    out = capsys.readouterr().out
    assert out == library.text("goddard")
    assert validate(load_document(out, "goddard.yaml")) == library.get("goddard")


def test_show_json_is_a_valid_spec(capsys):
    assert main(["show", "bunt", "--format", "json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert validate(doc) == library.get("bunt")


def test_show_unknown_problem(capsys):
    assert main(["show", "brachistochrome"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "unknown problem 'brachistochrome'" in captured.err


@pytest.mark.parametrize("name", ["good.json", "good.yaml"])
def test_validate_a_good_file(files, capsys, name):
    assert main(["validate", str(files[name])]) == 0
    assert capsys.readouterr().out == f"{files[name]}: valid\n"


def test_validate_a_library_name(capsys):
    assert main(["validate", "f8"]) == 0
    assert capsys.readouterr().out == "f8: valid\n"


@pytest.mark.parametrize("name", ["broken.yaml", "broken.json"])
def test_validate_prints_every_error_one_per_line(files, capsys, name):
    assert main(["validate", str(files[name])]) == 2
    assert capsys.readouterr().out.splitlines() == BROKEN_LINES


@pytest.mark.parametrize("name, lines", [
    ("typo.yaml", ["phases[0].dynamcis: unknown field (did you mean 'dynamics'?)"]),
    ("latin1.yaml", ["document is not valid UTF-8 (byte 9)"]),
    ("nan.json", ["NaN is not a number in JSON; numbers must be finite"]),
    ("newline-key.json", ["constants.a\\nb: 'a\\nb' is not a valid name (a letter, then letters, digits or '_', "
                          "at most 64 characters)",
                          "constants.\\u202eg: '\\u202eg' is not a valid name (a letter, then letters, digits "
                          "or '_', at most 64 characters)"]),
])
def test_validate_reports_document_problems(files, capsys, name, lines):
    assert main(["validate", str(files[name])]) == 2
    assert capsys.readouterr().out.splitlines() == lines


def test_validate_a_missing_file(tmp_path, capsys):
    missing = tmp_path / "nope.yaml"
    assert main(["validate", str(missing)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "is neither a library problem" in captured.err


# ---------------------------------------------------------------------- subprocess
def _command() -> list[str]:
    script = shutil.which("costate")
    return [script] if script else [sys.executable, "-m", "service.cli"]


def _run(*args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONIOENCODING="utf-8")
    return subprocess.run(_command() + list(args), capture_output=True, text=True, timeout=120,
                          cwd=ROOT, env=env)


def test_console_script(files):
    """One real process per command: the entry point, exit codes and output streams."""
    done = _run("problems")
    assert done.returncode == 0, done.stderr
    assert [line.split()[0] for line in done.stdout.splitlines()] == library.names()

    done = _run("show", "brachistochrone")
    assert done.returncode == 0, done.stderr
    assert done.stdout == library.text("brachistochrone")

    done = _run("validate", str(files["good.yaml"]))
    assert (done.returncode, done.stdout) == (0, f"{files['good.yaml']}: valid\n")

    done = _run("validate", str(files["broken.yaml"]))
    assert done.returncode == 2, done.stderr
    assert done.stdout.splitlines() == BROKEN_LINES

    done = _run("validate", str(files["newline-key.json"]))
    assert done.returncode == 2, done.stderr
    assert len(done.stdout.splitlines()) == 2


def test_solve_notes_a_ringing_control(tmp_path, capsys):
    # flight-level-climb without its control regularization, from one start: theta zigzags on its
    # singular arc
    out = tmp_path / "sol.json"
    code = main(["solve", "flight-level-climb", "--option", "nlp.control_regularization=0",
                 "--option", "mesh.tolerance=1e-5", "--option", "search.strategy=local", "--out", str(out),
                 "--quiet"])
    assert code == 0
    notes = [line for line in capsys.readouterr().err.splitlines() if line.startswith("note: ")]
    assert len(notes) == 1 and "control theta of phase climb zigzags" in notes[0]
    assert "options.nlp.control_regularization" in notes[0]
    assert json.loads(out.read_text())["diagnostics"][0]["kind"] == "ringing"


def test_solve_notes_a_repaired_singular_arc(tmp_path, capsys):
    # the same with the robust search (the default): re-solved regularised, and the note says so
    out = tmp_path / "sol.json"
    code = main(["solve", "flight-level-climb", "--option", "nlp.control_regularization=0",
                 "--option", "mesh.tolerance=1e-5", "--out", str(out), "--quiet"])
    assert code == 0
    notes = [line for line in capsys.readouterr().err.splitlines() if line.startswith("note: ")]
    assert any("rang on a singular arc" in n and "control_regularization" in n for n in notes)
    doc = json.loads(out.read_text())
    assert "ringing" not in [d["kind"] for d in doc["diagnostics"]]
    assert doc["objective"] == pytest.approx(74.01, abs=0.05)


def test_a_reader_that_goes_away_is_no_traceback():
    # `costate show NAME | head`: the read end of the pipe is closed before the command writes
    read, write = os.pipe()
    os.close(read)
    try:
        done = subprocess.run([sys.executable, "-m", "service.cli", "show", "min-time-to-climb"], cwd=ROOT,
                              stdout=write, stderr=subprocess.PIPE, text=True, timeout=120)
    finally:
        os.close(write)
    assert done.returncode == 1 and "Traceback" not in done.stderr and "BrokenPipe" not in done.stderr, done.stderr


@pytest.mark.parametrize("command", [[], ["problems"], ["show"], ["validate"], ["solve"], ["serve"], ["submit"],
                                     ["watch"], ["status"], ["fetch"], ["cancel"], ["sweep"], ["closed-loop"]])
def test_help_is_plain_text(command, capsys):
    # (docstrings are reStructuredText; what --help prints is read in a terminal)
    assert main([*command, "--help"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("Usage: costate") and not any(mark in out for mark in ("``", ":func:", ":mod:", ":class:"))


@pytest.mark.parametrize("argv, message", [
    (["solve"], "Missing argument 'NAME_OR_FILE'"),
    (["sweep", "bunt"], "Missing option '--grid'"),
    (["show", "bunt", "--format", "xml"], "Invalid value for '--format'"),
    (["frobnicate"], "No such command 'frobnicate'"),
    (["submit", "bunt", "--priority", "high"], "'high' is not a valid integer"),
])
def test_usage_errors_exit_2_with_the_usage(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("Usage: costate") and message in err, err


def test_help_loads_no_command_module():
    """The commands' modules (the problems package, httpx, rich) are imported when a command runs:
    ``costate --help`` stays instant."""
    code = ("import sys; from service.cli import main; main(['--help']); main(['submit', '--help']); "
            "print(sorted(m for m in ('problems', 'httpx', 'uvicorn', 'rich', 'numpy', 'service.cli.remote') "
            "if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0 and done.stdout.splitlines()[-1] == "[]", done.stdout + done.stderr
