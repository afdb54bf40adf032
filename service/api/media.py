"""The media types of request bodies: JSON everywhere, YAML too where a spec is sent.

``POST /jobs``, ``/sweeps`` and ``/validate`` take ``application/yaml`` (or ``application/x-yaml``,
``text/yaml``, ``text/x-yaml``) as well as JSON, since specs are written in YAML (README, the
library).  :class:`YamlBodies` parses such a body with :func:`problems.documents.load_document`
(YAML's safe loader only: no tags that construct anything; non-UTF-8, alias bombs and nesting
beyond its depth refused) and hands the route the same request as JSON, so the request model,
its located 422s and every check after it are the ones a JSON body gets; the body's size was
already bounded by :class:`~service.api.app.BodyLimit`.  A body sent without a ``Content-Type``
is taken as JSON (what the CLI, curl's ``-d`` users and most clients mean).  Any other type is
refused with 415 by :class:`~service.api.guard.RequestGuard` (:func:`accepted`).

A middleware rather than a FastAPI dependency: FastAPI reads a body as JSON only when its
Content-Type says so, before any dependency runs, and its body parameter is what types the
request in OpenAPI.
"""

from __future__ import annotations

import json

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from problems.documents import load_document
from problems.issues import SpecError

from ..errors import MalformedBody
from .responses import error_response

JSON = "application/json"
YAML_TYPES = ("application/yaml", "application/x-yaml", "text/yaml", "text/x-yaml")
#: The routes whose body may be YAML (each takes a spec).
YAML_PATHS = ("/jobs", "/sweeps", "/validate")
BODY_METHODS = {"POST", "PUT", "PATCH"}


def yaml_body(model: str) -> dict:
    """``openapi_extra`` of a route that also takes YAML: the same schema under application/yaml."""
    return {"requestBody": {"content": {"application/yaml": {"schema": {"$ref": f"#/components/schemas/{model}"}}}}}


def media_type(value: str) -> str:
    """``application/yaml; charset=utf-8`` -> ``application/yaml``."""
    return value.split(";")[0].strip().lower()


def is_json(kind: str) -> bool:
    return kind == JSON or kind.endswith("+json")


def accepted(path: str, kind: str) -> bool:
    """Whether a body of media type ``kind`` (``""``: none given) may be sent to ``path``.  (A
    cross-site HTML form can send only form data or text/plain; JSON and YAML types need a CORS
    preflight, which this service never grants, so accepting them keeps the guard's promise.)"""
    return not kind or is_json(kind) or (kind in YAML_TYPES and path.rstrip("/") in YAML_PATHS)


def accepted_types(path: str) -> str:
    return "application/json or application/yaml" if path.rstrip("/") in YAML_PATHS else "application/json"


class YamlBodies:
    """YAML bodies of :data:`YAML_PATHS` as JSON, and a body with no Content-Type as JSON."""

    def __init__(self, app: ASGIApp):
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in BODY_METHODS:
            await self.app(scope, receive, send)
            return
        headers = list(scope.get("headers") or [])
        kind = next((media_type(v.decode("latin-1")) for k, v in headers if k == b"content-type"), "")
        if not kind:
            headers = [*headers, (b"content-type", JSON.encode())]
            await self.app({**scope, "headers": headers}, receive, send)
            return
        if kind not in YAML_TYPES or scope["path"].rstrip("/") not in YAML_PATHS:
            await self.app(scope, receive, send)
            return
        chunks = []
        while True:
            message = await receive()
            if message["type"] != "http.request":
                break
            chunks.append(message.get("body", b""))
            if not message.get("more_body", False):
                break
        try:
            data = load_document(b"".join(chunks), "body.yaml")
        except SpecError as err:
            message = "; ".join(i.message for i in err.issues).replace("a spec must be", "the body must be")
            await error_response(MalformedBody(
                f"the body is not valid YAML: {message}",
                errors=[{"path": "body", "message": message}]))(scope, receive, send)
            return
        body = json.dumps(data, separators=(",", ":"), allow_nan=True, default=str).encode()  # (YAML dates as text)
        headers = [(k, v) for k, v in headers if k not in (b"content-type", b"content-length", b"transfer-encoding")]
        headers += [(b"content-type", JSON.encode()), (b"content-length", str(len(body)).encode())]
        await self.app({**scope, "headers": headers}, replayed(body, receive), send)


def replayed(body: bytes, receive: Receive) -> Receive:
    """A ``receive`` that gives ``body`` (read already by a middleware) as the whole request, then
    whatever ``receive`` gives (the disconnect)."""
    sent = False

    async def replay() -> Message:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()

    return replay
