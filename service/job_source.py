"""A job in the store, as a viewer reads it: the service's :class:`web.source.Source`.

A :class:`JobSource` follows one job of one tenant: its spec, its state and progress, and its
solution document - the latest mesh iteration's ("live") while the job runs (a closed loop's:
its flight so far, which ``step`` events bring now and then), the final one when it ends.
:meth:`JobSource.poll` is cheap when nothing happened (the job's events after the last one
seen, a short summary row); the document is read only when a ``mesh`` or a ``state`` event,
or a ``step`` event with ``live_solution``, says it changed.

A sweep's viewer is a viewer over one ``JobSource`` per member.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from problems import Solution, Spec, SpecError, validate

from .status import ACTIVE, QUEUED, RUNNING, TERMINAL
from .store import Store


@dataclass
class JobSource:
    store: Store
    job_id: str
    tenant: str
    label: str = ""
    job: dict[str, Any] | None = None    # the store's summary row
    spec: Spec | None = None
    solution: Solution | None = None
    body: str | None = None
    kind: str | None = None              # "live" or "final": which document is shown
    etag: str | None = None
    last_event: int = 0
    gone: bool = False
    mesh: dict[str, Any] | None = None   # the data of the last 'mesh' event (the live document's)
    steps: dict[int, dict[str, Any]] = field(default_factory=dict)  # a closed loop's step events so far
    problems: list[str] = field(default_factory=list)
    _no_final: bool = False

    # ------------------------------------------------------------ the job's row, as the protocol names it
    @property
    def status(self) -> str:
        return self.job["status"] if self.job else "gone"

    @property
    def queued(self) -> bool:
        return self.status == QUEUED

    @property
    def running(self) -> bool:
        return self.status == RUNNING

    @property
    def problem(self) -> str | None:
        return self.job["problem"] if self.job else None

    @property
    def parameters(self) -> dict[str, Any]:
        return (self.job or {}).get("parameters") or {}

    @property
    def progress(self) -> dict[str, Any]:
        return (self.job or {}).get("progress") or {}

    @property
    def closed_loop(self) -> dict[str, Any] | None:
        loop = (self.job or {}).get("closed_loop")
        return loop if isinstance(loop, dict) else None

    @property
    def error(self) -> str | None:
        err = (self.job or {}).get("error")
        return str(err.get("message", "")) if err else None

    @property
    def objective(self) -> float | None:
        return ((self.job or {}).get("result") or {}).get("objective")

    @property
    def done(self) -> bool:
        return self.gone or (self.job is not None and self.job["status"] in TERMINAL
                             and (self.kind == "final" or self._no_final))

    # ------------------------------------------------------------ reading the store
    def load(self) -> bool:
        job = self.store.get_job(self.job_id, self.tenant, with_spec=True)
        if job is None:
            self.gone = True
            return False
        spec_doc = job.pop("spec", None)
        self.job = job
        if not self.label:  # a closed loop's controller names it in an overlay of controllers
            loop = job.get("closed_loop")
            kind = (loop.get("controller") or {}).get("kind") if isinstance(loop, dict) else None
            self.label = f"{job['problem']}{f' {kind}' if kind else ''} {job['id'][:8]}"
        if isinstance(spec_doc, dict):
            try:
                self.spec = validate(spec_doc)
            except SpecError as err:  # an old job whose spec no longer validates: draw without hints
                self.problems.append(f"the job's spec does not validate here: {err}")
        self._note(self.store.events_after(job["seq"], 0, limit=100_000))
        return self._read_document()

    def poll(self) -> bool:
        if self.job is None or self.done:
            return False
        events = self.store.events_after(self.job["seq"], self.last_event)
        job = self.store.get_job(self.job_id, self.tenant)
        if job is None:
            self.gone = True
            return False
        self.job = job
        self._note(events)
        kinds = {e["kind"] for e in events}
        flight = any(e["kind"] == "step" and e["data"].get("live_solution") for e in events)
        if "mesh" in kinds or "state" in kinds or flight or self.body is None or (
                job["status"] in TERMINAL and self.kind != "final"):
            return self._read_document()
        return False

    def _note(self, events: list[dict[str, Any]]) -> None:
        if events:
            self.last_event = events[-1]["id"]
        for e in events:
            if e["kind"] == "mesh":
                self.mesh = e["data"]
            elif e["kind"] == "state" and e["data"].get("status") in ACTIVE:
                self.mesh = None  # a new attempt starts over
                self.steps = {}
            elif e["kind"] == "step" and isinstance(e["data"].get("step"), int):
                self.steps[e["data"]["step"]] = e["data"]  # a closed loop's step

    def _read_document(self) -> bool:
        assert self.job is not None
        seq = self.job["seq"]
        if self.job["status"] in TERMINAL:
            got, kind = self.store.get_document(seq, "final"), "final"
            if got is None:
                self._no_final = True
                return False
        else:
            got, kind = self.store.get_document(seq, "live"), "live"
            if got is None:
                # Between the job's end and this read the live document may have become the final one.
                got, kind = self.store.get_document(seq, "final"), "final"
        if got is None:
            return False
        body, etag = got
        if etag == self.etag and kind == self.kind:
            return False
        try:
            solution = Solution.model_validate_json(body)
        except Exception as err:  # noqa: BLE001 - show the job, say why there is no trajectory
            self.problems.append(f"the {kind} document does not parse: {err}")
            return False
        self.solution, self.body, self.kind, self.etag = solution, body, kind, etag
        return True
