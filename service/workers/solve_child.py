"""A solve process as its worker sees it: :class:`SolveChild`, started ahead of its job - forked
by the worker's fork server (:class:`Zygote`, the worker's end of :mod:`service.workers.zygote`)
or a fresh interpreter (:mod:`service.workers.solve_process`) - with its progress channel, its log
file, and how it is ended (SIGTERM to its process group, then SIGKILL).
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
from pathlib import Path
from typing import Any, Protocol

log = logging.getLogger("costate.worker")


class Limits(Protocol):
    """What a solve process is held to (the worker's configuration has these)."""

    job_memory_mb: int      # its address-space limit [MiB], 0: none (its forked children share it)
    solve_processes: int    # processes it may run at once (its worker's share of the cores)
    max_log_bytes: int      # the log kept of it
    term_grace: float       # seconds between SIGTERM and SIGKILL


def pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie is dead for our purposes
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[-1].split()[0] != "Z"
    except (FileNotFoundError, IndexError):
        return True


def signal_name(num: int) -> str:
    try:
        return signal.Signals(num).name
    except ValueError:
        return f"signal {num}"


def child_env(cfg: Limits) -> dict[str, str]:
    """The environment of a solve process: no thread pools, and the job's budget for the processes it
    forks, read by solvers.parallel (not imported here: it loads CasADi): the processes it may run at
    once (its worker's share of the cores) and its memory limit, which its children share."""
    env = dict(os.environ)
    env["COSTATE_SOLVE_PROCESSES"] = str(max(1, cfg.solve_processes))
    env["COSTATE_JOB_MEMORY_MB"] = str(cfg.job_memory_mb or 0)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")  # one solve per process: no thread pools (and a zygote must not have threads)
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Zygote:
    """The worker's end of its fork server (:mod:`service.workers.zygote`)."""

    def __init__(self, cfg: Limits):
        mine, theirs = socket.socketpair()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "service.workers.zygote", "--socket-fd", str(theirs.fileno()),
             "--memory-mb", str(cfg.job_memory_mb),
             "--max-structures", str(getattr(cfg, "shared_nlp_max", 8))], pass_fds=(theirs.fileno(),),
            env=child_env(cfg), stdin=subprocess.DEVNULL)
        theirs.close()
        self.sock = mine
        self.buffer = b""
        self.ready = False
        self.forked: list[int] = []
        self.exits: dict[int, int] = {}
        self.learning = 0  # learn requests not yet answered (forks wait behind them)
        self.held = 0  # structures it holds built
        self.rss_mb = 0.0  # its resident memory after its last build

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
                elif "learned" in msg:
                    self.learning = max(0, self.learning - 1)
                    self.held, self.rss_mb = int(msg["held"]), float(msg["rss_mb"])
            timeout = 0.0

    def wait_ready(self, timeout: float = 120.0) -> bool:
        deadline = time.monotonic() + timeout
        while not self.ready and self.alive() and time.monotonic() < deadline:
            self.pump(0.1)
        return self.ready

    def learn(self, recipes: list[dict[str, Any]]) -> None:
        """Have it build what a job built (:func:`solvers.cache.recipes`); answered later."""
        self.sock.sendall(json.dumps({"op": "learn", "recipes": recipes}, separators=(",", ":")).encode() + b"\n")
        self.learning += 1

    def fork(self, fds: list[int], timeout: float = 10.0) -> int:
        socket.send_fds(self.sock, [b'{"op":"fork"}\n'], fds)
        if self.learning:  # it builds first
            timeout += 300.0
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

    def __init__(self, cfg: Limits, log_path: Path, zygote: Zygote | None = None):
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
                    start_new_session=True, env=child_env(cfg), close_fds=True)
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
