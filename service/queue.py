"""A queued job's place in the queue and an estimate of when it starts and ends (issue 21,
item 5), as ``GET /jobs/{id}`` shows it in ``queue``.

The estimate is deliberately simple and says what it rests on (``based_on``): the median wall
time of the newest finished runs (of the job's problem when there are at least
:data:`MIN_OWN_RUNS` of them, else of every problem), the workers, the jobs running, and the
queued jobs a worker takes first.  With the workers all busy, the job starts after
``running + ahead + 1 - workers`` more runs end, ``workers`` at a time."""

from __future__ import annotations

from typing import Any, Mapping

from .store import Store
from .store.queue import median

MIN_OWN_RUNS = 3


def standing(store: Store, job: Mapping[str, Any], workers: int) -> dict[str, Any] | None:
    """The ``queue`` of a queued job (``None`` for any other): its ``position`` (1: next), the jobs
    ``queued`` and ``running`` in all, the ``workers``, and, when there are workers and finished
    runs to go by, ``estimated_start_seconds`` and ``estimated_finish_seconds`` from now."""
    place = store.queue_standing(job["seq"])
    if place is None:
        return None
    ahead, running = place["ahead"], place["running"]
    out: dict[str, Any] = {"position": ahead + 1, "queued": place["queued"], "running": running,
                           "workers": workers, "estimated_start_seconds": None, "estimated_finish_seconds": None}
    if workers <= 0:
        out["based_on"] = "no estimate: this service runs no workers of its own (jobs wait for an external executor)"
        return out
    own = store.recent_run_seconds(job["problem"])
    runs = own if len(own) >= MIN_OWN_RUNS else store.recent_run_seconds()
    typical = median(runs)
    if typical is None:
        out["based_on"] = "no estimate yet: no run has finished here"
        return out
    waves = max(0, running + ahead + 1 - workers)
    start = waves * typical / workers
    out["estimated_start_seconds"] = round(start, 1)
    out["estimated_finish_seconds"] = round(start + typical, 1)
    whose = f"'{job['problem']}'" if runs is own else "all problems (too few of this one)"
    out["based_on"] = (f"the median wall time ({typical:.3g} s) of the last {len(runs)} finished runs of {whose}, "
                       f"{workers} worker{'s' * (workers != 1)}, {running} running, {ahead} queued ahead")
    return out
