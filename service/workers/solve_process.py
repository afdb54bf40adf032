"""One solve in its own OS process.

Such a process is forked by the worker's fork server (:mod:`service.workers.zygote`,
which has Python and the libraries loaded already), or started afresh as
``python -m service.workers.solve_process --progress-fd N``.  Either way it exists
before its job; the worker then writes the job as one JSON line on stdin:
``{"spec": {...}, "parameters": {...}, "options": {...}, "closed_loop": {...} | null}`` (options
are solver options only; a ``closed_loop`` makes it a closed-loop job), with ``"warm_start": {...}``
(the solution document of the job that starts this one) when there is one, or ``"sweep": {...}``
for a sweep's unit of work.  Messages go back as JSON lines on the progress file descriptor:

* ``{"kind": "ready"}`` once the imports are done;
* the solver's progress events (``stage``, ``nlp``, ``mesh``, and a closed loop's ``step``) as
  they come;
* finally ``{"kind": "result", "solution": {...}}`` or ``{"kind": "error", ...}``.

stdout and stderr (IPOPT's output among them) go to the job's log file, with a line of this
process's own for each stage and mesh iteration and for the outcome (:func:`log_line`), so the log
says what happened even at IPOPT's ``print_level`` 0 (the default, which prints nothing).  The
address-space limit is set before the job is read.  The spec is
validated again here with :func:`problems.validate`; nothing a client sent is
ever evaluated as code or unpickled.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import threading
import time
import traceback
from typing import Any

from problems import Solution, SpecError, validate
from problems.closed_loop import validate_closed_loop

from ..jsonsafe import finite
from .sweep_process import run_sweep


class Channel:
    def __init__(self, fd: int):
        self.out = os.fdopen(fd, "w", encoding="utf-8", buffering=1)

    def send(self, message: dict[str, Any]) -> None:
        self.out.write(json.dumps(finite(message), separators=(",", ":"), allow_nan=False, default=str) + "\n")
        self.out.flush()

    def send_raw(self, line: str) -> None:
        self.out.write(line + "\n")
        self.out.flush()


def limit_memory(megabytes: int) -> None:
    if megabytes > 0:
        limit = megabytes * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    try:
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    except (ValueError, OSError):
        pass


def watch_parent(interval: float = 0.5) -> None:
    """End this process when its worker is gone (a crash of the service must not leave solves running)."""
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(interval)
            if os.getppid() != parent:
                os._exit(70)

    threading.Thread(target=watch, name="watch-parent", daemon=True).start()


def preload() -> None:
    """Load the solver (done while the worker waits for a job).  It is imported here and where a
    job needs it, not with this module: its absence (or a broken CasADi) is then reported per job."""
    try:
        import solvers  # noqa: F401
        from solvers.plugins import load_plugins

        load_plugins()  # (a forked solve under its memory limit may not be able to map them later)
    except Exception:
        pass


WARM_UP = {"name": "warm-up", "phases": [{
    "name": "p", "time": {"t0": 0, "tf": 1}, "states": {"x": {"initial": 0, "final": 1}}, "controls": {"u": {}},
    "dynamics": {"x": "u"}, "integrals": {"energy": "u^2"}, "mesh": {"intervals": 2, "points": 3}}],
    "objective": {"minimize": "p.energy"}, "options": {"mesh": {"max_iterations": 0}}}


def warm_up() -> None:
    """One tiny solve in the fork server, then its model dropped: what every first solve of a
    process pays once (IPOPT's and MUMPS's libraries loaded, CasADi's plugins and first-call
    set-up) is then paid before any job, and every fork inherits it done."""
    try:
        from problems import validate
        from solvers import cache, solve

        solve(validate(WARM_UP))
        cache.clear()
        for k in cache.stats:
            cache.stats[k] = 0
    except Exception:
        pass


def built(channel: Channel) -> None:
    """Tell the worker what this solve built (for its fork server to build again, when it shares
    built NLPs) and write what it found built to the log."""
    try:
        from solvers import cache, search
    except Exception:
        return
    s = cache.stats
    log(f"built models and NLPs: {s['models_built']} models and {s['transcriptions_built']} NLPs built "
        f"here, {s['models_reused']} models and {s['transcriptions_reused']} NLPs found built")
    new = s["models_built"] + s["transcriptions_built"] > 0
    # (and the default parameters' solutions it solved: a later job continues from them)
    channel.send({"kind": "built", "stats": dict(s),
                  "recipes": (cache.recipes() if new else []) + search.default_solution_recipes()})


def serve_one(channel: Channel, memory_mb: int) -> int:
    """Announce readiness, read one job from stdin, solve it, send the outcome; the exit status."""
    channel.send({"kind": "ready", "pid": os.getpid()})
    line = sys.stdin.readline()
    if not line.strip():
        return 0  # the worker stopped before giving a job
    try:
        job = json.loads(line)
        solution = run(job, channel)
    except MemoryError:
        log(f"out of memory (limit {memory_mb} MiB)")
        channel.send({"kind": "error", "type": "MemoryError",
                      "message": f"the solve ran out of memory (limit {memory_mb} MiB)"})
        return 3
    except Exception as err:
        message: dict[str, Any] = {"kind": "error", "type": type(err).__name__, "message": str(err) or repr(err)}
        if isinstance(err, SpecError):
            message["errors"] = [i.as_dict() for i in err.issues]
        else:
            message["traceback"] = traceback.format_exc(limit=20)
            traceback.print_exc()
        channel.send(message)
        return 2
    status, objective, note = (getattr(solution, k, None) for k in ("status", "objective", "message"))
    log(f"done: {status}" + (f", objective {objective:.10g}" if isinstance(objective, (int, float)) else "")
        + (f": {note}" if note else ""))
    built(channel)
    channel.send_raw('{"kind":"result","solution":' + solution.model_dump_json() + "}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--progress-fd", type=int, required=True)
    ap.add_argument("--memory-mb", type=int, default=0)
    args = ap.parse_args(argv)
    limit_memory(args.memory_mb)
    watch_parent()
    channel = Channel(args.progress_fd)
    preload()
    return serve_one(channel, args.memory_mb)


def log(text: str) -> None:
    print(f"[costate] {text}", flush=True)


def log_line(event: dict[str, Any]) -> str | None:
    """The log's line for a progress event (stages and mesh iterations; the NLP's iterations are
    IPOPT's to print, and a closed loop's steps too many)."""
    kind = event.get("kind")
    if kind == "stage":
        return f"stage: {event.get('stage')}"
    if kind != "mesh":
        return None
    parts = [f"mesh {event.get('mesh_iteration')}: {event.get('intervals')} intervals, {event.get('points')} points",
             f"NLP {event.get('status')}"]
    if isinstance(event.get("objective"), (int, float)):
        parts.append(f"objective {event['objective']:.10g}")
    if isinstance(event.get("max_error"), (int, float)):
        parts.append(f"max relative error {event['max_error']:.3g}")
    return ", ".join(parts)


def run(job: dict[str, Any], channel: Channel):
    options = job.get("options") or {}
    level = (options.get("nlp") or {}).get("print_level", 0) if isinstance(options, dict) else 0
    log(f"solving {(job.get('spec') or {}).get('name', '?')}"
        + (f" (a sweep of {len(job['sweep'].get('points') or [])} members)" if "sweep" in job else "")
        + f"; IPOPT prints at options.nlp.print_level = {level}" + (" (nothing; 5 for its iterations)" if not level else ""))
    if job.get("scope"):  # models built for another scope (tenant) in the fork server are not ours
        from solvers import cache

        cache.set_scope(str(job["scope"]))
    if "sweep" in job:  # a sweep's members, by continuation in this one process
        return run_sweep(job, channel)
    spec = validate(job["spec"])
    options = job.get("options") or None
    parameters = job.get("parameters") or None

    def progress(event: dict[str, Any]) -> None:
        line = log_line(event)
        if line is not None:
            log(line)
        try:
            channel.send(event)
        except BrokenPipeError:
            os._exit(70)  # the worker is gone: nobody wants this result

    if job.get("closed_loop") is not None:
        from solvers.closed_loop import run_closed_loop  # loaded by preload(); see there

        return run_closed_loop(spec, validate_closed_loop(job["closed_loop"], spec), parameters=parameters,
                               options=options, progress=progress)
    from solvers import solve  # loaded by preload(); see there

    warm = Solution.model_validate(job["warm_start"]) if job.get("warm_start") is not None else None
    return solve(spec, parameters=parameters, options=options, progress=progress, warm_start=warm)


def _exit(code: int) -> None:
    """Leave without the interpreter's teardown (unloading CasADi, NumPy and SciPy takes ~0.4 s)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


if __name__ == "__main__":
    _exit(main())
