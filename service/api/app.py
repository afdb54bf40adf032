"""The FastAPI application: ``create_app(settings)``.

Routes are thin (``service/api/routes/*.py``); what they do lives in plain
modules (:mod:`service.submission`, :mod:`service.resources`, :mod:`service.store`, ...).
Every router is included explicitly (:data:`ROUTERS`), the viewer's too
(``routes/viewer.py``, which serves :mod:`web`).  A router reads the runtime
(store, settings) from ``request.app.state.runtime``.
"""

from __future__ import annotations

import asyncio
import logging
import os
import signal
import time
from contextlib import asynccontextmanager
from http import HTTPStatus
from importlib.metadata import version
from typing import Any

from fastapi import APIRouter, FastAPI, Request, Response
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.utils import get_openapi
from fastapi_offline import FastAPIOffline
from pydantic import BaseModel
from sqlalchemy.exc import OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from problems import Solution

from .. import __doc__ as package_doc
from ..checks import Checks, ClientGone
from ..errors import MalformedBody, ServiceError
from ..settings import Settings
from ..store import Store
from ..workers.executor import Executor
from ..workers.factory import make_executor
from .deps import RateLimiter, Runtime
from .guard import RequestGuard
from .media import YamlBodies, replayed
from .sse import Watches
from .responses import error_response, problem_response, validation_items
from .routes import jobs, specs, sweeps, system, viewer
from .routes import problems as library
from .schemas import Problem, Samples
from .spec_schema import add_to_openapi

log = logging.getLogger("costate.api")

ROUTERS: list[APIRouter] = [system.router, library.router, specs.router, jobs.router, sweeps.router, viewer.router]

TAGS = [
    {"name": "jobs", "description": "Submit, watch, fetch and cancel solves."},
    {"name": "sweeps", "description": "Families of solves over a grid of parameter values, by continuation."},
    {"name": "problems", "description": "The reference library."},
    {"name": "specs", "description": "The spec's JSON Schema; checking a request or a spec without solving it."},
    {"name": "service", "description": "Liveness, readiness and metrics."},
]


class DocsPolicy:
    """The documentation pages (``/docs``, ``/redoc``) may load nothing from elsewhere: a
    Content-Security-Policy of this origin only.  ReDoc's bundle still names an image on its
    CDN (its attribution logo); the browser, held to the policy, never asks for it."""

    PATHS = ("/docs", "/redoc")
    POLICY = (b"default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
              b"img-src 'self' data:; font-src 'self' data:; worker-src 'self' blob:")

    def __init__(self, app: ASGIApp):
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope.get("path") not in self.PATHS:
            await self.app(scope, receive, send)
            return

        async def send_with_policy(message: Message) -> None:
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []),
                                                  (b"content-security-policy", self.POLICY)]}
            await send(message)

        await self.app(scope, receive, send_with_policy)


class BodyLimit:
    """Refuse bodies larger than ``limit`` bytes with 413, whether announced or streamed."""

    def __init__(self, app: ASGIApp, limit: int):
        self.app, self.limit = app, limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = dict(scope.get("headers") or [])
        length = headers.get(b"content-length")
        if length is not None and length.isdigit() and int(length) > self.limit:
            await self._refuse(scope, receive, send)
            return
        if length is None and b"transfer-encoding" not in headers:
            await self.app(scope, receive, send)
            return
        chunks, size = [], 0
        while True:
            message = await receive()
            if message["type"] != "http.request":
                break
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.limit:
                await self._refuse(scope, receive, send)
                return
            chunks.append(chunk)
            if not message.get("more_body", False):
                break
        await self.app(scope, replayed(b"".join(chunks), receive), send)

    async def _refuse(self, scope: Scope, receive: Receive, send: Send) -> None:
        response = problem_response(413, "Content too large", f"the body has more than {self.limit} bytes",
                                    type_="urn:costate:error:too-large", headers={"Connection": "close"})
        await response(scope, receive, send)


def _body_model(request: Request) -> type[BaseModel] | None:
    """The pydantic model of the matched route's body (``JobRequest``), for "did you mean" hints."""
    field = getattr(request.scope.get("route"), "body_field", None)
    model = getattr(getattr(field, "field_info", None), "annotation", None)
    return model if isinstance(model, type) and issubclass(model, BaseModel) else None


def create_app(settings: Settings | None = None, *, executor: Executor | None = None) -> FastAPI:
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        settings.data_dir.mkdir(parents=True, exist_ok=True)
        settings.log_dir.mkdir(parents=True, exist_ok=True)
        store = Store(settings.database_url)
        store.migrate()
        ex = executor or make_executor(settings)
        checks = Checks(settings.check_workers, settings.check_timeout, settings.check_per_tenant)
        app.state.runtime = Runtime(settings=settings, store=store, executor=ex, keys=settings.key_table(),
                                    limiter=RateLimiter(settings.submit_rate, settings.submit_burst),
                                    checks=checks)
        app.state.runtime.watches = Watches(app.state.runtime)
        ex.start()
        log.info("costate ready: %s, %s", store.url.split("://")[0], ex.status()["detail"])
        expiry = asyncio.get_running_loop().create_task(_expire_forever(settings, store))
        watch = asyncio.get_running_loop().create_task(_watch_store(app, settings, store))
        try:
            yield
        finally:
            expiry.cancel()
            watch.cancel()
            app.state.runtime.stopping.set()
            checks.stop()
            ex.stop(settings.shutdown_grace)
            if store.broken is None:  # (closing an SQLite store whose -shm is not writable: SIGBUS)
                store.close()

    # /docs and /redoc from the assets packaged with fastapi-offline (FastAPI's own pages load them from a
    # CDN, which a machine without internet, or a careful browser, never reaches)
    app = FastAPIOffline(
        title="costate", version=_version(), lifespan=lifespan, openapi_tags=TAGS,
        description=(package_doc or "").strip() + "\n\nEvery error is RFC 9457 `application/problem+json`. "
        "With API keys configured, send `Authorization: Bearer KEY` or `X-API-Key: KEY`; a tenant sees only "
        "its own jobs.",
    )
    app.add_middleware(YamlBodies)  # inside BodyLimit: a YAML body is bounded before it is parsed
    app.add_middleware(BodyLimit, limit=settings.max_request_bytes)
    app.add_middleware(DocsPolicy)
    # Outermost: a request from a foreign Host or Origin is refused before anything reads it.
    app.add_middleware(RequestGuard, trusted_hosts=settings.trusted_host_names,
                       allowed_origins=settings.allowed_origins)
    for router in ROUTERS:
        app.include_router(router)
    _exception_handlers(app)
    _openapi(app)
    return app


async def _watch_store(app: FastAPI, settings: Settings, store: Store) -> None:
    """Check every ``store_check_seconds`` that the store takes writes; log when it stops and when
    it is back; past ``store_fail_exit_seconds`` of failing, stop the service (exit status 3, set
    in ``app.state.fatal``), for a supervisor to restart it."""
    failing_since: float | None = None
    while True:
        await asyncio.sleep(settings.store_check_seconds)
        try:
            await asyncio.to_thread(store.check_writable)
        except asyncio.CancelledError:
            raise
        except Exception as err:
            now = time.monotonic()
            if failing_since is None:
                failing_since = now
                log.error("the store does not take writes: %s: %s", type(err).__name__, err)
            if settings.store_fail_exit_seconds and now - failing_since >= settings.store_fail_exit_seconds:
                app.state.fatal = (f"the store has not taken writes for {now - failing_since:.0f} s "
                                   f"({type(err).__name__}: {err}); stopping")
                log.critical("%s", app.state.fatal)
                os.kill(os.getpid(), signal.SIGTERM)  # uvicorn's graceful stop; cmd_serve exits 3
                return
            continue
        if failing_since is not None:
            log.warning("the store takes writes again")
            failing_since = None


async def _expire_forever(settings: Settings, store: Store) -> None:
    """Delete finished jobs and sweeps older than ``retention_days`` (when it is set)."""
    if settings.retention_days <= 0:
        return
    while True:
        try:
            before = time.time() - settings.retention_days * 86_400
            n = await asyncio.to_thread(store.expire, before)
            if n:
                log.info("expired %d finished jobs (retention_days = %g)", n, settings.retention_days)
        except asyncio.CancelledError:
            raise
        except Exception:  # the store is unavailable for now: next time
            log.exception("expiring old jobs")
        await asyncio.sleep(settings.retention_check_seconds)


def _version() -> str:
    try:
        return version("costate")
    except Exception:
        return "0"


def _exception_handlers(app: FastAPI) -> None:
    @app.exception_handler(ServiceError)
    async def _service_error(request: Request, err: ServiceError):
        return error_response(err)

    @app.exception_handler(ClientGone)
    async def _client_gone(request: Request, err: ClientGone):
        # Nobody reads this: the client hung up while its request was checked, and the check was ended.
        return Response(status_code=499)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, err: RequestValidationError):
        for e in err.errors():
            if e.get("type") == "json_invalid":
                why = str(e.get("ctx", {}).get("error", "")) or "it does not parse"
                at = [p for p in e.get("loc", ()) if isinstance(p, int)]
                if at:
                    why += f" at character {at[0] + 1}"
                return error_response(MalformedBody(f"the body is not valid JSON: {why}",
                                                    errors=[{"path": "body", "message": why}]))
        items = validation_items(err.errors(), model=_body_model(request))
        n = len(items)
        return problem_response(422, "Invalid request", f"the request has {n} problem{'s' if n != 1 else ''}",
                                type_="urn:costate:error:invalid-request", errors=items)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, err: StarletteHTTPException):
        try:
            title = HTTPStatus(err.status_code).phrase
        except ValueError:
            title = "Error"
        detail = err.detail if isinstance(err.detail, str) else title
        if err.status_code == 400 and "parsing the body" in detail:
            return error_response(MalformedBody("the body is not valid JSON", errors=[
                {"path": "body", "message": "it does not parse"}]))
        return problem_response(err.status_code, title, detail, headers=getattr(err, "headers", None))

    @app.exception_handler(OperationalError)
    async def _store_unavailable(request: Request, err: OperationalError):
        # The store cannot write for now (disk full, read-only directory, locked): the request is
        # not done and may be retried; nothing was accepted.
        log.error("store unavailable in %s %s: %s", request.method, request.url.path, err.orig or err)
        return problem_response(503, "Service unavailable", "the job store cannot be written just now; retry "
                                "later", type_="urn:costate:error:unavailable", headers={"Retry-After": "5"})

    @app.exception_handler(Exception)
    async def _internal(request: Request, err: Exception):
        log.exception("unexpected error in %s %s", request.method, request.url.path)
        return problem_response(500, "Internal Server Error", "an unexpected error; the service's log has the "
                                "details", type_="urn:costate:error:internal")


def _openapi(app: FastAPI) -> None:
    def openapi() -> dict[str, Any]:
        if app.openapi_schema:
            return app.openapi_schema
        schema = get_openapi(title=app.title, version=app.version, description=app.description,
                             routes=app.routes, tags=app.openapi_tags)
        comps = schema.setdefault("components", {}).setdefault("schemas", {})
        add_to_openapi(comps)  # Spec: what JobRequest.spec, SweepRequest.spec and ProblemDetail.spec name
        for model in (Problem, Solution, Samples):
            sub_schema = model.model_json_schema(ref_template="#/components/schemas/{model}")
            for name, sub in sub_schema.pop("$defs", {}).items():
                comps.setdefault(name, sub)
            comps.setdefault(model.__name__, sub_schema)
        # FastAPI's own validation-error schemas are never sent (every error is problem+json).
        for name in ("HTTPValidationError", "ValidationError"):
            comps.pop(name, None)
        app.openapi_schema = schema
        return schema

    app.openapi = openapi  # type: ignore[method-assign]
