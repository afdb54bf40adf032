"""The client's reading of a job's Server-Sent Events (httpx-sse), from the bytes a server sends:
keep-alive comments and events before the first id are skipped, data that is not JSON is kept as text,
the stream ends at the final state, and a refused stream is an ApiError."""

from __future__ import annotations

import httpx
import pytest

from service.client import ApiError, Client

STREAM = (b": keep-alive\n\n"
          b"event: note\ndata: before any id: skipped\n\n"
          b"id: 1\nevent: state\ndata: {\"kind\": \"state\", \"status\": \"running\"}\n\n"
          b"event: note\ndata: {\"text\": \"no id: the last one (SSE's rule)\"}\n\n"
          b"id: 2\nevent: mesh\ndata: {\"mesh_iteration\": 0,\ndata: \"objective\": 1.5}\n\n"
          b"id: 3\nevent: log\ndata: not json\n\n"
          b"id: 4\nevent: state\ndata: {\"status\": \"succeeded\"}\n\n"
          b"id: 5\nevent: state\ndata: {\"status\": \"never read\"}\n\n")


def _client(handler) -> Client:
    return Client("http://costate.test", transport=httpx.MockTransport(handler))


def test_events_from_the_bytes_of_a_stream():
    seen = []

    def handler(request: httpx.Request) -> httpx.Response:
        seen.append(request.headers.get("last-event-id"))
        return httpx.Response(200, headers={"content-type": "text/event-stream"}, content=STREAM)

    with _client(handler) as c:
        events = list(c.events("j1", last_event_id=0))
    assert [(e.id, e.kind) for e in events] == [(1, "state"), (1, "note"), (2, "mesh"), (3, "log"), (4, "state")]
    assert events[2].data == {"mesh_iteration": 0, "objective": 1.5}  # two data lines, one JSON text
    assert events[3].data == {"text": "not json"}
    assert events[-1].final and seen == ["0"]


def test_a_refused_stream_is_an_api_error():
    def handler(request: httpx.Request) -> httpx.Response:
        return httpx.Response(404, json={"title": "Not Found", "status": 404, "detail": "no job j1"})

    with _client(handler) as c, pytest.raises(ApiError) as err:
        list(c.events("j1", reconnect=False))
    assert err.value.status == 404 and "no job j1" in err.value.describe()
