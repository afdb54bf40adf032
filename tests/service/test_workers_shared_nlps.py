"""Built NLPs that outlive a job: the fork server builds again what a job built, so that a later job
of the same structure and tenant forks with its model and NLPs built (the job's log says what it found
built, its document's build time is nil).  A worker hands its fork server what jobs built when nothing
is queued, and replaces its idle solve process once the fork server has built it (it logs that, at
level info: the tests wait for that line); the fork server's bound drops the oldest structure; a tenant
never finds another's; the setting switches it off.  Real ``costate serve`` processes over HTTP."""

from __future__ import annotations

import re
import time

import pytest

from .helpers import wait_for

SWAP = "solve processes now fork with"


def learned(srv, before: int, timeout: float = 120.0) -> int:
    """Wait until the worker has forked a solve process after one more build of its fork server."""
    deadline = time.monotonic() + timeout
    while True:
        n = srv.log_path.read_text(errors="replace").count(SWAP)
        if n > before:
            return n
        assert time.monotonic() < deadline, "the fork server did not build what the job built"
        time.sleep(0.1)


def swaps(srv) -> int:
    return srv.log_path.read_text(errors="replace").count(SWAP)

pytestmark = pytest.mark.solve

ALICE, BOB = "alice-key-123456", "bob-key-12345678"


def spec(name: str, power: int = 2) -> dict:
    """A small fixed-mesh problem; ``power`` changes its structure, ``x_f`` (a parameter) only numbers."""
    return {"name": name, "parameters": {"x_f": {"default": 1.0}},
            "phases": [{"name": "p", "time": {"t0": 0, "tf": 1},
                        "states": {"x": {"initial": 0, "final": "x_f", "lower": -10, "upper": 10}},
                        "controls": {"u": {"lower": -10, "upper": 10}}, "dynamics": {"x": "u"},
                        "integrals": {"energy": f"u^{power}"}, "mesh": {"intervals": 4, "points": 3}}],
            "objective": {"minimize": "p.energy"},
            "options": {"mesh": {"max_iterations": 0}, "search": {"strategy": "local"}}}


def run(client, body: dict) -> dict:
    job = client.post("/jobs", json=body)
    assert job.status_code == 202, job.text
    done = wait_for(client, job.json()["id"])
    assert done["status"] == "succeeded", done
    log = client.get(f"/jobs/{done['id']}/log").text
    found = re.search(r"\[costate\] built models and NLPs: (\d+) models and (\d+) NLPs built here, "
                      r"(\d+) models and (\d+) NLPs found built", log)
    assert found, log
    doc = client.get(f"/jobs/{done['id']}/solution").json()
    built_models, built_nlps, found_models, found_nlps = map(int, found.groups())
    return {"built": built_models + built_nlps, "found": found_models + found_nlps, "build_s": doc["timing"]["build"],
            "objective": doc["objective"]}


INFO = {"COSTATE_LOG_LEVEL": "info"}


def test_second_job_of_a_structure_finds_its_nlp_built(make_server):
    srv = make_server(workers=1, env=INFO).start()
    with srv.client() as c:
        first = run(c, {"spec": spec("a")})
        assert first["built"] > 0 and first["found"] == 0
        learned(srv, 0)
        second = run(c, {"spec": spec("a"), "parameters": {"x_f": 2.0}})
        assert second["built"] == 0 and second["found"] > 0
        assert second["build_s"] == 0.0
        assert second["objective"] == pytest.approx(4 * first["objective"], rel=1e-6)  # (2 x_f)^2 against 1


def test_tenants_do_not_share_built_nlps(make_server):
    srv = make_server(workers=1, env={"COSTATE_API_KEYS": f'["alice={ALICE}","bob={BOB}"]', **INFO}).start()
    alice = srv.client(headers={"X-API-Key": ALICE})
    bob = srv.client(headers={"X-API-Key": BOB})
    with alice, bob:
        assert run(alice, {"spec": spec("a")})["found"] == 0
        n = learned(srv, 0)
        assert run(bob, {"spec": spec("a")})["found"] == 0  # alice's model is held, but not for bob
        n = learned(srv, n)
        assert run(alice, {"spec": spec("a")})["found"] > 0
        assert run(bob, {"spec": spec("a")})["found"] > 0


def test_the_bound_drops_the_oldest_structure(make_server):
    srv = make_server(workers=1, env={"COSTATE_SHARED_NLP_MAX": "1", **INFO}).start()
    with srv.client() as c:
        run(c, {"spec": spec("a", power=2)})
        n = learned(srv, 0)
        assert run(c, {"spec": spec("a", power=2)})["found"] > 0
        run(c, {"spec": spec("b", power=6)})  # learned after 'a': the fork server holds 'b' alone
        learned(srv, n)
        assert run(c, {"spec": spec("a", power=2)})["found"] == 0


def test_the_setting_switches_it_off(make_server):
    srv = make_server(workers=1, env={"COSTATE_SHARED_NLPS": "false", **INFO}).start()
    with srv.client() as c:
        run(c, {"spec": spec("a")})
        run(c, {"spec": spec("b", power=4)})  # (had the fork server built 'a', it would have by now)
        assert run(c, {"spec": spec("a")})["found"] == 0
        assert swaps(srv) == 0


def test_a_fork_server_past_its_memory_bound_is_replaced(make_server):
    """``shared_nlp_memory_mb`` below what a fork server holds: it is replaced by a fresh one (which
    holds nothing) before the next fork."""
    srv = make_server(workers=1, env={"COSTATE_SHARED_NLP_MEMORY_MB": "64", **INFO}).start()
    with srv.client() as c:
        run(c, {"spec": spec("a")})
        learned(srv, 0)
        assert "starting a fresh one" in srv.log_path.read_text(errors="replace")
        assert run(c, {"spec": spec("a")})["found"] == 0


ROBUST = {"search": {"strategy": "robust"}}
SOLVES_DEFAULTS = "stage: search: the default parameters"


def solved_log(client, body: dict) -> tuple[dict, str]:
    job = client.post("/jobs", json=body)
    assert job.status_code == 202, job.text
    done = wait_for(client, job.json()["id"])
    assert done["status"] == "succeeded", done
    return client.get(f"/jobs/{done['id']}/solution").json(), client.get(f"/jobs/{done['id']}/log").text


def test_a_later_job_continues_from_the_default_solution_an_earlier_one_solved(make_server):
    """A robust solve at other parameters than the defaults continues from the defaults' solution: the
    first job solves it, the fork server keeps it, a later job of the tenant starts from it (its log has
    the continuation, not the defaults' solve); another tenant's job solves its own."""
    srv = make_server(workers=1, env={"COSTATE_API_KEYS": f'["alice={ALICE}","bob={BOB}"]', **INFO}).start()
    alice = srv.client(headers={"X-API-Key": ALICE})
    bob = srv.client(headers={"X-API-Key": BOB})
    with alice, bob:
        _, log = solved_log(alice, {"spec": spec("a"), "parameters": {"x_f": 2.0}, "options": ROBUST})
        assert SOLVES_DEFAULTS in log and "stage: search: continuation" in log
        n = learned(srv, 0)
        doc, log = solved_log(alice, {"spec": spec("a"), "parameters": {"x_f": 3.0}, "options": ROBUST})
        assert SOLVES_DEFAULTS not in log and "stage: search: continuation" in log, log
        assert doc["objective"] == pytest.approx(9.0, rel=1e-6)  # u = x_f on [0, 1]
        assert any("continuation" in o["found_by"] for o in doc["search"]["optima"])
        _, log = solved_log(bob, {"spec": spec("a"), "parameters": {"x_f": 3.0}, "options": ROBUST})
        assert SOLVES_DEFAULTS in log  # alice's is held, but not for bob
        learned(srv, n)
