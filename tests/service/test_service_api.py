"""The API over HTTP against a real ``costate serve`` (2 workers), solving for real."""

from __future__ import annotations

import importlib.util
import json
import math

import httpx
import pytest

from .helpers import read_events, wait_for

PROBLEM_JSON = "application/problem+json"


def assert_problem(r: httpx.Response, status: int) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM_JSON)
    body = r.json()
    assert body["status"] == status and body["title"] and "type" in body
    return body


# ------------------------------------------------------------------ no solves
def test_health_ready_metrics(server):
    with server.client() as c:
        assert c.get("/health").json() == {"status": "ok"}
        ready = c.get("/ready")
        assert ready.status_code == 200 and ready.json()["status"] == "ready"
        assert ready.json()["workers"] == "2 of 2 workers alive"
        text = c.get("/metrics").text
        for needle in ('costate_jobs{state="queued"}', "costate_queue_depth", "costate_solve_duration_seconds_bucket",
                       'costate_workers{state="alive"} 2'):
            assert needle in text


def test_problems_library_with_parameters_and_references(server):
    from problems import library

    with server.client() as c:
        listed = c.get("/problems").json()
        assert [p["name"] for p in listed] == library.names()
        bunt = c.get("/problems/bunt").json()
        assert bunt["parameters"]["W"]["default"] == 0.5
        assert any(r["quantity"] == "objective" for r in bunt["references"])
        assert bunt["spec"]["name"] == "bunt"
        assert_problem(c.get("/problems/not-a-problem"), 404)


def test_openapi_documents_every_error(server):
    with server.client() as c:
        spec = c.get("/openapi.json").json()
    post = spec["paths"]["/jobs"]["post"]
    for code in ("202", "400", "404", "413", "422", "429"):
        assert code in post["responses"], code
    assert PROBLEM_JSON in post["responses"]["422"]["content"]
    assert post["requestBody"]["content"]["application/json"]["schema"]
    assert "examples" in spec["components"]["schemas"]["JobRequest"]
    for path, ops in spec["paths"].items():
        for method, op in ops.items():
            assert "500" in op["responses"], (method, path)


def test_unknown_problem_404(server):
    with server.client() as c:
        body = assert_problem(c.post("/jobs", json={"problem": "no-such-thing"}), 404)
        assert body["errors"][0]["path"] == "problem"
        assert_problem(c.get("/jobs/0123456789abcdef0123456789abcdef"), 404)
        assert_problem(c.get("/jobs/0123456789abcdef0123456789abcdef/solution"), 404)
        assert_problem(c.post("/jobs/0123456789abcdef0123456789abcdef/cancel"), 404)


def test_invalid_spec_422_lists_every_problem_with_its_path(server):
    from problems import library

    spec = library.get("brachistochrone").model_dump(mode="json", by_alias=True, exclude_none=True)
    spec["phases"][0]["dynamics"]["v"] = "gg*cos(theta)"
    spec["phases"][0]["controls"]["theta"]["lower"] = 4
    spec["phases"][0]["controls"]["theta"]["upper"] = 1
    spec["objective"] = {"minimize": "tf", "maximize": "tf"}
    with server.client() as c:
        body = assert_problem(c.post("/jobs", json={"spec": spec, "options": {"mesh.tolerance": -1}}), 422)
    paths = [e["path"] for e in body["errors"]]
    assert any(p.startswith("spec.objective") for p in paths), paths
    assert body["type"] == "urn:costate:error:invalid-spec"
    with server.client() as c:
        spec["objective"] = {"minimize": "tf"}
        body = assert_problem(c.post("/jobs", json={"spec": spec, "options": {"mesh.tolerance": -1}}), 422)
    paths = [e["path"] for e in body["errors"]]
    assert "spec.phases[0].dynamics.v" in paths and "options.mesh.tolerance" in paths
    assert any(p.startswith("spec.phases[0].controls.theta") for p in paths)
    assert all(e["message"] for e in body["errors"])


def test_request_shape_and_json_errors(server):
    with server.client() as c:
        body = assert_problem(c.post("/jobs", json={"problem": "bunt", "spec": {}}), 422)
        assert body["errors"]
        body = assert_problem(c.post("/jobs", json={"problem": "bunt", "parameters": {"W": "x"}}), 422)
        assert body["errors"][0]["path"] == "parameters.W"
        body = assert_problem(c.post("/jobs", json={"problem": "bunt", "colour": 1}), 422)
        assert body["errors"][0] == {"path": "colour", "message": "unknown field"}
        assert_problem(c.post("/jobs", content=b"{not json", headers={"content-type": "application/json"}), 400)
        assert_problem(c.get("/jobs", params={"cursor": "!!"}), 422)
        assert_problem(c.get("/jobs", params={"status": "sleeping"}), 422)
        assert_problem(c.get("/nowhere"), 404)


def test_oversize_body_413_and_oversize_spec_413(server):
    with server.client() as c:
        big = b'{"problem": "bunt", "pad": "' + b"x" * 4_100_000 + b'"}'
        body = assert_problem(c.post("/jobs", content=big, headers={"content-type": "application/json"}), 413)
        assert "4000000" in body["detail"]
        spec = {"name": "big", "phases": [], "objective": {"minimize": "1"}, "metadata": {"notes": "y" * 2_100_000}}
        body = assert_problem(c.post("/jobs", json={"spec": spec}), 413)
        assert "spec" in body["detail"]


# ------------------------------------------------------------------ real solves
def _inprocess(name: str, options: dict | None = None):
    from problems import library
    from solvers import solve

    return solve(library.get(name), options=options)


def _assert_same_solution(doc: dict, ref) -> None:
    assert doc["status"] == ref.status
    assert math.isclose(doc["objective"], ref.objective, rel_tol=1e-6, abs_tol=1e-9)
    assert [p["name"] for p in doc["phases"]] == [p.name for p in ref.phases]
    for got, want in zip(doc["phases"], ref.phases):
        assert len(got["time"]) == len(want.time)
        for name, values in want.states.items():
            scale = max(1.0, max(abs(v) for v in values))
            assert max(abs(a - b) for a, b in zip(got["states"][name], values)) <= 1e-5 * scale, name


def _check_events(events: list[dict], job_id: str) -> None:
    ids = [e["id"] for e in events]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)
    states = [e["data"]["status"] for e in events if e["event"] == "state"]
    assert states[0] == "queued" and "running" in states and states[-1] == "succeeded"
    assert all(e["data"]["job"] == job_id for e in events)
    assert sum(1 for s in states if s in ("succeeded", "failed", "cancelled")) == 1
    meshes = [e for e in events if e["event"] == "mesh"]
    # Live documents go at a bounded rate (live_document_seconds): not every mesh brings one.
    assert meshes and all("solution" not in e["data"] for e in meshes)
    assert any(e["data"].get("live_solution") for e in meshes)
    assert any(e["event"] == "nlp" and "objective" in e["data"] for e in events)


def _solve_over_http(server, name: str, options: dict | None = None):
    body = {"problem": name}
    if options:
        body["options"] = options
    with server.client() as c:
        r = c.post("/jobs", json=body)
        assert r.status_code == 202, r.text
        job = r.json()
        assert r.headers["location"] == f"/jobs/{job['id']}" and job["status"] in ("queued", "running")
        assert job["links"]["viewer"] == f"/jobs/{job['id']}/viewer/"
        events = read_events(c, job["id"], timeout=240)
        _check_events(events, job["id"])
        final = c.get(f"/jobs/{job['id']}").json()
        assert final["status"] == "succeeded", final
        assert final["result"]["status"] in ("optimal", "acceptable")
        assert final["progress"]["mesh_iteration"] is not None and final["finished_at"] and final["started_at"]
        doc = c.get(f"/jobs/{job['id']}/solution").json()
    return final, doc


@pytest.mark.solve
@pytest.mark.parametrize("name", ["brachistochrone", "bryson-denham"])
def test_solve_over_http_matches_in_process_solve(server, name):
    final, doc = _solve_over_http(server, name)
    _assert_same_solution(doc, _inprocess(name))
    assert math.isclose(final["result"]["objective"], doc["objective"])


@pytest.mark.solve
def test_bunt_over_http_matches_in_process_solve(server):
    from datetime import datetime

    final, doc = _solve_over_http(server, "bunt")
    _assert_same_solution(doc, _inprocess("bunt"))
    assert math.isclose(doc["objective"], 4.0217e5, rel_tol=2e-3)
    with server.client() as c:
        events = read_events(c, final["id"])
    # NLP iterations are throttled (5 a second), the latest one flushed before each stage or mesh event.
    nlp = [e for e in events if e["event"] == "nlp"]
    flushes = sum(1 for e in events if e["event"] in ("stage", "mesh"))
    span = (datetime.fromisoformat(nlp[-1]["data"]["time"]) - datetime.fromisoformat(nlp[0]["data"]["time"]))
    assert len(nlp) <= 5 * span.total_seconds() + flushes + 1, (len(nlp), span, flushes)
    assert max(e["data"]["nlp_iteration"] for e in nlp) > 5


@pytest.mark.solve
@pytest.mark.skipif(importlib.util.find_spec("solvers.minlp") is None,
                    reason="F-8 needs solvers.minlp, which has not landed yet")
def test_f8_over_http_matches_in_process_solve(server):
    # The global multi-start search takes minutes; the two-phase strategy takes seconds.
    options = {"minlp": {"strategy": "two-phase"}}
    final, doc = _solve_over_http(server, "f8", options)
    _assert_same_solution(doc, _inprocess("f8", options))
    assert doc["discrete"], "a bang-bang solution lists its switching times"


@pytest.mark.solve
def test_events_resume_after_last_event_id_and_formats(server):
    from problems import Solution

    with server.client() as c:
        job = c.post("/jobs", json={"problem": "brachistochrone", "options": {"nlp": {"print_level": 5}}}).json()
        events = read_events(c, job["id"])
        later = read_events(c, job["id"], headers={"Last-Event-ID": str(events[2]["id"])})
        assert [e["id"] for e in later] == [e["id"] for e in events[3:]]
        assert read_events(c, job["id"], headers={"Last-Event-ID": str(events[-1]["id"])}) == []

        r = c.get(f"/jobs/{job['id']}/solution")
        etag = r.headers["etag"]
        assert c.get(f"/jobs/{job['id']}/solution", headers={"If-None-Match": etag}).status_code == 304
        sol = Solution.model_validate_json(r.content)

        csv = c.get(f"/jobs/{job['id']}/solution", params={"format": "csv"})
        assert csv.headers["content-type"].startswith("text/csv") and csv.headers["etag"] != etag
        lines = csv.text.splitlines()
        assert lines[0].startswith("phase,time,x,y,v,theta") and lines[1].startswith("descent,")
        assert len(lines) == 1 + len(sol.phases[0].time)

        tf = sol.phases[0].tf
        samples = c.get(f"/jobs/{job['id']}/solution", params={"t": f"0:{tf}:5"}).json()
        expected = sol.sample([k * tf / 4 for k in range(5)])
        assert samples["time"] == pytest.approx(expected["time"])
        assert samples["states"]["x"] == pytest.approx(expected["states"]["x"], rel=1e-12, abs=1e-12)
        listed = c.get(f"/jobs/{job['id']}/solution", params={"t": "0,0.1", "format": "csv"}).text.splitlines()
        assert listed[0] == "time,phase,v,x,y,theta" and len(listed) == 3
        assert_problem(c.get(f"/jobs/{job['id']}/solution", params={"t": "0:1"}), 422)
        assert_problem(c.get(f"/jobs/{job['id']}/solution", params={"phase": "nope", "format": "csv"}), 422)

        spec = c.get(job["links"]["spec"]).json()
        assert spec["name"] == "brachistochrone" and spec["phases"][0]["name"] == "descent"

        log = c.get(f"/jobs/{job['id']}/log")
        assert log.status_code == 200 and "Ipopt" in log.text  # IPOPT's own output, from the solve process
        assert c.get(f"/jobs/{job['id']}/log", params={"offset": 5}).text == log.text[5:]


@pytest.mark.solve
def test_idempotency_key(server):
    body = {"problem": "brachistochrone", "priority": 1}
    with server.client() as c:
        a = c.post("/jobs", json=body, headers={"Idempotency-Key": "key-1"})
        b = c.post("/jobs", json=body, headers={"Idempotency-Key": "key-1"})
        assert a.status_code == b.status_code == 202
        assert a.json()["id"] == b.json()["id"] and b.headers["idempotent-replayed"] == "true"
        other = c.post("/jobs", json={**body, "priority": 2}, headers={"Idempotency-Key": "key-1"})
        assert assert_problem(other, 422)["errors"][0]["path"] == "header.idempotency-key"
        fresh = c.post("/jobs", json=body, headers={"Idempotency-Key": "key-2"})
        assert fresh.json()["id"] != a.json()["id"]
        for j in (a.json(), fresh.json()):
            assert wait_for(c, j["id"])["status"] == "succeeded"


@pytest.mark.solve
def test_list_jobs_filters_and_cursor_pagination(server):
    with server.client() as c:
        made = [c.post("/jobs", json={"problem": "bryson-denham"}).json()["id"] for _ in range(3)]
        for j in made:
            wait_for(c, j)
        page = c.get("/jobs", params={"problem": "bryson-denham", "limit": 2}).json()
        assert len(page["items"]) == 2 and page["next_cursor"]
        seen = [j["id"] for j in page["items"]]
        while page["next"]:
            page = c.get(page["next"]).json()
            seen += [j["id"] for j in page["items"]]
        assert seen[:3] == made[::-1] and all(j["problem"] == "bryson-denham" for j in page["items"])
        assert len(seen) == len(set(seen))
        done = c.get("/jobs", params=[("status", "succeeded"), ("status", "failed")]).json()["items"]
        assert set(made) <= {j["id"] for j in done}
        assert c.get("/jobs", params={"created_after": "2999-01-01T00:00:00Z"}).json()["items"] == []
        assert c.get("/jobs", params={"status": "queued", "problem": "bryson-denham"}).json()["items"] == []


@pytest.mark.solve
def test_cancelled_job_has_no_solution_and_cannot_be_cancelled_again(server):
    with server.client() as c:
        job = c.post("/jobs", json={"problem": "bunt", "options": {"mesh": {"tolerance": 1e-9,
                                                                           "max_iterations": 50}}}).json()
        assert c.post(f"/jobs/{job['id']}/cancel").status_code == 202
        final = wait_for(c, job["id"], timeout=10)
        assert final["status"] == "cancelled" and final["error"]["type"] == "cancelled"
        solution = c.get(f"/jobs/{job['id']}/solution")
        if (final.get("result") or {}).get("partial"):  # (its first mesh solved before the cancel came)
            assert solution.status_code == 200 and solution.json()["partial"] is True
        else:
            assert_problem(solution, 409)
        assert_problem(c.post(f"/jobs/{job['id']}/cancel"), 409)
        events = read_events(c, job["id"])
        assert events[-1]["data"]["status"] == "cancelled"


def test_json_of_job_resource_is_complete(server):
    with server.client() as c:
        spec = c.get("/openapi.json").json()["components"]["schemas"]["Job"]
    assert {"id", "status", "progress", "result", "error", "links", "created_at"} <= set(spec["properties"])
    assert json.dumps(spec)  # serialisable
