"""Progress that costs next to nothing when nobody listens: a job followed by an event stream has
its live documents relayed to the store (here every one: ``live_document_seconds`` 0), one nobody
follows only its first (``unfollowed_document_seconds`` long), and each job's log says what its
worker relayed.  A real ``costate serve`` with one worker over HTTP."""

from __future__ import annotations

import re
import threading
import time

import pytest

from .helpers import TERMINAL, read_events, wait_for

pytestmark = pytest.mark.solve

BUNT = {"problem": "bunt", "options": {"search": {"strategy": "local"}}}


def relayed(client, job_id: str) -> tuple[int, int]:
    """(progress messages, live documents) the job's worker relayed to the store, from its log."""
    log = client.get(f"/jobs/{job_id}/log").text
    m = re.search(r"costate worker: relayed to the store (\d+) progress messages \(\d+ bytes\) "
                  r"and (\d+) live documents", log)
    assert m, log[-2000:]
    return int(m.group(1)), int(m.group(2))


def test_live_documents_go_to_the_store_only_while_someone_follows(make_server):
    srv = make_server(workers=1, env={"COSTATE_LIVE_DOCUMENT_SECONDS": "0",
                                      "COSTATE_UNFOLLOWED_DOCUMENT_SECONDS": "600"}).start()
    with srv.client() as c, srv.client() as follower:
        holder = c.post("/jobs", json=BUNT).json()  # keeps the one worker busy while the others queue
        followed = c.post("/jobs", json=BUNT).json()
        unfollowed = c.post("/jobs", json=BUNT).json()
        connected = threading.Event()

        def follow() -> None:  # until the stream ends (after the job's final state)
            with follower.stream("GET", f"/jobs/{followed['id']}/events") as r:
                for _line in r.iter_lines():
                    connected.set()  # the stream's poller has marked the job followed before its first event

        reader = threading.Thread(target=follow, daemon=True)
        reader.start()
        assert connected.wait(30)
        assert c.get(f"/jobs/{followed['id']}").json()["status"] == "queued"  # followed before it started
        for job in (holder, followed, unfollowed):
            assert wait_for(c, job["id"], timeout=240)["status"] == "succeeded"
        reader.join(timeout=30)

        meshes = {}
        for job in (followed, unfollowed):
            evs = read_events(c, job["id"])
            meshes[job["id"]] = [e["data"] for e in evs if e["event"] == "mesh"]
            assert len(meshes[job["id"]]) >= 2  # refined: more than one live document to relay
        _, docs_followed = relayed(c, followed["id"])
        _, docs_unfollowed = relayed(c, unfollowed["id"])
        assert docs_followed == len(meshes[followed["id"]])  # every one, while followed
        assert all(m.get("live_solution") for m in meshes[followed["id"]])
        assert docs_unfollowed == 1  # its first only: a reader finds one
        assert [bool(m.get("live_solution")) for m in meshes[unfollowed["id"]]][:2] == [True, False]


def test_reading_the_live_document_marks_the_job_followed(make_server):
    """A client that polls the live document (``partial=true``) counts as following the job: here from
    before the job starts until it ends."""
    srv = make_server(workers=1, env={"COSTATE_LIVE_DOCUMENT_SECONDS": "0",
                                      "COSTATE_UNFOLLOWED_DOCUMENT_SECONDS": "600"}).start()
    with srv.client() as c:
        holder = c.post("/jobs", json=BUNT).json()
        job = c.post("/jobs", json=BUNT).json()
        r = c.get(f"/jobs/{job['id']}/solution", params={"partial": "true"})  # queued: nothing yet
        assert r.status_code != 200
        assert c.get(f"/jobs/{job['id']}").json()["status"] == "queued"
        deadline = time.monotonic() + 240
        while c.get(f"/jobs/{job['id']}").json()["status"] not in TERMINAL:
            assert time.monotonic() < deadline
            c.get(f"/jobs/{job['id']}/solution", params={"partial": "true"})
            time.sleep(0.5)
        for j in (holder, job):
            assert wait_for(c, j["id"])["status"] == "succeeded"
        meshes = [e["data"] for e in read_events(c, job["id"]) if e["event"] == "mesh"]
        assert relayed(c, job["id"])[1] == len(meshes) >= 2
