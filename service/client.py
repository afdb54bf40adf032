"""A small typed client of the costate API, over httpx (a job's Server-Sent Events parsed by httpx-sse).

    from service.client import Client

    with Client("http://127.0.0.1:8000") as c:
        job = c.submit("bunt", parameters={"W": 0.75}, options={"mesh.tolerance": 1e-7})
        job = c.wait(job.id, on_event=print)
        solution = c.solution(job.id)          # a problems.Solution
        table = c.solution(job.id, format="csv")

Errors come back as :class:`ApiError` carrying the RFC 9457 problem details.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Iterator, Literal, Mapping, Sequence

import httpx
from httpx_sse import ServerSentEvent, connect_sse

from problems import Solution

from .api.schemas import ClosedLoopCase, Job, JobPage, ProblemDetail, ProblemSummary, SweepPage
from .status import TERMINAL


class ApiError(Exception):
    """A response with an error status; ``problem`` holds the problem+json body."""

    def __init__(self, status: int, problem: Mapping[str, Any]):
        self.status = status
        self.problem = dict(problem)
        super().__init__(self.describe())

    @property
    def errors(self) -> list[dict[str, str]]:
        return list(self.problem.get("errors") or [])

    def describe(self) -> str:
        head = f"{self.status} {self.problem.get('title', '')}: {self.problem.get('detail', '')}".rstrip(": ")
        lines = [head] + [f"  {e.get('path') or '(document)'}: {e.get('message')}" for e in self.errors]
        return "\n".join(lines)


@dataclass
class Event:
    """One Server-Sent Event of a job."""

    id: int
    kind: str
    data: dict[str, Any] = field(default_factory=dict)

    @property
    def final(self) -> bool:
        return self.kind == "state" and self.data.get("status") in TERMINAL


class Client:
    def __init__(self, base_url: str = "http://127.0.0.1:8000", *, api_key: str | None = None,
                 timeout: float = 30.0, transport: httpx.BaseTransport | None = None):
        headers = {"User-Agent": "costate-client"}
        if api_key:
            headers["Authorization"] = f"Bearer {api_key}"
        self.http = httpx.Client(base_url=base_url.rstrip("/"), headers=headers, timeout=timeout,
                                 transport=transport)

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        self.http.close()

    # ------------------------------------------------------------ plumbing
    def _check(self, r: httpx.Response) -> httpx.Response:
        if r.status_code >= 400:
            try:
                body = r.json()
                if not isinstance(body, dict):
                    raise ValueError
            except ValueError:
                body = {"title": r.reason_phrase, "status": r.status_code, "detail": r.text[:500]}
            raise ApiError(r.status_code, body)
        return r

    def _get(self, path: str, **kw: Any) -> httpx.Response:
        return self._check(self.http.get(path, **kw))

    # ------------------------------------------------------------ problems
    def problems(self) -> list[ProblemSummary]:
        return [ProblemSummary.model_validate(p) for p in self._get("/problems").json()]

    def problem(self, name: str) -> ProblemDetail:
        return ProblemDetail.model_validate(self._get(f"/problems/{name}").json())

    def closed_loop_cases(self) -> list[ClosedLoopCase]:
        return [ClosedLoopCase.model_validate(c) for c in self._get("/closed-loop-cases").json()]

    # ---------------------------------------------------------------- jobs
    def submit(self, problem: str | Mapping[str, Any] | None = None, *, case: str | None = None,
               closed_loop: Mapping[str, Any] | None = None, parameters: Mapping[str, float] | None = None,
               options: Mapping[str, Any] | None = None, priority: int = 0,
               idempotency_key: str | None = None, warm_start: str | None = None) -> Job:
        """``problem`` is a library name or a spec (a dict); or ``case``, a closed-loop case's name.
        ``closed_loop`` makes it a closed-loop job (on a case: merged onto the case's loop);
        ``warm_start`` names an earlier job whose solution starts this one."""
        if (problem is None) == (case is None):
            raise ValueError("give a problem (a library name or a spec) or a closed-loop case")
        body: dict[str, Any] = ({"case": case} if case is not None else {"problem": problem}
                                if isinstance(problem, str) else {"spec": dict(problem)})
        if closed_loop is not None:
            body["closed_loop"] = dict(closed_loop)
        if parameters:
            body["parameters"] = dict(parameters)
        if options:
            body["options"] = dict(options)
        if priority:
            body["priority"] = priority
        if warm_start is not None:
            body["warm_start"] = warm_start
        headers = {"Idempotency-Key": idempotency_key} if idempotency_key else None
        return Job.model_validate(self._check(self.http.post("/jobs", json=body, headers=headers)).json())

    def get(self, job_id: str) -> Job:
        return Job.model_validate(self._get(f"/jobs/{job_id}").json())

    def list(self, *, status: Sequence[str] | None = None, problem: str | None = None, limit: int = 50,
             cursor: str | None = None) -> JobPage:
        """A page of jobs, newest first; pass the page's ``next_cursor`` as ``cursor`` for the next one."""
        return JobPage.model_validate(self._get("/jobs", params=_listing(status, problem, limit, cursor)).json())

    def cancel(self, job_id: str) -> Job:
        return Job.model_validate(self._check(self.http.post(f"/jobs/{job_id}/cancel")).json())

    def log(self, job_id: str, offset: int = 0) -> str:
        return self._get(f"/jobs/{job_id}/log", params={"offset": offset}).text

    def solution(self, job_id: str, *, format: Literal["json", "csv"] = "json", t: str | Sequence[float] | None = None,
                 phase: str | None = None, partial: bool = False, layout: Literal["table", "blocks"] = "table") -> Any:
        """A :class:`problems.Solution`; with ``t`` the samples as a dict; with ``format="csv"`` text (one
        table with a phase column, or with ``layout="blocks"`` a table per phase)."""
        r = self._solution(job_id, format, t, phase, partial, layout)
        if format == "csv":
            return r.text
        if t is not None:
            return r.json()
        return Solution.model_validate_json(r.content)

    def solution_text(self, job_id: str, *, format: Literal["json", "csv"] = "json", t: str | None = None,
                      phase: str | None = None, partial: bool = False,
                      layout: Literal["table", "blocks"] = "table") -> str:
        """The solution (or its samples) as the service sent it: JSON or CSV text."""
        return self._solution(job_id, format, t, phase, partial, layout).text

    def _solution(self, job_id: str, format: str, t: str | Sequence[float] | None, phase: str | None,
                  partial: bool, layout: str = "table") -> httpx.Response:
        params: dict[str, Any] = {"format": format}
        if format == "csv" and layout != "table":
            params["layout"] = layout
        if t is not None:
            params["t"] = t if isinstance(t, str) else ",".join(repr(float(x)) for x in t)
        if phase:
            params["phase"] = phase
        if partial:
            params["partial"] = "true"
        return self._get(f"/jobs/{job_id}/solution", params=params)

    # --------------------------------------------------------------- events
    def events(self, job_id: str, *, last_event_id: int | None = None, reconnect: bool = True) -> Iterator[Event]:
        """The job's events until its final state; reconnects (resuming by id) if the stream drops."""
        last = last_event_id
        while True:
            headers = {"Accept": "text/event-stream"}
            if last is not None:
                headers["Last-Event-ID"] = str(last)
            try:
                with connect_sse(self.http, "GET", f"/jobs/{job_id}/events", headers=headers,
                                 timeout=httpx.Timeout(self.http.timeout.connect, read=None)) as source:
                    if source.response.status_code >= 400:
                        source.response.read()
                        self._check(source.response)
                    for ev in _events(source.iter_sse()):
                        last = ev.id
                        yield ev
                        if ev.final:
                            return
                # The stream ended without a final event (server shutting down): look again.
            except (httpx.TransportError, httpx.RemoteProtocolError):
                if not reconnect:
                    raise
            if not reconnect:
                return
            time.sleep(1.0)
            job = self._try_get(job_id)
            if job is not None and job.status in TERMINAL and last is None:
                return

    def _try_get(self, job_id: str) -> Job | None:
        try:
            return self.get(job_id)
        except (httpx.TransportError, ApiError):
            return None

    def wait(self, job_id: str, *, timeout: float | None = None,
             on_event: Callable[[Event], None] | None = None) -> Job:
        """Follow the job's events until it finishes; returns the final job."""
        deadline = None if timeout is None else time.monotonic() + timeout
        for ev in self.events(job_id):
            if on_event is not None:
                on_event(ev)
            if ev.final:
                break
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"job {job_id} still {self.get(job_id).status} after {timeout} s")
        return self.get(job_id)


    # -------------------------------------------------------------- sweeps
    def submit_sweep(self, problem: str | Mapping[str, Any], grid: Mapping[str, Sequence[float]], *,
                     mode: Literal["factorial", "zip"] = "factorial", outputs: Sequence[str] | None = None,
                     parameters: Mapping[str, float] | None = None, options: Mapping[str, Any] | None = None,
                     priority: int = 0) -> dict[str, Any]:
        """A sweep over ``grid`` (parameter -> values); the sweep resource (a dict)."""
        body: dict[str, Any] = {"problem": problem} if isinstance(problem, str) else {"spec": dict(problem)}
        body.update(grid={k: list(v) for k, v in grid.items()}, mode=mode)
        if outputs:
            body["outputs"] = list(outputs)
        if parameters:
            body["parameters"] = dict(parameters)
        if options:
            body["options"] = dict(options)
        if priority:
            body["priority"] = priority
        return self._check(self.http.post("/sweeps", json=body)).json()

    def list_sweeps(self, *, status: Sequence[str] | None = None, problem: str | None = None, limit: int = 50,
                    cursor: str | None = None) -> SweepPage:
        """A page of sweeps, newest first, each with its members' ``counts`` by state (not the members:
        :meth:`sweep` has them); pass the page's ``next_cursor`` as ``cursor`` for the next one."""
        return SweepPage.model_validate(self._get("/sweeps", params=_listing(status, problem, limit, cursor)).json())

    def sweep(self, sweep_id: str) -> dict[str, Any]:
        """The sweep: members, their states, and ``summary`` (columns and rows)."""
        return self._get(f"/sweeps/{sweep_id}").json()

    def sweep_csv(self, sweep_id: str) -> str:
        return self._get(f"/sweeps/{sweep_id}", params={"format": "csv"}).text

    def cancel_sweep(self, sweep_id: str) -> dict[str, Any]:
        return self._check(self.http.post(f"/sweeps/{sweep_id}/cancel")).json()

    def wait_sweep(self, sweep_id: str, *, timeout: float | None = None, poll: float = 0.5,
                   on_change: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
        """Poll the sweep until it ends; ``on_change`` sees it whenever a member's state changes."""
        deadline = None if timeout is None else time.monotonic() + timeout
        seen = None
        while True:
            sweep = self.sweep(sweep_id)
            states = [m["status"] for m in sweep["members"]]
            if on_change is not None and states != seen:
                on_change(sweep)
            seen = states
            if sweep["status"] in TERMINAL:
                return sweep
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"sweep {sweep_id} still {sweep['status']} after {timeout} s")
            time.sleep(poll)


def _listing(status: Sequence[str] | None, problem: str | None, limit: int,
             cursor: str | None) -> list[tuple[str, Any]]:
    """The query of a listing (GET /jobs, GET /sweeps): ``status`` repeated, the others once."""
    params: list[tuple[str, Any]] = [("limit", limit)]
    params += [("status", s) for s in status or []]
    if problem:
        params.append(("problem", problem))
    if cursor:
        params.append(("cursor", cursor))
    return params


def _events(messages: Iterable[ServerSentEvent]) -> Iterator[Event]:
    """httpx-sse's messages as a job's events: those with data and an id (an event without an id
    line has the stream's last one, SSE's rule; a keep-alive comment has no data), the data parsed
    as JSON (kept as ``{"text": ...}`` when it is not)."""
    for sse in messages:
        if not sse.data or not sse.id.isdigit():
            continue
        try:
            payload = sse.json()
        except ValueError:
            payload = {"text": sse.data}
        yield Event(int(sse.id), sse.event, payload if isinstance(payload, dict) else {"value": payload})
