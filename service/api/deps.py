"""Things routes depend on: the runtime (settings, store, executor), the caller's tenant (or,
for operators' routes, an admin key; for the pages and websockets a browser opens, a key that may
also come from a cookie), the submission rate limit, and the documented error responses."""

from __future__ import annotations

import hmac
import threading
import time
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import unquote, urlsplit

from fastapi import Request, Security
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer
from starlette.requests import HTTPConnection

from web.pages import KEY_COOKIE

from ..checks import Checks
from ..errors import Forbidden, InsufficientStorage, RateLimited, Unauthorized
from ..settings import Settings, hash_key
from ..store import Store
from ..workers.executor import Executor


class RateLimiter:
    """A token bucket per tenant: ``rate`` tokens a second, at most ``burst`` saved up."""

    def __init__(self, rate: float, burst: int):
        self.rate, self.burst = rate, burst
        self.buckets: dict[str, tuple[float, float]] = {}
        self.lock = threading.Lock()

    def take(self, tenant: str) -> float:
        """0 if allowed, else the seconds until a token is there."""
        now = time.monotonic()
        with self.lock:
            tokens, last = self.buckets.get(tenant, (float(self.burst), now))
            tokens = min(float(self.burst), tokens + (now - last) * self.rate)
            if tokens >= 1.0:
                self.buckets[tenant] = (tokens - 1.0, now)
                return 0.0
            self.buckets[tenant] = (tokens, now)
            return (1.0 - tokens) / self.rate

    def wait(self, tenant: str) -> float:
        """0 if a token is there (none is taken), else the seconds until one is."""
        now = time.monotonic()
        with self.lock:
            tokens, last = self.buckets.get(tenant, (float(self.burst), now))
            tokens = min(float(self.burst), tokens + (now - last) * self.rate)
            if len(self.buckets) > 100_000:  # forget the full buckets of addresses long gone
                self.buckets = {k: v for k, v in self.buckets.items()
                                if v[0] + (now - v[1]) * self.rate < self.burst}
            return 0.0 if tokens >= 1.0 else (1.0 - tokens) / self.rate


class StorageQuota:
    """Each tenant's stored bytes against ``storage_quota_mb``.  The store is asked at most every
    ``ttl`` seconds per tenant (the sum reads every row of the tenant's); what is accepted in between
    is added here, and a deletion forgets the tenant's figure."""

    def __init__(self, store: Store, quota_mb: float, ttl: float = 30.0):
        self.store, self.limit, self.ttl = store, int(quota_mb * 1_000_000), ttl
        self.known: dict[str, tuple[int, float]] = {}
        self.lock = threading.Lock()

    def check(self, tenant: str, adding: int) -> None:
        """Raise 507 if ``adding`` more bytes would take the tenant past its quota; else count them."""
        if self.limit <= 0:
            return
        now = time.monotonic()
        with self.lock:
            used, when = self.known.get(tenant, (0, -1e9))
        if now - when > self.ttl:
            used = self.store.tenant_bytes(tenant)
            with self.lock:
                self.known[tenant] = (used, now)
        if used + adding > self.limit:
            raise InsufficientStorage(
                f"this would store {adding / 1e6:.2f} MB more; your jobs hold {used / 1e6:.2f} MB of the "
                f"{self.limit / 1e6:g} MB a tenant may keep (storage_quota_mb): DELETE /jobs/{{id}} or "
                "/sweeps/{id} of finished ones to make room")
        with self.lock:
            old, when = self.known.get(tenant, (used, now))
            self.known[tenant] = (old + adding, when)

    def forget(self, tenant: str) -> None:
        with self.lock:
            self.known.pop(tenant, None)


@dataclass
class Runtime:
    settings: Settings
    store: Store
    executor: Executor
    keys: dict[str, str] = field(default_factory=dict)  # sha256 hex -> tenant
    limiter: RateLimiter | None = None
    checks: Checks | None = None
    key_failures: RateLimiter | None = None  # unknown keys, per client address
    watches: Any = None  # sse.Watches: the event pollers of the jobs that have open streams
    quota: StorageQuota | None = None
    stopping: threading.Event = field(default_factory=threading.Event)
    admin_keys: dict[str, str] = field(init=False)  # sha256 hex -> operator's name

    def __post_init__(self) -> None:
        self.admin_keys = self.settings.admin_key_table()
        if self.quota is None:
            self.quota = StorageQuota(self.store, self.settings.storage_quota_mb)
        if self.key_failures is None:
            self.key_failures = RateLimiter(self.settings.key_failure_rate, self.settings.key_failure_burst)


def runtime(request: HTTPConnection) -> Runtime:
    return request.app.state.runtime


bearer = HTTPBearer(auto_error=False, description="An API key: `Authorization: Bearer KEY`.")
api_key = APIKeyHeader(name="X-API-Key", auto_error=False, description="An API key: `X-API-Key: KEY`.")


_CHALLENGE = {"WWW-Authenticate": 'Bearer realm="costate"'}


def _presented(creds: HTTPAuthorizationCredentials | None, key: str | None, what: str) -> str:
    presented = creds.credentials if creds is not None else key
    if not presented:
        raise Unauthorized(f"{what} is required: 'Authorization: Bearer KEY' or 'X-API-Key: KEY'",
                           headers=dict(_CHALLENGE))
    return presented


def tenant(request: Request, creds: HTTPAuthorizationCredentials | None = Security(bearer),
           key: str | None = Security(api_key)) -> str:
    """The caller's tenant ('' when the service runs without keys)."""
    rt = runtime(request)
    if not rt.keys:
        return ""
    return _known(rt, request, _presented(creds, key, "an API key"), rt.keys)


def browser_tenant(conn: HTTPConnection) -> str:
    """The tenant of a browser's page or websocket, as :func:`tenant` decides it.  A browser cannot
    add headers to a page it navigates to or to a websocket, so the key may also come from the
    ``costate_key`` cookie (set by the job list at ``/`` when the service runs with keys;
    ``SameSite=Strict``)."""
    rt = runtime(conn)
    if not rt.keys:
        return ""
    auth = conn.headers.get("authorization", "")
    if auth[:7].lower() == "bearer ":
        presented = auth[7:].strip()
    else:
        presented = (conn.headers.get("x-api-key") or unquote(conn.cookies.get(KEY_COOKIE, ""))).strip()
    if not presented:
        raise Unauthorized("an API key is required: 'Authorization: Bearer KEY', 'X-API-Key: KEY', or the job list "
                           "at / (it keeps the key in a cookie for the viewer)", headers=dict(_CHALLENGE))
    return _known(rt, conn, presented, rt.keys)


def _known(rt: Runtime, conn: HTTPConnection, presented: str, table: dict[str, str],
           also: dict[str, str] | None = None) -> str:
    """The name of the presented key in ``table``.  Unknown keys are counted per client address
    (``key_failure_rate``/``key_failure_burst``): past the burst an address gets 429 for every key
    it presents, known or not, until its bucket refills, so keys cannot be guessed at speed."""
    address = conn.client.host if conn.client else "-"
    limiter = rt.key_failures
    if limiter is not None:
        wait = limiter.wait(address)
        if wait > 0:
            raise RateLimited(f"too many unknown API keys from this address; retry in {wait:.1f} s",
                              headers={"Retry-After": str(max(1, int(wait + 0.999)))})
    found = match_key(table, presented)
    if found is None:
        if also is not None and match_key(also, presented) is not None:  # a tenant's key: not a guess
            raise Forbidden("this route is for operators: it needs an admin key (COSTATE_ADMIN_KEYS), not a "
                            "tenant's API key")
        if limiter is not None:
            limiter.take(address)
        raise Unauthorized("unknown API key", headers=dict(_CHALLENGE))
    return found


def same_origin(conn: HTTPConnection) -> bool:
    """A websocket's Origin (if the client sent one) names the host it connects to: a page of another
    origin may not open one (viser itself checks no Origin, and a cookie would otherwise let any site
    open one)."""
    origin = conn.headers.get("origin")
    if not origin or origin == "null":
        return origin is None
    host = conn.headers.get("host", "")
    try:
        return urlsplit(origin).netloc.lower() == host.lower()
    except ValueError:
        return False


def admin(request: Request, creds: HTTPAuthorizationCredentials | None = Security(bearer),
          key: str | None = Security(api_key)) -> str:
    """The operator on an operators' route (/metrics): anyone when the service has no keys at all,
    else the name of an admin key (a tenant's key is refused with 403: it reaches only its jobs)."""
    rt = runtime(request)
    if rt.settings.metrics_open:
        return ""
    return _known(rt, request, _presented(creds, key, "an admin key"), rt.admin_keys, also=rt.keys)


def match_key(table: dict[str, str], presented: str) -> str | None:
    """The name of the presented key in ``table`` (sha256 hex -> name), or ``None``."""
    digest = hash_key(presented)
    found = None
    for stored, name in table.items():  # look at every key: the time taken says nothing
        if hmac.compare_digest(stored, digest):
            found = name
    return found


def rate_limit(rt: Runtime, who: str) -> None:
    if rt.limiter is None:
        return
    wait = rt.limiter.take(who)
    if wait > 0:
        raise RateLimited(f"more than {rt.settings.submit_rate:g} submissions a second "
                          f"(burst {rt.settings.submit_burst}); retry in {wait:.1f} s",
                          headers={"Retry-After": str(max(1, int(wait + 0.999)))})


# --------------------------------------------------------------- documented errors
_DESCRIPTIONS = {
    400: "The request is malformed (a body that is not valid JSON or YAML, or not valid HTTP).",
    401: "No API key, or an unknown one (only when the service runs with keys).",
    403: "The key is a tenant's and this route needs an admin key; or a POST from another site's Origin.",
    404: "No such resource (another tenant's job is not found either).",
    409: "The job is not in a state that allows this.",
    413: "The body or the spec is larger than the service accepts.",
    415: "The body is neither JSON nor, where a spec is sent (POST /jobs, /sweeps, /validate), YAML.",
    422: "The request is invalid; `errors` lists every problem with its JSON path.",
    429: "Too many submissions, or too many unknown keys from this address; see Retry-After.",
    500: "An unexpected error in the service.",
    503: "Not ready: the store or the workers are not usable.",
    507: "The tenant's stored jobs are at its storage quota; delete finished ones.",
}

_EXAMPLES: dict[int, dict[str, Any]] = {
    400: {"type": "urn:costate:error:malformed-body", "title": "Malformed body", "status": 400,
          "detail": "the body is not valid JSON: Expecting value at character 13",
          "errors": [{"path": "body", "message": "Expecting value at character 13"}]},
    401: {"type": "urn:costate:error:unauthorized", "title": "Unauthorized", "status": 401,
          "detail": "unknown API key"},
    403: {"type": "urn:costate:error:forbidden", "title": "Forbidden", "status": 403,
          "detail": "this route is for operators: it needs an admin key (COSTATE_ADMIN_KEYS), not a tenant's API key"},
    404: {"type": "urn:costate:error:not-found", "title": "Not found", "status": 404,
          "detail": "no job 0f3c8f0b2f6e4a7e9d1c3b5a79e8d6c4"},
    409: {"type": "urn:costate:error:conflict", "title": "Conflict", "status": 409,
          "detail": "the job has finished (succeeded)"},
    413: {"type": "urn:costate:error:too-large", "title": "Content too large", "status": 413,
          "detail": "the body has more than 4000000 bytes"},
    415: {"type": "urn:costate:error:media-type", "title": "Unsupported Media Type", "status": 415,
          "detail": "the body is 'application/x-www-form-urlencoded'; send application/json or application/yaml"},
    422: {"type": "urn:costate:error:invalid-spec", "title": "Invalid spec", "status": 422,
          "detail": "the request has 2 problems",
          "errors": [{"path": "spec.phases[0].dynamics.v", "message": "unknown name 'gg' (did you mean 'g'?)"},
                     {"path": "options.mesh.tolerance", "message": "Input should be greater than 0"}]},
    429: {"type": "urn:costate:error:rate-limited", "title": "Too many requests", "status": 429,
          "detail": "more than 10 submissions a second (burst 100); retry in 0.3 s"},
    507: {"type": "urn:costate:error:insufficient-storage", "title": "Insufficient storage", "status": 507,
          "detail": "this would store 1.00 MB more; your jobs hold 2047.50 MB of the 2048 MB a tenant may keep "
                    "(storage_quota_mb): DELETE /jobs/{id} or /sweeps/{id} of finished ones to make room"},
    500: {"type": "urn:costate:error:internal", "title": "Internal Server Error", "status": 500,
          "detail": "an unexpected error; the service's log has the details"},
    503: {"type": "urn:costate:error:unavailable", "title": "Service unavailable", "status": 503,
          "detail": "0 of 2 workers alive"},
}


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI ``responses`` entries for these error statuses (problem+json), plus 400, 401, 429 and 500
    (a malformed request or a foreign Host, a missing key, too many unknown keys and a bug can happen
    anywhere)."""
    out: dict[int | str, dict[str, Any]] = {}
    for code in sorted({*codes, 400, 401, 429, 500}):
        out[code] = {"description": _DESCRIPTIONS[code], "content": {"application/problem+json": {
            "schema": {"$ref": "#/components/schemas/Problem"}, "example": _EXAMPLES[code]}}}
    return out


def changing(*codes: int) -> dict[int | str, dict[str, Any]]:
    """:func:`errors` of a state-changing route: also 403 (another site's Origin) and 415 (not JSON)."""
    return errors(*codes, 403, 415)
