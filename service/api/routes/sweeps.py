"""Sweeps: a family of solves of one problem over a grid of parameter values, solved as one unit
of work (continuation in one solve process); each member is a job of its own."""

from __future__ import annotations

import json
from collections import OrderedDict
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, Query, Request, Response
from fastapi import Path as P
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import StreamingResponse

from problems import validate

from ... import sweeps as logic
from ...errors import Conflict, InvalidRequest, NotFound
from ...status import ACTIVE, TERMINAL, JobStatus
from ..deps import Runtime, changing, errors, rate_limit, runtime, tenant
from ..media import yaml_body
from .jobs import DELETE_WAIT_SECONDS, delete_after_cancel
from ..schemas import Sweep, SweepPage, SweepRequest
from ..pagination import page, uncursor
from ..sse import SSE_EVENT, event_stream, resume_from

router = APIRouter(tags=["sweeps"])

SweepId = Annotated[str, P(max_length=64, description="The sweep's id.")]


_specs: OrderedDict[str, Any] = OrderedDict()


def _spec_of(rt: Runtime, sweep: dict[str, Any], who: str) -> Any:
    sid = sweep["id"]
    if sid in _specs:
        _specs.move_to_end(sid)
        return _specs[sid]
    unit = rt.store.get_job(sweep["unit"]["id"], who, with_spec=True)
    spec = validate(unit["spec"])
    _specs[sid] = spec
    while len(_specs) > 64:
        _specs.popitem(last=False)
    return spec


def _sweep_or_404(rt: Runtime, sweep_id: str, who: str) -> dict[str, Any]:
    sweep = rt.store.get_sweep(sweep_id, who)
    if sweep is None:
        raise NotFound(f"no sweep {sweep_id}")
    if _settle(rt, sweep):
        sweep = rt.store.get_sweep(sweep_id, who) or sweep
    return sweep


def _settle(rt: Runtime, sweep: dict[str, Any]) -> bool:
    """Members left behind by a unit of work that ended without its worker settling them (the
    reaper failed or re-queued it after its worker died): they follow the unit now."""
    unit, states = sweep["unit"], {m["status"] for m in sweep["members"]}
    if unit["status"] == "queued" and "running" in states:
        return rt.store.settle_members(sweep["id"], "queued", {"message": "re-queued with its sweep"},
                                 statuses=("running",)) > 0
    if unit["status"] in TERMINAL and states & set(ACTIVE):
        err = unit["error"] or {"type": "sweep", "message": "the sweep ended without a solution for this member"}
        status = "cancelled" if unit["status"] == "cancelled" else "failed"
        return rt.store.settle_members(sweep["id"], status, err) > 0
    return False


@router.post("/sweeps", status_code=202, response_model=Sweep, summary="Submit a sweep",
             openapi_extra=yaml_body("SweepRequest"),
             description="Validated like a job, plus the grid (every value checked against the parameter's "
                         "bounds), the mode and the outputs. One member job per grid point; the sweep runs "
                         "as one unit of work (continuation, reusing the built NLP) in one solve process. "
                         "JSON or YAML (`application/yaml`).",
             responses={202: {"description": "Accepted: queued. `Location` names the sweep."},
                        **changing(404, 413, 422, 429, 507)})
async def submit(body: SweepRequest, request: Request, response: Response,
                 who: str = Depends(tenant)) -> dict[str, Any]:
    rt = runtime(request)
    s = rt.settings
    rate_limit(rt, who or "-")
    try:
        raw = body.model_dump(mode="json", exclude_unset=True)
    except (ValueError, RecursionError):  # pydantic's serializer refuses very deep nesting
        raise InvalidRequest("the request nests too deeply", errors=[{"path": "", "message": "nested too deeply"}])
    assert rt.checks is not None
    p = await rt.checks.run(request, logic.prepare_sweep, raw, max_spec_bytes=s.max_spec_bytes,
                            max_wall_time=s.job_wall_time, tenant=who, local=raw.get("spec") is None)
    assert rt.quota is not None
    adding = sum(len(json.dumps(x, separators=(",", ":"))) for x in (p.base.spec, p.points, p.base.options))
    await run_in_threadpool(rt.quota.check, who, adding)
    sweep = await run_in_threadpool(
        rt.store.create_sweep, tenant=who, problem=p.base.problem, source=p.base.source, spec=p.base.spec,
        base=p.base.parameters, points=p.points, options=p.base.options, unit_options=p.unit_options,
        grid=p.grid, mode=p.mode, outputs=p.outputs, priority=body.priority)
    rt.executor.notify()
    response.headers["Location"] = f"/sweeps/{sweep['id']}"
    return logic.resource(sweep)


@router.get("/sweeps", response_model=SweepPage, summary="List sweeps, newest first",
            description="Each sweep with its state (its unit of work's) and its members' `counts` by state; "
                        "`GET /sweeps/{id}` has the members and the summary table. Filters combine with AND; "
                        "`status` may be repeated. Pages are cut by `cursor`.",
            responses=errors(422))
def list_sweeps(request: Request, who: str = Depends(tenant),
                status: Annotated[list[JobStatus] | None, Query(description="Only sweeps in these states.")] = None,
                problem: Annotated[str | None, Query(max_length=64)] = None,
                limit: Annotated[int, Query(ge=1, le=200)] = 50,
                cursor: Annotated[str | None, Query(max_length=100)] = None) -> dict[str, Any]:
    rt = runtime(request)
    rows, nxt = rt.store.list_sweeps(who, status=list(status) if status else None, problem=problem,
                               before_unit_seq=uncursor(cursor) if cursor else None, limit=limit)
    return page(request, "/sweeps", [logic.resource(r) for r in rows], nxt)


@router.get("/sweeps/{sweep_id}", response_model=Sweep,
            summary="A sweep: its members, their states and the summary table",
            description="`format=csv`: the summary table alone (member, job, status, swept parameters, outputs).",
            responses={200: {"content": {"text/csv": {"schema": {"type": "string"}}}},
                       **errors(404, 422)})
def get_sweep(sweep_id: SweepId, request: Request, who: str = Depends(tenant),
              format: Annotated[Literal["json", "csv"], Query(description="json or csv")] = "json") -> Any:
    rt = runtime(request)
    sweep = _sweep_or_404(rt, sweep_id, who)
    spec = _spec_of(rt, sweep, who)
    etags = rt.store.member_etags([m["seq"] for m in sweep["members"]])
    table = logic.summary(spec, sweep, etags, lambda seqs: rt.store.member_documents(seqs))
    if format == "csv":
        return Response(logic.summary_csv(table), media_type="text/csv; charset=utf-8")
    return logic.resource(sweep, table)


@router.post("/sweeps/{sweep_id}/cancel", status_code=202, response_model=Sweep, summary="Cancel a sweep and its unfinished members",
             responses={202: {"description": "Cancelled, or the cancel is on its way to the worker."},
                        **changing(404, 409, 422)})
def cancel(sweep_id: SweepId, request: Request, who: str = Depends(tenant)) -> dict[str, Any]:
    rt = runtime(request)
    sweep = _sweep_or_404(rt, sweep_id, who)
    if sweep["unit"]["status"] in TERMINAL:
        raise Conflict(f"the sweep has finished ({sweep['unit']['status']})")
    sweep = rt.store.request_cancel_sweep(sweep_id, who)
    if sweep is None:
        raise NotFound(f"no sweep {sweep_id}")
    return logic.resource(sweep)


@router.delete("/sweeps/{sweep_id}", status_code=204, summary="Delete a sweep and all its jobs",
               description="Its unit of work and its members, with their events, documents and logs. A sweep "
                           "still queued or running is cancelled first and deleted once its worker has stopped "
                           f"it (409 if that takes more than {DELETE_WAIT_SECONDS:g} s: DELETE again).",
               response_class=Response, responses={204: {"description": "Deleted."}, **changing(404, 409, 422)})
async def delete_sweep(sweep_id: SweepId, request: Request, who: str = Depends(tenant)) -> Response:
    rt = runtime(request)
    await delete_after_cancel(
        lambda: rt.store.delete_sweep(sweep_id, who), lambda: rt.store.request_cancel_sweep(sweep_id, who),
        what=f"sweep {sweep_id}", path=f"/sweeps/{sweep_id}")
    _specs.pop(sweep_id, None)
    if rt.quota is not None:
        rt.quota.forget(who)
    return Response(status_code=204)


@router.get("/sweeps/{sweep_id}/events", summary="Server-Sent Events of the sweep",
            description="`state` of the sweep (queued, running, then its end) and `member` events (a member's "
                        "kept solution: its index, job, status, objective). Each member's own progress is at "
                        "its job's events. Resume with `Last-Event-ID`.",
            response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {"schema": SSE_EVENT}}}, **errors(404, 422)})
async def events(sweep_id: SweepId, request: Request, who: str = Depends(tenant),
                 last_event_id: Annotated[int | None, Query(ge=0)] = None):
    rt = runtime(request)
    sweep = await run_in_threadpool(_sweep_or_404, rt, sweep_id, who)
    return event_stream(rt, job_id=sweep["unit"]["id"], seq=sweep["unit_seq"], tenant=who,
                        start=resume_from(request, last_event_id),
                        decorate=lambda ev: {**ev, "data": {**ev["data"], "sweep": sweep_id}})
