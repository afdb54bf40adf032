"""The typed client and the remote CLI commands, against a live server, solving for real."""

from __future__ import annotations

import json
import subprocess

import pytest

from service.client import ApiError, Client
from .helpers import costate_command

pytestmark = pytest.mark.solve


def costate(*args: str, timeout: float = 180) -> subprocess.CompletedProcess:
    return subprocess.run([*costate_command(), *args], capture_output=True, text=True, timeout=timeout)


def test_client_submit_wait_solution_and_errors(server):
    from problems import Solution

    with Client(server.url) as c:
        names = [p.name for p in c.problems()]
        assert "brachistochrone" in names and c.problem("bunt").parameters["W"].default == 0.5
        job = c.submit("brachistochrone", parameters={"xf": 3.0}, options={"mesh.tolerance": 1e-7}, priority=2)
        assert job.status in ("queued", "running") and job.priority == 2
        seen = []
        final = c.wait(job.id, on_event=seen.append, timeout=120)
        assert final.status == "succeeded" and final.result.status in ("optimal", "acceptable")
        assert seen[-1].final and seen[0].data["status"] == "queued"
        assert [e.id for e in seen] == sorted(e.id for e in seen)
        sol = c.solution(job.id)
        assert isinstance(sol, Solution) and sol.objective == pytest.approx(final.result.objective)
        assert sol.phases[0].states["x"][-1] == pytest.approx(3.0)
        assert c.solution(job.id, format="csv").startswith("phase,time,x,")
        samples = c.solution(job.id, t=[0.0, sol.phases[0].tf])
        assert samples["states"]["x"] == pytest.approx([0.0, 3.0], abs=1e-6)
        assert [e.id for e in c.events(job.id, last_event_id=seen[-2].id)] == [seen[-1].id]
        assert job.id in [j.id for j in c.list(status=["succeeded"]).items]
        assert isinstance(c.log(job.id), str)

        with pytest.raises(ApiError) as info:
            c.cancel(job.id)
        assert info.value.status == 409
        with pytest.raises(ApiError) as info:
            c.submit("brachistochrone", parameters={"nope": 1.0})
        assert info.value.status == 422 and info.value.errors[0]["path"] == "parameters.nope"
        with pytest.raises(ApiError) as info:
            c.get("0" * 32)
        assert info.value.status == 404 and "no job" in str(info.value)


def test_cli_submit_wait_status_fetch_cancel(server, tmp_path):
    r = costate("submit", "bryson-denham", "--server", server.url, "--wait", "--option", "mesh.tolerance=1e-7",
                "--priority", "1")
    assert r.returncode == 0, r.stderr
    job_id = r.stdout.strip()
    assert len(job_id) == 32 and f"{job_id}: succeeded" in r.stderr
    assert "mesh" in r.stderr  # the progress bar, fed by the event stream

    r = costate("status", job_id, "--server", server.url)
    assert r.returncode == 0 and json.loads(r.stdout)["status"] == "succeeded"

    out = tmp_path / "bd.csv"
    r = costate("fetch", job_id, "--format", "csv", "--out", str(out), "--server", server.url)
    assert r.returncode == 0 and out.read_text().startswith("phase,time,")
    r = costate("fetch", job_id, "--format", "csv", "--layout", "blocks", "--server", server.url)
    assert r.returncode == 0 and r.stdout.startswith("# phase: main\ntime,")
    r = costate("fetch", job_id, "--server", server.url)
    assert r.returncode == 0 and json.loads(r.stdout)["status"] in ("optimal", "acceptable")

    r = costate("cancel", job_id, "--server", server.url)
    assert r.returncode == 1 and "409" in r.stderr  # finished already

    r = costate("submit", "bunt", "--server", server.url, "--option", "mesh.tolerance=1e-9",
                "--option", "mesh.max_iterations=50")
    long_id = r.stdout.strip()
    r = costate("cancel", long_id, "--server", server.url)
    assert r.returncode == 0
    with Client(server.url) as c:
        assert c.wait(long_id, timeout=30).status == "cancelled"


def test_cli_submit_reports_invalid_input(server, tmp_path):
    r = costate("submit", "no-such-problem-or-file", "--server", server.url)
    assert r.returncode == 2 and "neither a library problem nor a file" in r.stderr

    from problems import library

    spec = library.get("brachistochrone").model_dump(mode="json", by_alias=True, exclude_none=True)
    spec["phases"][0]["dynamics"]["x"] = "v*sinn(theta)"
    path = tmp_path / "broken.json"
    path.write_text(json.dumps(spec))
    r = costate("submit", str(path), "--server", server.url)
    assert r.returncode == 2
    assert "422" in r.stderr and "spec.phases[0].dynamics.x" in r.stderr

    r = costate("submit", "brachistochrone", "--set", "xf=-1", "--server", server.url)
    assert r.returncode == 2 and "parameters.xf" in r.stderr

    r = costate("status", "0" * 32, "--server", server.url)
    assert r.returncode == 2 and "404" in r.stderr


def test_client_lists_sweeps_in_cursor_pages(make_server):
    """No workers: the sweeps stay queued (one is cancelled), so the listing is known exactly."""
    from service.api.schemas import SweepPage

    srv = make_server(workers=0).start()
    with Client(srv.url) as c:
        made = [c.submit_sweep("brachistochrone", {"xf": [1.0, 2.0, 3.0][:k]})["id"] for k in (1, 2, 3)]
        bunt = c.submit_sweep("bunt", {"W": [0.0, 1.0]})["id"]
        c.cancel_sweep(made[1])
        newest_first = [bunt, *made[::-1]]
        first = c.list_sweeps(limit=3)
        assert isinstance(first, SweepPage) and len(first.items) == 3 and first.next_cursor
        last = c.list_sweeps(limit=3, cursor=first.next_cursor)
        assert last.next_cursor is None and last.next is None
        seen = first.items + last.items
        assert [s.id for s in seen] == newest_first
        assert [s.counts for s in seen] == [{"queued": 2}, {"queued": 3}, {"cancelled": 2}, {"queued": 1}]
        assert seen[0].grid == {"W": [0.0, 1.0]} and seen[0].problem == "bunt"
        assert [s.id for s in c.list_sweeps(status=["cancelled"]).items] == [made[1]]
        assert [s.id for s in c.list_sweeps(status=["queued"], problem="brachistochrone").items] == [made[2], made[0]]
        with pytest.raises(ApiError) as info:
            c.list_sweeps(cursor="not-a-cursor")
        assert info.value.status == 422 and info.value.errors[0]["path"] == "query.cursor"


def test_serve_takes_admin_keys_as_flags(make_server):
    """``--admin-key`` does for COSTATE_ADMIN_KEYS what ``--api-key`` does for COSTATE_API_KEYS."""
    tenant, admin = "ka-0123456789abcdef", "ops-0123456789abcdef"
    srv = make_server(workers=0, args=["--api-key", f"alice={tenant}", "--admin-key", f"ops={admin}"]).start()
    with srv.client() as c:
        assert c.get("/metrics", headers={"X-API-Key": admin}).status_code == 200
        assert c.get("/metrics", headers={"X-API-Key": tenant}).status_code == 403
        assert c.get("/metrics").status_code == 401
        assert c.get("/jobs", headers={"X-API-Key": admin}).status_code == 401  # an operator is no tenant
    r = costate("serve", "--port", "1", "--api-key", f"alice={tenant}", "--admin-key", f"ops={tenant}", timeout=60)
    assert r.returncode == 2 and "both an API key and an admin key" in r.stderr


def test_cli_submit_wait_bar_moves_with_each_mesh_of_a_continuation(server):
    """Issue 21: with parameters other than the defaults the bar stayed at ``mesh 0/12`` until the
    end (the continuation ran in a forked process whose progress went nowhere).  Off a terminal
    the bar prints a line per stage and per mesh, from the job's SSE events."""
    r = costate("submit", "brachistochrone", "--set", "xf=3", "--option", "mesh.initial_intervals=1",
                "--option", "mesh.initial_points=3", "--server", server.url, "--wait")
    assert r.returncode == 0, r.stderr
    lines = r.stderr.splitlines()
    default = [line for line in lines if line.startswith("search: the default parameters | [")]
    continued = [line for line in lines if line.startswith("search: continuation, 100% of the way | [")]
    assert [line.split("] ")[1].split(" |")[0] for line in default] == ["mesh 0/12", "mesh 0/12", "mesh 1/12"]
    assert "nlp " in default[-1] and default[-1].count("#") > default[1].count("#") > 0
    assert continued and "nlp " in continued[-1]
    assert "succeeded, optimal" in lines[-1]
