"""Issue 21, items 3-5, over HTTP against a real ``costate serve``: the spec's published JSON
Schema (and OpenAPI's references to it), typed sweep responses, POST /validate, YAML bodies and
415s, one URN scheme for every error; the solution CSV as one tidy table; a queued job's place
and estimate, DELETE (cancelling a running job first), the solver log, a cancelled job's partial
solution."""

from __future__ import annotations

import csv
import io
import json
import re
import time
from pathlib import Path

import httpx
import jsonschema_rs
import pytest
import yaml

from problems import library

from .helpers import read_events, running, wait_for

ROOT = Path(__file__).resolve().parents[2]
SPEC_FILES = sorted((ROOT / "problems" / "library").glob("*.yaml")) + sorted((ROOT / "tests" / "specs").glob("*.yaml"))
PROBLEM_JSON = "application/problem+json"
URN = "urn:costate:error:"


def problem(r: httpx.Response, status: int, slug: str | None = None) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM_JSON)
    body = r.json()
    assert body["status"] == status and body["type"].startswith(URN), body
    if slug is not None:
        assert body["type"] == URN + slug, body
    return body


class Yaml12Loader(yaml.SafeLoader):
    """YAML 1.2's floats (``1.0e5``, which PyYAML's YAML 1.1 reads as a string; pydantic then
    reads the string as the number): the specs as an editor holding the schema reads them."""


Yaml12Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)\.?[0-9_]*(?:[eE][-+]?[0-9]+)$|^[-+]?\.[0-9_]+(?:[eE][-+]?[0-9]+)?$"),
    list("-+0123456789."))


@pytest.fixture(scope="module")
def idle(tmp_path_factory: pytest.TempPathFactory):
    """A server without workers: accepted jobs stay queued."""
    with running(tmp_path_factory.mktemp("contract") / "data", workers=0) as s:
        yield s


@pytest.fixture(scope="module")
def solving(tmp_path_factory: pytest.TempPathFactory):
    """A server with one worker: a second job waits behind a running one."""
    with running(tmp_path_factory.mktemp("contract-solve") / "data", workers=1) as s:
        yield s


# ------------------------------------------------------------------ item 3: the schema
def test_every_spec_file_is_valid_under_the_published_schema(idle):
    with idle.client() as c:
        r = c.get("/schema/spec.json")
    assert r.status_code == 200 and r.headers["content-type"].startswith("application/schema+json")
    schema = r.json()
    assert schema["$schema"].endswith("2020-12/schema") and schema["description"]
    assert schema["examples"] and schema["properties"]["phases"]["description"]
    validator = jsonschema_rs.validator_for(schema)
    assert len(SPEC_FILES) >= len(library.names()) + 10
    for path in SPEC_FILES:
        doc = yaml.load(path.read_text(), Loader=Yaml12Loader)
        errors = [f"{list(e.instance_path)}: {e.message}" for e in validator.iter_errors(doc)]
        assert not errors, f"{path.name}: {errors}"
    for example in schema["examples"]:
        assert validator.is_valid(example)
    # and it can fail: a spec without phases, an unknown field, an integral of the wrong type
    spec = yaml.load((ROOT / "problems/library/brachistochrone.yaml").read_text(), Loader=Yaml12Loader)
    assert not validator.is_valid({k: v for k, v in spec.items() if k != "phases"})
    assert not validator.is_valid({**spec, "colour": "red"})
    spec["phases"][0]["integrals"] = {"e": 3}
    assert not validator.is_valid(spec)


def test_openapi_names_the_spec_schema_and_types_sweeps(idle):
    with idle.client() as c:
        api = c.get("/openapi.json").json()
        published = c.get("/schema/spec.json").json()
    comps = api["components"]["schemas"]
    assert comps["Spec"]["properties"].keys() == published["properties"].keys()
    assert comps["Spec"]["description"] == published["description"]
    for model in ("JobRequest", "SweepRequest", "ProblemDetail"):
        assert "#/components/schemas/Spec" in json.dumps(comps[model]["properties"]["spec"]), model
    for path in ("/jobs", "/sweeps"):
        body = api["paths"][path]["post"]["requestBody"]["content"]
        assert set(body) >= {"application/json", "application/yaml"}, path
    ref = lambda op, code: op["responses"][code]["content"]["application/json"]["schema"]["$ref"]  # noqa: E731
    assert ref(api["paths"]["/sweeps"]["post"], "202") == "#/components/schemas/Sweep"
    assert ref(api["paths"]["/sweeps/{sweep_id}"]["get"], "200") == "#/components/schemas/Sweep"
    assert ref(api["paths"]["/sweeps/{sweep_id}/cancel"]["post"], "202") == "#/components/schemas/Sweep"
    assert {"members", "summary", "links"} <= set(comps["Sweep"]["properties"]) | set(
        comps["SweepItem"]["properties"])
    assert ref(api["paths"]["/validate"]["post"], "200") == "#/components/schemas/ValidationReport"
    assert "queue" in comps["Job"]["properties"] and "QueueStanding" in comps
    assert "about:blank" not in json.dumps(api)


def test_a_sweep_answers_as_its_schema_says(idle):
    with idle.client() as c:
        api = c.get("/openapi.json").json()
        made = c.post("/sweeps", json={"problem": "brachistochrone", "grid": {"xf": [1.5, 2.0]}})
        assert made.status_code == 202, made.text
        got = c.get(f"/sweeps/{made.json()['id']}").json()
        cancelled = c.post(f"/sweeps/{made.json()['id']}/cancel")
    comps = api["components"]["schemas"]
    fields = set(comps["Sweep"]["properties"])
    for body in (made.json(), got, cancelled.json()):
        assert set(body) <= fields and {"members", "links", "counts"} <= set(body)
        assert [m["index"] for m in body["members"]] == [0, 1]
        assert set(body["members"][0]) == set(comps["SweepMember"]["properties"])
    assert got["summary"]["columns"][:4] == ["member", "job", "status", "xf"]
    assert cancelled.json()["status"] == "cancelled"


# ------------------------------------------------------------------ item 3: bodies and errors
def test_yaml_bodies_and_json_without_a_content_type(idle):
    with idle.client() as c:
        for kind in ("application/yaml", "application/x-yaml", "text/yaml", "application/yaml; charset=utf-8"):
            r = c.post("/jobs", content=b"problem: brachistochrone\nparameters: {xf: 1.5}\n",
                       headers={"content-type": kind})
            assert r.status_code == 202, (kind, r.text)
            assert r.json()["parameters"] == {"xf": 1.5}
        spec = (ROOT / "tests/specs/two-phase-transfer.yaml").read_bytes()
        r = c.post("/validate", content=spec, headers={"content-type": "application/yaml"})
        assert r.status_code == 200 and r.json()["valid"] is True, r.text
        wrapped = yaml.safe_dump({"spec": yaml.safe_load(spec), "priority": 3}).encode()
        r = c.post("/jobs", content=wrapped, headers={"content-type": "application/yaml"})
        assert r.status_code == 202 and r.json()["source"] == "spec" and r.json()["priority"] == 3, r.text
        # no Content-Type: JSON
        r = c.send(c.build_request("POST", "/jobs", content=b'{"problem": "brachistochrone"}'))
        assert "content-type" not in r.request.headers and r.status_code == 202, r.text
        # a YAML body's own errors are the located ones a JSON body gets
        body = problem(c.post("/jobs", content=b"problem: bunt\nparameters: {W: x}\n",
                              headers={"content-type": "application/yaml"}), 422, "invalid-request")
        assert body["errors"][0]["path"] == "parameters.W"


def test_yaml_is_parsed_safely_within_the_limits(idle):
    with idle.client() as c:
        yml = {"content-type": "application/yaml"}
        body = problem(c.post("/jobs", content=b"problem: [bunt\n", headers=yml), 400, "malformed-body")
        assert "line 2" in body["detail"] and body["errors"][0]["path"] == "body"
        problem(c.post("/jobs", content=b"!!python/object/apply:os.system ['true']\n", headers=yml), 400,
                "malformed-body")
        problem(c.post("/jobs", content=b"- 1\n- 2\n", headers=yml), 400, "malformed-body")
        bomb = "a: &a [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
            f"{n}: &{n} [*{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}, *{p}]\n"
            for p, n in zip("abcdefg", "bcdefgh"))
        assert "more than" in problem(c.post("/validate", content=bomb.encode(), headers=yml), 400)["detail"]
        deep = "spec: " + "[" * 200 + "]" * 200 + "\n"
        assert "nested" in problem(c.post("/jobs", content=deep.encode(), headers=yml), 400)["detail"]
        huge = b"problem: bunt\nx: '" + b"y" * 5_000_000 + b"'\n"
        problem(c.post("/jobs", content=huge, headers=yml), 413, "too-large")


def test_other_media_types_are_refused_with_415(idle):
    with idle.client() as c:
        for path in ("/jobs", "/sweeps", "/validate"):
            body = problem(c.post(path, content=b"problem=bunt", headers={
                "content-type": "application/x-www-form-urlencoded"}), 415, "media-type")
            assert "application/yaml" in body["detail"]
        body = problem(c.post("/jobs/x/cancel", content=b"a: 1", headers={"content-type": "application/yaml"}),
                       415, "media-type")
        assert body["detail"].endswith("send application/json")


def test_every_error_has_a_costate_urn(idle):
    with idle.client() as c:
        body = problem(c.post("/jobs", content=b'{"problem": ', headers={"content-type": "application/json"}), 400,
                       "malformed-body")
        assert body["errors"] == [{"path": "body", "message": "Expecting value at character 13"}]
        problem(c.get("/nowhere"), 404, "not-found")
        problem(c.put("/jobs"), 405, "method-not-allowed")
        problem(c.post("/jobs", json={"problem": "bunt", "colour": 1}), 422, "invalid-request")
        problem(c.post("/jobs", json={"problem": "nope"}), 404, "not-found")
        problem(c.get("/jobs/nope"), 404, "not-found")
        problem(c.get("/jobs", params={"limit": 0}), 422, "invalid-request")


def test_validate_lists_every_issue_and_stores_nothing(idle):
    with idle.client() as c:
        before = len(c.get("/jobs", params={"limit": 200}).json()["items"])
        spec = yaml.safe_load((ROOT / "problems/library/brachistochrone.yaml").read_text())
        spec["phases"][0]["dynamics"]["v"] = "gg*cos(theta)"
        spec["phases"][0]["states"]["x"]["upper"] = -1
        r = c.post("/validate", json={"spec": spec, "options": {"mesh": {"tolerance": -1}}})
        assert r.status_code == 200, r.text
        report = r.json()
        assert report["valid"] is False and report["problem"] == "brachistochrone"
        paths = [i["path"] for i in report["issues"]]
        assert "spec.phases[0].dynamics.v" in paths and "options.mesh.tolerance" in paths
        assert any(p.startswith("spec.phases[0].states.x") for p in paths)
        assert "did you mean 'g'" in next(i["message"] for i in report["issues"] if i["path"].endswith("dynamics.v"))
        bare = c.post("/validate", json=spec).json()  # the spec alone: its own paths
        assert "phases[0].dynamics.v" in [i["path"] for i in bare["issues"]]
        r = c.post("/validate", json={"problem": "bunt", "parameters": {"W": -1}}).json()
        assert r["valid"] is False and r["issues"][0]["path"].startswith("parameters.W")
        assert c.post("/validate", json={"problem": "nope"}).json()["issues"] == [
            {"path": "problem", "message": "unknown problem 'nope'"}]
        r = c.post("/validate", json={"problem": "bunt", "colour": 1}).json()
        assert r["issues"] == [{"path": "colour", "message": "unknown field"}]
        ok = c.post("/validate", json={"problem": "bunt", "parameters": {"W": 0.5}}).json()
        assert ok == {"valid": True, "problem": "bunt", "issues": []}
        assert len(c.get("/jobs", params={"limit": 200}).json()["items"]) == before


def test_an_unknown_request_field_gets_a_did_you_mean(idle):
    with idle.client() as c:
        body = problem(c.post("/jobs", json={"problem": "bunt", "optoins": {}}), 422, "invalid-request")
        assert body["errors"] == [{"path": "optoins", "message": "unknown field (did you mean 'options'?)"}]
        body = problem(c.post("/sweeps", json={"problem": "bunt", "grid": {"W": [0, 1]}, "output": []}), 422,
                       "invalid-request")
        assert body["errors"] == [{"path": "output", "message": "unknown field (did you mean 'outputs'?)"}]
        r = c.post("/validate", json={"problem": "bunt", "parameter": {"W": 1}}).json()
        assert r["issues"] == [{"path": "parameter", "message": "unknown field (did you mean 'parameters'?)"}]
        assert problem(c.post("/jobs", json={"problem": "bunt", "colour": 1}), 422,
                       "invalid-request")["errors"] == [{"path": "colour", "message": "unknown field"}]


# ------------------------------------------------------------------ item 5 without solving
def test_queue_position_follows_priority_then_age(idle):
    with idle.client() as c:
        for j in c.get("/jobs", params={"status": "queued", "limit": 200}).json()["items"]:
            c.post(f"/jobs/{j['id']}/cancel")
        low = c.post("/jobs", json={"problem": "brachistochrone"}).json()
        high = c.post("/jobs", json={"problem": "brachistochrone", "priority": 5}).json()
        later = c.post("/jobs", json={"problem": "brachistochrone"}).json()
        got = {k: c.get(f"/jobs/{j['id']}").json()["queue"] for k, j in
               (("low", low), ("high", high), ("later", later))}
        assert (got["high"]["position"], got["low"]["position"], got["later"]["position"]) == (1, 2, 3)
        assert got["low"]["queued"] == 3 and got["low"]["running"] == 0 and got["low"]["workers"] == 0
        assert got["low"]["estimated_start_seconds"] is None and "no workers" in got["low"]["based_on"]
        c.post(f"/jobs/{high['id']}/cancel")
        assert c.get(f"/jobs/{low['id']}").json()["queue"]["position"] == 1
        assert c.get(f"/jobs/{high['id']}").json()["queue"] is None
        listed = c.get("/jobs", params={"status": "queued"}).json()["items"]
        assert listed and all(j["queue"] is None for j in listed)  # (a listing does not count)
        for j in (low, later):
            assert c.delete(f"/jobs/{j['id']}").status_code == 204  # queued: cancelled, then deleted
            problem(c.get(f"/jobs/{j['id']}"), 404, "not-found")
            problem(c.delete(f"/jobs/{j['id']}"), 404, "not-found")


# ------------------------------------------------------------------ items 4 and 5, solving
@pytest.mark.solve
def test_solution_csv_is_one_tidy_table(solving):
    spec = (ROOT / "tests/specs/two-phase-transfer.yaml").read_bytes()
    with solving.client() as c:
        body = b"spec:\n" + b"".join(b"  " + line + b"\n" for line in spec.splitlines())
        job = c.post("/jobs", content=body, headers={"content-type": "application/yaml"}).json()
        assert wait_for(c, job["id"])["status"] == "succeeded"
        sol = c.get(f"/jobs/{job['id']}/solution").json()
        text = c.get(f"/jobs/{job['id']}/solution", params={"format": "csv"}).text
        blocks = c.get(f"/jobs/{job['id']}/solution", params={"format": "csv", "layout": "blocks"}).text
        one = c.get(f"/jobs/{job['id']}/solution", params={"format": "csv", "phase": sol["phases"][1]["name"]}).text
    rows = list(csv.DictReader(io.StringIO(text)))
    header = text.splitlines()[0].split(",")
    assert header[:2] == ["phase", "time"] and not text.startswith("#")
    assert len(rows) == sum(len(p["time"]) for p in sol["phases"]) and len(sol["phases"]) == 2
    for ph in sol["phases"]:
        mine = [r for r in rows if r["phase"] == ph["name"]]
        assert [float(r["time"]) for r in mine] == ph["time"]
        for name, values in ph["states"].items():
            assert [float(r[name]) for r in mine] == values
        for name, values in ph.get("costates", {}).items():
            assert [float(r[f"lambda_{name}"]) for r in mine] == values
    assert {r["phase"] for r in csv.DictReader(io.StringIO(one))} == {sol["phases"][1]["name"]}
    assert blocks.startswith(f"# phase: {sol['phases'][0]['name']}\ntime,")
    assert blocks.count("# phase: ") == 2


@pytest.mark.solve
def test_log_says_what_happened_at_print_level_0(solving):
    with solving.client() as c:
        job = c.post("/jobs", json={"problem": "brachistochrone"}).json()
        assert job["options"]["nlp"]["print_level"] == 0
        done = wait_for(c, job["id"])
        log = c.get(f"/jobs/{job['id']}/log").text
    assert done["status"] == "succeeded"
    assert "[costate] solving brachistochrone; IPOPT prints at options.nlp.print_level = 0" in log
    assert re.search(r"\[costate\] mesh \d+: \d+ intervals, \d+ points, NLP optimal, objective ", log), log
    assert f"[costate] done: {done['result']['status']}, objective " in log


def _running_with_a_mesh(c: httpx.Client, job_id: str, timeout: float = 120.0) -> None:
    """Until the job has stored a solved mesh iteration's live document."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        r = c.get(f"/jobs/{job_id}/solution", params={"partial": "true"})
        if r.status_code == 200 and r.json()["status"] in ("optimal", "acceptable"):
            return
        assert c.get(f"/jobs/{job_id}").json()["status"] == "running" or r.status_code == 409
        time.sleep(0.1)
    raise AssertionError("no solved mesh iteration in time")


LONG = {"problem": "bunt", "options": {"mesh": {"tolerance": 1e-12, "max_iterations": 60}}}


@pytest.mark.solve
def test_a_cancelled_job_keeps_its_last_solved_mesh_as_a_partial_solution(solving):
    with solving.client() as c:
        job = c.post("/jobs", json=LONG).json()
        _running_with_a_mesh(c, job["id"])
        assert c.post(f"/jobs/{job['id']}/cancel").status_code == 202
        final = wait_for(c, job["id"], timeout=30)
        assert final["status"] == "cancelled" and final["error"]["type"] == "cancelled"
        assert final["result"]["partial"] is True and final["result"]["status"] in ("optimal", "acceptable")
        r = c.get(f"/jobs/{job['id']}/solution")
        assert r.status_code == 200
        doc = r.json()
        assert doc["partial"] is True and doc["message"].startswith("partial: the job was cancelled")
        assert doc["objective"] == final["result"]["objective"] and doc["phases"]
        meshes = [e["data"]["mesh_iteration"] for e in read_events(c, job["id"]) if e["event"] == "mesh"]
        assert f"this is mesh iteration {meshes[-1]}, the last solved" in doc["message"]
        assert c.get(f"/jobs/{job['id']}/solution", params={"format": "csv"}).text.startswith("phase,time,")
        assert "[costate] mesh 0:" in c.get(f"/jobs/{job['id']}/log").text
        events = read_events(c, job["id"])
        assert events[-1]["data"]["status"] == "cancelled"
        assert c.delete(f"/jobs/{job['id']}").status_code == 204


@pytest.mark.solve
def test_queue_estimate_then_delete_running_cancels_it_first(solving):
    with solving.client() as c:
        first = c.post("/jobs", json={"problem": "brachistochrone"}).json()
        assert wait_for(c, first["id"])["status"] == "succeeded"
        long = c.post("/jobs", json=LONG).json()
        wait_for(c, long["id"], statuses=("running",))
        behind = c.post("/jobs", json={"problem": "bryson-denham"}).json()
        q = c.get(f"/jobs/{behind['id']}").json()["queue"]
        assert q["position"] == 1 and q["running"] == 1 and q["workers"] == 1
        assert q["estimated_start_seconds"] > 0 and q["estimated_finish_seconds"] > q["estimated_start_seconds"]
        assert "median wall time" in q["based_on"] and "1 running" in q["based_on"]
        assert c.get(f"/jobs/{long['id']}").json()["queue"] is None

        r = c.delete(f"/jobs/{long['id']}")  # running: cancelled, stopped, then deleted
        assert r.status_code == 204, r.text
        for path in ("", "/solution", "/log", "/spec"):
            problem(c.get(f"/jobs/{long['id']}{path}"), 404, "not-found")
        assert wait_for(c, behind["id"])["status"] == "succeeded"  # the worker went on to the next
        assert c.delete(f"/jobs/{behind['id']}").status_code == 204
