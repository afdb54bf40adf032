"""Hostile input over HTTP: a corpus of malicious job requests and malformed bodies.

Each is rejected with a 4xx in bounded time, or accepted and then failed (or solved) within its
limits; the server's memory (RSS of the API process) stays bounded and a normal job still
succeeds afterwards.  Library-level corpora are in tests/problems/test_expressions_hostile.py and
tests/problems/test_validation.py; this is the same idea through the service's front door.
"""

from __future__ import annotations

import copy
import gzip
import json
import time
from typing import Any

import httpx
import pytest

from .helpers import wait_all, write_figures
from ..service.helpers import Server

pytestmark = pytest.mark.solve

BASE: dict[str, Any] = {
    "spec_version": 1, "name": "hostile", "constants": {"g": 9.81},
    "phases": [{"name": "descent", "time": {"t0": 0, "tf": {"lower": 0.01, "upper": 20, "guess": 1.0}},
                "states": {"x": {"initial": 0, "final": 2, "lower": 0, "upper": 100},
                           "y": {"initial": 0, "final": 2, "lower": 0, "upper": 100},
                           "v": {"initial": 0, "lower": 0, "upper": 100}},
                "controls": {"theta": {"lower": 0, "upper": "pi", "guess": 1.0}},
                "dynamics": {"x": "v*sin(theta)", "y": "v*cos(theta)", "v": "g*cos(theta)"}}],
    "objective": {"minimize": "tf"},
}


def spec_with(**dynamics: str) -> dict[str, Any]:
    s = copy.deepcopy(BASE)
    s["phases"][0]["dynamics"].update(dynamics)
    return {"spec": s}


def many_phases(n: int) -> dict[str, Any]:
    s = copy.deepcopy(BASE)
    s["phases"] = [{**copy.deepcopy(BASE["phases"][0]), "name": f"p{i}"} for i in range(n)]
    return {"spec": s}


def nan_everywhere() -> str:
    s = copy.deepcopy(BASE)
    s["constants"]["g"] = float("nan")
    s["phases"][0]["time"]["tf"]["upper"] = float("inf")
    s["phases"][0]["states"]["x"]["final"] = float("-inf")
    return json.dumps({"spec": s, "parameters": {"w": float("nan")}, "options": {"mesh.tolerance": float("nan")}})


INJECTIONS = ["__import__('os').system('touch /tmp/costate-pwned')", "().__class__.__bases__[0].__subclasses__()",
              "eval('1')", "exec('import os')", "open('/etc/passwd')", "v.__class__", "lambda: 0", "[x for x in ()]",
              "v; import os", "globals()", "sin(theta) if True else 0", "x @ y", "f'{v}'", "v**99999999999",
              "1" * 5000, "9" * 400 + "e999"]

# (name, request): a JSON body, or (raw bytes, headers)
CORPUS: list[tuple[str, Any]] = [
    *[(f"injection-{i}", spec_with(v=e)) for i, e in enumerate(INJECTIONS)],
    ("nested-parens-50k", spec_with(v="(" * 50_000 + "v" + ")" * 50_000)),
    ("nested-unary-100k", spec_with(v="-" * 100_000 + "v")),
    ("nested-calls-2k", spec_with(v="sin(" * 2000 + "v" + ")" * 2000)),
    ("enormous-sum-1.9MB", spec_with(v="+".join(["v*cos(theta)"] * 150_000))),
    ("power-tower", spec_with(v="v" + "^v" * 5000)),
    ("nested-json-100k", (b'{"spec": ' + b"[" * 100_000 + b"]" * 100_000 + b"}", {"content-type": "application/json"})),
    ("nested-objects-100k", (b'{"spec": ' + b'{"a":' * 100_000 + b"1" + b"}" * 100_001, {"content-type": "application/json"})),
    ("mesh-10^6-points", {"problem": "brachistochrone", "options": {"mesh": {"initial_intervals": 100_000,
                                                                             "initial_points": 10,
                                                                             "max_total_points": 1_000_000}}}),
    ("max-iterations-10^9", {"problem": "brachistochrone", "options": {"mesh.max_iterations": 10 ** 9,
                                                                     "nlp.max_iterations": 10 ** 12}}),
    ("wall-time-10^9", {"problem": "brachistochrone", "options": {"limits.wall_time": 1e9}}),
    ("phases-10^4", many_phases(10_000)),
    ("unicode-homoglyph", spec_with(v="g*cοs(theta)")),  # Greek omicron
    ("unicode-rtl-override", spec_with(v="g*cos(theta)\u202e)1(nis")),
    ("unicode-zero-width", spec_with(v="g*co\u200bs(theta)")),
    ("unicode-names", {"spec": {**BASE, "name": "\u0000\ud7ff\U0010ffff" * 100}}),
    ("unicode-fullwidth-digits", spec_with(v="\uff11\uff12*v")),
    ("problem-path-traversal", {"problem": "../../../etc/passwd"}),
    ("problem-nul", {"problem": "brachistochrone\u0000"}),
    ("priority-huge", {"problem": "brachistochrone", "priority": 10 ** 30}),
    ("parameters-huge-count", {"problem": "brachistochrone", "parameters": {f"p{i}": 1.0 for i in range(50_000)}}),
    ("options-deep", {"problem": "brachistochrone", "options": json.loads('{"a":' * 500 + '1' + '}' * 500)}),
    ("nan-everywhere", (nan_everywhere().encode(), {"content-type": "application/json"})),
    ("nan-literals", (b'{"problem": "brachistochrone", "parameters": {"xf": NaN, "yf": Infinity}}',
                      {"content-type": "application/json"})),
    ("invalid-utf8", (b'{"problem": "brachi\xff\xfe\xc0\xafstochrone"}', {"content-type": "application/json"})),
    ("invalid-utf8-surrogate", (b'{"problem": "\xed\xa0\x80"}', {"content-type": "application/json"})),
    ("lone-surrogate-escape", (b'{"problem": "\\ud800"}', {"content-type": "application/json"})),
    ("utf16-body", ('{"problem": "brachistochrone"}'.encode("utf-16"), {"content-type": "application/json"})),
    ("not-json", (b"problem=brachistochrone", {"content-type": "application/x-www-form-urlencoded"})),
    ("truncated-json", (b'{"problem": "brachis', {"content-type": "application/json"})),
    ("huge-number", (b'{"problem": "brachistochrone", "priority": 1' + b"0" * 100_000 + b"}",
                     {"content-type": "application/json"})),
    ("body-over-limit", (b'{"problem": "' + b"a" * 5_000_000 + b'"}', {"content-type": "application/json"})),
    ("gzip-bomb", (gzip.compress(b'{"problem": "brachistochrone", "x": "' + b"0" * 200_000_000 + b'"}', 9),
                   {"content-type": "application/json", "content-encoding": "gzip"})),
    ("gzip-small", (gzip.compress(b'{"problem": "brachistochrone"}'),
                    {"content-type": "application/json", "content-encoding": "gzip"})),
]


def rss_mb(pid: int) -> float:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS"):
            return int(line.split()[1]) / 1024
    return 0.0


@pytest.fixture(scope="module")
def hostile_server(tmp_path_factory):
    s = Server(tmp_path_factory.mktemp("hostile") / "data", workers=1,
               env={"COSTATE_JOB_WALL_TIME": "20", "COSTATE_KILL_MARGIN": "2", "COSTATE_SUBMIT_RATE": "1000",
                    "COSTATE_SUBMIT_BURST": "1000", "COSTATE_JOB_MEMORY_MB": "2048"}).start()
    yield s
    try:
        s.stop(timeout=20)
    finally:
        s.kill()


def test_hostile_corpus_rejected_or_failed_cleanly(hostile_server, tmp_path):
    srv = hostile_server
    pid = srv.proc.pid
    outcomes: dict[str, Any] = {}
    accepted: dict[str, str] = {}
    with srv.client() as c:
        # warm up the API process (imports, first solve) before the baseline is taken
        ok = c.post("/jobs", json={"problem": "brachistochrone"}).json()["id"]
        assert wait_all(c, [ok], 60)[ok]["status"] == "succeeded"
        before = rss_mb(pid)
        for name, req in CORPUS:
            t0 = time.monotonic()
            try:
                if isinstance(req, tuple):
                    r = c.post("/jobs", content=req[0], headers=req[1])
                else:
                    r = c.post("/jobs", json=req)
                status = r.status_code
            except httpx.TransportError as err:  # a refused body may close the connection: never a crash
                status = f"closed: {type(err).__name__}"
            dt = time.monotonic() - t0
            outcomes[name] = {"status": status, "seconds": round(dt, 3)}
            assert dt < 20, (name, dt)  # bounded time (a functional limit, generous)
            assert srv.proc.poll() is None, f"{name} killed the server"
            if status == 202:
                accepted[name] = r.json()["id"]
            elif isinstance(status, int):
                assert 400 <= status < 500, (name, status, r.text[:500])
                if status != 413 or r.headers.get("content-type", "").startswith("application/problem+json"):
                    assert r.headers["content-type"].startswith("application/problem+json"), (name, r.headers)
            else:
                assert name in ("body-over-limit", "wrong-length", "gzip-bomb"), (name, status)
            assert c.get("/health").status_code == 200, name
        assert not __import__("os").path.exists("/tmp/costate-pwned")
        finals = wait_all(c, list(accepted.values()), timeout=240)
        for name, job_id in accepted.items():
            j = finals[job_id]
            outcomes[name]["final"] = j["status"]
            if j["status"] == "failed":
                assert j["error"]["type"] and j["error"]["message"], (name, j)
            outcomes[name]["ran_s"] = j.get("result", {}) and j["result"].get("wall_time")
        after = rss_mb(pid)
        # a normal job still succeeds afterwards
        ok = c.post("/jobs", json={"problem": "bryson-denham"}).json()["id"]
        assert wait_all(c, [ok], 60)[ok]["status"] == "succeeded"
        assert c.get("/ready").json()["status"] == "ready"
    figures = {"tried": len(CORPUS), "accepted": sorted(accepted), "rss_before_mb": round(before, 1),
               "rss_after_mb": round(after, 1), "outcomes": outcomes}
    write_figures(tmp_path, "hostile", figures)
    assert after - before < 300, figures  # bounded memory: no request may blow up the API process


def test_hostile_bodies_on_every_submitting_endpoint(hostile_server):
    """The request-shaped part of the corpus on every POST that takes a body (sweeps too, where present)."""
    with hostile_server.client() as c:
        posts = [p for p, ops in c.get("/openapi.json").json()["paths"].items() if "post" in ops and "{" not in p]
        deep = json.loads('{"a":' * 500 + '1' + '}' * 500)
        for path in posts:
            for body in ({"problem": "brachistochrone", "options": deep, "grid": {"xf": [1.0]}},
                         {"problem": "brachistochrone", "grid": deep},
                         {"spec": {"phases": deep}, "grid": {"xf": [1.0]}}):
                r = c.post(path, json=body)
                if path == "/validate" and r.status_code == 200:  # its answer to a bad spec: what is wrong
                    assert r.json()["valid"] is False and r.json()["issues"], r.text[:300]
                else:
                    assert 400 <= r.status_code < 500, (path, r.status_code, r.text[:300])
            for raw in (b'{"problem": "\xff\xfe"}', b"[" * 100_000, gzip.compress(b"{}" * 1000)):
                r = c.post(path, content=raw, headers={"content-type": "application/json"})
                assert 400 <= r.status_code < 500, (path, r.status_code, r.text[:300])
        assert c.get("/ready").json()["status"] == "ready"
