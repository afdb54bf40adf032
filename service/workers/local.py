"""The local executor: N worker processes on this machine, supervised by a thread.

The supervisor restarts a worker that died, and reaps orphaned jobs at start
and every ``reaper_seconds``: running jobs whose lease expired, or whose worker
process on this host is gone, go back to the queue (or fail after
``max_attempts`` runs).

The pool is ready once every worker has had its first solve process waiting (its
fork server started, the solver loaded and warmed up): a job submitted to a
ready pool starts at once, not a second or two later on a fresh server.
"""

from __future__ import annotations

import gc
import logging
import multiprocessing as mp
import socket
import threading
import time
from typing import Any

from ..store import Store
from .executor import Executor
from .solve_child import pid_alive
from .worker import WorkerConfig, worker_main

log = logging.getLogger("costate.pool")


class LocalPool(Executor):
    def __init__(self, settings: Any):
        self.settings = settings
        self.size = settings.workers
        self.cfg = WorkerConfig.from_settings(settings)
        self.ctx = mp.get_context("spawn")  # never fork a process that has threads
        self.wake = self.ctx.Event()
        self.stop_event = self.ctx.Event()
        self.primed = self.ctx.Array("b", self.size, lock=False)  # worker i had a solve process waiting
        self.procs: list[Any] = [None] * self.size
        self.host = socket.gethostname()
        self.store = Store(settings.database_url)
        self._thread: threading.Thread | None = None
        self._halt = threading.Event()
        self._lock = threading.Lock()
        self.restarts = 0
        self.started_at: list[float] = [0.0] * self.size
        self.backoff: list[float] = [0.0] * self.size

    # ----------------------------------------------------------------- API
    def start(self) -> None:
        self.reap()
        for i in range(self.size):
            self._spawn(i)
        self._thread = threading.Thread(target=self._supervise, name="costate-pool", daemon=True)
        self._thread.start()

    def stop(self, grace: float = 0.0) -> None:
        self._halt.set()
        self.stop_event.set()
        self.wake.set()
        deadline = time.monotonic() + grace + self.cfg.term_grace + 10.0
        for p in self.procs:
            if p is not None:
                p.join(timeout=max(0.1, deadline - time.monotonic()))
        for p in self.procs:
            if p is not None and p.is_alive():
                log.warning("worker %d did not stop; killing it", p.pid)
                p.kill()
                p.join(timeout=5)
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.reap()  # jobs of workers that had to be killed
        self.store.close()
        # Drop the semaphores now, not at interpreter exit (the resource tracker warns about those).
        self.procs = [None] * self.size
        self.wake = self.stop_event = self.primed = None  # type: ignore[assignment]
        gc.collect()

    def notify(self) -> None:
        if self.wake is not None:
            self.wake.set()

    def status(self) -> dict[str, Any]:
        alive = sum(1 for p in self.procs if p is not None and p.is_alive())
        starting = self.size - sum(1 for f in self.primed if f) if self.primed is not None else 0
        ok = alive == self.size and not starting and not self._halt.is_set()
        detail = f"{alive} of {self.size} workers alive" + (f", {starting} starting" if starting else "")
        return {"ready": ok, "detail": detail, "workers": self.size, "alive": alive, "restarts": self.restarts}

    # ------------------------------------------------------------ internals
    def _spawn(self, i: int) -> None:
        p = self.ctx.Process(target=worker_main, name=f"costate-worker-{i}",
                             args=(self.cfg, i, self.wake, self.stop_event, self.settings.log_level, self.primed))
        p.start()
        self.procs[i] = p
        self.started_at[i] = time.monotonic()

    def _owner_dead(self, owner: str) -> bool:
        host, _, rest = owner.partition("/")
        pid_text = rest.split("/", 1)[0]
        if host != self.host or not pid_text.isdigit():
            return False  # another machine's worker: only its lease tells
        pid = int(pid_text)
        mine = {p.pid for p in self.procs if p is not None and p.is_alive()}
        return pid not in mine and not pid_alive(pid)

    def reap(self) -> None:
        with self._lock:
            try:
                for job_id, status in self.store.reap(self.settings.max_attempts, self._owner_dead):
                    log.warning("orphaned job %s is now %s", job_id, status)
            except Exception:
                log.exception("reaper failed")

    def _supervise(self) -> None:
        next_reap = time.monotonic() + self.settings.reaper_seconds
        while not self._halt.wait(1.0):
            now = time.monotonic()
            for i, p in enumerate(self.procs):
                if p is not None and not p.is_alive() and not self._halt.is_set():
                    if self.backoff[i] and now < self.backoff[i]:
                        continue
                    p.join(timeout=0)
                    # A worker that dies young is restarted ever more slowly (up to a minute).
                    young = now - self.started_at[i] < 10.0
                    delay = min(60.0, max(1.0, 2 * (self.backoff[i] - self.started_at[i]))) if young else 0.0
                    if young and not self.backoff[i]:
                        self.backoff[i] = now + 1.0
                        continue
                    log.error("worker %d (pid %s) died with exit code %s; restarting it", i, p.pid, p.exitcode)
                    self.restarts += 1
                    self._spawn(i)
                    self.backoff[i] = now + delay if young else 0.0
                    next_reap = 0.0  # its job, if any, is an orphan now
            if time.monotonic() >= next_reap:
                self.reap()
                next_reap = time.monotonic() + self.settings.reaper_seconds
