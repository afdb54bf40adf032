"""Closed-loop jobs over HTTP against a real ``costate serve`` (2 workers), flying for real:
the request (a library case, or a problem with a ``closed_loop`` object), its validation with
JSON paths, the job's kind, step events on the event stream, the document, cancel, and the
``costate`` console script."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest

from .helpers import read_events, wait_for

PROBLEM_JSON = "application/problem+json"
SHORT = {"case": "flight-level-gust", "closed_loop": {"duration": 4.0}}  # two 2 s periods from t = 0


def assert_problem(r: httpx.Response, status: int) -> dict:
    assert r.status_code == status, r.text
    assert r.headers["content-type"].startswith(PROBLEM_JSON)
    return r.json()


def paths(body: dict) -> list[str]:
    return [e["path"] for e in body.get("errors") or []]


# ------------------------------------------------------------------ no solves
def test_closed_loop_cases_are_listed_with_their_loops(server):
    from problems import library

    with server.client() as c:
        cases = c.get("/closed-loop-cases").json()
        assert [k["name"] for k in cases] == library.closed_loop_cases()
        problems = {p["name"] for p in c.get("/problems").json()}
        for k in cases:
            assert k["problem"] in problems and k["closed_loop"]["period"] > 0
        one = c.get("/closed-loop-cases/bunt-replan").json()
        assert one == library_case("bunt-replan")
        assert_problem(c.get("/closed-loop-cases/no-such-case"), 404)
    from service.client import Client

    with Client(server.url) as client:  # the typed client reads the same list
        assert [k.model_dump() for k in client.closed_loop_cases()] == cases


def library_case(name: str) -> dict:
    from problems import library

    case = library.closed_loop_case(name)
    return {"name": name, "title": case.get("title", ""), "description": case.get("description", ""),
            "problem": case["problem"], "parameters": case.get("parameters") or {},
            "options": case.get("options") or {}, "closed_loop": case["closed_loop"]}


def test_bad_closed_loop_is_422_naming_the_path(server):
    with server.client() as c:
        before = len(c.get("/jobs").json()["items"])
        body = assert_problem(c.post("/jobs", json={"problem": "flight-level-tracking", "closed_loop": {
            "period": 2.0, "plant": {"disturbance": {"gammma": "0.01"}}}}), 422)
        assert paths(body) == ["closed_loop.plant.disturbance.gammma"]
        assert "gamma" in body["errors"][0]["message"]  # the suggestion

        body = assert_problem(c.post("/jobs", json={"problem": "flight-level-tracking", "closed_loop": {
            "period": 2.0, "plant": {"disturbance": {"gamma": "0.01*exp(-(t - 10"}}}}), 422)
        assert paths(body) == ["closed_loop.plant.disturbance.gamma"]
        assert "column" in body["errors"][0]["message"]

        body = assert_problem(c.post("/jobs", json={**SHORT, "closed_loop": {"period": -1}}), 422)
        assert paths(body) == ["closed_loop.period"]

        body = assert_problem(c.post("/jobs", json={"case": "flight-level-gust",
                                                    "closed_loop": {"controller": {"kind": "lqr"}}}), 422)
        assert paths(body) == ["closed_loop.controller.kind"]
        # A STACV controller kind on another problem: what it lacks is named.
        body = assert_problem(c.post("/jobs", json={"case": "flight-level-gust",
                                                    "closed_loop": {"controller": {"kind": "pid"}}}), 422)
        assert set(paths(body)) == {"closed_loop.controller.kind", "closed_loop.driver", "closed_loop.duration",
                                    "closed_loop.plant.disturbance", "closed_loop.plant.noise"}

        body = assert_problem(c.post("/jobs", json={"case": "no-such-case"}), 404)
        assert paths(body) == ["case"]
        body = assert_problem(c.post("/jobs", json={"case": "flight-level-gust", "problem": "bunt"}), 422)
        assert "exactly one" in body["errors"][0]["message"]
        # Nothing was queued by any of these.
        assert len(c.get("/jobs").json()["items"]) == before


# ------------------------------------------------------------------ solves
@pytest.mark.solve
def test_short_closed_loop_of_a_case_runs_to_succeeded(server):
    from problems import Solution

    with server.client() as c:
        r = c.post("/jobs", json=SHORT)
        assert r.status_code == 202, r.text
        job = r.json()
        assert job["kind"] == "closed-loop" and job["problem"] == "flight-level-tracking"
        assert job["closed_loop"]["duration"] == 4.0 and job["closed_loop"]["period"] == 2.0
        horizon = job["closed_loop"]["controller"]["horizon"]  # the case's, with the defaults filled in
        assert horizon["kind"] == "receding" and horizon["length"] == 20.0
        assert "closed_loop" not in job["options"] and job["options"]["mesh"]["tolerance"] == 1e-5
        assert job["parameters"] == {"horizon": 40}
        final = wait_for(c, job["id"], timeout=300)
        assert final["status"] == "succeeded", final
        assert final["kind"] == "closed-loop" and final["result"]["status"] in ("optimal", "limit")

        doc = c.get(f"/jobs/{job['id']}/solution").json()
        loop = doc["closed_loop"]
        assert [s["step"] for s in loop["steps"]] == [0, 1]
        assert [s["t"] for s in loop["steps"]] == pytest.approx([0.0, 2.0])
        assert loop["period"] == 2.0 and loop["controller"] == "ocp" and loop["plans"]
        flown = Solution.model_validate(doc)
        plan = Solution.model_validate(loop["open_loop"])
        assert flown.phases[0].t0 == pytest.approx(0.0) and flown.phases[-1].tf == pytest.approx(4.0)
        # No perturbation: the flight starts where the plan does (the noise is on the measurement only).
        for name, values in plan.phases[0].states.items():
            assert flown.phases[0].states[name][0] == pytest.approx(values[0], rel=1e-9, abs=1e-9)
        assert set(loop["tracking"]) == set(plan.phases[0].states)

        events = read_events(c, job["id"])
        steps = [e for e in events if e["event"] == "step"]
        assert [e["data"]["step"] for e in steps] == [s["step"] for s in loop["steps"]]
        assert all(e["data"]["steps"] == 2 and "solution" not in e["data"] for e in steps)
        assert steps[0]["data"]["live_solution"] is True  # the first step brings the flight so far
        assert [e["data"]["t"] for e in steps] == pytest.approx([0.0, 2.0])
        assert not any("steps" in e["data"] for e in events if e["event"] != "step")
        assert events[-1]["data"]["status"] == "succeeded"
        assert any(e["event"] == "stage" and e["data"].get("stage") == "open-loop" for e in events)

        # An ordinary job says it is one.
        plain = c.post("/jobs", json={"problem": "brachistochrone"}).json()
        assert plain["kind"] == "solve" and plain["closed_loop"] is None
        wait_for(c, plain["id"], timeout=120)


def _fly_in_process(body: dict) -> dict:
    """The same request flown in this process: the case as the library gives it."""
    from problems import library
    from problems.closed_loop import validate_closed_loop
    from solvers.closed_loop import run_closed_loop

    case = library.closed_loop_case(body["case"])
    loop = {**case["closed_loop"], **body.get("closed_loop", {})}
    spec = library.get(case["problem"])
    return run_closed_loop(spec, validate_closed_loop(loop, spec), parameters=case.get("parameters") or None,
                           options=case.get("options") or None).model_dump(mode="json")


@pytest.mark.solve
@pytest.mark.parametrize("body", [{"case": "bunt-replan"}, {"case": "attitude-mpc"}, SHORT],
                         ids=["bunt-replan", "attitude-mpc", "flight-level-gust-4s"])
def test_each_case_over_http_flies_as_in_process(server, body):
    with server.client() as c:
        job = c.post("/jobs", json=body).json()
        final = wait_for(c, job["id"], timeout=300)
        assert final["status"] == "succeeded", final
        doc = c.get(f"/jobs/{job['id']}/solution").json()
    here = _fly_in_process(body)
    assert doc["status"] == here["status"] == final["result"]["status"]
    steps, mine = doc["closed_loop"]["steps"], here["closed_loop"]["steps"]
    # IPOPT may call the same point "optimal" in one process and "acceptable" in another (its
    # history differs with what the process solved before): compare solved or not, then the states.
    solved = ("optimal", "acceptable", "held")
    assert [(s["step"], s["status"] in solved) for s in steps] == [(s["step"], s["status"] in solved) for s in mine]
    assert [s["t"] for s in steps] == pytest.approx([s["t"] for s in mine])
    assert [p["name"] for p in doc["phases"]] == [p["name"] for p in here["phases"]]
    for a, b in zip(doc["phases"], here["phases"]):
        assert a["time"] == pytest.approx(b["time"])
        for name, values in a["states"].items():
            assert values == pytest.approx(b["states"][name], rel=1e-6, abs=1e-8), name


@pytest.mark.solve
def test_cancel_stops_a_running_closed_loop(server):
    with server.client() as c:
        # 4000 steps of 0.01 s (a warm step takes ~10 ms on a quiet machine): far more than the time
        # the cancel takes to arrive.
        job = c.post("/jobs", json={"case": "flight-level-gust",
                                    "closed_loop": {"period": 0.01, "max_steps": 4000}}).json()
        deadline = time.monotonic() + 240
        while (job := c.get(f"/jobs/{job['id']}").json())["progress"].get("step") is None:
            assert job["status"] in ("queued", "running") and time.monotonic() < deadline, job
            time.sleep(0.2)
        assert job["status"] == "running"  # flying: past the open-loop solve, re-planning step by step
        assert job["progress"]["steps"] == 4000
        # The live document is the flight so far, shaped like the final document.
        live = c.get(f"/jobs/{job['id']}/solution", params={"partial": "true"})
        assert live.status_code == 200, live.text
        flight = live.json()
        assert flight["phases"][0]["t0"] == pytest.approx(0.0) and flight["closed_loop"]["steps"]
        assert flight["phases"][-1]["tf"] == pytest.approx(0.01 * len(flight["closed_loop"]["steps"]))
        assert flight["closed_loop"]["open_loop"]["phases"] and "in flight" in flight["message"]
        assert c.post(f"/jobs/{job['id']}/cancel").status_code == 202
        final = wait_for(c, job["id"], timeout=30)
        assert final["status"] == "cancelled" and final["error"]["type"] == "cancelled"
        assert_problem(c.get(f"/jobs/{job['id']}/solution"), 409)
        steps = [e["data"] for e in read_events(c, job["id"]) if e["event"] == "step"]
        assert steps and steps[-1]["step"] + 1 < steps[-1]["steps"]  # stopped mid-flight


# ------------------------------------------------------------------ the CLI
def costate(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """The installed console script (the tree under test is installed editable)."""
    exe = shutil.which("costate", path=str(Path(sys.executable).parent))
    assert exe is not None, "the costate console script is not installed in this environment"
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=timeout)


@pytest.mark.solve
def test_cli_submits_a_case_with_a_closed_loop_file_and_watches_it(server, tmp_path):
    short = tmp_path / "short.yaml"
    short.write_text("duration: 4\n")
    r = costate("submit", "flight-level-gust", "--closed-loop", str(short), "--wait", "--server", server.url)
    job_id = r.stdout.strip()
    assert len(job_id) == 32, r.stderr
    assert f"{job_id}: succeeded" in r.stderr
    assert "step 2/2" in r.stderr  # the progress bar, fed by the step events
    assert r.returncode == (0 if "succeeded, optimal" in r.stderr else 1)
    with httpx.Client(base_url=server.url) as c:
        job = c.get(f"/jobs/{job_id}").json()
    assert job["kind"] == "closed-loop" and job["closed_loop"]["duration"] == 4.0

    r = costate("watch", job_id, "--server", server.url)
    assert f"{job_id}: succeeded" in r.stderr and "step 2/2" in r.stderr

    r = costate("status", job_id, "--server", server.url)
    assert json.loads(r.stdout)["kind"] == "closed-loop"

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"period": 1.0, "plant": {"perturbation": {"hh": 1.0}}}))
    r = costate("submit", "flight-level-tracking", "--closed-loop", str(bad), "--server", server.url)
    assert r.returncode == 2 and "422" in r.stderr and "closed_loop.plant.perturbation.hh" in r.stderr
    r = costate("submit", "flight-level-gust", "--closed-loop", str(tmp_path / "missing.json"),
                "--server", server.url)
    assert r.returncode == 2 and "missing.json" in r.stderr


@pytest.mark.solve
def test_wall_time_limit_ends_a_closed_loop(server):
    with server.client() as c:
        # 2000 steps of 0.02 s under a 3 s wall-time limit (the worker ends it after its kill margin).
        job = c.post("/jobs", json={"case": "flight-level-gust", "closed_loop": {"period": 0.02, "max_steps": 2000},
                                    "options": {"limits.wall_time": 3}}).json()
        assert job["options"]["limits"]["wall_time"] == 3
        final = wait_for(c, job["id"], timeout=120)
        assert final["status"] == "failed" and final["error"]["type"] == "wall_time", final
        steps = [e["data"] for e in read_events(c, job["id"]) if e["event"] == "step"]
        assert steps and steps[-1]["step"] + 1 < steps[-1]["steps"] == 2000


@pytest.mark.solve
def test_fast_steps_are_stored_a_few_a_second_and_the_last_always(server):
    """A linear MPC steps every few milliseconds: the store keeps a few step events a second
    (each the latest), the last step among them, and the progress names the last step."""
    with server.client() as c:
        job = c.post("/jobs", json={"case": "attitude-mpc", "closed_loop": {"period": 0.01, "duration": 10.0}}).json()
        final = wait_for(c, job["id"], timeout=300)
        assert final["status"] == "succeeded", final
        doc = c.get(f"/jobs/{job['id']}/solution").json()
        flown = doc["closed_loop"]["steps"]
        assert len(flown) == 1000
        events = read_events(c, job["id"])
        steps = [e["data"] for e in events if e["event"] == "step"]
        assert 1 <= len(steps) < len(flown) / 10
        numbers = [s["step"] for s in steps]
        assert numbers == sorted(set(numbers)) and numbers[-1] == flown[-1]["step"] == 999
        assert final["progress"]["step"] == 999 and final["progress"]["steps"] == 1000
        live = [s for s in steps if s.get("live_solution")]
        assert live and live[0]["step"] == 0  # the flight so far, from the first step on


@pytest.mark.solve
def test_idempotent_replay_of_a_case_request(server):
    with server.client() as c:
        headers = {"Idempotency-Key": "closed-loop-case-replay"}
        body = {"case": "flight-level-gust", "closed_loop": {"duration": 2.0}}
        first = c.post("/jobs", json=body, headers=headers)
        again = c.post("/jobs", json=body, headers=headers)
        assert first.status_code == again.status_code == 202, again.text
        assert again.json()["id"] == first.json()["id"] and again.headers["Idempotent-Replayed"] == "true"
        other = c.post("/jobs", json={**body, "closed_loop": {"duration": 4.0}}, headers=headers)
        assert paths(assert_problem(other, 422)) == ["header.idempotency-key"]
        wait_for(c, first.json()["id"], timeout=120)


@pytest.mark.solve
def test_a_stacv_case_runs_as_a_job(server, tmp_path):
    """The joint road under OPT, shortened to 4 s (past the terrain change at t = 3 s): a job by name,
    its document without an open-loop plan, the STACV figures in it, the same as flown here."""
    body = {"case": "stacv-joint-road-opt", "closed_loop": {"duration": 4.0}}
    with server.client() as c:
        r = c.post("/jobs", json=body)
        assert r.status_code == 202, r.text
        job = r.json()
        assert job["kind"] == "closed-loop" and job["problem"] == "stacv"
        assert job["closed_loop"]["controller"]["kind"] == "optimal-power"
        assert job["closed_loop"]["driver"] == {"initial_speed": 1.0, "speed": 1.0, "ramp": 0.0}
        final = wait_for(c, job["id"], timeout=300)
        assert final["status"] == "succeeded", final
        doc = c.get(f"/jobs/{job['id']}/solution").json()
        events = read_events(c, job["id"])
    cl = doc["closed_loop"]
    assert doc["status"] == final["result"]["status"] == "optimal", doc["message"]
    assert cl["open_loop"] is None and cl["plans"] == [] and len(cl["steps"]) == 80
    assert cl["real_time_factor"] > 0  # (measured in BENCHMARKS.md, not asserted)
    m = cl["metrics"]
    assert m["bounds_violated"] == [] and m["load_ratio_hard"] < 0.02 and m["fan_soft"] > 100
    steps = [e for e in events if e["event"] == "step"]
    seen = [e["data"]["step"] for e in steps]  # a few a second are stored, the first and last always
    assert seen[0] == 0 and seen[-1] == 79 and seen == sorted(set(seen))
    assert steps[0]["data"]["live_solution"] is True
    here = _fly_in_process(body)
    for name, values in doc["phases"][0]["states"].items():
        assert values == pytest.approx(here["phases"][0]["states"][name], rel=1e-6, abs=1e-8), name

    # The same by the console script, as README says.
    short = tmp_path / "short.yaml"
    short.write_text("duration: 1\n")
    r = costate("submit", "stacv-joint-road-opt", "--closed-loop", str(short), "--wait", "--server", server.url)
    job_id = r.stdout.strip()
    assert len(job_id) == 32 and f"{job_id}: succeeded" in r.stderr and r.returncode == 0, r.stderr
