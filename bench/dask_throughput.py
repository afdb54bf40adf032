"""Jobs per second through a Dask cluster: ``costate serve --executor dask://...`` with 1 and 2 workers.

    python bench/dask_throughput.py                        # prints a table
    python bench/dask_throughput.py --update BENCHMARKS.md # also rewrites its "## Scale-out" section

For each size it starts a real ``dask scheduler`` and N ``dask worker --nthreads 1`` processes on
loopback, a ``costate serve`` pointed at the scheduler (SQLite store in a temporary directory),
warms the workers (their fork servers load the solver once), then submits a burst of jobs at once
and times first submit to last finish.  Two jobs: the trivial spec of bench/service_overhead.py
(the service's and Dask's overhead) and the library's brachistochrone (a small real solve).  The
local pool with the same number of workers is measured the same way, for comparison.  Everything
it starts it stops (by PID).
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parent))
from service_overhead import TRIVIAL, Server, free_port, machine, wait_all  # noqa: E402
from sections import write_section  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def dask_exe() -> str:
    exe = Path(sys.executable).parent / "dask"
    return str(exe) if exe.exists() else (shutil.which("dask") or "dask")


class Cluster:
    def __init__(self, tmp: Path, workers: int):
        self.port = free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
        self.procs: list[subprocess.Popen] = []

        def start(args: list[str]) -> None:
            self.procs.append(subprocess.Popen([dask_exe(), *args], stdout=subprocess.DEVNULL,
                                               stderr=subprocess.DEVNULL, env=env, cwd=tmp, start_new_session=True))

        start(["scheduler", "--host", "127.0.0.1", "--port", str(self.port), "--no-dashboard"])
        deadline = time.monotonic() + 60
        while True:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline:
                    self.stop()
                    raise RuntimeError("the scheduler did not start")
                time.sleep(0.2)
        for i in range(workers):
            start(["worker", self.address, "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1",
                   "--name", f"w{i}", "--local-directory", str(tmp / f"w{i}")])
        from distributed import Client

        with Client(self.address, timeout="30s") as c:
            c.wait_for_workers(workers, timeout=120)

    def stop(self) -> None:
        for p in reversed(self.procs):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(timeout=15)
            except subprocess.TimeoutExpired:
                pass
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait(timeout=10)


def burst(srv: Server, body: dict, n: int) -> float:
    with httpx.Client(base_url=srv.url, timeout=30) as c:
        t = time.perf_counter()
        ids = [c.post("/jobs", json=body).json()["id"] for _ in range(n)]
        done = wait_all(c, ids)
        elapsed = time.perf_counter() - t
    bad = [j.get("error") for j in done.values() if j["status"] != "succeeded"]
    assert not bad, bad
    return n / elapsed


JOBS = {"trivial": {"spec": TRIVIAL}, "brachistochrone": {"problem": "brachistochrone"}}


def measure(sizes: list[int], n: int) -> dict[tuple[str, int, str], float]:
    out = {}
    with tempfile.TemporaryDirectory(prefix="costate-dask-bench-") as tmp:
        for size in sizes:
            for kind in ("dask", "local"):
                base = Path(tmp) / f"{kind}-{size}"
                base.mkdir()
                cluster = Cluster(base, size) if kind == "dask" else None
                try:
                    if cluster is not None:
                        srv = Server(base / "data", workers=0,
                                     env={"COSTATE_EXECUTOR": f"dask://127.0.0.1:{cluster.port}"})
                    else:
                        srv = Server(base / "data", workers=size)
                    try:
                        burst(srv, JOBS["trivial"], 2 * size)  # warm: fork servers loaded
                        time.sleep(1.0)
                        for name, body in JOBS.items():
                            out[(kind, size, name)] = burst(srv, body, n)
                            print(f"{kind:5s} {size} workers  {name:16s} {out[(kind, size, name)]:.2f} jobs/s",
                                  file=sys.stderr)
                    finally:
                        srv.stop()
                finally:
                    if cluster is not None:
                        cluster.stop()
    return out


def section(r: dict, sizes: list[int], n: int) -> str:
    load = os.getloadavg()[0]
    lines = [
        "## Scale-out", "",
        f"`python bench/dask_throughput.py` on {time.strftime('%Y-%m-%d')}: {machine()}. "
        f"A real `dask scheduler` and N `dask worker --nthreads 1` on loopback, `costate serve --executor "
        f"dask://...` pointed at it; bursts of {n} jobs submitted at once, first submit to last finish. "
        "The local pool (`--workers N`) on the same machine for comparison. Both workers share the same 2 "
        "cores with the scheduler and the API, so this measures the overhead of the path, not how a real "
        f"cluster of separate machines scales. The machine is shared: load average {load:.1f} at the end.", "",
        "| job | executor | " + " | ".join(f"{s} worker{'s' if s > 1 else ''}" for s in sizes) + " |",
        "|---|---|" + "---|" * len(sizes),
    ]
    for name in JOBS:
        for kind in ("dask", "local"):
            cells = " | ".join(f"{r[(kind, s, name)]:.2f} jobs/s" for s in sizes)
            lines.append(f"| {name} | {'Dask' if kind == 'dask' else 'local pool'} | {cells} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--jobs", type=int, default=30, help="jobs per burst")
    ap.add_argument("--update", type=Path, help="rewrite the '## Scale-out' section of this file")
    args = ap.parse_args()
    sizes = [1, 2]
    r = measure(sizes, args.jobs)
    text = section(r, sizes, args.jobs)
    print(text)
    if args.update:
        write_section(args.update, text)


if __name__ == "__main__":
    main()
