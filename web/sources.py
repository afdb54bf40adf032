"""Where a viewer's solutions come from: jobs in the store, read through its public methods.

A :class:`JobSource` follows one job: its spec (for the view hints, bounds and labels), its
status and progress, and its solution document - the latest mesh iteration's ("live") while
the job runs (a closed loop's: its flight so far, which ``step`` events bring now and then),
the final one when it ends.  :meth:`JobSource.poll` is cheap when nothing happened (the job's
events after the last one seen, a short summary row); the document is read only when a
``mesh`` or a ``state`` event, or a ``step`` event with ``live_solution``, says it changed.

A sweep (its own issue) is a list of jobs: its viewer is a :class:`~web.viewer.Viewer` over
one ``JobSource`` per member.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

from problems import Solution, Spec

log = logging.getLogger("costate.web")

TERMINAL = ("succeeded", "failed", "cancelled")


def md(text: str) -> str:
    """Text for viser's markdown (which renders raw HTML): no tags, no markdown syntax."""
    import html
    import re

    return re.sub(r"([\\`*_{}\[\]()#+!|~])", r"\\\1", html.escape(text, quote=False))


@dataclass
class JobSource:
    store: Any
    job_id: str
    tenant: str
    label: str = ""
    job: dict[str, Any] | None = None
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

    @property
    def status(self) -> str:
        return self.job["status"] if self.job else "gone"

    @property
    def final(self) -> bool:
        return self.job is not None and self.job["status"] in TERMINAL and self.kind == "final"

    @property
    def done(self) -> bool:
        """Nothing more will change: the job ended and its last document (if any) is shown."""
        return self.gone or (self.job is not None and self.job["status"] in TERMINAL
                             and (self.kind == "final" or self._no_final))

    _no_final: bool = False

    def load(self) -> bool:
        """First read: the job with its spec, and its document if there is one."""
        job = self.store.get_job(self.job_id, self.tenant, with_spec=True)
        if job is None:
            self.gone = True
            return False
        spec_doc = job.pop("spec", None)
        self.job = job
        if not self.label:
            self.label = f"{job['problem']} {job['id'][:8]}"
        if isinstance(spec_doc, dict):
            from problems import SpecError, validate

            try:
                self.spec = validate(spec_doc)
            except SpecError as err:  # an old job whose spec no longer validates: draw without hints
                self.problems.append(f"the job's spec does not validate here: {err}")
        events = self.store.events_after(job["seq"], 0, limit=100_000)
        self._note(events)
        return self._read_document()

    def poll(self) -> bool:
        """Catch up with the store; ``True`` when a new document was loaded."""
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
            elif e["kind"] == "state" and e["data"].get("status") in ("queued", "running"):
                self.mesh = None  # a new attempt starts over
                self.steps = {}
            elif e["kind"] == "step" and isinstance(e["data"].get("step"), int):
                self.steps[e["data"]["step"]] = e["data"]  # a closed loop's step

    def _read_document(self) -> bool:
        assert self.job is not None
        seq = self.job["seq"]
        got, kind = None, None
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

    @property
    def closed_loop(self) -> dict[str, Any] | None:
        """A closed-loop job's loop (``None`` for a plain solve)."""
        loop = (self.job or {}).get("closed_loop")
        return loop if isinstance(loop, dict) else None

    # ------------------------------------------------------------ for display
    def progress_text(self) -> str:
        """One line: status; while running the stage, NLP iteration and the mesh iteration shown."""
        if self.gone or self.job is None:
            return "the job is gone"
        job = self.job
        st = job["status"]
        bits = [f"**{st}**"]
        prog = job.get("progress") or {}
        sol = self.solution
        if st == "queued":
            return bits[0] + " (waiting for a worker)"
        if st == "running" and self.closed_loop is not None and self.steps:
            last = self.steps[max(self.steps)]
            at = f" at t = {last['t']:.6g}" if isinstance(last.get("t"), (int, float)) else ""
            bits.append(f"step {last['step'] + 1} of {last['steps']}{at}")
            if last.get("status"):
                bits.append(f"last re-solve {md(str(last['status']))}")
            if self.solution is not None and (self.solution.model_extra or {}).get("closed_loop") is not None:
                bits.append("shown: the flight so far")
            elif self.body is not None:
                bits.append("shown: the open-loop plan (the flight so far comes with the next steps)")
            return " · ".join(bits)
        if st == "running":
            if prog.get("stage"):
                bits.append(md(str(prog["stage"])))
            if prog.get("nlp_iteration") is not None:
                bits.append(f"NLP iteration {prog['nlp_iteration']}")
            m = self.mesh if self.kind == "live" else None
            if m is not None:
                total = prog.get("mesh_max_iterations")
                shown = f"shown: mesh iteration {m.get('mesh_iteration')}" + (f" of {total}" if total else "")
                if m.get("max_error") is not None:
                    shown += f", max error {m['max_error']:.2e}"
                if m.get("points") is not None:
                    shown += f", {m['points']} points"
                bits.append(shown)
                if m.get("objective") is not None:
                    bits.append(f"J = {m['objective']:.8g}")
            else:
                bits.append("no mesh iteration finished yet")
            return " · ".join(bits)
        if sol is not None and sol.mesh_history:
            last = sol.mesh_history[-1]
            err = f", max error {last.max_error:.2e}" if last.max_error is not None else ""
            bits.append(f"{len(sol.mesh_history)} mesh iterations{err}")
        objective = sol.objective if sol is not None else (job.get("result") or {}).get("objective")
        if objective is not None:
            bits.append(f"J = {objective:.8g}")
        if self.kind == "live":
            bits.append("shown: its last mesh iteration")
        if job.get("error"):
            bits.append(md(str(job["error"].get("message", ""))[:300]))
        return " · ".join(bits)
