"""The worker's side of a sweep's unit of work: routes the solve process's per-member messages
to the member jobs (state, throttled progress, live and final documents) and settles the members
when the unit ends.  Used by :meth:`service.workers.worker.Worker.run_job` for jobs whose source
is 'sweep'; everything else about the unit (lease, heartbeat, cancel, wall time, log) is the
worker's ordinary job handling.
"""

from __future__ import annotations

import json
import time
from typing import Any


PROGRESS_FIELDS = ("stage", "mesh_max_iterations", "mesh_iteration", "nlp_iteration", "objective", "infeasibility",
                   "dual_infeasibility", "max_error", "points", "intervals")


class SweepRelay:
    def __init__(self, store: Any, owner: str, job: dict[str, Any], nlp_events_per_second: float,
                 unit_progress: dict[str, Any] | None = None, listened: Any = lambda: True,
                 counts: dict[str, int] | None = None, live_gaps: tuple[float, float] = (0.0, 0.0)):
        #: whether someone follows the sweep now (its unit or a member): then a member's live document
        #: goes at most every ``live_gaps[0]`` seconds, else every ``live_gaps[1]`` (its first at once; one
        #: that comes sooner is dropped: the member's next mesh brings a newer one), and NLP events at most
        #: once a second per member
        self.listened = listened
        self.live_gaps = live_gaps
        self.last_live: dict[int, float] = {}
        self.counts = counts if counts is not None else {"messages": 0, "bytes": 0, "documents": 0,
                                                         "document_bytes": 0}
        self.unit_progress = unit_progress if unit_progress is not None else {}
        self.store, self.owner, self.unit_seq = store, owner, job["seq"]
        self.attempt = job["attempts"]
        sweep = store.sweep_of_unit(job["seq"])
        if sweep is None:
            raise RuntimeError(f"job {job['id']} is a sweep's unit of work without its sweep")
        self.sweep = sweep
        self.members = sweep["members"]
        self.gap = 1.0 / nlp_events_per_second
        self.started: set[int] = set()
        self.progress: dict[int, dict[str, Any]] = {}
        self.last_nlp: dict[int, float] = {}
        self.pending: dict[int, dict[str, Any]] = {}
        self.kept: dict[int, str] = {}

    def payload(self) -> dict[str, Any]:
        return {"points": [m["parameters"] for m in self.members],
                "options": self.members[0]["options"] if self.members else {}}

    def handle(self, msg: dict[str, Any]) -> bool:
        """Whether ``msg`` was a member's (and is dealt with here)."""
        i = msg.get("member")
        if not isinstance(i, int) or not 0 <= i < len(self.members):
            return False
        seq = self.members[i]["seq"]
        kind = msg.get("kind")
        if i not in self.started:
            self.started.add(i)
            self.store.member_running(self.unit_seq, self.owner, seq, self.attempt)
        if kind == "member_result":
            self._result(i, seq, msg.get("solution") or {})
            return True
        event = {k: v for k, v in msg.items() if k != "member"}
        prog = self.progress.setdefault(i, {})
        prog.update({k: event[k] for k in PROGRESS_FIELDS if k in event and event[k] is not None})
        listened = self.listened()
        if kind == "nlp":
            now = time.monotonic()
            if now - self.last_nlp.get(i, 0.0) >= (self.gap if listened else max(self.gap, 1.0)):
                self.last_nlp[i] = now
                self.pending.pop(i, None)
                self._progress(seq, "nlp", event, prog)
            else:
                self.pending[i] = event
            return True
        if i in self.pending:
            self._progress(seq, "nlp", self.pending.pop(i), prog)
        doc = None
        if kind == "mesh" and isinstance(event.get("solution"), dict):
            solution = event.pop("solution")
            now = time.monotonic()
            if now - self.last_live.get(i, -1e9) >= self.live_gaps[0 if listened else 1]:
                self.last_live[i] = now
                doc = json.dumps(solution, separators=(",", ":"))
                event["live_solution"] = True
        self._progress(seq, str(kind or "stage"), event, prog, doc)
        return True

    def _progress(self, seq: int, kind: str, event: dict[str, Any], prog: dict[str, Any],
                  doc: str | None = None) -> None:
        self.counts["messages"] += 1
        self.counts["bytes"] += len(json.dumps(event, default=str))
        if doc is not None:
            self.counts["documents"] += 1
            self.counts["document_bytes"] += len(doc)
        self.store.member_progress(self.unit_seq, self.owner, seq, kind, event, prog, doc)

    def _result(self, i: int, seq: int, sol: dict[str, Any]) -> None:
        info = sol.get("sweep") or {}
        result = {k: sol.get(k) for k in ("status", "objective", "message")}
        result.update({"seconds": info.get("seconds"), "found_by": info.get("found_by")})
        err = None
        if sol.get("status") == "failed":
            err = {"type": "solver", "message": sol.get("message") or "the solver failed"}
        status = "failed" if err else "succeeded"
        ok = self.store.member_result(self.unit_seq, self.owner, seq, status, result=result, error=err,
                              document=json.dumps(sol, separators=(",", ":")))
        if ok:
            self.kept[i] = status
            # The unit's progress (the worker's dict: it is what the unit's final state keeps).
            self.unit_progress.update({"stage": "sweep", "members": len(self.members),
                                       "members_done": len(self.kept)})
            self.store.record_progress(self.unit_seq, self.owner, "member", {
                "member": i, "job": self.members[i]["id"], "status": status, "objective": sol.get("objective"),
                "found_by": info.get("found_by")}, self.unit_progress)

    def finish(self) -> None:
        """The unit ended (however): members it did not finish follow it."""
        unit = self.store.job_at(self.unit_seq)
        if unit is None:
            return
        status, err = unit["status"], unit["error"]
        if status == "queued":
            self.store.settle_members(self.sweep["id"], "queued", {"message": "re-queued with its sweep"},
                              statuses=("running",))
        elif status == "cancelled":
            self.store.settle_members(self.sweep["id"], "cancelled",
                              err or {"type": "cancelled", "message": "the sweep was cancelled"})
        elif status == "failed":
            self.store.settle_members(self.sweep["id"], "failed",
                              {"type": (err or {}).get("type", "sweep"),
                               "message": "the sweep failed: " + str((err or {}).get("message", ""))})
        elif status == "succeeded":
            self.store.settle_members(self.sweep["id"], "failed",
                              {"type": "sweep", "message": "the sweep ended without a solution for this member"})
