"""The Dask executor: solves run on a Dask distributed cluster instead of the local pool.

``--executor dask://HOST:PORT`` (``COSTATE_EXECUTOR``) points the service at a running
``dask scheduler``; ``dask worker`` processes on any number of machines give the capacity.

How a job travels (the store stays the source of truth):

* API side (:class:`DaskExecutor`, a thread in the service): claims a queued job from the store
  (as the local workers do), submits one Dask task for it, renews the lease while the task waits,
  and sets the job's ``distributed.Event`` when a cancel is requested or the service stops.
* Dask side (:func:`run_job_task`, on a worker): runs the solve in a child OS process exactly as a
  local worker does (:meth:`service.workers.worker.Worker.run_job`: a subprocess speaking JSON
  lines), writing progress, log and result straight into the store (the task gets the database
  URL, so on several machines that is PostgreSQL).  A thread waits on the Event; when it is set
  the task ends its child (SIGTERM, then SIGKILL): Dask's own cancel does not stop a running task.
  The child is a subprocess: Dask workers are daemonic and cannot have multiprocessing children.
* Worker death: the solve process dies with its worker (it watches its parent), and the scheduler
  runs the task again elsewhere.  That second run finds the job's ``solve_pid`` already set for
  this attempt, so it puts the job back in the queue (counted as an attempt; after
  ``max_attempts`` runs the job fails), and the API side claims it afresh.  When the cluster
  gives up on the task (``KilledWorker``) or the task raises, the API side does the same.
* No solve log (the worker's log directory cannot be written): the task queues the job again
  likewise; after ``max_attempts`` the job fails with error type ``log``, as on the local pool.
"""

from __future__ import annotations

import logging
import os
import socket
import tempfile
import threading
import time
import uuid
from dataclasses import dataclass, replace
from typing import Any

from ..store import Store
from .executor import Executor
from .solve_child import LogUnavailable
from .worker import Worker, WorkerConfig

log = logging.getLogger("costate.dask")

EVENT_PREFIX = "costate-stop-"


def scheduler_address(executor: str) -> str:
    """``dask://HOST:PORT`` -> ``tcp://HOST:PORT``."""
    if not executor.startswith("dask://"):
        raise ValueError(f"not a Dask executor: {executor!r}")
    rest = executor[len("dask://"):].rstrip("/")
    if not rest:
        raise ValueError("dask:// needs HOST:PORT")
    return rest if "://" in rest else f"tcp://{rest}"


# ------------------------------------------------------------------ Dask side
_zygotes: dict[int, Any] = {}  # thread id -> that thread's fork server (one per worker thread)
_zygote_lock = threading.Lock()


class _TaskWorker(Worker):
    """A :class:`Worker` that runs one given job under the owner the API side claimed it as."""

    def __init__(self, cfg: WorkerConfig, owner: str, stop_flag: threading.Event):
        super().__init__(cfg, 0)
        self.owner = owner
        self.stop_flag = stop_flag

    def stopping(self) -> bool:
        # The job's Event was set: a cancel (the store says so, and requeue() then cancels) or the
        # service stopping (the job goes back to the queue).
        return self.stop_flag.is_set()


def _wait_event(ev: Any, flag: threading.Event, done: threading.Event) -> None:
    while not done.is_set():
        try:
            if ev.wait(timeout=0.5):
                flag.set()
                return
        except Exception:  # the scheduler is gone for a moment: try again
            log.debug("waiting on %s", ev.name, exc_info=True)
            if done.wait(0.5):
                return


def run_job_task(cfg: WorkerConfig, job: dict[str, Any], owner: str, event_name: str,
                 max_attempts: int) -> str:
    """One job on a Dask worker; returns what became of it (for the API side's log)."""
    cfg = replace(cfg, log_dir=os.path.join(tempfile.gettempdir(), "costate-dask-logs"), shutdown_grace=0.0)
    store = Store(cfg.database_url)
    try:
        seq, job_id = job["seq"], job["id"]
        owned, _ = store.control(seq, owner)
        if not owned:
            return "lost"  # re-queued or cancelled meanwhile
        if store.solve_pid(job_id) is not None:
            # This attempt ran before, on a worker that died: count it and queue the job again.
            return _again_or_fail(store, job, owner, max_attempts, "orphaned",
                                  f"its Dask worker died during attempt {job['attempts']} of {max_attempts}",
                                  "re-queued: its Dask worker died")
    finally:
        store.close()

    from distributed import Event, get_client

    stop_flag, done = threading.Event(), threading.Event()
    # The worker's client, looked up here in the task's thread: an Event used from another thread
    # needs it given explicitly.
    ev = Event(event_name, client=get_client())
    waiter = threading.Thread(target=_wait_event, args=(ev, stop_flag, done), daemon=True,
                              name=f"costate-event-{job_id}")
    waiter.start()
    worker = _TaskWorker(cfg, owner, stop_flag)
    tid = threading.get_ident()
    try:
        if cfg.fork_server:
            with _zygote_lock:
                worker.zygote = _zygotes.get(tid)
        try:
            child = worker.new_child()
        except LogUnavailable as err:
            # This machine cannot hold the solve's log: another worker may; after the last attempt
            # the job fails with the log as its cause (as on the local pool), not as a failed task.
            return _again_or_fail(worker.store, job, owner, max_attempts, "log", str(err), f"re-queued: {err}")
        finally:
            if cfg.fork_server:
                with _zygote_lock:
                    _zygotes[tid] = worker.zygote  # kept for the next job of this thread
        worker.run_job(job, child)
        worker.learn()  # the next job of this thread forks after the fork server has built what this one built
        status = worker.store.control(seq, owner)
        return "done" if not status[0] else "running?"
    finally:
        done.set()
        worker.store.close()


def _again_or_fail(store: Store, job: dict[str, Any], owner: str, max_attempts: int, kind: str, why: str,
                   reason: str) -> str:
    """An attempt that could not run its solve: the job is queued again (the attempt counted), or,
    after ``max_attempts``, failed with ``kind`` and ``why`` as its error."""
    if job["attempts"] >= max_attempts:
        store.finish(job["seq"], owner, "failed", error={"type": kind, "message": f"{why}; not retried"})
        return "failed"
    store.requeue(job["seq"], owner, reason, count_attempt=True)
    return "requeued"


# ------------------------------------------------------------------- API side
@dataclass
class _InFlight:
    seq: int
    job_id: str
    attempt: int
    owner: str
    event: str
    future: Any
    stop_sent: bool = False


class DaskExecutor(Executor):
    def __init__(self, settings: Any):
        self.settings = settings
        self.address = scheduler_address(settings.executor)
        self.cfg = replace(WorkerConfig.from_settings(settings), shutdown_grace=0.0)
        self.store = Store(settings.database_url)
        self.prefix = f"dask:{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"
        self.client: Any = None
        self.inflight: dict[int, _InFlight] = {}
        self._count = 0
        self._wake = threading.Event()
        self._halt = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._workers = 0
        self._threads = 0
        self._error = ""
        self._tried = False
        self.requeued = 0

    # ----------------------------------------------------------------- API
    def start(self) -> None:
        self._reap()
        self._thread = threading.Thread(target=self._run, name="costate-dask", daemon=True)
        self._thread.start()

    def stop(self, grace: float = 0.0) -> None:
        # In a thread of its own: the service calls this from its event loop, where Dask's
        # synchronous calls must not run.
        t = threading.Thread(target=self._stop, args=(grace,), name="costate-dask-stop")
        t.start()
        t.join()

    def _stop(self, grace: float) -> None:
        deadline = time.monotonic() + grace
        self._halt.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        while self.inflight and time.monotonic() < deadline:
            self._collect()
            time.sleep(0.2)
        for f in list(self.inflight.values()):
            self._set_event(f)  # the tasks end their solves and re-queue the jobs
        deadline = time.monotonic() + self.cfg.term_grace + 10.0
        while self.inflight and time.monotonic() < deadline and self.client is not None:
            self._collect()
            time.sleep(0.2)
        for f in list(self.inflight.values()):  # tasks that never started, or a cluster that is gone
            try:
                f.future.cancel()
            except Exception:
                pass
            if self.store.requeue(f.seq, f.owner, "re-queued: the service was shut down"):
                log.warning("job %s re-queued at shutdown", f.job_id)
            self._clear_event(f)
        self.inflight.clear()
        if self.client is not None:
            try:
                self.client.close(timeout=5)
            except Exception:
                pass
            self.client = None
        self.store.close()

    def notify(self) -> None:
        self._wake.set()

    def status(self) -> dict[str, Any]:
        connected = self.client is not None
        ok = connected and self._workers > 0 and not self._halt.is_set()
        if connected:
            detail = f"dask scheduler {self.address}: {self._workers} workers, {self._threads} threads"
        elif not self._tried:
            detail = f"connecting to the dask scheduler {self.address}"
        else:
            detail = f"dask scheduler {self.address} not reachable{': ' + self._error if self._error else ''}"
        return {"ready": ok, "detail": detail, "workers": self._workers, "alive": self._workers,
                "running": len(self.inflight), "requeued": self.requeued, "executor": "dask"}

    # ------------------------------------------------------------ internals
    def _connect(self) -> bool:
        if self.client is not None:
            return True
        try:
            from distributed import Client

            try:
                self.client = Client(self.address, timeout="5s", set_as_default=False)
            finally:
                self._tried = True
            self._error = ""
            log.info("connected to the Dask scheduler at %s", self.address)
            return True
        except Exception as err:
            self._error = str(err)[:200]
            log.warning("cannot reach the Dask scheduler at %s: %s", self.address, err)
            return False

    def _capacity(self) -> int:
        try:
            threads = self.client.nthreads()
        except Exception as err:
            self._error = str(err)[:200]
            return 0
        self._workers = len(threads)
        self._threads = sum(threads.values())
        return self._threads

    def _set_event(self, f: _InFlight) -> None:
        if f.stop_sent or self.client is None:
            return
        try:
            from distributed import Event

            Event(f.event, client=self.client).set()
            f.stop_sent = True
        except Exception:
            log.exception("could not set the stop event of job %s", f.job_id)

    def _clear_event(self, f: _InFlight) -> None:
        if f.stop_sent and self.client is not None:
            try:
                from distributed import Event

                Event(f.event, client=self.client).clear()
            except Exception:
                pass

    def _dispatch(self) -> None:
        capacity = self._capacity()
        while len(self.inflight) < capacity and not self._halt.is_set():
            self._count += 1
            owner = f"{self.prefix}/{self._count}"
            job = self.store.claim(owner, self.cfg.lease_seconds)
            if job is None:
                return
            payload = dict(job)  # the whole row: what Worker.run_job reads of it
            name = f"{EVENT_PREFIX}{job['id']}-{job['attempts']}"
            future = self.client.submit(run_job_task, self.cfg, payload, owner, name,
                                        self.settings.max_attempts, key=f"costate-{job['id']}-{job['attempts']}",
                                        pure=False, retries=0)
            self.inflight[job["seq"]] = _InFlight(job["seq"], job["id"], job["attempts"], owner, name, future)
            future.add_done_callback(lambda _f: self._wake.set())  # collect it and claim the next job now

    def _collect(self) -> None:
        for seq, f in list(self.inflight.items()):
            if not f.future.done():
                continue
            del self.inflight[seq]
            self._clear_event(f)
            try:
                outcome = f.future.result(timeout=5)
                log.info("job %s: %s", f.job_id, outcome)
                if outcome == "requeued":
                    self.requeued += 1
                    self._wake.set()
                continue
            except (KeyboardInterrupt, SystemExit):
                raise
            except BaseException as err:  # also the cancelled futures of a scheduler that restarted
                why = f"{type(err).__name__}: {err}"[:300]
            # The task did not run to its end (its workers kept dying, or it raised): the store
            # decides, through the attempt count, whether the job runs again.
            log.error("job %s: its Dask task failed (%s)", f.job_id, why)
            if f.attempt >= self.settings.max_attempts:
                self.store.finish(f.seq, f.owner, "failed", error={
                    "type": "executor", "message": f"the Dask task failed during attempt {f.attempt} of "
                                                   f"{self.settings.max_attempts}: {why}"})
            elif self.store.requeue(f.seq, f.owner, f"re-queued: the Dask task failed ({why})",
                                    count_attempt=True):
                self.requeued += 1

    def _control(self) -> None:
        for f in list(self.inflight.values()):
            if f.stop_sent:
                continue
            owned, cancel = self.store.control(f.seq, f.owner)
            if cancel:
                self._set_event(f)

    def _heartbeat(self) -> None:
        for f in list(self.inflight.values()):
            self.store.heartbeat(f.seq, f.owner, self.cfg.lease_seconds)

    def _owner_dead(self, owner: str) -> bool:
        # Ours (this very service process) but no longer in flight: nothing will finish it.
        if not owner.startswith(self.prefix + "/"):
            return False
        return all(f.owner != owner for f in self.inflight.values())

    def _reap(self) -> None:
        try:
            for job_id, status in self.store.reap(self.settings.max_attempts, self._owner_dead):
                log.warning("orphaned job %s is now %s", job_id, status)
        except Exception:
            log.exception("reaper failed")

    def _run(self) -> None:
        now = time.monotonic()
        next_beat, next_reap, next_control = now, now + self.settings.reaper_seconds, now
        while not self._halt.is_set():
            try:
                if not self._connect():
                    self._wake.wait(2.0)
                    continue
                self._collect()
                now = time.monotonic()
                if now >= next_control:
                    self._control()
                    next_control = now + self.cfg.control_seconds
                if now >= next_beat:
                    self._heartbeat()
                    next_beat = now + self.cfg.heartbeat_seconds
                if now >= next_reap:
                    self._reap()
                    next_reap = now + self.settings.reaper_seconds
                self._dispatch()
            except Exception:
                log.exception("Dask executor loop")
            if self._wake.wait(min(self.cfg.control_seconds, self.settings.poll_seconds)):
                self._wake.clear()
