"""Where a queued job stands (issue 21, item 5): the jobs a worker takes before it, and how
long recent runs took, for the estimate ``GET /jobs/{id}`` shows (:mod:`service.queue`)."""

from __future__ import annotations

import statistics
from typing import Any

from sqlalchemy import and_, func, or_, select

from ..status import FAILED, QUEUED, RUNNING, SUCCEEDED
from .tables import jobs

#: Finished runs an estimate is based on (the newest).
RECENT_RUNS = 20


class QueueStore:
    """Mixed into :class:`~service.store.Store` (its ``read`` transactions)."""

    def queue_standing(self, seq: int) -> dict[str, Any] | None:
        """``{"ahead": n, "queued": m, "running": r}`` of a queued job: ``n`` queued jobs that a
        worker takes before it (the order of ``Store.claim``: higher priority first, then older),
        ``m`` queued and ``r`` running in all (every tenant's: workers are shared).  ``None`` when
        the job is not queued."""
        claimable = and_(jobs.c.status == QUEUED, jobs.c.sweep_index.is_(None))
        with self.read() as conn:  # type: ignore[attr-defined]
            row = conn.execute(select(jobs.c.priority, jobs.c.status).where(jobs.c.seq == seq)).first()
            if row is None or row.status != QUEUED:
                return None
            ahead = conn.execute(select(func.count()).where(claimable, or_(
                jobs.c.priority > row.priority, and_(jobs.c.priority == row.priority, jobs.c.seq < seq)))).scalar()
            queued = conn.execute(select(func.count()).where(claimable)).scalar()
            running = conn.execute(select(func.count()).where(jobs.c.status == RUNNING,
                                                              jobs.c.sweep_index.is_(None))).scalar()
        return {"ahead": int(ahead or 0), "queued": int(queued or 0), "running": int(running or 0)}

    def recent_run_seconds(self, problem: str | None = None, limit: int = RECENT_RUNS) -> list[float]:
        """Wall times of the newest ``limit`` finished runs (succeeded or failed; a cancelled run
        says little about how long one takes), of ``problem`` only when it is given."""
        q = select(jobs.c.finished_at - jobs.c.started_at).where(
            jobs.c.status.in_((SUCCEEDED, FAILED)), jobs.c.started_at.is_not(None),
            jobs.c.finished_at.is_not(None), jobs.c.sweep_index.is_(None))
        if problem is not None:
            q = q.where(jobs.c.problem == problem)
        with self.read() as conn:  # type: ignore[attr-defined]
            return [max(0.0, float(r[0])) for r in conn.execute(q.order_by(jobs.c.finished_at.desc()).limit(limit))]


def median(values: list[float]) -> float | None:
    return statistics.median(values) if values else None
