"""The job store on a real SQLite file (and on PostgreSQL when one answers on 127.0.0.1)."""

from __future__ import annotations

import json
import multiprocessing as mp
import time
from pathlib import Path

import pytest

from service.store import IdempotencyConflict, Store
from .helpers import postgres_database


def _job(store: Store, priority: int = 0, **kw):
    job, created = store.create_job(tenant=kw.pop("tenant", ""), problem="p", source="library", spec={"name": "p"},
                                    parameters={}, options={}, priority=priority, **kw)
    return job


@pytest.fixture(params=["sqlite", "postgresql"])
def store(request, tmp_path: Path):
    if request.param == "sqlite":
        s = Store(f"sqlite:///{tmp_path / 'store.sqlite'}")
        s.migrate()
        yield s
        s.close()
        return
    with postgres_database("costate_test") as (_, url):
        s = Store(url)
        s.migrate()
        try:
            yield s
        finally:
            s.close()


def test_migrations_create_the_schema_and_are_idempotent(store: Store):
    assert store.revision() == "0003"
    store.migrate()  # a second start changes nothing
    assert store.revision() == "0003"
    assert store.counts() == {"queued": 0, "running": 0, "succeeded": 0, "failed": 0, "cancelled": 0}


@pytest.fixture(params=["sqlite", "postgresql"])
def blank_url(request, tmp_path: Path):
    """The URL of an empty database (a file, or a fresh PostgreSQL database dropped after the test)."""
    if request.param == "sqlite":
        yield f"sqlite:///{tmp_path / 'blank.sqlite'}"
        return
    with postgres_database("costate_test") as (_, url):
        yield url


def _downgrade(store: Store, revision: str) -> None:
    from alembic import command
    from alembic.config import Config

    from service.store import store as module

    cfg = Config()
    cfg.set_main_option("script_location", str(Path(module.__file__).parent / "migrations"))
    with store.write() as conn:
        cfg.attributes["connection"] = conn
        command.downgrade(cfg, revision)


def test_upgrade_moves_a_closed_loop_out_of_the_options_of_an_existing_database(blank_url: str):
    """A database made at revision 0002, when a closed-loop job kept its loop in its options:
    the upgrade moves the loop to its column (and the downgrade puts it back)."""
    import json

    from sqlalchemy import inspect, text

    old = Store(blank_url)
    old.migrate("0002")
    assert old.revision() == "0002"
    loop = {"period": 2.0, "controller": {"kind": "ocp", "horizon": {"kind": "receding", "length": 20.0}}}
    rows = [("a" * 32, {"mesh": {"tolerance": 1e-6}, "closed_loop": loop}), ("b" * 32, {"mesh": {"tolerance": 1e-7}})]
    with old.write() as conn:  # the columns of revision 0002 only
        columns = [c["name"] for c in inspect(conn).get_columns("jobs")]
        assert "sweep_id" in columns and "closed_loop" not in columns and "warm_start" not in columns
        for job_id, options in rows:
            conn.execute(text(
                "INSERT INTO jobs (id, tenant, problem, source, spec, parameters, options, priority, status, "
                "created_at, updated_at, attempts, cancel_requested) VALUES (:id, '', 'p', 'library', '{}', "
                "'{}', :options, 0, 'succeeded', 1.0, 1.0, 1, :no)"), {"id": job_id, "options": json.dumps(options),
                                                                     "no": False})
    old.close()

    new = Store(blank_url)
    new.migrate()
    assert new.revision() == "0003"
    looped, plain = new.get_job("a" * 32, ""), new.get_job("b" * 32, "")
    assert looped["closed_loop"] == loop and looped["options"] == {"mesh": {"tolerance": 1e-6}}
    assert plain["closed_loop"] is None and plain["options"] == {"mesh": {"tolerance": 1e-7}}
    assert looped["warm_start"] is None
    _downgrade(new, "0002")
    assert new.revision() == "0002"
    with new.read() as conn:
        assert "closed_loop" not in [c["name"] for c in inspect(conn).get_columns("jobs")]
        back = conn.execute(text("SELECT options FROM jobs WHERE id = :id"), {"id": "a" * 32}).scalar_one()
    assert json.loads(back) == {"mesh": {"tolerance": 1e-6}, "closed_loop": loop}
    new.close()


def test_a_job_keeps_its_closed_loop_apart_from_its_options(store: Store):
    loop = {"period": 0.5, "plant": {"noise": {"seed": 3}}}
    job = _job(store, closed_loop=loop)
    assert job["closed_loop"] == loop and job["options"] == {}
    assert store.get_job(job["id"], "")["closed_loop"] == loop
    claimed = store.claim("h/1/0", 30)
    assert claimed["closed_loop"] == loop and claimed["options"] == {}
    assert _job(store)["closed_loop"] is None


def test_a_warm_start_names_a_solved_job_of_the_same_tenant(store: Store):
    from service.errors import Conflict, NotFound

    first = _job(store, tenant="t1")
    with pytest.raises(Conflict) as queued:  # no solution yet
        _job(store, tenant="t1", warm_start=first["id"])
    assert queued.value.errors[0]["path"] == "warm_start" and "not finished" in queued.value.errors[0]["message"]
    claimed = store.claim("h/1/0", 30)
    assert store.finish(claimed["seq"], "h/1/0", "succeeded", document='{"status":"optimal"}')
    for tenant, wanted in (("t2", "t1"), ("t1", "f" * 32)):  # another tenant's job; no such job
        with pytest.raises(NotFound) as unknown:
            _job(store, tenant=tenant, warm_start=first["id"] if wanted == "t1" else wanted)
        assert unknown.value.errors[0]["path"] == "warm_start"
    second = _job(store, tenant="t1", warm_start=first["id"])
    assert second["warm_start"] == first["id"]
    assert store.warm_start_document(second) == '{"status":"optimal"}'
    failed = _job(store, tenant="t1")
    assert store.claim("h/1/0", 30)["id"] == second["id"]
    claimed = store.claim("h/1/0", 30)
    assert claimed["id"] == failed["id"]
    store.finish(claimed["seq"], "h/1/0", "failed", document='{"status":"failed"}')
    with pytest.raises(Conflict) as bad:
        _job(store, tenant="t1", warm_start=failed["id"])
    assert "ended failed" in bad.value.errors[0]["message"]


def test_a_solution_s_nlp_point_is_kept_apart_for_warm_starts(store: Store):
    """Clients read the document without the NLP point; a warm start gets it back."""
    import json

    first = _job(store, tenant="t1")
    claimed = store.claim("h/1/0", 30)
    nlp = {"structure": "k", "degrees": [[3, 3]], "scales": {}, "w": [1.5, -2.0], "lam_w": [0.0, 0.1], "lam_g": [3.0]}
    doc = {"status": "optimal", "objective": 1.25, "nlp": nlp}
    assert store.finish(claimed["seq"], "h/1/0", "succeeded", document=json.dumps(doc))
    body, _ = store.get_document(claimed["seq"], "final")
    assert json.loads(body) == {"status": "optimal", "objective": 1.25}
    second = _job(store, tenant="t1", warm_start=first["id"])
    assert json.loads(store.warm_start_document(second)) == doc


def test_sqlite_runs_in_wal_mode(tmp_path: Path):
    s = Store(f"sqlite:///{tmp_path / 'w.sqlite'}")
    s.migrate()
    with s.read() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA busy_timeout").scalar() == 30000
    s.close()


def test_claims_follow_priority_then_fifo(store: Store):
    ids = [_job(store, p)["id"] for p in (0, 5, 0, 5, -1, 10)]
    order = []
    while (job := store.claim("host/1/0", 30)) is not None:
        order.append(job["id"])
    assert order == [ids[5], ids[1], ids[3], ids[0], ids[2], ids[4]]
    assert store.counts()["running"] == 6


def test_finish_is_fenced_by_the_lease(store: Store):
    j = _job(store)
    claimed = store.claim("a/1/0", 30)
    assert claimed["id"] == j["id"] and claimed["attempts"] == 1
    assert not store.finish(j["seq"], "b/2/0", "succeeded", document="{}")  # not the owner
    assert store.finish(j["seq"], "a/1/0", "succeeded", result={"status": "optimal"}, document='{"x":1}')
    assert not store.finish(j["seq"], "a/1/0", "failed", error={"type": "x", "message": "late"})  # only once
    job = store.get_job(j["id"], "")
    assert job["status"] == "succeeded" and job["result"] == {"status": "optimal"} and job["error"] is None
    assert store.get_document(j["seq"])[0] == '{"x":1}'
    finals = [e for e in store.events_after(j["seq"]) if e["data"]["status"] in ("succeeded", "failed")]
    assert len(finals) == 1


def test_reaper_requeues_expired_leases_then_fails_after_max_attempts(store: Store):
    j = _job(store)
    for attempt in (1, 2):
        assert store.claim("gone/1/0", 0.01)["attempts"] == attempt
        time.sleep(0.05)
        assert store.reap(max_attempts=2) == ([(j["id"], "queued")] if attempt < 2 else [(j["id"], "failed")])
    job = store.get_job(j["id"], "")
    assert job["status"] == "failed" and job["error"]["type"] == "orphaned"
    assert store.claim("x/1/0", 30) is None


def test_reaper_takes_jobs_of_dead_workers_at_once(store: Store):
    j = _job(store)
    store.claim("here/4242/0", 300)
    assert store.reap(3, owner_dead=lambda owner: False) == []  # lease still valid
    assert store.reap(3, owner_dead=lambda owner: owner == "here/4242/0") == [(j["id"], "queued")]
    assert store.get_job(j["id"], "")["status"] == "queued"


def test_requeue_on_shutdown_does_not_count_the_attempt(store: Store):
    j = _job(store)
    store.claim("w/1/0", 30)
    assert store.requeue(j["seq"], "w/1/0", "shutdown")
    job = store.get_job(j["id"], "")
    assert job["status"] == "queued" and job["attempts"] == 0
    assert not store.requeue(j["seq"], "w/1/0", "again")  # no longer owned


def test_cancel_queued_at_once_and_running_by_flag(store: Store):
    a, b = _job(store, 1), _job(store, 0)
    store.claim("w/1/0", 30)  # a runs
    assert store.request_cancel(b["id"], "")["status"] == "cancelled"
    ra = store.request_cancel(a["id"], "")
    assert ra["status"] == "running" and ra["cancel_requested"]
    assert store.control(a["seq"], "w/1/0") == (True, True)
    assert store.request_cancel(a["id"], "other-tenant") is None


def test_idempotency_keys_are_per_tenant(store: Store):
    a = _job(store, idempotency_key="k1", request_hash="h1")
    again, created = store.create_job(tenant="", problem="p", source="library", spec={}, parameters={}, options={},
                                      idempotency_key="k1", request_hash="h1")
    assert again["id"] == a["id"] and not created
    with pytest.raises(IdempotencyConflict):
        store.create_job(tenant="", problem="p", source="library", spec={}, parameters={}, options={},
                         idempotency_key="k1", request_hash="other")
    other = _job(store, tenant="t2", idempotency_key="k1", request_hash="h1")
    assert other["id"] != a["id"]


def test_listing_pages_and_filters(store: Store):
    made = [_job(store, tenant="t") for _ in range(7)]
    _job(store, tenant="u")
    page, cursor = store.list_jobs("t", limit=3)
    assert [j["id"] for j in page] == [m["id"] for m in made[::-1][:3]]
    seen = [j["id"] for j in page]
    while cursor is not None:
        page, cursor = store.list_jobs("t", limit=3, before_seq=cursor)
        seen += [j["id"] for j in page]
    assert seen == [m["id"] for m in made[::-1]]
    store.request_cancel(made[0]["id"], "t")
    assert [j["id"] for j in store.list_jobs("t", status=["cancelled"])[0]] == [made[0]["id"]]
    assert store.list_jobs("t", created_after=time.time() + 60)[0] == []


def test_progress_and_live_document(store: Store):
    j = _job(store)
    store.claim("w/1/0", 30)
    assert store.record_progress(j["seq"], "w/1/0", "mesh", {"mesh_iteration": 1}, {"mesh_iteration": 1},
                                 live_document='{"status":"optimal"}')
    assert store.get_document(j["seq"], "live")[0] == '{"status":"optimal"}'
    assert not store.record_progress(j["seq"], "other/1/0", "nlp", {}, {})
    store.append_log(j["seq"], 1, "hello\n")
    assert "hello" in store.get_log(j["seq"])
    store.finish(j["seq"], "w/1/0", "succeeded", document="{}")
    assert store.get_document(j["seq"], "live") is None  # the final one supersedes it


@pytest.mark.parametrize("how", ["finish", "requeue", "reap"])
def test_a_job_cancelled_while_running_keeps_its_last_solved_mesh(store: Store, how: str):
    """Issue 21, item 5: whichever way the cancel ends the run (its worker, a shutdown, the reaper),
    the live document of a solved mesh iteration stays as the job's solution, marked partial; an
    unsolved one does not."""
    solved, unsolved = _job(store), _job(store)
    for j, status in ((solved, "acceptable"), (unsolved, "infeasible")):
        assert store.claim("w/1/0", 30)["id"] == j["id"]
        live = json.dumps({"status": status, "objective": 2.5, "message": "", "phases": []})
        store.record_progress(j["seq"], "w/1/0", "mesh", {"mesh_iteration": 3}, {"mesh_iteration": 3}, live)
        store.request_cancel(j["id"], "")
        if how == "finish":
            assert store.finish(j["seq"], "w/1/0", "cancelled", error={"type": "cancelled", "message": "by request"})
        elif how == "requeue":
            assert store.requeue(j["seq"], "w/1/0", "shutdown")
        else:
            assert store.reap(3, owner_dead=lambda owner: True) == [(j["id"], "cancelled")]
    job = store.get_job(solved["id"], "")
    assert job["status"] == "cancelled" and job["result"]["partial"] is True and job["result"]["objective"] == 2.5
    doc = json.loads(store.get_document(solved["seq"])[0])
    assert doc["partial"] is True and doc["status"] == "acceptable"
    assert doc["message"].startswith("partial: the job was cancelled; this is mesh iteration 3")
    assert store.get_document(solved["seq"], "live") is None
    assert store.events_after(solved["seq"])[-1]["data"]["result"]["partial"] is True
    assert store.get_job(unsolved["id"], "")["result"] is None and store.get_document(unsolved["seq"]) is None


def test_queue_standing_follows_the_claim_order(store: Store):
    a, b, c = _job(store, 0), _job(store, 5), _job(store, 0)
    assert [store.queue_standing(j["seq"])["ahead"] for j in (a, b, c)] == [1, 0, 2]
    store.claim("w/1/0", 30)  # b runs
    assert store.queue_standing(b["seq"]) is None
    assert store.queue_standing(c["seq"]) == {"ahead": 1, "queued": 2, "running": 1}
    store.finish(b["seq"], "w/1/0", "succeeded", result={"status": "optimal"})
    assert len(store.recent_run_seconds("p")) == 1 and store.recent_run_seconds("other") == []


def _claimer(url: str, owner: str, out) -> None:
    s = Store(url)
    got = []
    while (job := s.claim(owner, 30)) is not None:
        got.append(job["id"])
    out.put(got)
    s.close()


def test_concurrent_claims_from_processes_take_each_job_once(tmp_path: Path):
    url = f"sqlite:///{tmp_path / 'c.sqlite'}"
    s = Store(url)
    s.migrate()
    ids = {_job(s)["id"] for _ in range(60)}
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    procs = [ctx.Process(target=_claimer, args=(url, f"h/{i}/0", out)) for i in range(3)]
    for p in procs:
        p.start()
    results = [out.get(timeout=60) for _ in procs]
    for p in procs:
        p.join(timeout=10)
    claimed = [i for r in results for i in r]
    assert len(claimed) == len(set(claimed)) == 60 and set(claimed) == ids
    s.close()
