"""A worker process: claims queued jobs and runs each in its own solve process.

The worker watches its solve process and is the only writer of that job while
it holds the lease: it forwards progress events (NLP iterations and a closed
loop's steps throttled; a mesh's document, or a step's flight so far, kept as
the job's live document), renews the lease, copies the solver log into the
store, honours cancel requests (SIGTERM, then SIGKILL after a grace period),
enforces the wall-time limit and turns a crash into a failed job with its
cause.  A stopping worker (service shutdown, or its parent gone) ends its solve
and re-queues the job.  One job's run is a :class:`JobRun`.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import signal
import socket
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..store import Store
from .solve_child import LogUnavailable, SolveChild, Zygote, signal_name
from .sweep_relay import SweepRelay

log = logging.getLogger("costate.worker")

# A solve log that cannot be created (its directory read-only or gone) may be a passing
# condition: the worker retries this long before it fails jobs for it.
LOG_GRACE_SECONDS = 5.0

PROGRESS_FIELDS = ("stage", "mesh_max_iterations", "mesh_iteration", "nlp_iteration", "objective", "infeasibility",
                   "dual_infeasibility", "max_error", "points", "intervals", "step", "steps")


class Throttled:
    """The latest of a stream of frequent events (NLP iterations; a closed loop's steps, ~3 ms
    apart under a linear MPC), let through at most ``per_second`` times a second: an event is
    held until the gap has passed, and a newer one replaces it.  A document that came with a
    replaced event rides on the next one let through, so a live document is never dropped."""

    def __init__(self, per_second: float):
        self.gap = 1.0 / per_second
        self.last = 0.0
        self.pending: dict[str, Any] | None = None
        self.document: str | None = None

    def offer(self, event: dict[str, Any], document: str | None = None) -> None:
        self.pending = event
        if document is not None:
            self.document = document

    def due(self, now: float, gap: float = 0.0) -> bool:
        return self.pending is not None and now - self.last >= max(self.gap, gap)

    def take(self, now: float) -> tuple[dict[str, Any], str | None]:
        assert self.pending is not None
        event, document = self.pending, self.document
        if document is not None:
            event["live_solution"] = True
        self.pending, self.document, self.last = None, None, now
        return event, document


@dataclass(frozen=True)
class WorkerConfig:
    """What a worker process needs from the settings (picklable, sent to spawned processes)."""

    database_url: str
    log_dir: str
    lease_seconds: float = 30.0
    heartbeat_seconds: float = 5.0
    poll_seconds: float = 1.0
    control_seconds: float = 0.25
    kill_margin: float = 10.0
    job_wall_time: float = 600.0
    job_memory_mb: int = 4096
    solve_processes: int = 1  # a job's processes at once: the worker's share of the cores
    term_grace: float = 1.0
    shutdown_grace: float = 0.0
    nlp_events_per_second: float = 5.0
    step_events_per_second: float = 4.0
    max_log_bytes: int = 5_000_000
    fork_server: bool = True
    shared_nlps: bool = True
    shared_nlp_max: int = 8
    shared_nlp_memory_mb: int = 1024
    live_document_seconds: float = 0.25
    unfollowed_document_seconds: float = 5.0
    relay_unlistened: bool = False

    @classmethod
    def from_settings(cls, s: Any) -> "WorkerConfig":
        return cls(database_url=s.database_url, log_dir=str(s.log_dir), lease_seconds=s.lease_seconds,
                   heartbeat_seconds=s.heartbeat_seconds, poll_seconds=s.poll_seconds, kill_margin=s.kill_margin,
                   job_wall_time=s.job_wall_time, job_memory_mb=s.job_memory_mb,
                   solve_processes=s.solve_process_share(), term_grace=s.term_grace,
                   shutdown_grace=s.shutdown_grace, nlp_events_per_second=s.nlp_events_per_second,
                   max_log_bytes=s.max_log_bytes, fork_server=s.fork_server, shared_nlps=s.shared_nlps,
                   shared_nlp_max=s.shared_nlp_max, shared_nlp_memory_mb=s.shared_nlp_memory_mb,
                   live_document_seconds=s.live_document_seconds,
                   unfollowed_document_seconds=s.unfollowed_document_seconds, relay_unlistened=s.relay_unlistened)


class Worker:
    def __init__(self, cfg: WorkerConfig, index: int, wake: Any = None, stop: Any = None, primed: Any = None):
        self.cfg = cfg
        self.primed = primed
        self.index = index
        self.wake = wake
        self.stop_event = stop
        self.store = Store(cfg.database_url)
        self.owner = f"{socket.gethostname()}/{os.getpid()}/{index}"
        self.parent = os.getppid()
        self.spawned = 0
        self.stopping_since: float | None = None
        self.terminated = False  # SIGTERM to this worker alone
        self.zygote: Zygote | None = None
        self.recipes_pending: list[dict[str, Any]] = []  # what jobs built, for the fork server once idle
        self.stale = False  # the idle solve process was forked before the fork server's latest build
        self.swapping = False  # ... and is being replaced
        self.log_trouble_since: float | None = None  # when solve logs began to fail, if they do

    # ----------------------------------------------------------- lifecycle
    def stopping(self) -> bool:
        if self.terminated:
            return True
        if self.stop_event is not None and self.stop_event.is_set():
            return True
        return os.getppid() != self.parent  # the service died: do not run on as an orphan

    def new_child(self) -> SolveChild:
        self.spawned += 1
        path = Path(self.cfg.log_dir) / f"worker-{os.getpid()}-{self.spawned}.log"
        if self.cfg.fork_server:
            if self.zygote is not None and not self.zygote.alive():
                log.error("the fork server died (%s); starting another", self.zygote.proc.returncode)
                self.zygote.close()
                self.zygote = None
            if self.zygote is not None and self.zygote.rss_mb > self.cfg.shared_nlp_memory_mb:
                log.info("the fork server holds %.0f MiB (%d structures built); starting a fresh one",
                         self.zygote.rss_mb, self.zygote.held)
                self.zygote.close()
                self.zygote = None
            if self.zygote is None:
                self.zygote = Zygote(self.cfg)
                if not self.zygote.wait_ready():
                    log.error("the fork server did not get ready; solves start as fresh interpreters")
                    self.zygote.close()
                    self.zygote = None
        try:
            return SolveChild(self.cfg, path, self.zygote)
        except RuntimeError:
            log.exception("fork failed; starting a fresh interpreter")
            return SolveChild(self.cfg, path, None)

    def run(self) -> None:
        child: SolveChild | None = None
        try:
            while not self.stopping():
                if child is None or child.proc.poll() is not None:
                    if child is not None:
                        log.warning("idle solve process %d exited (%s): %s", child.pid, child.proc.returncode,
                                    child.log_tail(500))
                        child.close()
                        time.sleep(1.0)
                    try:
                        child = self.new_child()
                        self.log_trouble_since = None
                        if self.primed is not None:
                            self.primed[self.index] = 1
                        if self.swapping:
                            self.swapping = False
                            held = (self.zygote.held, self.zygote.rss_mb) if self.zygote is not None else (0, 0.0)
                            log.info("solve processes now fork with %d structures built (the fork server holds "
                                     "%.0f MiB)", *held)
                    except LogUnavailable as err:
                        child = None
                        self.log_unavailable(str(err))
                        continue
                elif self.stale and (self.zygote is None or not self.zygote.alive() or not self.zygote.learning):
                    # The fork server has built what the last jobs built: the idle solve process, forked
                    # before that, makes way for one that inherits it (forked above, next time round).
                    child.close()
                    child = None
                    self.stale = False
                    self.swapping = True
                    continue
                try:
                    job = self.store.claim(self.owner, self.cfg.lease_seconds)
                except Exception:
                    log.exception("claim failed")
                    time.sleep(self.cfg.poll_seconds)
                    continue
                if job is None:
                    self.learn()
                    self.idle()
                    continue
                current, child = child, None
                self.run_job(job, current)
        finally:
            if child is not None:
                child.close()
            if self.zygote is not None:
                self.zygote.close()
            self.store.close()

    def log_unavailable(self, why: str) -> None:
        """No solve can start (its log cannot be created).  For ``LOG_GRACE_SECONDS`` the worker
        only retries; after that the next queued job fails with this cause rather than wait on a
        worker that cannot run it.  A pause before each retry."""
        now = time.monotonic()
        if self.log_trouble_since is None:
            self.log_trouble_since = now
        log.error("%s", why)
        if now - self.log_trouble_since >= LOG_GRACE_SECONDS:
            try:
                job = self.store.claim(self.owner, self.cfg.lease_seconds)
                if job is not None:
                    self.store.finish(job["seq"], self.owner, "failed", error={"type": "log", "message": why})
            except Exception:
                log.exception("claim failed")
        time.sleep(self.cfg.poll_seconds)

    def learn(self) -> None:
        """With nothing queued: hand the fork server what the last jobs built (it builds it while this
        worker waits for jobs; one that comes meanwhile runs on the solve process already forked)."""
        if not self.recipes_pending:
            return
        recipes, self.recipes_pending = self.recipes_pending, []
        if self.zygote is None or not self.zygote.alive():
            return
        try:
            self.zygote.learn(recipes)
            self.stale = True
        except OSError:
            log.exception("could not hand the fork server what the last jobs built")

    def idle(self) -> None:
        # While the fork server builds, look often: the idle solve process is replaced when it is done.
        wait = min(self.cfg.poll_seconds, 0.05) if self.stale else self.cfg.poll_seconds
        if self.wake is not None:
            if self.wake.wait(wait):
                self.wake.clear()
        else:
            time.sleep(wait)

    # ------------------------------------------------------------ one job
    def run_job(self, job: dict[str, Any], child: SolveChild) -> None:
        run = JobRun(self, job, child)
        run.run()
        if run.recipes and self.cfg.shared_nlps and self.zygote is not None:
            self.recipes_pending = (self.recipes_pending + run.recipes)[-2 * self.cfg.shared_nlp_max:]


def scope_of(job: dict[str, Any]) -> str:
    """The scope of the models a job's solve builds and finds built (:func:`solvers.cache.set_scope`):
    its tenant's, hashed (a fork server holds several tenants' models; none serves another's)."""
    return hashlib.sha256(str(job.get("tenant", "")).encode()).hexdigest()[:24]


Outcome = tuple[str, "dict[str, Any] | None", "dict[str, Any] | None", "str | None"]


class JobRun:
    """One job on one solve process, in four parts: :meth:`payload` (what the solve process is
    given), :meth:`dispatch` (each of its messages: progress forwarded to the store, throttled,
    or its outcome kept), :meth:`supervise` (the loop: messages, the lease, cancel requests, the
    wall time, a shutdown) and :meth:`settle` (the job's end, written to the store)."""

    def __init__(self, worker: Worker, job: dict[str, Any], child: SolveChild):
        self.worker, self.job, self.child = worker, job, child
        self.store, self.cfg = worker.store, worker.cfg
        self.seq, self.attempt = job["seq"], job["attempts"]
        options = job["options"] or {}
        self.options = options
        self.wall = min(float((options.get("limits") or {}).get("wall_time", self.cfg.job_wall_time)),
                        self.cfg.job_wall_time)
        self.started = time.monotonic()
        # The wall time counts from when the solve process is ready (its imports done), so a cold
        # start does not eat a short limit; a process that never gets ready is ended after a minute.
        self.deadline = self.started + 60.0 + self.wall + self.cfg.kill_margin
        self.progress: dict[str, Any] = {}
        self.throttled = {"nlp": Throttled(self.cfg.nlp_events_per_second),
                          "step": Throttled(self.cfg.step_events_per_second)}
        # Live documents and every throttled event go to the store only while someone follows the job.
        self.listened = self.cfg.relay_unlistened
        self.live_last = -1e9  # when the last live document was relayed
        self.live_pending: dict[str, Any] | None = None  # a newer one (not yet serialized), held until its turn
        self.relayed = {"messages": 0, "bytes": 0, "documents": 0, "document_bytes": 0}
        self.outcome: Outcome | None = None
        self.recipes: list[dict[str, Any]] = []  # what the solve built (for the fork server to keep)
        self.lost = False
        # A sweep's members, solved by this one process: their messages go to the member jobs.
        self.relay = SweepRelay(self.store, worker.owner, job, self.cfg.nlp_events_per_second, self.progress,
                                listened=lambda: self.listened, counts=self.relayed,
                                live_gaps=(self.cfg.live_document_seconds, self.cfg.unfollowed_document_seconds)) \
            if job.get("source") == "sweep" else None
        self.followed = [self.seq] + ([m["seq"] for m in self.relay.members] if self.relay is not None else [])

    def run(self) -> None:
        job_id = self.job["id"]
        final_log = Path(self.cfg.log_dir) / f"{job_id}-{self.attempt}.log"
        try:
            os.replace(self.child.log_path, final_log)
            self.child.log_path = final_log
        except OSError:
            pass
        try:
            self.child.send_job(self.payload())
        except (BrokenPipeError, OSError):
            pass  # the child died before the job: reported below from its exit status
        self.store.heartbeat(self.seq, self.worker.owner, self.cfg.lease_seconds, solve_pid=self.child.pid)
        self.check_listened()
        reason = self.supervise()
        if reason is not None:
            self.child.terminate()
        else:
            self.child.proc.wait()
        self.flush(time.monotonic())
        r = self.relayed
        relayed = (f"costate worker: relayed to the store {r['messages']} progress messages ({r['bytes']} bytes) "
                   f"and {r['documents']} live documents ({r['document_bytes']} bytes)\n")
        try:
            self.store.append_log(self.seq, self.attempt, self.child.new_log_text() + relayed)
        except Exception:
            log.exception("could not store the log of job %s", job_id)
        self.settle(reason)
        if self.relay is not None and reason != "lost":
            try:
                self.relay.finish()
            except Exception:
                log.exception("could not settle the members of sweep job %s", job_id)
        self.child.close(remove_log=True)

    # ------------------------------------------------------------ payload
    def payload(self) -> dict[str, Any]:
        """The job line: ``{"spec", "parameters", "options", "closed_loop"}``, with a sweep's
        members (``"sweep"``) or the solution that warm-starts it (``"warm_start"``)."""
        job = self.job
        payload: dict[str, Any] = {"spec": job["spec"], "parameters": job["parameters"], "options": self.options,
                                   "closed_loop": job.get("closed_loop"), "scope": scope_of(job)}
        if self.relay is not None:
            payload["sweep"] = self.relay.payload()
        if job.get("warm_start"):
            warm = self.store.warm_start_document(job)
            if warm is None:  # checked when the job was made; documents are not deleted, but be safe
                log.warning("job %s: the solution of job %s is gone; solving cold", job["id"], job["warm_start"])
            else:
                payload["warm_start"] = json.loads(warm)
        return payload

    # ------------------------------------------------------------ dispatch
    def forward(self, kind: str, event: dict[str, Any], document: str | None = None) -> None:
        self.progress.update({k: event[k] for k in PROGRESS_FIELDS if k in event and event[k] is not None})
        self.relayed["messages"] += 1
        self.relayed["bytes"] += len(json.dumps(event, default=str))
        if document is not None:
            self.relayed["documents"] += 1
            self.relayed["document_bytes"] += len(document)
            if kind == "mesh":
                self.live_last, self.live_pending = time.monotonic(), None
        if not self.store.record_progress(self.seq, self.worker.owner, kind, event, self.progress, document):
            self.lost = True

    def check_listened(self) -> None:
        if not self.cfg.relay_unlistened:
            try:
                self.listened = self.store.listened(self.followed)
            except Exception:
                log.exception("could not read whether job %s is followed", self.job["id"])

    def live_gap(self) -> float:
        """Seconds between live documents: short while someone follows the job, long otherwise
        (the first one always goes at once, so that a reader finds one)."""
        return self.cfg.live_document_seconds if self.listened else self.cfg.unfollowed_document_seconds

    def relay_live(self, now: float) -> None:
        """The held live document (the latest only), when its turn has come."""
        if self.live_pending is not None and now - self.live_last >= self.live_gap() and not self.lost:
            document = json.dumps(self.live_pending, separators=(",", ":"))
            self.live_pending = None
            self.relayed["documents"] += 1
            self.relayed["document_bytes"] += len(document)
            self.live_last = now
            if not self.store.put_live(self.seq, self.worker.owner, document):
                self.lost = True

    def flush(self, now: float) -> None:
        """Forward what the throttles hold (before an event that must follow them, and at the end)."""
        for kind, t in self.throttled.items():
            if t.pending is not None and not self.lost:
                self.forward(kind, *t.take(now))

    def dispatch(self, msg: dict[str, Any]) -> None:
        """One message of the solve process."""
        if self.relay is not None and self.relay.handle(msg):
            return
        kind = msg.get("kind")
        if kind == "ready":
            self.deadline = max(self.started, time.monotonic()) + self.wall + self.cfg.kill_margin
        elif kind in self.throttled:
            doc = None
            if isinstance(msg.get("solution"), dict):  # a closed loop's flight so far
                doc = json.dumps(msg.pop("solution"), separators=(",", ":"))
            self.throttled[kind].offer(msg, doc)
        elif kind in ("stage", "mesh"):
            self.flush(time.monotonic())
            doc = None
            if kind == "mesh" and isinstance(msg.get("solution"), dict):
                solution = msg.pop("solution")
                if time.monotonic() - self.live_last >= self.live_gap():
                    doc = json.dumps(solution, separators=(",", ":"))
                    msg["live_solution"] = True
                else:  # its turn comes later, unless a newer one replaces it first
                    self.live_pending = solution
            self.forward(kind, msg, doc)
        elif kind == "built":
            if isinstance(msg.get("recipes"), list):
                self.recipes = msg["recipes"]
        elif kind == "result":
            self.outcome = self._result(msg.get("solution") or {})
        elif kind == "error":
            err = {k: v for k, v in msg.items() if k != "kind"}
            err.setdefault("type", "error")
            self.outcome = ("failed", None, err, None)

    def _result(self, sol: dict[str, Any]) -> Outcome:
        result = {k: sol.get(k) for k in ("status", "objective", "message")}
        document = json.dumps(sol, separators=(",", ":"))
        if sol.get("status") != "failed":
            return "succeeded", result, None, document
        # The solver gave up (an exception inside it, say): the job failed, and its document with
        # the diagnostics stays readable.
        err = {"type": "solver", "message": sol.get("message") or "the solver failed"}
        if self.cfg.job_memory_mb and "bad_alloc" in json.dumps(sol.get("diagnostics", [])):
            err["message"] += f" (out of memory? the limit is {self.cfg.job_memory_mb} MiB)"
        return "failed", result, err, document

    # ------------------------------------------------------------ supervision
    def supervise(self) -> str | None:
        """Until the solve process ends (``None``) or must be ended: ``"lost"`` (the job was taken
        from this worker), ``"cancel"``, ``"timeout"`` or ``"shutdown"``."""
        child, cfg, owner = self.child, self.cfg, self.worker.owner
        last_beat = last_control = time.monotonic()
        while True:
            for msg in child.messages(0.1):
                self.dispatch(msg)
            now = time.monotonic()
            slow = 0.0 if self.listened else 1.0  # events nobody follows: at most one a second
            for kind, t in self.throttled.items():
                if t.due(now, slow) and not self.lost:
                    self.forward(kind, *t.take(now))
            self.relay_live(now)
            if self.lost:
                return "lost"
            if child.eof and child.proc.poll() is not None:
                return None
            if child.eof:
                try:
                    child.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    child.terminate()
                return None
            if now - last_control >= cfg.control_seconds:
                last_control = now
                self.check_listened()
                owned, cancel = self.store.control(self.seq, owner)
                if not owned:
                    return "lost"
                if cancel:
                    return "cancel"
            if now >= self.deadline:
                return "timeout"
            if self.worker.stopping():
                if self.worker.stopping_since is None:
                    self.worker.stopping_since = now
                if now - self.worker.stopping_since >= cfg.shutdown_grace:
                    return "shutdown"
            if now - last_beat >= cfg.heartbeat_seconds:
                last_beat = now
                if not self.store.heartbeat(self.seq, owner, cfg.lease_seconds):
                    return "lost"
                self.store.append_log(self.seq, self.attempt, child.new_log_text())

    # ------------------------------------------------------------ settling
    def settle(self, reason: str | None) -> None:
        """The job's end in the store, by why the run ended and what the solve process said."""
        store, seq, owner, progress = self.store, self.seq, self.worker.owner, self.progress
        seconds = round(time.monotonic() - self.started, 3)
        if reason == "lost":
            log.warning("job %s was taken from this worker; its result is dropped", self.job["id"])
        elif reason == "cancel":
            store.finish(seq, owner, "cancelled", progress=progress,
                         error={"type": "cancelled", "message": "cancelled by request while running"})
        elif reason == "shutdown":
            store.requeue(seq, owner, "re-queued: the service was shut down")
        elif reason == "timeout":
            store.finish(seq, owner, "failed", progress=progress, error={
                "type": "wall_time", "message": f"exceeded the wall-time limit of {self.wall:g} s "
                                                f"(ended after {seconds:g} s)"})
        elif self.outcome is not None:
            status, result, err, document = self.outcome
            if result is not None:
                result["seconds"] = seconds
            store.finish(seq, owner, status, result=result, error=err, document=document, progress=progress)
        else:
            store.finish(seq, owner, "failed", error=self._crash(), progress=progress)

    def _crash(self) -> dict[str, Any]:
        """The error of a solve process that ended without a result."""
        rc, cfg = self.child.proc.returncode, self.cfg
        if rc is not None and rc < 0:
            message = f"solve process killed by signal {-rc} ({signal_name(-rc)})"
            if -rc == signal.SIGKILL and cfg.job_memory_mb:
                message += "; killed from outside, or by the system for memory"
        else:
            message = f"solve process exited with status {rc} without a result"
        tail = self.child.log_tail()
        if tail and cfg.job_memory_mb and ("MemoryError" in tail or "bad_alloc" in tail
                                           or "Cannot allocate memory" in tail):
            message += f" (memory limit {cfg.job_memory_mb} MiB)"
        err: dict[str, Any] = {"type": "crash", "message": message, "exit_status": rc}
        if tail:
            err["log_tail"] = tail
        return err


def worker_main(cfg: WorkerConfig, index: int, wake: Any = None, stop: Any = None, log_level: str = "info",
                primed: Any = None) -> None:
    """Entry point of a worker process (multiprocessing, spawn start method); ``primed[index]`` is set
    once its first solve process waits for a job (the pool's readiness)."""
    logging.basicConfig(level=log_level.upper(), format=f"%(asctime)s worker-{index} %(levelname)s %(message)s")
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group; the service stops us
    worker = Worker(cfg, index, wake, stop, primed)

    def _term(_sig, _frame):
        worker.terminated = True
    signal.signal(signal.SIGTERM, _term)
    worker.run()
