"""Helpers of the service tests (and of tests/reliability): a real ``costate serve`` in a
subprocess, on a free port; a pool of them torn down after a test; a fresh PostgreSQL database;
readers of a job's state and events."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator

import httpx
import pytest

TERMINAL = ("succeeded", "failed", "cancelled")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def costate_command() -> list[str]:
    """``python -m service.cli``: the tree under test (the working directory) runs, whatever is installed."""
    return [sys.executable, "-m", "service.cli"]


class Server:
    """``costate serve`` as a child process; stopped (SIGTERM) or killed (SIGKILL) on demand."""

    def __init__(self, data_dir: Path, *, workers: int = 2, port: int | None = None, args: list[str] | None = None,
                 env: dict[str, str] | None = None):
        self.data_dir = Path(data_dir)
        self.workers = workers
        self.port = port or free_port()
        self.args = args or []
        self.env = {"COSTATE_LOG_LEVEL": "warning", **(env or {})}
        self.proc: subprocess.Popen | None = None
        self.url = f"http://127.0.0.1:{self.port}"
        self.log_path = self.data_dir / f"server-{self.port}.log"
        self.starts = 0

    def start(self, timeout: float = 30.0) -> "Server":
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.starts += 1
        log = open(self.log_path, "ab")
        env = {**os.environ, **self.env}
        self.proc = subprocess.Popen(
            [*costate_command(), "serve", "--port", str(self.port), "--data-dir", str(self.data_dir),
             "--workers", str(self.workers), *self.args],
            stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        log.close()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.log()}")
            try:
                r = httpx.get(self.url + "/ready", timeout=2)
                if r.status_code == 200:
                    return self
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        raise RuntimeError(f"server not ready after {timeout} s:\n{self.log()}")

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-5000:]
        except FileNotFoundError:
            return ""

    def stop(self, timeout: float = 30.0) -> int | None:
        """Graceful: SIGTERM, as a service manager would."""
        if self.proc is None or self.proc.poll() is not None:
            return self.proc.returncode if self.proc else None
        self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.kill()
            raise

    def kill(self) -> None:
        """The whole process group (server, workers, solves): nothing may be left running."""
        if self.proc is None:
            return
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=10)

    def client(self, **kw: Any) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=30, **kw)


@contextmanager
def server_pool(data_dir: Path) -> Iterator[Callable[..., Server]]:
    """``make(**kw)``: a :class:`Server` (not started; in ``data_dir`` unless ``data_dir=`` is given).
    At the end every server made is stopped and its process group killed, whatever became of it."""
    servers: list[Server] = []

    def make(**kw: Any) -> Server:
        s = Server(kw.pop("data_dir", data_dir), **kw)
        servers.append(s)
        return s

    try:
        yield make
    finally:
        for s in servers:
            try:
                s.stop(timeout=20)
            except Exception:  # it would not stop: killed below
                pass
            s.kill()  # leftovers of the group



@contextmanager
def running(data_dir: Path, **kw: Any) -> Iterator[Server]:
    """A started :class:`Server` (``kw`` as its own), stopped and its process group killed at the end."""
    with server_pool(data_dir) as make:
        yield make(**kw).start()

PG_ADMIN = "host=127.0.0.1 port=5432 user=postgres dbname=postgres connect_timeout=3"


def _pg_unavailable(reason: str) -> None:
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(f"CI=true but PostgreSQL is not usable: {reason}")
    pytest.skip(reason)


@contextmanager
def postgres_database(prefix: str) -> Iterator[tuple[str, str]]:
    """A PostgreSQL database made for one test on 127.0.0.1:5432 and dropped after it: its name and
    its SQLAlchemy URL.  Without PostgreSQL the test is skipped, except under CI (``CI=true``),
    where it fails."""
    try:
        import psycopg
    except ImportError:
        _pg_unavailable("psycopg is not installed (pip install -e '.[postgres]')")
    try:
        psycopg.connect(PG_ADMIN, autocommit=True).close()
    except Exception as err:
        _pg_unavailable(f"no PostgreSQL on 127.0.0.1:5432 ({err})")
    db = f"{prefix}_{uuid.uuid4().hex[:10]}"
    with psycopg.connect(PG_ADMIN, autocommit=True) as c:
        c.execute(f'CREATE DATABASE "{db}"')
    try:
        yield db, f"postgresql+psycopg://postgres@127.0.0.1:5432/{db}"
    finally:
        with psycopg.connect(PG_ADMIN, autocommit=True) as c:
            c.execute(f'DROP DATABASE "{db}" WITH (FORCE)')


def wait_for(client: httpx.Client, job_id: str, statuses: tuple[str, ...] = TERMINAL, timeout: float = 120.0,
             path: str = "") -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        job = client.get(f"/jobs/{job_id}").json()
        if job["status"] in statuses:
            return job
        if time.monotonic() > deadline:
            raise AssertionError(f"job {job_id} still {job['status']} after {timeout} s")
        time.sleep(0.1)


def read_events(client: httpx.Client, job_id: str, headers: dict[str, str] | None = None,
                timeout: float = 120.0) -> list[dict[str, Any]]:
    """Every SSE event of a job until the stream ends: ``{"id", "event", "data"}``."""
    out: list[dict[str, Any]] = []
    cur: dict[str, Any] = {}
    with client.stream("GET", f"/jobs/{job_id}/events", headers=headers or {},
                       timeout=httpx.Timeout(10, read=timeout)) as r:
        assert r.status_code == 200, r.read()
        assert r.headers["content-type"].startswith("text/event-stream")
        assert r.headers.get("x-accel-buffering") == "no"
        for line in r.iter_lines():
            if line == "":
                if "data" in cur:
                    out.append({"id": int(cur["id"]), "event": cur["event"], "data": json.loads(cur["data"])})
                cur = {}
            elif not line.startswith(":"):
                k, _, v = line.partition(":")
                cur[k] = v[1:] if v.startswith(" ") else v
    return out
