"""Server-Sent Events of a job's stored event log (a job's own, or a sweep's unit).

While a job has an open stream its poller marks it followed (:meth:`Store.mark_listener`), and
only then does its worker relay live documents and every throttled progress event; a job nobody
follows costs its worker and the store next to nothing.

One stream for every events endpoint, sse-starlette's (it ends the stream when the client goes or
the server stops, and sends a keep-alive comment every ``sse_keepalive_seconds``): the stored,
increasing event ids are the SSE ids (so ``Last-Event-ID`` resumes), and the stream ends after the
final state or when the job is no longer visible to the caller.  Reading the store, one poller per
job however many streams follow it, is this module's own: sse-starlette only writes the stream.
"""

from __future__ import annotations

import asyncio
from typing import Any, AsyncIterator, Callable, Mapping

from fastapi import Request
from fastapi.concurrency import run_in_threadpool
from sse_starlette import EventSourceResponse, ServerSentEvent

from ..errors import RateLimited
from ..jsonsafe import dumps
from ..resources import iso
from ..status import TERMINAL
from .deps import Runtime

#: (sse-starlette sets Cache-Control and X-Accel-Buffering itself)
HEADERS = {"Connection": "keep-alive"}
#: SSE's line separator: a bare newline, as the stream always had (the spec allows \r\n too)
SEPARATOR = "\n"

# One event of a text/event-stream, for the events endpoints' OpenAPI (how OpenAPI tools read
# such a stream: event by event).
SSE_EVENT = {"type": "object", "required": ["data"], "properties": {
    "id": {"type": "string"}, "event": {"type": "string"}, "data": {"type": "string"},
    "retry": {"type": "string"}}}


def resume_from(request: Request, last_event_id: int | None) -> int:
    """The event id to resume after: the ``last_event_id`` query or the ``Last-Event-ID`` header."""
    header = request.headers.get("last-event-id", "").strip()
    return max(last_event_id or 0, int(header) if header.isdigit() and len(header) < 20 else 0)


def sse_message(job_id: str, event: Mapping[str, Any]) -> ServerSentEvent:
    """One stored event as a Server-Sent Event: its id, its kind as the event name, its data with
    the job and the time."""
    data = {"kind": event["kind"], "job": job_id, "time": iso(event["created_at"]), **event["data"]}
    return ServerSentEvent(dumps(data), id=str(event["id"]), event=event["kind"], sep=SEPARATOR)


def is_final(event: Mapping[str, Any]) -> bool:
    """A job's last event: its final state (a stream ends after it)."""
    return event["kind"] == "state" and event["data"].get("status") in TERMINAL


class Watch:
    """One job's events as they arrive, read from the store by one poller however many streams
    follow the job: ``buffer`` holds every event with an id above ``floor`` (the newest
    :data:`BUFFER` of them), ``terminal`` says the job has ended or is gone, and ``changed`` is set
    (then replaced) after each read that found something."""

    BUFFER = 2000

    def __init__(self, floor: int):
        self.floor, self.latest = floor, floor
        self.buffer: list[dict[str, Any]] = []
        self.terminal = False
        self.changed = asyncio.Event()
        self.streams = 0
        self.task: asyncio.Task | None = None

    def after(self, last: int) -> list[dict[str, Any]] | None:
        """The buffered events after ``last``, or None when ``last`` is older than the buffer."""
        if last < self.floor:
            return None
        return [ev for ev in self.buffer if ev["id"] > last]


class Watches:
    """The pollers of the jobs that have open streams (one each), and the open streams per tenant
    (at most ``sse_max_streams`` each: 429 beyond)."""

    def __init__(self, rt: Runtime):
        self.rt = rt
        self.watches: dict[tuple[str, str, int], Watch] = {}
        self.per_tenant: dict[str, int] = {}

    def counts(self) -> dict[str, int]:
        """Open streams, and the pollers that feed them (still reading the store)."""
        return {"streams": sum(self.per_tenant.values()),
                "pollers": sum(1 for w in self.watches.values() if w.task is not None and not w.task.done())}

    def open(self, tenant: str) -> None:
        """Count a new stream of ``tenant``, or refuse it (429)."""
        limit = self.rt.settings.sse_max_streams
        if self.per_tenant.get(tenant, 0) >= limit:
            raise RateLimited(f"at most {limit} open event streams per tenant (sse_max_streams); close one first",
                              headers={"Retry-After": "5"})
        self.per_tenant[tenant] = self.per_tenant.get(tenant, 0) + 1

    def close(self, tenant: str) -> None:
        n = self.per_tenant.get(tenant, 0) - 1
        if n > 0:
            self.per_tenant[tenant] = n
        else:
            self.per_tenant.pop(tenant, None)

    def join(self, job_id: str, tenant: str, seq: int, start: int) -> Watch:
        key = (job_id, tenant, seq)
        w = self.watches.get(key)
        if w is None:
            w = self.watches[key] = Watch(start)
            w.task = asyncio.get_running_loop().create_task(self._poll(key, w))
        w.streams += 1
        return w

    def leave(self, job_id: str, tenant: str, seq: int, w: Watch) -> None:
        w.streams -= 1
        if w.streams <= 0 and self.watches.get((job_id, tenant, seq)) is w:
            del self.watches[(job_id, tenant, seq)]
            if w.task is not None:
                w.task.cancel()

    async def _poll(self, key: tuple[str, str, int], w: Watch) -> None:
        job_id, tenant, seq = key
        store, poll = self.rt.store, self.rt.settings.sse_poll_seconds

        def read(after: int) -> tuple[bool, list[dict[str, Any]]]:
            row = store.get_job(job_id, tenant)  # first: the events read after it include its final one
            if row is not None and row["status"] not in TERMINAL:
                store.mark_listener(seq)  # its worker relays live documents while someone follows it
            return row is None or row["status"] in TERMINAL, store.events_after(seq, after)

        while not self.rt.stopping.is_set():
            try:
                terminal, batch = await run_in_threadpool(read, w.latest)
            except asyncio.CancelledError:
                raise
            except Exception:  # the store is unavailable for now: the streams wait
                terminal, batch = False, []
            if batch:
                w.buffer.extend(batch)
                w.latest = batch[-1]["id"]
                if len(w.buffer) > Watch.BUFFER:
                    dropped = w.buffer[:-Watch.BUFFER]
                    w.buffer = w.buffer[-Watch.BUFFER:]
                    w.floor = dropped[-1]["id"]
            if batch or terminal != w.terminal:
                w.terminal = terminal and len(batch) < 500  # (a full page: more to read first)
                old, w.changed = w.changed, asyncio.Event()
                old.set()
            if w.terminal:
                return  # nothing more will come; the streams drain the buffer and end
            if batch and len(batch) >= 500:
                continue
            await asyncio.sleep(poll)


class _Stream(EventSourceResponse):
    """sse-starlette's stream (it ends the generator when the client goes or the server stops, and
    sends the keep-alive comments), giving back its slot however it ends (also when it never starts)."""

    def __init__(self, content: Any, release: Callable[[], None], **kw: Any):
        super().__init__(content, **kw)
        self.release = release

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        try:
            await super().__call__(scope, receive, send)
        finally:
            self.release()


def event_stream(rt: Runtime, *, job_id: str, seq: int, tenant: str, start: int,
                 decorate: Callable[[dict[str, Any]], dict[str, Any]] = lambda ev: ev) -> EventSourceResponse:
    """The job's events after ``start`` as a stream.  Events come from the job's one poller
    (:class:`Watches`); a stream that resumes from before the poller's buffer reads its backlog
    from the store first.  Counted against the tenant's ``sse_max_streams`` (429 beyond)."""
    keepalive = rt.settings.sse_keepalive_seconds
    watches = rt.watches
    assert watches is not None
    watches.open(tenant)
    released = False

    def release() -> None:
        nonlocal released
        if not released:
            released = True
            watches.close(tenant)

    async def stream() -> AsyncIterator[ServerSentEvent]:
        last = start
        w = watches.join(job_id, tenant, seq, start)
        try:
            yield ServerSentEvent(retry=2000, sep=SEPARATOR)
            while not rt.stopping.is_set():
                changed = w.changed
                batch = w.after(last)
                if batch is None:  # older than the buffer: the backlog from the store
                    batch = await run_in_threadpool(rt.store.events_after, seq, last)
                    if not batch:
                        last = max(last, w.floor)
                        continue
                for ev in batch:
                    last = ev["id"]
                    ev = decorate(ev)
                    yield sse_message(job_id, ev)
                    if is_final(ev):
                        return
                if batch:
                    continue
                if w.terminal and last >= w.latest:
                    return
                try:  # (a second at most: rt.stopping is looked at again)
                    await asyncio.wait_for(changed.wait(), 1.0)
                except asyncio.TimeoutError:
                    pass
        finally:
            watches.leave(job_id, tenant, seq, w)
            release()

    return _Stream(stream(), release, headers=HEADERS, ping=keepalive, sep=SEPARATOR,
                   ping_message_factory=lambda: ServerSentEvent(comment="keep-alive", sep=SEPARATOR))
