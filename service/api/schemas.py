"""Request and response bodies of the API (they are the OpenAPI document's schemas)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StrictFloat, WithJsonSchema, model_validator

from problems.closed_loop import Case

from ..status import JobStatus

PROBLEM_NAME = r"^[a-z0-9][a-z0-9_-]{0,63}$"

#: A spec in a request: a mapping at runtime (problems.validate checks it and names every problem's
#: path and an expression's column, which pydantic's own 422 would not), the spec's JSON Schema
#: (GET /schema/spec.json, components/schemas/Spec) in the OpenAPI document.
SpecDocument = Annotated[dict[str, Any], WithJsonSchema({"allOf": [{"$ref": "#/components/schemas/Spec"}]})]


class ValidationReport(BaseModel):
    """POST /validate's answer: every problem of the request, each with its path; nothing solved."""

    model_config = ConfigDict(json_schema_extra={"examples": [
        {"valid": False, "problem": "my-problem", "issues": [
            {"path": "spec.phases[0].dynamics.v", "message": "unknown name 'gg' (did you mean 'g'?)"}]},
        {"valid": True, "problem": "brachistochrone", "issues": []}]})

    valid: bool
    problem: str | None = Field(None, description="The problem's name, when it could be read.")
    issues: list[ErrorItem] = Field(description="Every problem found (as POST /jobs would refuse it with 422), "
                                                "each with its JSON path into the request.")


class ErrorItem(BaseModel):
    path: str = Field(description="JSON path into the request (body paths start at the body's top level: "
                                  "'spec.phases[0].dynamics.v', 'options.mesh.tolerance', 'parameters.W'; "
                                  "query and header parameters as 'query.t', 'header.idempotency-key').")
    message: str


class Problem(BaseModel):
    """An error, as RFC 9457 problem details (media type application/problem+json)."""

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "type": "urn:costate:error:invalid-spec", "title": "Invalid spec", "status": 422,
        "detail": "the spec has 1 problem",
        "errors": [{"path": "spec.phases[0].dynamics.v", "message": "unknown name 'gg' (did you mean 'g'?)"}]}]})

    type: str = Field(description="A URN naming the kind of error, always `urn:costate:error:SLUG` "
                                  "(invalid-spec, invalid-request, malformed-body, media-type, not-found, ...).",
                      examples=["urn:costate:error:invalid-spec"])
    title: str
    status: int
    detail: str | None = None
    instance: str | None = None
    errors: list[ErrorItem] | None = Field(None, description="Every problem found, each with its JSON path.")


class JobRequest(BaseModel):
    """A library problem by name, a whole spec, or a closed-loop case; options and parameters on top."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"problem": "bunt", "parameters": {"W": 0.75}, "options": {"mesh.tolerance": 1e-7}, "priority": 0},
        {"problem": "brachistochrone"},
        {"case": "flight-level-gust", "closed_loop": {"duration": 5}},
    ]})

    problem: str | None = Field(None, pattern=PROBLEM_NAME, description="A name from GET /problems.")
    spec: SpecDocument | None = Field(None, description="A full problem spec (see docs/SPEC.md; its JSON Schema "
                                                        "is GET /schema/spec.json).")
    case: str | None = Field(None, pattern=PROBLEM_NAME, description=(
        "A closed-loop case from GET /closed-loop-cases: its problem, parameters, options and closed_loop, "
        "with this request's on top (closed_loop merged key by key)."))
    closed_loop: dict[str, Any] | None = Field(None, description=(
        "Run the problem as a closed loop (plant, controller, sampling period; see docs/SPEC.md, "
        "'Closed-loop jobs') instead of one open-loop solve."))
    parameters: dict[str, StrictFloat] = Field({}, description="Values for the problem's parameters.")
    options: dict[str, Any] = Field({}, description="Solver options, nested or as dotted keys "
                                                    "({'mesh': {'tolerance': 1e-7}} or {'mesh.tolerance': 1e-7}).")
    priority: int = Field(0, ge=-1000, le=1000, description="Higher runs first; equal priorities in order.")
    warm_start: str | None = Field(None, min_length=1, max_length=64, description=(
        "The id of an earlier job of yours that succeeded: its solution (mesh, NLP point and multipliers) "
        "starts this solve, so the same problem with other parameters re-solves in a few iterations. "
        "404 when you have no such job, 409 while it has no solution; not for closed-loop jobs."))

    @model_validator(mode="after")
    def _one_source(self) -> "JobRequest":
        if sum(x is not None for x in (self.problem, self.spec, self.case)) != 1:
            raise ValueError("give exactly one of 'problem' (a library name), 'spec' or 'case' (a closed-loop case)")
        return self


class Progress(BaseModel):
    model_config = ConfigDict(extra="allow")

    stage: str | None = None
    mesh_iteration: int | None = None
    mesh_max_iterations: int | None = None
    nlp_iteration: int | None = None
    objective: float | None = None
    infeasibility: float | None = None
    dual_infeasibility: float | None = None
    max_error: float | None = None
    points: int | None = None
    intervals: int | None = None
    step: int | None = Field(None, description="A closed loop's last step stored (from 0).")
    steps: int | None = Field(None, description="A closed loop's steps in all (as planned at that step).")


class JobResult(BaseModel):
    """The solution's summary. A job succeeds when the solver ends with a solution document whose
    status is optimal, acceptable, infeasible or limit; status 'failed' fails the job (the document
    stays readable)."""

    model_config = ConfigDict(extra="allow")

    status: str | None = Field(None, description="The solution's status: optimal, acceptable, infeasible, limit, "
                                                 "failed.")
    objective: float | None = None
    message: str | None = None
    seconds: float | None = Field(None, description="Wall time of the solve process.")


class JobError(BaseModel):
    model_config = ConfigDict(extra="allow")

    type: str = Field(description="cancelled, crash (the solve process died), wall_time, orphaned (its worker "
                                  "stopped too often), solver (the solver reported status 'failed'), or the "
                                  "exception type raised in the solve process.")
    message: str
    errors: list[ErrorItem] | None = None


class QueueStanding(BaseModel):
    """Where a queued job stands, and an estimate of when it starts and ends (null without one)."""

    position: int = Field(description="1: the next job a worker takes; the order is priority, then age, "
                                      "over every tenant's jobs (the workers are shared).")
    queued: int = Field(description="Jobs queued in all.")
    running: int = Field(description="Jobs running now.")
    workers: int = Field(description="The service's workers.")
    estimated_start_seconds: float | None = Field(
        description="About how long until it starts, from now: the runs to wait for, `workers` at a time, "
                    "each taking the median of recent runs.")
    estimated_finish_seconds: float | None = Field(
        description="About how long until it ends: its start plus the median run of its problem.")
    based_on: str = Field(description="What the estimate rests on, in words (or why there is none).")


class JobLinks(BaseModel):
    self: str
    spec: str
    solution: str
    live_solution: str
    events: str
    log: str
    cancel: str
    viewer: str
    delete: str | None = Field(None, description="DELETE it (the job and all it stored; a running job is "
                                                 "cancelled first).")
    sweep: str | None = Field(None, description="The sweep this job is a member of (GET /sweeps/{id}).")


class Job(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "id": "0f3c8f0b2f6e4a7e9d1c3b5a79e8d6c4", "problem": "bunt", "status": "running", "priority": 0,
        "parameters": {"W": 0.75}, "options": {"mesh": {"tolerance": 1e-7}},
        "created_at": "2026-12-12T09:00:00Z", "started_at": "2026-12-12T09:00:01Z", "finished_at": None,
        "updated_at": "2026-12-12T09:00:03Z", "attempts": 1, "cancel_requested": False,
        "progress": {"stage": "mesh 2", "mesh_iteration": 2, "nlp_iteration": 14, "objective": 4.02e5,
                     "infeasibility": 1e-9},
        "result": None, "error": None,
        "links": {"self": "/jobs/0f3c...", "spec": "/jobs/0f3c.../spec", "solution": "/jobs/0f3c.../solution",
                  "live_solution": "/jobs/0f3c.../solution?partial=true", "events": "/jobs/0f3c.../events",
                  "log": "/jobs/0f3c.../log", "cancel": "/jobs/0f3c.../cancel", "viewer": "/jobs/0f3c.../viewer/"}}]})

    id: str
    problem: str
    kind: Literal["solve", "closed-loop"] = Field(
        "solve", description="'closed-loop': the problem flown as a closed loop (its solution document has "
                             "the field 'closed_loop'); 'solve': one open-loop solve.")
    source: Literal["library", "spec", "sweep"] = Field(
        description="'sweep': the unit of work that solves a sweep's members in one process.")
    status: JobStatus
    priority: int
    parameters: dict[str, Any]
    options: dict[str, Any] = Field(description="The options the solver runs with: the spec's, with the "
                                                "request's on top.")
    closed_loop: dict[str, Any] | None = Field(None, description="A closed-loop job's loop, validated, with "
                                                                 "its defaults filled in.")
    warm_start: str | None = Field(None, description="The job whose solution started this one, if any.")
    created_at: datetime
    updated_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    attempts: int = Field(description="Runs started (a job re-queued after a worker stopped runs again).")
    cancel_requested: bool
    progress: Progress
    result: JobResult | None
    error: JobError | None
    queue: QueueStanding | None = Field(None, description="A queued job's place and estimate (GET /jobs/{id} "
                                                          "only; null in listings and once it runs).")
    links: JobLinks


class JobPage(BaseModel):
    items: list[Job]
    next_cursor: str | None = Field(None, description="Pass as ?cursor= for the next (older) page.")
    next: str | None = Field(None, description="URL of the next page.")


class ParameterInfo(BaseModel):
    default: float | str
    description: str = ""
    unit: str = ""
    lower: float | None = None
    upper: float | None = None
    choices: list[float] | None = None


class ReferenceInfo(BaseModel):
    model_config = ConfigDict(extra="allow")

    quantity: str
    value: float | list[float]
    tolerance: float | None = None
    relative: bool = False
    setting: str = ""
    source: str = ""


class ProblemSummary(BaseModel):
    model_config = ConfigDict(json_schema_extra={"examples": [{
        "name": "brachistochrone", "title": "Brachistochrone to (2, 2)", "description": "",
        "tags": ["minimum-time", "classic"], "phases": ["descent"],
        "parameters": {"xf": {"default": 2.0, "unit": "m", "description": "final x (right)", "lower": 0.01}},
        "references": [{"quantity": "objective", "value": 0.8243387, "tolerance": 1e-7}],
        "link": "/problems/brachistochrone"}]})

    name: str
    title: str
    description: str
    source: str = ""
    tags: list[str]
    phases: list[str]
    parameters: dict[str, ParameterInfo]
    references: list[ReferenceInfo]
    link: str


class ProblemDetail(ProblemSummary):
    spec: SpecDocument = Field(description="The problem's full spec, as JSON.")


class ClosedLoopCase(Case):
    """A closed-loop case of the library: POST /jobs with {"case": name} runs it."""

    name: str


class Health(BaseModel):
    status: Literal["ok"] = "ok"


class Readiness(BaseModel):
    status: Literal["ready", "not ready"]
    store: str
    workers: str
    schema_revision: str | None = None


class Samples(BaseModel):
    """Dense output: states and controls at the requested times, from the collocation polynomials."""

    time: list[float]
    phase: list[str]
    states: dict[str, list[float | None]]
    controls: dict[str, list[float | None]]


class SweepRequest(BaseModel):
    """A job's base (library problem or spec, parameters, options) and a grid of parameter values."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [
        {"problem": "bunt", "grid": {"W": [0, 0.25, 0.5, 0.75, 1]},
         "outputs": ["objective", "bunt.duration", "bunt.tf", "max(bunt.h)"]}]})

    problem: str | None = Field(None, pattern=PROBLEM_NAME, description="A name from GET /problems.")
    spec: SpecDocument | None = Field(None, description="A full problem spec (see docs/SPEC.md; its JSON Schema "
                                                        "is GET /schema/spec.json).")
    parameters: dict[str, StrictFloat] = Field({}, description="Values of the parameters the grid does not set.")
    options: dict[str, Any] = Field({}, description="Solver options of every member (as for a job).")
    priority: int = Field(0, ge=-1000, le=1000)
    grid: dict[str, Any] = Field(description="Parameter name -> list of values.")
    mode: Literal["factorial", "zip"] = Field("factorial", description="factorial: every combination; zip: "
                                                                       "the lists side by side (equal lengths).")
    outputs: list[Any] | None = Field(None, description="Summary columns: 'objective', 'PHASE.t0', 'PHASE.tf', "
                                                        "'PHASE.duration', 'max(PHASE.EXPR)', 'min(PHASE.EXPR)' "
                                                        "(EXPR of the phase's states, controls, expressions). "
                                                        "Default: objective and each phase's duration and tf.")

    @model_validator(mode="after")
    def _one_source(self) -> "SweepRequest":
        if (self.problem is None) == (self.spec is None):
            raise ValueError("give exactly one of 'problem' (a library name) or 'spec'")
        return self


class SweepLinks(BaseModel):
    self: str
    csv: str = Field(description="The summary table as CSV.")
    events: str
    cancel: str
    unit: str = Field(description="The sweep's unit of work, a job.")
    viewer: str


class SweepItem(BaseModel):
    """A sweep in a listing: its state (its unit of work's) and its members' counts by state."""

    id: str
    problem: str
    status: JobStatus
    mode: Literal["factorial", "zip"]
    grid: dict[str, list[float]]
    outputs: list[str]
    parameters: dict[str, Any] = Field(description="The values of the parameters the grid does not set.")
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    cancel_requested: bool
    progress: dict[str, Any]
    result: dict[str, Any] | None
    error: dict[str, Any] | None
    counts: dict[str, int] = Field(description="Members by state.")
    unit: str = Field(description="The job id of the sweep's unit of work.")
    links: SweepLinks


class SweepMember(BaseModel):
    """One grid point of a sweep: a job of its own."""

    index: int = Field(description="Its place in the grid (from 0).")
    id: str = Field(description="Its job's id (GET /jobs/{id}, its solution, its viewer).")
    status: JobStatus
    parameters: dict[str, float | None] = Field(description="The swept parameters' values at this point.")
    result: JobResult | None
    error: dict[str, Any] | None = Field(description="Why it did not succeed (as a job's `error`; a member "
                                                     "settled with its sweep may have only a `message`).")
    links: JobLinks


class SweepSummary(BaseModel):
    """The summary table: one row per member (member, job, status, swept parameters, outputs)."""

    model_config = ConfigDict(json_schema_extra={"examples": [{
        "columns": ["member", "job", "status", "W", "objective", "bunt.tf"],
        "rows": [[0, "0f3c...", "succeeded", 0.0, 401234.5, 151.2]]}]})

    columns: list[str]
    rows: list[list[Any]] = Field(description="Values in the order of `columns`; null where a member has none.")


class Sweep(SweepItem):
    """A sweep with its members (and, from GET /sweeps/{id}, the summary table)."""

    members: list[SweepMember]
    summary: SweepSummary | None = Field(None, description="GET /sweeps/{id} only.")


class SweepPage(BaseModel):
    items: list[SweepItem]
    next_cursor: str | None = Field(None, description="Pass as ?cursor= for the next (older) page.")
    next: str | None = Field(None, description="URL of the next page.")
