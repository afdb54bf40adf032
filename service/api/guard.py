"""What a browser on another site must not make the service do (issue 19, item 9).

* **Host**: a request (or websocket) whose ``Host`` is not a trusted name is refused with 400, so a
  DNS-rebinding page (``attacker.example`` resolving to 127.0.0.1) cannot talk to a service on
  loopback.  ``trusted_hosts`` (``Settings.trusted_host_names``) defaults to the loopback names when the
  service binds loopback, and to any name otherwise (then API keys guard it).
* **State-changing requests** (POST, PUT, PATCH, DELETE) are refused when they carry an ``Origin`` that is
  not the service's own (nor one of ``allowed_origins``): 403; and when they carry a body that is not
  JSON (nor, where a spec is sent, YAML: :mod:`service.api.media`): 415.  A cross-site HTML form can send only form data or text, with its page's Origin, and
  ``fetch`` from another page sends that Origin too; the CLI and the Python client send JSON and no
  Origin, and the job list at ``/`` is same-origin.
"""

from __future__ import annotations

from urllib.parse import urlsplit

from starlette.types import ASGIApp, Receive, Scope, Send

from .media import accepted, accepted_types, media_type
from .responses import problem_response

STATE_CHANGING = {"POST", "PUT", "PATCH", "DELETE"}


def host_name(host: str) -> str:
    """``Host`` without its port, lowercase (``[::1]:8000`` -> ``[::1]``)."""
    host = host.strip().lower()
    if host.startswith("["):
        end = host.find("]")
        return host[:end + 1] if end > 0 else host
    return host.rsplit(":", 1)[0] if host.count(":") == 1 else host


def trusted(name: str, patterns: list[str]) -> bool:
    for p in patterns:
        p = p.lower()
        if p == "*" or p == name or (p.startswith("*.") and name.endswith(p[1:])):
            return True
    return False


class RequestGuard:
    def __init__(self, app: ASGIApp, trusted_hosts: list[str], allowed_origins: list[str]):
        self.app, self.hosts = app, trusted_hosts
        self.origins = {o.rstrip("/").lower() for o in allowed_origins}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1"): v.decode("latin-1") for k, v in scope.get("headers") or []}
        host = headers.get("host", "")
        refusal = None
        if not trusted(host_name(host), self.hosts):
            refusal = problem_response(400, "Bad Request", f"the Host header '{host[:100]}' is not one this service "
                                       "answers to (trusted_hosts)", type_="urn:costate:error:untrusted-host")
        elif scope["type"] == "http" and scope["method"] in STATE_CHANGING:
            origin = headers.get("origin")
            if origin is not None and not self._same_origin(origin, host):
                refusal = problem_response(403, "Forbidden", f"a {scope['method']} from the origin '{origin[:100]}' "
                                           "is refused: another site may not change anything here "
                                           "(allowed_origins)", type_="urn:costate:error:cross-origin")
            else:
                kind = media_type(headers.get("content-type", ""))
                if not accepted(scope["path"], kind):
                    refusal = problem_response(415, "Unsupported Media Type", f"the body is '{kind[:100]}'; "
                                               f"send {accepted_types(scope['path'])}",
                                               type_="urn:costate:error:media-type")
        if refusal is None:
            await self.app(scope, receive, send)
        elif scope["type"] == "websocket":
            await send({"type": "websocket.close", "code": 1008})  # before accept: HTTP 403
        else:
            await refusal(scope, receive, send)

    def _same_origin(self, origin: str, host: str) -> bool:
        if origin.rstrip("/").lower() in self.origins:
            return True
        if origin == "null":
            return False
        try:
            return urlsplit(origin).netloc.lower() == host.strip().lower()
        except ValueError:
            return False
