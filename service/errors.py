"""Errors of the service's logic, each with its HTTP status and RFC 9457 fields.

Plain modules raise these; the API turns them into ``application/problem+json``.
"""

from __future__ import annotations

from typing import Any, Iterable

#: The one scheme of every error's ``type`` (RFC 9457): ``urn:costate:error:SLUG``.
URN = "urn:costate:error:"


def error_type(slug: str) -> str:
    return URN + slug


#: The slug of an HTTP error that no :class:`ServiceError` raised (an unknown route, a method the
#: route does not take, a body that does not parse): by status, so that every error has a type of
#: the one scheme and none is ``about:blank``.
STATUS_SLUGS = {400: "bad-request", 401: "unauthorized", 403: "forbidden", 404: "not-found",
                405: "method-not-allowed", 406: "not-acceptable", 409: "conflict", 413: "too-large",
                415: "media-type", 422: "invalid-request", 429: "rate-limited", 500: "internal",
                502: "unavailable", 503: "unavailable", 507: "insufficient-storage"}


def status_type(status: int) -> str:
    return error_type(STATUS_SLUGS.get(status, "bad-request" if status < 500 else "internal"))


class ServiceError(Exception):
    status = 400
    slug = "bad-request"
    title = "Bad request"

    def __init__(self, detail: str, *, errors: Iterable[dict[str, str]] | None = None,
                 headers: dict[str, str] | None = None, title: str | None = None):
        super().__init__(detail)
        self.detail = detail
        self.errors = list(errors) if errors is not None else None
        self.headers = headers or {}
        if title:
            self.title = title

    def __reduce__(self) -> tuple[Any, ...]:
        # Checks run in other processes (service.checks): an error crosses back whole.
        title = self.__dict__.get("title")
        return (_rebuild, (type(self), self.detail, self.errors, self.headers, title))

    @property
    def type(self) -> str:
        return error_type(self.slug)

    def body(self, instance: str | None = None) -> dict[str, Any]:
        out: dict[str, Any] = {"type": self.type, "title": self.title, "status": self.status, "detail": self.detail}
        if instance:
            out["instance"] = instance
        if self.errors is not None:
            out["errors"] = self.errors
        return out


class InvalidRequest(ServiceError):
    status, slug, title = 422, "invalid-request", "Invalid request"


class InvalidSpec(InvalidRequest):
    slug, title = "invalid-spec", "Invalid spec"


class MalformedBody(ServiceError):
    """The body does not parse as its media type says (broken JSON or YAML)."""

    status, slug, title = 400, "malformed-body", "Malformed body"


class UnsupportedMediaType(ServiceError):
    status, slug, title = 415, "media-type", "Unsupported Media Type"


class NotFound(ServiceError):
    status, slug, title = 404, "not-found", "Not found"


class Conflict(ServiceError):
    status, slug, title = 409, "conflict", "Conflict"


class TooLarge(ServiceError):
    status, slug, title = 413, "too-large", "Content too large"


class InsufficientStorage(ServiceError):
    status, slug, title = 507, "insufficient-storage", "Insufficient storage"


class RateLimited(ServiceError):
    status, slug, title = 429, "rate-limited", "Too many requests"


class Unauthorized(ServiceError):
    status, slug, title = 401, "unauthorized", "Unauthorized"


class Forbidden(ServiceError):
    status, slug, title = 403, "forbidden", "Forbidden"


class Unavailable(ServiceError):
    status, slug, title = 503, "unavailable", "Service unavailable"


class BadGateway(ServiceError):
    status, slug, title = 502, "unavailable", "Bad gateway"


def _rebuild(cls: type[ServiceError], detail: str, errors: Any, headers: Any, title: str | None) -> ServiceError:
    return cls(detail, errors=errors, headers=headers, title=title)
