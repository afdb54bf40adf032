"""RFC 9457 problem details as responses (``application/problem+json``)."""

from __future__ import annotations

from typing import Any, Iterable

from problems.issues import format_path
from problems.schema_issues import unknown_field

from fastapi.responses import JSONResponse
from pydantic import BaseModel

from ..errors import ServiceError, status_type


class ProblemResponse(JSONResponse):
    media_type = "application/problem+json"


def problem_response(status: int, title: str, detail: str | None = None, *, type_: str | None = None,
                     errors: list[dict[str, str]] | None = None, headers: dict[str, str] | None = None,
                     instance: str | None = None) -> ProblemResponse:
    """A problem+json response; ``type_`` defaults to the URN of ``status`` (never ``about:blank``)."""
    body: dict[str, Any] = {"type": type_ or status_type(status), "title": title, "status": status}
    if detail is not None:
        body["detail"] = detail
    if instance:
        body["instance"] = instance
    if errors is not None:
        body["errors"] = errors
    return ProblemResponse(body, status_code=status, headers=headers)


def error_response(err: ServiceError) -> ProblemResponse:
    """The response of one of the service's errors."""
    return ProblemResponse(err.body(), status_code=err.status, headers=err.headers)


def location(loc: Iterable[Any], body: bool = True) -> str:
    """A pydantic error's ``loc`` as a path: the body's top level first (``spec.phases[0]``), query
    and header parameters as ``query.t``, ``header.idempotency-key``.  ``body=False``: a model
    validated by hand, whose ``loc`` starts in the body."""
    parts = list(loc)
    if not body:
        return format_path(parts)
    if parts and parts[0] == "body":
        return format_path(parts[1:]) or "body"
    if parts and parts[0] in ("query", "header", "path", "cookie"):
        return f"{parts[0]}.{format_path(parts[1:])}" if len(parts) > 1 else str(parts[0])
    return format_path(parts)


def validation_items(errors: Iterable[dict[str, Any]], body: bool = True,
                     model: type[BaseModel] | None = None) -> list[dict[str, str]]:
    """pydantic's errors as the service's ``errors`` items: a path and a message each; an unknown
    field of the body with a "did you mean" among ``model``'s fields (the request's body model)."""
    items = []
    for e in errors:
        loc = tuple(e.get("loc", ()))
        if e.get("type") == "extra_forbidden" and model is not None and (not body or loc[:1] == ("body",)):
            msg = unknown_field(loc[1:] if body else loc, model)
        elif e.get("type") == "extra_forbidden":
            msg = "unknown field"
        else:
            msg = str(e.get("msg", "invalid"))
        msg = msg.removeprefix("Value error, ")
        items.append({"path": location(e.get("loc", ()), body), "message": msg})
    return items
