"""Issue 19: no request may cost the service more than its owner's share.  Each test here failed on
the code before the fix it names; all talk to a real ``costate serve`` over HTTP."""

from __future__ import annotations

import json
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest

from problems.issues import MAX_ISSUES

from ..web.helpers import listening_ports
from ..problems.helpers import name_bomb
from .helpers import Server


class HealthProbe:
    """GET /health every 50 ms on a thread of its own until stopped: every answer's status and latency."""

    def __init__(self, url: str):
        self.url, self.codes, self.latencies = url, [], []
        self.done = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        with httpx.Client(base_url=self.url, timeout=60) as c:
            while not self.done.is_set():
                t = time.monotonic()
                self.codes.append(c.get("/health").status_code)
                self.latencies.append(time.monotonic() - t)
                self.done.wait(0.05)

    def __enter__(self) -> "HealthProbe":
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.done.set()
        self.thread.join(timeout=60)

    def p(self, q: float) -> float:
        s = sorted(self.latencies)
        return s[min(len(s) - 1, int(q * len(s)))] if s else float("nan")


def test_name_bombs_are_checked_bounded_and_off_the_event_loop(make_server):
    """Item 1: 24 concurrent 18 KB name bombs (40 constants, 300 unknown 60-character names) each get
    422 with at most MAX_ISSUES problems (and a line saying the checks stopped), while /health answers."""
    srv: Server = make_server(workers=0).start()
    body = {"spec": name_bomb(40, 300)}
    with HealthProbe(srv.url) as probe, ThreadPoolExecutor(8) as pool:
        def post(_: int) -> httpx.Response:
            with srv.client() as c:
                return c.post("/jobs", json=body)
        answers = list(pool.map(post, range(24)))
    for r in answers:
        assert r.status_code == 422, r.text
        problem = r.json()
        assert r.headers["content-type"].startswith("application/problem+json")
        assert len(problem["errors"]) == MAX_ISSUES + 1
        assert problem["errors"][0]["path"] == "spec.phases[0].dynamics.x"
        assert problem["errors"][-1]["message"] == f"(the checks stopped after the first {MAX_ISSUES} problems)"
    assert probe.codes and set(probe.codes) == {200}
    print(f"\n/health during 24 name bombs: n={len(probe.latencies)} p50 {1000 * probe.p(0.5):.0f} ms "
          f"p99 {1000 * probe.p(0.99):.0f} ms")
    with srv.client() as c:  # nothing was accepted, and a normal job still is
        assert c.get("/jobs").json()["items"] == []
        assert c.post("/jobs", json={"problem": "brachistochrone"}).status_code == 202


def test_a_check_longer_than_check_timeout_is_ended(make_server):
    """Item 1: a check runs in a process of its own and is ended after ``check_timeout``: 422 naming
    the setting (a 0.9 MB spec of 50 000 constants takes about 0.6 s to check; the limit here is 20 ms)."""
    srv: Server = make_server(workers=0, env={"COSTATE_CHECK_TIMEOUT": "0.02"}).start()
    spec = {"name": "big", "constants": {f"c{i}": float(i) for i in range(50_000)},
            "phases": [{"name": "p", "time": {"t0": 0, "tf": 1}, "states": {"x": {"initial": 0}},
                        "controls": {"u": {}}, "dynamics": {"x": "u"}}], "objective": {"minimize": "tf"}}
    with srv.client() as c:
        r = c.post("/jobs", json={"spec": spec})
        assert r.status_code == 422, r.text
        assert "check_timeout" in r.json()["detail"]
        assert r.json()["errors"] == [{"path": "", "message": "took more than 0.02 s to check"}]
        assert c.get("/health").status_code == 200
        assert c.get("/jobs").json()["items"] == []


ALICE, BOB = "alice-key-0123456789", "bob-key-9876543210"


def test_unknown_keys_are_rate_limited_per_address(make_server):
    """Item 10: unknown keys were answered 401 at any rate (187/s).  Past ``key_failure_burst`` an
    address gets 429 with Retry-After for every key it presents, the right one too, so keys cannot be
    guessed at speed; requests without a key are not guesses."""
    srv: Server = make_server(workers=0, args=["--api-key", f"alice={ALICE}"],
                              env={"COSTATE_KEY_FAILURE_BURST": "5", "COSTATE_KEY_FAILURE_RATE": "0.01"}).start()
    with srv.client() as c:
        assert c.get("/jobs", headers={"X-API-Key": ALICE}).status_code == 200
        codes = [c.get("/jobs", headers={"X-API-Key": f"guess-{i:08d}"}).status_code for i in range(8)]
        assert codes == [401] * 5 + [429] * 3
        r = c.get("/jobs", headers={"Authorization": f"Bearer {ALICE}"})
        assert r.status_code == 429 and int(r.headers["retry-after"]) >= 1
        assert r.headers["content-type"].startswith("application/problem+json")
        assert "too many unknown API keys" in r.json()["detail"]
        assert c.get("/metrics", headers={"X-API-Key": "guess-admin-0"}).status_code == 429
        assert c.get("/health").status_code == 200
        assert c.get("/jobs").status_code == 401  # no key: not counted, not limited


def test_keys_come_from_a_file_not_the_command_line(make_server, tmp_path):
    """Item 10: ``--api-key`` puts keys where ``ps`` shows them to every local user; ``--api-key-file``
    (and COSTATE_API_KEYS) do not.  The client commands read theirs from a file or COSTATE_API_KEY."""
    keys = tmp_path / "keys.txt"
    keys.write_text(f"# tenants\nalice={ALICE}\n\nbob={BOB}\n")
    srv: Server = make_server(workers=0, args=["--api-key-file", str(keys)]).start()
    cmdline = open(f"/proc/{srv.proc.pid}/cmdline", "rb").read().decode()
    assert ALICE not in cmdline and BOB not in cmdline
    with srv.client(headers={"X-API-Key": BOB}) as bob, srv.client() as anon:
        assert bob.get("/jobs").status_code == 200
        assert anon.get("/jobs").status_code == 401
        job = bob.post("/jobs", json={"problem": "brachistochrone"}).json()
    mine = tmp_path / "bob.key"
    mine.write_text(BOB + "\n")
    import os
    import subprocess

    from .helpers import costate_command
    env = {k: v for k, v in os.environ.items() if k != "COSTATE_API_KEY"}
    r = subprocess.run([*costate_command(), "status", job["id"], "--server", srv.url, "--api-key-file", str(mine)],
                       capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["id"] == job["id"] and "warning" not in r.stderr
    r = subprocess.run([*costate_command(), "status", job["id"], "--server", srv.url, "--api-key", BOB],
                       capture_output=True, text=True, timeout=60, env=env)
    assert r.returncode == 0 and "readable by every local user" in r.stderr


def test_a_parameter_that_puts_the_spec_out_of_bounds_is_refused(make_server):
    """Item 10: ``xf = 1e308`` is admissible for the parameter (lower 0.01) but makes the state x's
    fixed final value leave its bounds [0, 100]: it was accepted (202) and failed in CasADi; now 422
    at ``parameters.xf``, in the spec's words."""
    srv: Server = make_server(workers=0).start()
    with srv.client() as c:
        r = c.post("/jobs", json={"problem": "brachistochrone", "parameters": {"xf": 1e308}})
        assert r.status_code == 422, r.text
        assert r.json()["errors"] == [{"path": "parameters.xf", "message": "with xf = 1e+308, phases[0].states.x."
                                       "final: final value 1e+308 lies outside the bounds [0, 100]"}]
        assert c.post("/jobs", json={"problem": "brachistochrone", "parameters": {"xf": 3.0}}).status_code == 202


def test_a_foreign_host_or_origin_cannot_change_anything(make_server):
    """Item 9: with no keys on 127.0.0.1, a DNS-rebinding page (any Host) could use the API, and a
    cross-site form POST cancelled a job.  Now a foreign Host gets 400, a state-changing request with a
    foreign Origin 403, one whose body is not JSON 415; the CLI, the client and same-origin pages work."""
    import os
    import subprocess

    from .helpers import costate_command
    srv: Server = make_server(workers=0).start()
    port = srv.port
    with srv.client() as c:
        job = c.post("/jobs", json={"problem": "brachistochrone"}).json()
        r = c.get("/jobs", headers={"Host": f"rebound.attacker.example:{port}"})
        assert r.status_code == 400 and "trusted_hosts" in r.json()["detail"]
        assert r.headers["content-type"].startswith("application/problem+json")
        assert c.get("/jobs", headers={"Host": f"localhost:{port}"}).status_code == 200
        form = {"Content-Type": "application/x-www-form-urlencoded", "Origin": "http://attacker.example"}
        r = c.post(f"/jobs/{job['id']}/cancel", content=b"x=1", headers=form)
        assert r.status_code == 403 and "attacker.example" in r.json()["detail"]
        r = c.post(f"/jobs/{job['id']}/cancel", content=b"x=1",
                   headers={"Content-Type": "application/x-www-form-urlencoded"})
        assert r.status_code == 415
        r = c.post("/jobs", content=json.dumps({"problem": "brachistochrone"}), headers={"Content-Type": "text/plain"})
        assert r.status_code == 415
        r = c.post("/jobs", json={"problem": "brachistochrone"}, headers={"Origin": "null"})
        assert r.status_code == 403
        assert c.get(f"/jobs/{job['id']}").json()["status"] == "queued"  # nothing changed
        # the job list's page posts JSON from its own origin
        r = c.post("/jobs", json={"problem": "brachistochrone"}, headers={"Origin": f"http://127.0.0.1:{port}"})
        assert r.status_code == 202
        assert c.get("/", headers={"Host": f"evil.example:{port}"}).status_code == 400
    env = {k: v for k, v in os.environ.items() if k != "COSTATE_API_KEY"}
    r = subprocess.run([*costate_command(), "cancel", job["id"], "--server", srv.url], capture_output=True,
                       text=True, timeout=60, env=env)
    assert r.returncode == 0, r.stderr
    with srv.client() as c:
        assert c.get(f"/jobs/{job['id']}").json()["status"] == "cancelled"


def test_websockets_and_trusted_hosts_setting(make_server):
    """Item 9: the viewer's websocket refuses a foreign Host too; ``trusted_hosts`` names the hosts a
    service behind a name answers to."""
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect
    import pytest

    srv: Server = make_server(workers=0, env={"COSTATE_TRUSTED_HOSTS": "127.0.0.1,costate.test,*.costate.test"}).start()
    with srv.client() as c:
        assert c.get("/jobs", headers={"Host": "costate.test"}).status_code == 200
        assert c.get("/jobs", headers={"Host": "a.costate.test:80"}).status_code == 200
        assert c.get("/jobs", headers={"Host": f"localhost:{srv.port}"}).status_code == 400
        assert c.get("/jobs", headers={"Host": "costate.test.evil.example"}).status_code == 400
        job = c.post("/jobs", json={"problem": "brachistochrone"}, headers={"Host": "costate.test"}).json()
    ws = f"ws://127.0.0.1:{srv.port}/jobs/{job['id']}/viewer"
    with pytest.raises(InvalidStatus) as info:
        with connect(ws, additional_headers={"Host": "rebound.attacker.example"}, open_timeout=10):
            pass
    assert info.value.response.status_code == 403


@pytest.mark.solve
def test_dense_samples_are_bounded_and_csv_is_streamed(make_server):
    """Item 2: ``t=a:b:N`` allowed N up to 100 000 whatever the job's size (5000 samples of a 3000-state
    job cost +747 MB).  Now times x states and controls is at most ``max_sample_values`` (here 1000:
    brachistochrone has 3 states and 1 control, so 250 times), else 422 at query.t with the limit; CSV
    comes as a stream."""
    from .helpers import wait_for
    srv: Server = make_server(workers=1, env={"COSTATE_MAX_SAMPLE_VALUES": "1000"}).start()
    with srv.client() as c:
        job = wait_for(c, c.post("/jobs", json={"problem": "brachistochrone"}).json()["id"])
        assert job["status"] == "succeeded"
        r = c.get(f"/jobs/{job['id']}/solution", params={"t": "0:0.8:251"})
        assert r.status_code == 422, r.text
        detail = r.json()["detail"]
        assert "1004 values" in detail and "1000" in detail and "max_sample_values" in detail
        assert "at most 250 times" in detail and r.json()["errors"][0]["path"] == "query.t"
        assert c.get(f"/jobs/{job['id']}/solution", params={"t": "0:0.8:250"}).status_code == 200
        with c.stream("GET", f"/jobs/{job['id']}/solution", params={"t": "0:0.8:250", "format": "csv"}) as r:
            assert r.status_code == 200 and "content-length" not in r.headers
            text = r.read().decode()
        rows = text.strip().split("\n")
        assert rows[0] == "time,phase,v,x,y,theta" and len(rows) == 251
        with c.stream("GET", f"/jobs/{job['id']}/solution", params={"format": "csv"}) as r:
            assert r.status_code == 200 and "content-length" not in r.headers
            assert r.read().decode().startswith("phase,time,")
        r = c.get(f"/jobs/{job['id']}/solution", params={"format": "csv", "phase": "nope"})
        assert r.status_code == 422 and r.json()["errors"][0]["path"] == "query.phase"


def _open_streams(url: str, path: str, n: int, headers: dict[str, str] | None = None):
    """``n`` event streams held open (each has read its first bytes): (client, response, chunks)."""
    out = []
    for _ in range(n):
        c = httpx.Client(base_url=url, timeout=httpx.Timeout(10, read=60))
        r = c.send(c.build_request("GET", path, headers=headers or {}), stream=True)
        chunks = r.iter_raw()  # kept: a dropped iterator closes the response
        if r.status_code == 200:
            next(chunks)  # the stream's first event (retry:) has arrived
        out.append((c, r, chunks))
    return out


def _close(streams) -> None:
    for c, r, _ in streams:
        r.close()
        c.close()


def _gauge(c: httpx.Client, kind: str) -> int:
    for line in c.get("/metrics").text.splitlines():
        if line.startswith(f'costate_event_streams{{kind="{kind}"}}'):
            return int(float(line.split()[-1]))  # (prometheus_client writes 3.0)
    raise AssertionError("no costate_event_streams gauge")


def test_event_streams_share_one_poller_per_job_and_are_capped(make_server):
    """Item 5: each SSE stream polled the store 5 times a second (100 streams put /health at 543 ms),
    and a tenant could open any number.  Now the streams of a job share one poller (/metrics shows
    them), a tenant has at most ``sse_max_streams`` (429 beyond), and they all still end with the job."""
    srv: Server = make_server(workers=0, env={"COSTATE_SSE_MAX_STREAMS": "30"}).start()
    with srv.client() as c:
        a = c.post("/jobs", json={"problem": "brachistochrone"}).json()["id"]
        b = c.post("/jobs", json={"problem": "brachistochrone"}).json()["id"]
        streams = _open_streams(srv.url, f"/jobs/{a}/events", 20) + _open_streams(srv.url, f"/jobs/{b}/events", 10)
        try:
            assert [r.status_code for _, r, _ in streams] == [200] * 30
            assert _gauge(c, "streams") == 30 and _gauge(c, "pollers") == 2
            r = c.get(f"/jobs/{a}/events")
            assert r.status_code == 429 and "sse_max_streams" in r.json()["detail"]
            assert r.headers["content-type"].startswith("application/problem+json")
            # cancelling a job ends its 20 streams, each with the final state
            assert c.post(f"/jobs/{a}/cancel").status_code == 202
            for _, r, chunks in streams[:20]:
                text = b"".join(chunks).decode()
                assert "event: state" in text and '"status":"cancelled"' in text
            _close(streams[:20])
            deadline = time.monotonic() + 30
            while _gauge(c, "streams") != 10 and time.monotonic() < deadline:
                time.sleep(0.1)
            assert _gauge(c, "streams") == 10 and _gauge(c, "pollers") == 1
            more = _open_streams(srv.url, f"/jobs/{b}/events", 5)  # slots are given back
            assert [r.status_code for _, r, _ in more] == [200] * 5
            assert _gauge(c, "pollers") == 1
            _close(more)
        finally:
            _close(streams)


def test_viewer_slots_are_per_tenant_and_equal_overlays_share_a_scene(make_server):
    """Item 4: ``COSTATE_VIEWER_MAX`` was shared by all tenants, and overlays ``a,b`` and ``b,a`` were
    two viewers, so one tenant holding every slot made every other tenant's viewer answer 503.  Now
    equal overlays share one scene, and a tenant holds at most ``COSTATE_VIEWER_MAX_PER_TENANT``."""
    from contextlib import ExitStack

    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    mallory_key = "mallory-key-9876543210"
    srv: Server = make_server(workers=0, args=["--api-key", f"alice={ALICE}", "--api-key", f"mallory={mallory_key}"],
                              env={"COSTATE_VIEWER_MAX": "3", "COSTATE_VIEWER_MAX_PER_TENANT": "2"}).start()
    with srv.client(headers={"X-API-Key": mallory_key}) as m, srv.client(headers={"X-API-Key": ALICE}) as a:
        j1, j2, j3 = (m.post("/jobs", json={"problem": "brachistochrone"}).json()["id"] for _ in range(3))
        mine = a.post("/jobs", json={"problem": "brachistochrone"}).json()["id"]

        def ws(stack: ExitStack, ids: str, key: str) -> int:
            try:
                stack.enter_context(connect(f"ws://127.0.0.1:{srv.port}/jobs/{ids}/viewer", open_timeout=30,
                                            subprotocols=["viser-v1.1.1"], additional_headers={"X-API-Key": key}))
                return 101
            except InvalidStatus as err:
                return err.response.status_code

        with ExitStack() as stack:
            assert ws(stack, f"{j1},{j2}", mallory_key) == 101
            assert ws(stack, f"{j2},{j1}", mallory_key) == 101
            viewers = m.get("/viewer/status").json()["viewers"]
            assert len(viewers) == 1 and viewers[0]["clients"] == 2  # one scene for both orders
            assert ws(stack, j3, mallory_key) == 101
            assert ws(stack, j1, mallory_key) == 503  # both of mallory's slots are in use
            r = m.get(f"/jobs/{j1}/viewer/solution.csv")
            assert r.status_code == 503 and "limit is 2 each" in r.json()["detail"]
            assert ws(stack, mine, ALICE) == 101  # the other tenant still gets one
            assert len(a.get("/viewer/status").json()["viewers"]) == 1


def _wide_spec(constants: int) -> dict:
    """A valid spec made large by unused constants (~20 bytes each)."""
    return {"name": "wide", "constants": {f"k{i:06d}": float(i) for i in range(constants)},
            "parameters": {"a": {"default": 1.0, "lower": 0, "upper": 10}},
            "phases": [{"name": "p", "time": {"t0": 0, "tf": 1}, "states": {"x": {"initial": 0}},
                        "controls": {"u": {"lower": -1, "upper": 1}}, "dynamics": {"x": "a*u"}}],
            "objective": {"minimize": "tf"}}


def test_a_sweep_stores_its_spec_once(make_server):
    """Item 3: each sweep member stored its own copy of the spec (one 1 MB request with 200 grid
    values grew the store by 410 MB).  Now the members share their unit's: the store holds the spec
    about once, and every member's GET /jobs/{id}/spec is still the whole spec."""
    import sqlite3

    srv: Server = make_server(workers=0).start()
    spec = _wide_spec(2500)
    size = len(json.dumps(spec))
    with srv.client() as c:
        r = c.post("/sweeps", json={"spec": spec, "grid": {"a": [0.5 * i for i in range(1, 21)]}})
        assert r.status_code == 202, r.text
        sweep = c.get(r.headers["location"]).json()
        members = [m["id"] for m in sweep["members"]]
        assert len(members) == 20
        got = c.get(f"/jobs/{members[7]}/spec").json()
        assert got["constants"] == spec["constants"] and got["name"] == "wide"
    with sqlite3.connect(f"file:{srv.data_dir / 'costate.sqlite'}?mode=ro", uri=True) as db:
        stored = db.execute("SELECT SUM(LENGTH(spec)) FROM jobs").fetchone()[0]
    assert size / 2 < stored < 2 * size, (stored, size)  # (as stored: 20 copies before)


def test_delete_jobs_and_sweeps_and_the_storage_quota(make_server):
    """Item 3: a tenant could fill the disk, and nothing could be deleted.  Now a tenant's jobs may
    hold ``storage_quota_mb`` (507 past it, naming the setting), and DELETE /jobs/{id} and
    DELETE /sweeps/{id} remove them with all they stored (an active one is cancelled first; issue 21)."""
    srv: Server = make_server(workers=0, args=["--api-key", f"alice={ALICE}", "--api-key", f"bob={BOB}"],
                              env={"COSTATE_STORAGE_QUOTA_MB": "0.3"}).start()
    spec = _wide_spec(5000)  # ~ 95 KB
    with srv.client(headers={"X-API-Key": ALICE}) as a, srv.client(headers={"X-API-Key": BOB}) as b:
        ids = []
        while True:
            r = a.post("/jobs", json={"spec": spec})
            if r.status_code != 202:
                break
            ids.append(r.json()["id"])
            assert len(ids) < 10
        assert r.status_code == 507, r.text
        assert "storage_quota_mb" in r.json()["detail"] and r.headers["content-type"].startswith("application/problem")
        assert 2 <= len(ids) <= 3
        assert b.post("/jobs", json={"spec": spec}).status_code == 202  # bob has his own quota
        assert b.delete(f"/jobs/{ids[0]}").status_code == 404  # not bob's
        assert a.get(f"/jobs/{ids[0]}").json()["status"] == "queued"
        assert a.delete(f"/jobs/{ids[0]}").status_code == 204  # queued: cancelled, then deleted
        assert a.get(f"/jobs/{ids[0]}").status_code == 404
        assert a.get(f"/jobs/{ids[0]}/events").status_code == 404
        assert a.post("/jobs", json={"spec": spec}).status_code == 202  # room again
        # sweeps go whole
        r = b.post("/sweeps", json={"problem": "brachistochrone", "grid": {"xf": [1.0, 1.5, 2.0]}})
        sweep = b.get(r.headers["location"]).json()
        member = sweep["members"][0]["id"]
        assert "DELETE /sweeps/" in b.delete(f"/jobs/{member}").json()["detail"]
        assert a.delete(f"/sweeps/{sweep['id']}").status_code == 404  # not alice's
        assert b.delete(f"/sweeps/{sweep['id']}").status_code == 204  # queued: cancelled, then deleted
        assert b.get(f"/sweeps/{sweep['id']}").status_code == 404
        assert b.get(f"/jobs/{member}").status_code == 404


def test_finished_jobs_expire_after_retention_days(make_server):
    """Item 3: ``retention_days`` deletes finished jobs (and sweeps) that ended longer ago; active
    ones stay."""
    srv: Server = make_server(workers=0, env={"COSTATE_RETENTION_DAYS": str(1.0 / 86_400),
                                              "COSTATE_RETENTION_CHECK_SECONDS": "0.2"}).start()
    with srv.client() as c:
        done = c.post("/jobs", json={"problem": "brachistochrone"}).json()["id"]
        waiting = c.post("/jobs", json={"problem": "brachistochrone"}).json()["id"]
        assert c.post(f"/jobs/{done}/cancel").status_code == 202
        deadline = time.monotonic() + 30
        while c.get(f"/jobs/{done}").status_code == 200 and time.monotonic() < deadline:
            time.sleep(0.2)
        assert c.get(f"/jobs/{done}").status_code == 404
        assert c.get(f"/jobs/{waiting}").json()["status"] == "queued"


def test_a_store_that_stops_taking_writes_is_not_ready_and_ends_the_service(make_server):
    """Item 8: with the store unwritable, /ready kept answering "ready" while POST answered 503, and
    the API process died silently.  Now /ready is 503 naming the file, the service logs it, and past
    ``store_fail_exit_seconds`` it stops with exit status 3 for its supervisor to restart it."""
    import os
    import shutil
    import subprocess

    if os.geteuid() != 0 or not shutil.which("chattr"):
        pytest.skip("needs root and chattr (root ignores file modes)")
    srv: Server = make_server(workers=0, env={"COSTATE_STORE_CHECK_SECONDS": "0.3",
                                              "COSTATE_STORE_FAIL_EXIT_SECONDS": "2"}).start()
    shm = srv.data_dir / "costate.sqlite-shm"  # the issue's case: SQLite's mapped writes died of SIGBUS
    with srv.client() as c:
        assert c.get("/ready").status_code == 200
        job = c.post("/jobs", json={"problem": "brachistochrone"}).json()["id"]
        assert shm.exists()
        r = subprocess.run(["chattr", "+i", str(shm)], capture_output=True, text=True)
        if r.returncode != 0:
            pytest.skip(f"chattr +i does not work here: {r.stderr.strip()}")
        try:
            r = c.get("/ready")
            assert r.status_code == 503 and "costate.sqlite-shm is not writable" in r.json()["store"], r.text
            assert c.post("/jobs", json={"problem": "brachistochrone"}).status_code == 503
            assert srv.proc.wait(timeout=60) == 3  # not -7 (SIGBUS)
        finally:
            subprocess.run(["chattr", "-i", str(shm)], check=True)
    log = srv.log()
    assert "the store does not take writes" in log and "stopping" in log
    srv.start()  # as its supervisor would: nothing accepted was lost
    with srv.client() as c:
        assert c.get(f"/jobs/{job}").json()["status"] == "queued"
        assert c.get("/ready").status_code == 200


def test_viser_ports_answer_only_the_api(make_server):
    """Item 6: each viewer's viser server listened on 127.0.0.1 with no check, /viewer/status showed
    its port, and any local process could receive another tenant's scene.  Now the port is not shown,
    and a connection to it without the API's secret is refused (403); through the API it works."""
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    srv: Server = make_server(workers=0, args=["--api-key", f"alice={ALICE}"]).start()
    with srv.client(headers={"X-API-Key": ALICE}) as a:
        job = a.post("/jobs", json={"problem": "brachistochrone"}).json()["id"]
        before = listening_ports(srv.proc.pid)
        with connect(f"ws://127.0.0.1:{srv.port}/jobs/{job}/viewer", subprotocols=["viser-v1.1.1"],
                     additional_headers={"X-API-Key": ALICE}, open_timeout=30) as ws:
            assert ws.subprotocol == "viser-v1.1.1"
            viewers = a.get("/viewer/status").json()["viewers"]
            assert len(viewers) == 1 and "port" not in viewers[0]
            viser_ports = listening_ports(srv.proc.pid) - before - {srv.port}
            assert viser_ports, "no viser port found"
            for port in viser_ports:
                with pytest.raises(InvalidStatus) as info:
                    with connect(f"ws://127.0.0.1:{port}/", subprotocols=["viser-v1.1.1"], open_timeout=10):
                        pass
                assert info.value.response.status_code == 403
                r = httpx.get(f"http://127.0.0.1:{port}/", timeout=10)
                assert r.status_code == 403
