"""Jobs: submit, list, read, watch (SSE), fetch the solution and the log, cancel."""

from __future__ import annotations

import asyncio
import json
from datetime import datetime
from typing import Annotated, Any, Callable, Literal

from fastapi import APIRouter, Depends, Header, Query, Request, Response
from fastapi import Path as P
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import PlainTextResponse, StreamingResponse

from ... import queue, resources, solution_formats as formats
from ...submission import prepare, request_hash
from ...errors import Conflict, InvalidRequest, NotFound
from ...status import ACTIVE, QUEUED, RUNNING, TERMINAL
from ...store import IdempotencyConflict
from ..deps import Runtime, changing, errors, rate_limit, runtime, tenant
from ..media import yaml_body
from ..pagination import page, uncursor
from ..sse import SSE_EVENT, event_stream
from ..schemas import Job, JobPage, JobRequest, JobStatus

router = APIRouter(tags=["jobs"])

JobId = Annotated[str, P(max_length=64, description="The job's id.", examples=["0f3c8f0b2f6e4a7e9d1c3b5a79e8d6c4"])]


#: How long DELETE waits for a running job's worker to stop it.
DELETE_WAIT_SECONDS = 15.0


async def delete_after_cancel(delete: Callable[[], tuple[str, Any]], cancel: Callable[[], Any], *, what: str,
                              path: str) -> None:
    """Delete (``delete()`` -> the store's outcome); a job (or sweep) still active is cancelled
    first (``cancel()``), and deleted once it has ended.  Raises 404 / 409 as the outcome says."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + DELETE_WAIT_SECONDS
    cancelled = False
    while True:
        outcome, detail = await run_in_threadpool(delete)
        if outcome == "missing":
            raise NotFound(f"no {what}")
        if outcome == "member":
            raise Conflict(f"the job belongs to sweep {detail}: DELETE /sweeps/{detail} deletes it with its sweep")
        if outcome != "active":
            return
        if not cancelled:
            await run_in_threadpool(cancel)
            cancelled = True
            continue  # a queued one is cancelled at once
        if loop.time() >= deadline:
            raise Conflict(f"the {what} is still {detail}: it was asked to stop and has not yet; DELETE "
                           f"{path} again in a moment")
        await asyncio.sleep(0.2)


def _job_or_404(rt: Runtime, job_id: str, who: str, **kw: Any) -> dict[str, Any]:
    job = rt.store.get_job(job_id, who, **kw)
    if job is None:
        raise NotFound(f"no job {job_id}")
    return job


@router.post(
    "/jobs", status_code=202, response_model=Job, summary="Submit a job", openapi_extra=yaml_body("JobRequest"),
    description="A library problem by name (`problem`, with `parameters`) or a whole `spec`; `options` nested or "
                "as dotted keys; with `closed_loop`, a closed-loop job (or a closed-loop `case` by name, "
                "GET /closed-loop-cases). Everything is validated before the job is accepted; the job is stored "
                "(committed) before the response. With an `Idempotency-Key` header, the same key and body "
                "return the same job; the same key with another body is refused (422). `warm_start` names an "
                "earlier job of yours whose solution starts this one (404 if there is none, 409 while it "
                "has no solution). The body is JSON or YAML (`application/yaml`); POST /validate checks the same "
                "request without submitting it.",
    responses={202: {"description": "Accepted: queued. `Location` names the job.",
                     "headers": {"Location": {"schema": {"type": "string"}, "description": "/jobs/{id}"}}},
               **changing(400, 404, 409, 413, 422, 429, 507)})
async def submit(body: JobRequest, request: Request, response: Response, who: str = Depends(tenant),
                 idempotency_key: Annotated[str | None, Header(max_length=255, description=(
                     "Any unique string (a UUID); repeats of the same request return the same job."))] = None):
    rt = runtime(request)
    s = rt.settings
    try:
        raw = body.model_dump(mode="json", exclude_unset=True)
    except (ValueError, RecursionError):  # pydantic's serializer refuses very deep nesting
        raise InvalidRequest("the request nests too deeply", errors=[{"path": "", "message": "nested too deeply"}])
    if idempotency_key is not None:
        # A replay is answered before the rate limit and the checks: it creates nothing.
        old = await run_in_threadpool(rt.store.job_by_key, who, idempotency_key)
        if old is not None:
            return _replayed(rt, who, idempotency_key, raw, response, old)
    rate_limit(rt, who or "-")
    # The checks run in a process of their own (service.checks): bounded in time, ended if the client goes.
    assert rt.checks is not None
    # A library problem's check is small (its spec is ours; names and values are bounded): in this
    # process. A client's spec goes to the check processes.
    prepared = await rt.checks.run(request, prepare, raw, max_spec_bytes=s.max_spec_bytes,
                                   max_wall_time=s.job_wall_time, tenant=who,
                                   local=raw.get("spec") is None and raw.get("closed_loop") is None)
    assert rt.quota is not None
    await run_in_threadpool(rt.quota.check, who, _size(prepared.spec, prepared.parameters, prepared.options))
    try:
        job, created = await run_in_threadpool(
            rt.store.create_job,
            tenant=who, problem=prepared.problem, source=prepared.source, spec=prepared.spec,
            parameters=prepared.parameters, options=prepared.options, priority=body.priority,
            idempotency_key=idempotency_key, request_hash=prepared.request_hash if idempotency_key else None,
            closed_loop=prepared.closed_loop, warm_start=prepared.warm_start)
    except IdempotencyConflict:
        raise InvalidRequest("this Idempotency-Key was used with another request body", errors=[
            {"path": "header.idempotency-key", "message": "already used with a different body"}]) from None
    if created:
        rt.executor.notify()
    else:
        response.headers["Idempotent-Replayed"] = "true"
    response.headers["Location"] = f"/jobs/{job['id']}"
    return resources.resource(job)


def _size(*parts: Any) -> int:
    """What a new job will hold in the store at least (its request's JSON)."""
    return sum(len(json.dumps(p, separators=(",", ":"))) for p in parts)


def _replayed(rt: Runtime, who: str, key: str, raw: dict[str, Any], response: Response, old: dict[str, Any]):
    if old.get("request_hash") != request_hash(raw):
        raise InvalidRequest("this Idempotency-Key was used with another request body", errors=[
            {"path": "header.idempotency-key", "message": "already used with a different body"}])
    response.headers["Location"] = f"/jobs/{old['id']}"
    response.headers["Idempotent-Replayed"] = "true"
    return resources.resource(old)


@router.get("/jobs", response_model=JobPage, summary="List jobs, newest first",
            description="Filters combine with AND; `status` may be repeated. Pages are cut by `cursor`.",
            responses=errors(422))
def list_jobs(request: Request, who: str = Depends(tenant),
              status: Annotated[list[JobStatus] | None, Query(description="Only jobs in these states.")] = None,
              problem: Annotated[str | None, Query(max_length=64)] = None,
              created_after: Annotated[datetime | None, Query(description="ISO 8601, inclusive.")] = None,
              created_before: Annotated[datetime | None, Query(description="ISO 8601, exclusive.")] = None,
              limit: Annotated[int, Query(ge=1, le=200)] = 50,
              cursor: Annotated[str | None, Query(max_length=100)] = None) -> dict[str, Any]:
    rt = runtime(request)
    before = uncursor(cursor) if cursor else None

    def ts(d: datetime | None) -> float | None:
        if d is None:
            return None
        try:
            return d.timestamp()
        except (OverflowError, OSError, ValueError):
            raise InvalidRequest("date out of range", errors=[{"path": "query", "message": "date out of range"}])

    rows, nxt = rt.store.list_jobs(who, status=list(status) if status else None, problem=problem,
                                   created_after=ts(created_after), created_before=ts(created_before),
                                   before_seq=before, limit=limit)
    return page(request, "/jobs", [resources.resource(r) for r in rows], nxt)


@router.get("/jobs/{job_id}", response_model=Job, summary="A job: state, timestamps, live progress, result",
            description="A queued job also has `queue`: its position (1: next), the jobs queued and running, "
                        "and estimates of when it starts and ends, with what they are based on.",
            responses=errors(404, 422))
def get_job(job_id: JobId, request: Request, who: str = Depends(tenant)) -> dict[str, Any]:
    rt = runtime(request)
    job = _job_or_404(rt, job_id, who)
    out = resources.resource(job)
    if job["status"] == QUEUED:
        out["queue"] = queue.standing(rt.store, job, int(rt.executor.status().get("workers") or 0))
    return out


@router.get("/jobs/{job_id}/spec", summary="The spec the job solves (a library problem's as it was then)",
            responses={200: {"content": {"application/json": {"schema": {"type": "object", "description": (
                "The spec as it was accepted (a Spec, though numbers may be given as numeric text).")}}}},
                       **errors(404, 422)})
def get_spec(job_id: JobId, request: Request, who: str = Depends(tenant)) -> dict[str, Any]:
    return _job_or_404(runtime(request), job_id, who, with_spec=True)["spec"]


@router.post("/jobs/{job_id}/cancel", status_code=202, response_model=Job, summary="Cancel a queued or running job",
             description="A queued job is cancelled at once; a running one is stopped by its worker (its solve "
                         "process is ended) within about a second, then its state is `cancelled`.",
             responses={202: {"description": "Cancelled, or the cancel is on its way to the worker."},
                        **changing(404, 409, 422)})
def cancel(job_id: JobId, request: Request, who: str = Depends(tenant)) -> dict[str, Any]:
    rt = runtime(request)
    job = _job_or_404(rt, job_id, who)
    if job["status"] in TERMINAL:
        raise Conflict(f"the job has finished ({job['status']})")
    job = rt.store.request_cancel(job_id, who)
    if job is None:
        raise NotFound(f"no job {job_id}")
    return resources.resource(job)


@router.delete("/jobs/{job_id}", status_code=204, summary="Delete a job and all it stored",
               description="Its spec, events, solution documents and log go too (the tenant's storage quota "
                           "gets the room back); GET /jobs/{id} is 404 after. A queued job is cancelled and "
                           "deleted at once; a running one is cancelled first (its solve process ended, as by "
                           "POST /jobs/{id}/cancel) and deleted once its worker has stopped it, within about a "
                           f"second (409 if it has not stopped within {DELETE_WAIT_SECONDS:g} s: DELETE again). "
                           "A sweep's jobs go with their sweep (DELETE /sweeps/{id}, 409 here). "
                           "`retention_days` deletes finished jobs by itself.",
               response_class=Response, responses={204: {"description": "Deleted."}, **changing(404, 409, 422)})
async def delete_job(job_id: JobId, request: Request, who: str = Depends(tenant)) -> Response:
    rt = runtime(request)
    await delete_after_cancel(
        lambda: rt.store.delete_job(job_id, who), lambda: rt.store.request_cancel(job_id, who),
        what=f"job {job_id}", path=f"/jobs/{job_id}")
    if rt.quota is not None:
        rt.quota.forget(who)
    return Response(status_code=204)


_SOLUTION_200 = {
    "description": "The solution document (or, with `t`, dense samples); CSV with `format=csv`.",
    "headers": {"ETag": {"schema": {"type": "string"}}},
    "content": {
        "application/json": {"schema": {"anyOf": [{"$ref": "#/components/schemas/Solution"},
                                                  {"$ref": "#/components/schemas/Samples"}]}},
        "text/csv": {"schema": {"type": "string"}, "example": "phase,time,x,y,v,theta,lambda_x\ndescent,0.0,0.0,..."},
    },
}


@router.get("/jobs/{job_id}/solution", summary="The solution document, CSV tables or dense samples",
            description="`t=0,0.5,1` or `t=start:stop:count` samples the collocation polynomials (states and "
                        "controls) at those times, at most `max_sample_values` numbers (times x states and "
                        "controls; 422 at `query.t` with the limit beyond). CSV is streamed. `format=csv` gives one tidy table: "
                        "`phase`, `time`, then every state, control and costate (`lambda_NAME`), one row per node "
                        "(a cell empty where its phase has no such column); `layout=blocks` gives one table per "
                        "phase instead, each after a `# phase: NAME` line. `partial=true` gives, while the job runs, the latest mesh "
                        "iteration's document. Send `If-None-Match` with the ETag to get 304 when unchanged.",
            response_class=Response,
            responses={200: _SOLUTION_200, 304: {"description": "Not modified (matches If-None-Match)."},
                       **errors(404, 409, 422)})
async def get_solution(job_id: JobId, request: Request, who: str = Depends(tenant),
                 format: Annotated[Literal["json", "csv"], Query(description="json or csv")] = "json",
                 t: Annotated[str | None, Query(max_length=4000, description="Sample times.",
                                                examples=["0:1:11"])] = None,
                 phase: Annotated[str | None, Query(max_length=64)] = None,
                 layout: Annotated[Literal["table", "blocks"], Query(description=(
                     "CSV only: one tidy table with a `phase` column (table), or a table per phase "
                     "(blocks)."))] = "table",
                 partial: Annotated[bool, Query(description="The latest mesh's document while running.")] = False,
                 if_none_match: Annotated[str | None, Header(max_length=2000)] = None) -> Response:
    rt = runtime(request)
    job = await run_in_threadpool(_job_or_404, rt, job_id, who)
    doc = await run_in_threadpool(rt.store.get_document, job["seq"], "final")
    if doc is None and partial:
        doc = await run_in_threadpool(rt.store.get_document, job["seq"], "live")
    if doc is None:
        if job["status"] in ACTIVE:
            hint = " yet (partial=true gives the latest mesh's)" if job["status"] == RUNNING else " yet"
            raise Conflict(f"the job is {job['status']}: no solution{hint}")
        raise Conflict(f"the job {job['status']} without a solution")
    body, tag = doc
    variant = f"{format}|{t}|{phase}" + (f"|{layout}" if layout != "table" else "")
    etag = f'"{tag}"' if variant == "json|None|None" else f'"{tag}-{request_hash({"v": variant})[:12]}"'
    headers = {"ETag": etag, "Cache-Control": "no-cache"}
    if _etag_matches(if_none_match, etag):
        return Response(status_code=304, headers=headers)
    if t is not None:
        times = formats.parse_times(t)
        # Sampled (and serialised) in a check process: its CPU is not the API's (service.checks).
        assert rt.checks is not None
        text, media = await rt.checks.run(request, formats.samples_body, body, times, phase,
                                          rt.settings.max_sample_values, format, tenant=who)
        if format == "csv":
            return StreamingResponse(_chunks(text), media_type=media, headers=headers)
        return Response(text, media_type=media, headers=headers)
    if format == "csv":
        return StreamingResponse(formats.solution_csv_chunks(body, phase, layout), media_type="text/csv; charset=utf-8",
                                 headers=headers)
    return Response(body, media_type="application/json", headers=headers)


@router.get("/jobs/{job_id}/log", summary="The solver's log (stdout and stderr of the solve process)",
            response_class=PlainTextResponse,
            responses={200: {"content": {"text/plain": {"schema": {"type": "string"}}},
                             "headers": {"Costate-Log-Length": {"schema": {"type": "integer"}}}},
                       **errors(404, 422)})
def get_log(job_id: JobId, request: Request, who: str = Depends(tenant),
            offset: Annotated[int, Query(ge=0, description="Characters to skip (for tailing).")] = 0):
    rt = runtime(request)
    job = _job_or_404(rt, job_id, who)
    text = rt.store.get_log(job["seq"])
    return PlainTextResponse(text[offset:], headers={"Costate-Log-Length": str(len(text))})


@router.get("/jobs/{job_id}/events", summary="Server-Sent Events: progress and the final state",
            description="Each event has a stored, increasing `id`; reconnect with `Last-Event-ID` (or "
                        "`last_event_id`) to resume after it. Event names: `state` (queued, running, succeeded, "
                        "failed, cancelled), `stage`, `nlp` (at most a few a second), `mesh` (the document of "
                        "that mesh is at `links.live_solution`), and a closed-loop job's `step` (at most a few "
                        "a second, the last always) with the step's `step` (from 0), `steps`, `t`, `status`, "
                        "`solve_seconds`, `nlp_iterations`, `objective` and `max_violation`; about once a "
                        "second one with `live_solution: true` (the flight so far is at "
                        "`links.live_solution`). The stream ends "
                        "after the final state.",
            response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {"schema": SSE_EVENT, "example":
                             'id: 7\nevent: state\ndata: {"kind":"state","status":"succeeded",...}\n\n'}}},
                       **errors(404, 422)})
async def events(job_id: JobId, request: Request, who: str = Depends(tenant),
                 last_event_id_header: Annotated[str | None, Header(alias="Last-Event-ID", max_length=40)] = None,
                 last_event_id: Annotated[int | None, Query(ge=0)] = None):
    rt = runtime(request)
    job = await run_in_threadpool(_job_or_404, rt, job_id, who)
    start = last_event_id or 0
    if last_event_id_header and last_event_id_header.strip().isdigit():
        start = max(start, int(last_event_id_header.strip()))
    return event_stream(rt, job_id=job_id, seq=job["seq"], tenant=who, start=start)


def _chunks(text: str, size: int = 1 << 16):
    for i in range(0, len(text), size):
        yield text[i:i + size]


def _etag_matches(header: str | None, etag: str) -> bool:
    """Whether an If-None-Match header names ``etag`` (or is ``*``)."""
    if not header:
        return False
    if header.strip() == "*":
        return True
    tags = [t.strip() for t in header.split(",")]
    return any(t.removeprefix("W/") == etag for t in tags)
