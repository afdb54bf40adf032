"""The spec: its JSON Schema, and checking a request without solving it."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, Depends, Request
from fastapi.responses import JSONResponse
from pydantic import ValidationError

from ...errors import InvalidSpec, NotFound
from ...submission import prepare
from ..deps import changing, errors, rate_limit, runtime, tenant
from ..responses import validation_items
from ..schemas import JobRequest, ValidationReport
from ..spec_schema import PATH, spec_schema

router = APIRouter(tags=["specs"])

_REQUEST_KEYS = ("problem", "spec", "case")

_VALIDATE_BODY = {"required": True, "content": {
    media: {"schema": {"oneOf": [{"$ref": "#/components/schemas/JobRequest"},
                                 {"$ref": "#/components/schemas/Spec"}]}}
    for media in ("application/json", "application/yaml")}}


@router.get(PATH, summary="The spec's JSON Schema (draft 2020-12)",
            description="Generated from the spec's models, with descriptions and examples: point an editor at "
                        "it (YAML or JSON) or generate code from it. It checks a spec's shape; the meaning "
                        "(names that resolve, ordered bounds, units) is checked by POST /validate and POST "
                        "/jobs.", response_class=JSONResponse,
            responses={200: {"content": {"application/schema+json": {"schema": {"type": "object"}}}},
                       **errors()})
def get_spec_schema() -> JSONResponse:
    return JSONResponse(spec_schema(), media_type="application/schema+json",
                        headers={"Cache-Control": "public, max-age=300"})


@router.post("/validate", response_model=ValidationReport, summary="Check a request or a spec; solve nothing",
             description="The body is what POST /jobs takes (a `problem`, `spec` or `case` with `parameters` "
                         "and `options`), or a bare spec; JSON or YAML. The answer lists every problem POST "
                         "/jobs would refuse it for (422), each with its path (a bare spec's paths start at "
                         "the spec: `phases[0].dynamics.v`); `valid` is true when there is none. Nothing is "
                         "stored or solved; a `warm_start` job is not looked up. Counts against the submission "
                         "rate, like a submission (the checks are the same work).",
             openapi_extra={"requestBody": _VALIDATE_BODY},
             responses={200: {"description": "Checked: `valid`, and every issue with its path."},
                        **changing(413, 422, 429)})
async def validate_request(request: Request, body: Annotated[dict[str, Any], Body()],
                           who: str = Depends(tenant)) -> dict[str, Any]:
    rt = runtime(request)
    s = rt.settings
    rate_limit(rt, who or "-")
    bare = not any(k in body for k in _REQUEST_KEYS)
    wrapped = {"spec": body} if bare else body
    if bare:
        name = body.get("name")
    elif isinstance(body.get("spec"), dict):
        name = body["spec"].get("name")
    else:
        name = body.get("problem") or body.get("case")
    try:
        req = JobRequest.model_validate(wrapped)
        raw = req.model_dump(mode="json", exclude_unset=True)
    except ValidationError as err:
        return _report(name, validation_items(err.errors(), body=False, model=JobRequest), bare)
    except (ValueError, RecursionError):
        return _report(name, [{"path": "", "message": "nested too deeply"}], bare)
    assert rt.checks is not None
    try:
        prepared = await rt.checks.run(request, prepare, raw, max_spec_bytes=s.max_spec_bytes,
                                       max_wall_time=s.job_wall_time, tenant=who,
                                       local=raw.get("spec") is None and raw.get("closed_loop") is None)
    except (InvalidSpec, NotFound) as err:
        return _report(name, err.errors or [{"path": "", "message": err.detail}], bare)
    return _report(prepared.problem, [], bare)


def _report(name: Any, issues: list[dict[str, str]], bare: bool) -> dict[str, Any]:
    if bare:  # a bare spec's paths are the spec's own
        issues = [{**i, "path": _unwrap(i["path"])} for i in issues]
    return {"valid": not issues, "problem": name if isinstance(name, str) else None, "issues": issues}


def _unwrap(path: str) -> str:
    if path == "spec":
        return ""
    return path[len("spec."):] if path.startswith("spec.") else path[len("spec"):] if path.startswith("spec[") else path
