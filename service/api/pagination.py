"""Cursor pages of the listings (GET /jobs, GET /sweeps): an opaque cursor over the stored
sequence number, newest first, and the next page's link with the same filters."""

from __future__ import annotations

import base64
from typing import Any
from urllib.parse import urlencode

from fastapi import Request

from ..errors import InvalidRequest


def cursor(seq: int) -> str:
    """The cursor a client passes back as ``?cursor=`` to get the rows older than ``seq``."""
    return base64.urlsafe_b64encode(f"s{seq}".encode()).decode().rstrip("=")


def uncursor(text: str) -> int:
    """The sequence number in a cursor this service gave out (422 on ``query.cursor`` otherwise)."""
    try:
        raw = base64.urlsafe_b64decode(text + "=" * (-len(text) % 4)).decode()
        if not raw.startswith("s") or not raw[1:].isdigit():
            raise ValueError
        return int(raw[1:])
    except ValueError:
        raise InvalidRequest("invalid cursor", errors=[{"path": "query.cursor", "message": "not a cursor this "
                                                        "service gave out"}]) from None


def page(request: Request, path: str, items: list[dict[str, Any]], nxt: int | None) -> dict[str, Any]:
    """A listing's page: its items and, when there are older rows (``nxt``), the cursor and the URL
    of the next page (the request's own query, the cursor replaced)."""
    out: dict[str, Any] = {"items": items, "next_cursor": None, "next": None}
    if nxt is not None:
        out["next_cursor"] = cursor(nxt)
        query = [(k, v) for k, v in request.query_params.multi_items() if k != "cursor"]
        out["next"] = f"{path}?" + urlencode(query + [("cursor", out["next_cursor"])])
    return out
