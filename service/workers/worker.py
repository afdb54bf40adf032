"""A worker process: claims queued jobs and runs each in its own solve process.

The worker watches its solve process and is the only writer of that job while
it holds the lease: it forwards progress events (NLP iterations and a closed
loop's steps throttled; a mesh's document, or a step's flight so far, kept as
the job's live document), renews the lease, copies the solver log into the
store, honours cancel requests (SIGTERM, then SIGKILL after a grace period),
enforces the wall-time limit and turns a crash into a failed job with its
cause.  A stopping worker (service shutdown, or its parent gone) ends its solve
and re-queues the job.
"""

from __future__ import annotations

import codecs
import json
import logging
import os
import select
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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

    def due(self, now: float) -> bool:
        return self.pending is not None and now - self.last >= self.gap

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
    term_grace: float = 1.0
    shutdown_grace: float = 0.0
    nlp_events_per_second: float = 5.0
    step_events_per_second: float = 4.0
    max_log_bytes: int = 5_000_000
    fork_server: bool = True

    @classmethod
    def from_settings(cls, s: Any) -> "WorkerConfig":
        return cls(database_url=s.database_url, log_dir=str(s.log_dir), lease_seconds=s.lease_seconds,
                   heartbeat_seconds=s.heartbeat_seconds, poll_seconds=s.poll_seconds, kill_margin=s.kill_margin,
                   job_wall_time=s.job_wall_time, job_memory_mb=s.job_memory_mb, term_grace=s.term_grace,
                   shutdown_grace=s.shutdown_grace, nlp_events_per_second=s.nlp_events_per_second,
                   max_log_bytes=s.max_log_bytes, fork_server=s.fork_server)


def signal_name(num: int) -> str:
    try:
        return signal.Signals(num).name
    except ValueError:
        return f"signal {num}"


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")  # one solve per process: no thread pools (and a zygote must not have threads)
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Zygote:
    """The worker's end of its fork server (:mod:`service.workers.zygote`)."""

    def __init__(self, cfg: WorkerConfig):
        mine, theirs = socket.socketpair()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "service.workers.zygote", "--socket-fd", str(theirs.fileno()),
             "--memory-mb", str(cfg.job_memory_mb)], pass_fds=(theirs.fileno(),), env=child_env(),
            stdin=subprocess.DEVNULL)
        theirs.close()
        self.sock = mine
        self.buffer = b""
        self.ready = False
        self.forked: list[int] = []
        self.exits: dict[int, int] = {}

    def alive(self) -> bool:
        return self.proc.poll() is None

    def pump(self, timeout: float = 0.0) -> None:
        """Read what the zygote said: readiness, pids of forks, exit statuses."""
        while True:
            ready, _, _ = select.select([self.sock], [], [], timeout)
            if not ready:
                return
            try:
                data = self.sock.recv(65536)
            except (ConnectionResetError, OSError):
                data = b""
            if not data:
                return
            self.buffer += data
            while b"\n" in self.buffer:
                line, self.buffer = self.buffer.split(b"\n", 1)
                msg = json.loads(line)
                if msg.get("ready"):
                    self.ready = True
                elif "pid" in msg:
                    self.forked.append(int(msg["pid"]))
                elif "exit" in msg:
                    self.exits[int(msg["exit"])] = int(msg["status"])
            timeout = 0.0

    def wait_ready(self, timeout: float = 120.0) -> bool:
        deadline = time.monotonic() + timeout
        while not self.ready and self.alive() and time.monotonic() < deadline:
            self.pump(0.1)
        return self.ready

    def fork(self, fds: list[int], timeout: float = 10.0) -> int:
        socket.send_fds(self.sock, [b'{"op":"fork"}\n'], fds)
        deadline = time.monotonic() + timeout
        while not self.forked:
            if time.monotonic() > deadline or not self.alive():
                raise RuntimeError("the fork server did not fork")
            self.pump(0.05)
        return self.forked.pop(0)

    def close(self) -> None:
        try:
            self.sock.close()  # the zygote kills its children and exits
        except OSError:
            pass
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout=5)


class ForkedProc:
    """What :class:`subprocess.Popen` offers, for a process forked by the zygote."""

    def __init__(self, pid: int, zygote: Zygote, stdin_fd: int):
        self.pid = pid
        self.zygote = zygote
        self.stdin = os.fdopen(stdin_fd, "wb")
        self.returncode: int | None = None

    def poll(self) -> int | None:
        if self.returncode is None:
            self.zygote.pump()
            if self.pid in self.zygote.exits:
                self.returncode = self.zygote.exits.pop(self.pid)
            elif not self.zygote.alive():
                from .local import pid_alive

                if not pid_alive(self.pid):
                    self.returncode = 70  # its zygote died and took it along
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.poll() is None:
            if deadline is not None and time.monotonic() > deadline:
                raise subprocess.TimeoutExpired(f"pid {self.pid}", timeout or 0)
            time.sleep(0.005)
        assert self.returncode is not None
        return self.returncode


class LogUnavailable(Exception):
    """The solve log (the solve process's stdout and stderr) cannot be created."""

    def __init__(self, path: Path, err: OSError):
        super().__init__(f"the solve log {path} cannot be created: {err.strerror or err}")


class SolveChild:
    """A solve process, started ahead of its job: forked by the zygote, or a fresh interpreter."""

    def __init__(self, cfg: WorkerConfig, log_path: Path, zygote: Zygote | None = None):
        self.cfg = cfg
        self.log_path = log_path
        try:
            log_path.parent.mkdir(parents=True, exist_ok=True)
            self.log_file = open(log_path, "wb")
        except OSError as err:
            raise LogUnavailable(log_path, err) from err
        r, w = os.pipe()
        try:
            if zygote is not None:
                sr, sw = os.pipe()
                try:
                    pid = zygote.fork([sr, w, self.log_file.fileno()])
                except BaseException:
                    os.close(sw)
                    raise
                finally:
                    os.close(sr)
                self.proc: Any = ForkedProc(pid, zygote, sw)
            else:
                self.proc = subprocess.Popen(
                    [sys.executable, "-m", "service.workers.solve_process", "--progress-fd", str(w),
                     "--memory-mb", str(cfg.job_memory_mb)],
                    stdin=subprocess.PIPE, stdout=self.log_file, stderr=subprocess.STDOUT, pass_fds=(w,),
                    start_new_session=True, env=child_env(), close_fds=True)
        except BaseException:
            os.close(r)
            raise
        finally:
            os.close(w)
        self.fd = r
        os.set_blocking(r, False)
        self.buffer = b""
        self.eof = False
        self.log_offset = 0
        self.log_bytes = 0
        self.decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")

    @property
    def pid(self) -> int:
        return self.proc.pid

    def send_job(self, payload: dict[str, Any]) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write((json.dumps(payload, separators=(",", ":")) + "\n").encode())
        self.proc.stdin.close()

    def messages(self, timeout: float) -> list[dict[str, Any]]:
        """Messages that arrived within ``timeout`` seconds (an empty list if none)."""
        if self.eof:
            time.sleep(min(timeout, 0.01))
            return []
        ready, _, _ = select.select([self.fd], [], [], timeout)
        if not ready:
            return []
        while True:
            try:
                chunk = os.read(self.fd, 1 << 20)
            except BlockingIOError:
                break
            if not chunk:
                self.eof = True
                break
            self.buffer += chunk
        out = []
        *lines, self.buffer = self.buffer.split(b"\n")
        for line in lines:
            if line.strip():
                try:
                    out.append(json.loads(line))
                except ValueError:
                    log.warning("unreadable message from solve process %d", self.pid)
        return out

    def new_log_text(self) -> str:
        """Log text written since the last call (up to the per-job limit)."""
        self.log_file.flush()
        try:
            with open(self.log_path, "rb") as f:
                f.seek(self.log_offset)
                data = f.read()
        except FileNotFoundError:
            return ""
        self.log_offset += len(data)
        room = self.cfg.max_log_bytes - self.log_bytes
        if room <= 0:
            return ""
        if len(data) > room:
            data = data[:room]
            text = self.decoder.decode(data, final=True) + "\n[log truncated]\n"
        else:
            text = self.decoder.decode(data)
        self.log_bytes += len(data)
        return text

    def log_tail(self, chars: int = 2000) -> str:
        try:
            data = self.log_path.read_bytes()[-chars:]
        except FileNotFoundError:
            return ""
        return data.decode("utf-8", errors="replace").strip()

    def terminate(self) -> None:
        """SIGTERM to the solve's process group, SIGKILL after the grace period."""
        if self.proc.poll() is not None:
            return
        for sig, wait in ((signal.SIGTERM, self.cfg.term_grace), (signal.SIGKILL, 5.0)):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                return
            try:
                self.proc.wait(timeout=wait)
                return
            except subprocess.TimeoutExpired:
                continue

    def close(self, remove_log: bool = True) -> None:
        if self.proc.poll() is None:
            try:
                if self.proc.stdin and not self.proc.stdin.closed:
                    self.proc.stdin.close()  # an idle child exits on EOF
                self.proc.wait(timeout=2)
            except (subprocess.TimeoutExpired, BrokenPipeError, OSError):
                self.terminate()
        try:
            os.close(self.fd)
        except OSError:
            pass
        self.log_file.close()
        if remove_log:
            try:
                self.log_path.unlink()
            except OSError:  # gone, or its directory is read-only for now: nothing to keep
                pass


class Worker:
    def __init__(self, cfg: WorkerConfig, index: int, wake: Any = None, stop: Any = None):
        from ..store import Store

        self.cfg = cfg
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
                    except LogUnavailable as err:
                        child = None
                        self.log_unavailable(str(err))
                        continue
                try:
                    job = self.store.claim(self.owner, self.cfg.lease_seconds)
                except Exception:
                    log.exception("claim failed")
                    time.sleep(self.cfg.poll_seconds)
                    continue
                if job is None:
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

    def idle(self) -> None:
        if self.wake is not None:
            if self.wake.wait(self.cfg.poll_seconds):
                self.wake.clear()
        else:
            time.sleep(self.cfg.poll_seconds)

    # ------------------------------------------------------------ one job
    def run_job(self, job: dict[str, Any], child: SolveChild) -> None:
        seq, job_id, attempt = job["seq"], job["id"], job["attempts"]
        store, cfg = self.store, self.cfg
        final_log = Path(cfg.log_dir) / f"{job_id}-{attempt}.log"
        try:
            os.replace(child.log_path, final_log)
            child.log_path = final_log
        except OSError:
            pass
        options = job["options"] or {}
        wall = min(float((options.get("limits") or {}).get("wall_time", cfg.job_wall_time)), cfg.job_wall_time)
        started = time.monotonic()
        # The wall time counts from when the solve process is ready (its imports done), so a cold
        # start does not eat a short limit; a process that never gets ready is ended after a minute.
        deadline = started + 60.0 + wall + cfg.kill_margin
        progress: dict[str, Any] = {}
        throttled = {"nlp": Throttled(cfg.nlp_events_per_second), "step": Throttled(cfg.step_events_per_second)}
        outcome: tuple[str, dict[str, Any] | None, dict[str, Any] | None, str | None] | None = None
        reason_stop: str | None = None
        lost = False

        relay = None
        if job.get("source") == "sweep":  # a sweep's members, solved by this one process
            from .sweep_relay import SweepRelay

            relay = SweepRelay(store, self.owner, job, cfg.nlp_events_per_second, progress)
        payload: dict[str, Any] = {"spec": job["spec"], "parameters": job["parameters"], "options": options,
                                   "closed_loop": job.get("closed_loop")}
        if relay is not None:
            payload["sweep"] = relay.payload()
        if job.get("warm_start"):
            warm = store.warm_start_document(job)
            if warm is None:  # checked when the job was made; documents are not deleted, but be safe
                log.warning("job %s: the solution of job %s is gone; solving cold", job_id, job["warm_start"])
            else:
                payload["warm_start"] = json.loads(warm)
        try:
            child.send_job(payload)
        except (BrokenPipeError, OSError):
            pass  # the child died before the job: reported below from its exit status
        store.heartbeat(seq, self.owner, cfg.lease_seconds, solve_pid=child.pid)
        last_beat = last_control = time.monotonic()

        def forward(kind: str, event: dict[str, Any], document: str | None = None) -> None:
            nonlocal lost
            progress.update({k: event[k] for k in PROGRESS_FIELDS if k in event and event[k] is not None})
            if not store.record_progress(seq, self.owner, kind, event, progress, document):
                lost = True

        def flush(now: float) -> None:
            """Forward what the throttles hold (before an event that must follow them, and at the end)."""
            for kind, t in throttled.items():
                if t.pending is not None and not lost:
                    forward(kind, *t.take(now))

        while True:
            for msg in child.messages(0.1):
                if relay is not None and relay.handle(msg):
                    continue
                kind = msg.get("kind")
                if kind == "ready":
                    deadline = max(started, time.monotonic()) + wall + cfg.kill_margin
                    continue
                if kind in throttled:
                    doc = None
                    if isinstance(msg.get("solution"), dict):  # a closed loop's flight so far
                        doc = json.dumps(msg.pop("solution"), separators=(",", ":"))
                    throttled[kind].offer(msg, doc)
                elif kind in ("stage", "mesh"):
                    flush(time.monotonic())
                    doc = None
                    if kind == "mesh" and isinstance(msg.get("solution"), dict):
                        doc = json.dumps(msg.pop("solution"), separators=(",", ":"))
                        msg["live_solution"] = True
                    forward(kind, msg, doc)
                elif kind == "result":
                    sol = msg.get("solution") or {}
                    result = {k: sol.get(k) for k in ("status", "objective", "message")}
                    document = json.dumps(sol, separators=(",", ":"))
                    if sol.get("status") == "failed":
                        # The solver gave up (an exception inside it, say): the job failed, and its
                        # document with the diagnostics stays readable.
                        err = {"type": "solver", "message": sol.get("message") or "the solver failed"}
                        if cfg.job_memory_mb and "bad_alloc" in json.dumps(sol.get("diagnostics", [])):
                            err["message"] += f" (out of memory? the limit is {cfg.job_memory_mb} MiB)"
                        outcome = ("failed", result, err, document)
                    else:
                        outcome = ("succeeded", result, None, document)
                elif kind == "error":
                    err = {k: v for k, v in msg.items() if k != "kind"}
                    err.setdefault("type", "error")
                    outcome = ("failed", None, err, None)
            now = time.monotonic()
            for kind, t in throttled.items():
                if t.due(now) and not lost:
                    forward(kind, *t.take(now))
            if lost:
                reason_stop = "lost"
                break
            if child.eof and child.proc.poll() is not None:
                break
            if child.eof:
                try:
                    child.proc.wait(timeout=5)
                except subprocess.TimeoutExpired:
                    child.terminate()
                break
            if now - last_control >= cfg.control_seconds:
                last_control = now
                owned, cancel = store.control(seq, self.owner)
                if not owned:
                    reason_stop = "lost"
                    break
                if cancel:
                    reason_stop = "cancel"
                    break
            if now >= deadline:
                reason_stop = "timeout"
                break
            if self.stopping():
                if self.stopping_since is None:
                    self.stopping_since = now
                if now - self.stopping_since >= cfg.shutdown_grace:
                    reason_stop = "shutdown"
                    break
            if now - last_beat >= cfg.heartbeat_seconds:
                last_beat = now
                if not store.heartbeat(seq, self.owner, cfg.lease_seconds):
                    reason_stop = "lost"
                    break
                store.append_log(seq, attempt, child.new_log_text())

        if reason_stop is not None:
            child.terminate()
        else:
            child.proc.wait()
        flush(time.monotonic())
        try:
            store.append_log(seq, attempt, child.new_log_text())
        except Exception:
            log.exception("could not store the log of job %s", job_id)
        rc = child.proc.returncode
        seconds = round(time.monotonic() - started, 3)

        if reason_stop == "lost":
            log.warning("job %s was taken from this worker; its result is dropped", job_id)
        elif reason_stop == "cancel":
            store.finish(seq, self.owner, "cancelled", progress=progress,
                         error={"type": "cancelled", "message": "cancelled by request while running"})
        elif reason_stop == "shutdown":
            store.requeue(seq, self.owner, "re-queued: the service was shut down")
        elif reason_stop == "timeout":
            store.finish(seq, self.owner, "failed", progress=progress, error={
                "type": "wall_time", "message": f"exceeded the wall-time limit of {wall:g} s "
                                                f"(ended after {seconds:g} s)"})
        elif outcome is not None:
            status, result, err, document = outcome
            if result is not None:
                result["seconds"] = seconds
            store.finish(seq, self.owner, status, result=result, error=err, document=document, progress=progress)
        else:
            if rc is not None and rc < 0:
                message = f"solve process killed by signal {-rc} ({signal_name(-rc)})"
                if -rc == signal.SIGKILL and cfg.job_memory_mb:
                    message += "; killed from outside, or by the system for memory"
            else:
                message = f"solve process exited with status {rc} without a result"
            tail = child.log_tail()
            if tail and cfg.job_memory_mb and ("MemoryError" in tail or "bad_alloc" in tail
                                               or "Cannot allocate memory" in tail):
                message += f" (memory limit {cfg.job_memory_mb} MiB)"
            err = {"type": "crash", "message": message, "exit_status": rc}
            if tail:
                err["log_tail"] = tail
            store.finish(seq, self.owner, "failed", error=err, progress=progress)
        if relay is not None and reason_stop != "lost":
            try:
                relay.finish()
            except Exception:
                log.exception("could not settle the members of sweep job %s", job_id)
        child.close(remove_log=True)


def worker_main(cfg: WorkerConfig, index: int, wake: Any = None, stop: Any = None, log_level: str = "info") -> None:
    """Entry point of a worker process (multiprocessing, spawn start method)."""
    logging.basicConfig(level=log_level.upper(), format=f"%(asctime)s worker-{index} %(levelname)s %(message)s")
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group; the service stops us
    worker = Worker(cfg, index, wake, stop)

    def _term(_sig, _frame):
        worker.terminated = True
    signal.signal(signal.SIGTERM, _term)
    worker.run()
