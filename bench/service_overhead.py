"""The service's own overhead: submit latency, queue-to-start delay, jobs per second, and real
problems through the service against the same solves in one warm process.

    python bench/service_overhead.py                      # prints a table
    python bench/service_overhead.py --update BENCHMARKS.md   # also rewrites its section there
    python bench/service_overhead.py --no-sweep           # without the (minutes long) sweep rows

Starts real servers (``costate serve``) in a temporary directory on free ports:
one without workers for the submit latency (API + store only), one with 2 workers
for the queue-to-start delay and the throughput (a trivial problem: one state, one
control, 2 x 3 collocation points, no mesh refinement, so that what is measured is
the service, not the solver), and servers with 1 worker (so that a solve has both
cores, as in one process) for the real problems: the bunt, F-8 and Goddard as a
first job of their structure and a second with other parameters, with the fork
server's built NLPs shared (the default) and without (``shared_nlps`` false), each
against the same two solves in this process (warmed up like the fork server); and
the Table 3 sweep (bunt, W = 0 .. 1 step 0.25) through the service against the same
unit of work in this process, with what the worker relayed to the store, as now and
as before issue 20 (every live document and progress event, followed or not).
A job's time is the server's own: created -> finished.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

import httpx

from service.status import TERMINAL

from sections import write_section

TRIVIAL = {
    "name": "trivial",
    "phases": [{"name": "p", "time": {"t0": 0, "tf": 1}, "states": {"x": {"initial": 0, "final": 1, "lower": -10, "upper": 10}},
                "controls": {"u": {"lower": -10, "upper": 10}}, "dynamics": {"x": "u"}, "integrals": {"energy": "u^2"},
                "mesh": {"intervals": 2, "points": 3}}],
    "objective": {"minimize": "p.energy"},
    "options": {"mesh": {"max_iterations": 0}},
}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    def __init__(self, data_dir: Path, workers: int, env: dict[str, str] | None = None, log: bool = False):
        """``log``: the server's output (level info) in ``data_dir/server.log``, read by :meth:`swaps`."""
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        cmd = [sys.executable, "-m", "service.cli", "serve", "--port", str(self.port), "--data-dir", str(data_dir),
               "--workers", str(workers), "--log-level", "info" if log else "warning"]
        env = {**os.environ, "COSTATE_SUBMIT_RATE": "1000", "COSTATE_SUBMIT_BURST": "100000", **(env or {})}
        self.log_path = Path(data_dir) / "server.log"
        out = subprocess.DEVNULL
        if log:
            Path(data_dir).mkdir(parents=True, exist_ok=True)
            out = open(self.log_path, "ab")
        self.proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True)
        if log:
            out.close()
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                if httpx.get(self.url + "/ready", timeout=2).status_code == 200:
                    return
            except httpx.TransportError:
                time.sleep(0.1)
        self.stop()
        raise RuntimeError("server did not start")

    def swaps(self) -> int:
        """How often a worker has replaced its idle solve process after its fork server built what jobs built."""
        try:
            return self.log_path.read_text(errors="replace").count("solve processes now fork with")
        except FileNotFoundError:
            return 0

    def wait_swap(self, before: int, timeout: float = 300.0) -> float:
        """Seconds until one more such replacement (0 at once when the server does not log)."""
        t = time.perf_counter()
        while self.swaps() <= before and time.perf_counter() - t < timeout:
            time.sleep(0.05)
        return time.perf_counter() - t

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def ts(text: str) -> float:
    return datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()


def wait_all(c: httpx.Client, ids: list[str], timeout: float = 600) -> dict[str, dict]:
    pending, done = set(ids), {}
    deadline = time.monotonic() + timeout
    while pending:
        if time.monotonic() > deadline:
            raise TimeoutError(f"{len(pending)} jobs unfinished")
        page = c.get("/jobs", params=[("status", s) for s in TERMINAL] + [("limit", 200)]).json()
        for j in page["items"]:
            if j["id"] in pending:
                pending.discard(j["id"])
                done[j["id"]] = j
        if pending:
            time.sleep(0.05)
    return done


def pct(values: list[float], q: float) -> float:
    values = sorted(values)
    return values[min(len(values) - 1, int(round(q * (len(values) - 1))))]


def burst(srv: "Server", n: int) -> tuple[float, float]:
    """(seconds, jobs per second) from the first submit to the last finish of ``n`` jobs."""
    with httpx.Client(base_url=srv.url, timeout=30) as c:
        t = time.perf_counter()
        ids = [c.post("/jobs", json={"spec": TRIVIAL}).json()["id"] for _ in range(n)]
        done = wait_all(c, ids)
        elapsed = time.perf_counter() - t
    assert all(j["status"] == "succeeded" for j in done.values()), [j["error"] for j in done.values()]
    return elapsed, n / elapsed


#: (label, first job, second job with other parameters): request bodies of POST /jobs
def cases() -> list[tuple[str, dict, dict]]:
    from problems import library

    goddard = library.get("goddard").model_dump(mode="json", by_alias=True, exclude_none=True)
    goddard["phases"][0]["time"]["tf"]["upper"] = 0.9
    return [("bunt", {"problem": "bunt", "parameters": {"W": 0.5}}, {"problem": "bunt", "parameters": {"W": 0.75}}),
            ("F-8", {"problem": "f8"}, {"problem": "f8", "parameters": {"x1_0": 0.45}}),
            ("Goddard", {"problem": "goddard"}, {"spec": goddard})]


def in_process_solve(body: dict) -> float:
    from problems import library, validate
    from solvers import solve

    spec = library.get(body["problem"]) if "problem" in body else validate(body["spec"])
    t = time.perf_counter()
    solve(spec, parameters=body.get("parameters"))
    return time.perf_counter() - t


def in_process_jobs() -> dict[str, float]:
    """The cases' two solves each, one after the other in this process, after the fork server's warm-up."""
    from service.workers.solve_process import warm_up

    warm_up()
    out = {}
    for label, first, second in cases():
        out[f"{label}/first"] = in_process_solve(first)
        out[f"{label}/second"] = in_process_solve(second)
        print(f"in process {label}: {out[label + '/first']:.2f} s, {out[label + '/second']:.2f} s", file=sys.stderr)
    return out


def run_job(c: httpx.Client, body: dict) -> dict:
    job = c.post("/jobs", json=body).json()
    done = wait_all(c, [job["id"]])[job["id"]]
    assert done["status"] == "succeeded", done
    return done


def service_jobs(tmp: Path, name: str, env: dict[str, str] | None = None) -> dict[str, float]:
    """The cases through a fresh server with one worker: first and second job, created -> finished."""
    out = {}
    shared = (env or {}).get("COSTATE_SHARED_NLPS", "true") != "false"
    srv = Server(tmp / name, workers=1, env=env, log=shared)
    try:
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            for label, first, second in cases():
                for which, body in (("first", first), ("second", second)):
                    before = srv.swaps()
                    done = run_job(c, body)
                    out[f"{label}/{which}"] = ts(done["finished_at"]) - ts(done["created_at"])
                    found = re.search(r"(\d+) models and (\d+) NLPs found built", c.get(f"/jobs/{done['id']}/log").text)
                    out[f"{label}/{which}/found"] = float(int(found.group(2)) if found else -1)
                    if shared and which == "first":  # the fork server builds it again, in the background
                        out[f"{label}/learn"] = srv.wait_swap(before)
                print(f"service ({name}) {label}: {out[label + '/first']:.2f} s, {out[label + '/second']:.2f} s",
                      file=sys.stderr)
    finally:
        srv.stop()
    return out


SWEEP_W = [0.0, 0.25, 0.5, 0.75, 1.0]
RELAYED = re.compile(r"costate worker: relayed to the store (\d+) progress messages \((\d+) bytes\) "
                     r"and (\d+) live documents \((\d+) bytes\)")


def service_sweep(tmp: Path, name: str, env: dict[str, str] | None = None) -> dict[str, float]:
    """The Table 3 sweep through a fresh server with one worker: created -> finished of its unit of
    work, and what its worker relayed to the store (from the unit's log)."""
    srv = Server(tmp / name, workers=1, env=env)
    try:
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            r = c.post("/sweeps", json={"problem": "bunt", "grid": {"W": SWEEP_W}, "outputs": ["objective"]})
            r.raise_for_status()
            sid = r.json()["id"]
            while (sw := c.get(f"/sweeps/{sid}").json())["status"] not in TERMINAL:
                time.sleep(0.1)
            unit_id = sw["unit"]["id"] if isinstance(sw["unit"], dict) else sw["unit"]
            while (unit := c.get(f"/jobs/{unit_id}").json())["status"] not in TERMINAL:  # (not in GET /jobs)
                time.sleep(0.1)
            m = RELAYED.search(c.get(f"/jobs/{unit['id']}/log").text)
    finally:
        srv.stop()
    out = {"seconds": ts(unit["finished_at"]) - ts(unit["created_at"])}
    if m:
        out.update(zip(("messages", "bytes", "documents", "document_bytes"), map(float, m.groups())))
    print(f"sweep ({name}): {out}", file=sys.stderr)
    return out


def in_process_sweep() -> float:
    from problems import library
    from solvers import cache
    from solvers.parallel import processes
    from solvers.sweep import solve_sweep

    cache.clear()
    t = time.perf_counter()
    solve_sweep(library.get("bunt"), [{"W": w} for w in SWEEP_W], processes=processes(0))
    return time.perf_counter() - t


def fresh_first_job(tmp: Path) -> float:
    """Created -> claimed of the first job on a fresh server, submitted as soon as it is ready."""
    srv = Server(tmp / "fresh-first", workers=2)
    try:
        with httpx.Client(base_url=srv.url, timeout=30) as c:
            done = run_job(c, {"spec": TRIVIAL})
    finally:
        srv.stop()
    return ts(done["started_at"]) - ts(done["created_at"])


def measure_jobs(sweep: bool) -> dict[str, float]:
    """The real problems (and the sweep) through the service against one process."""
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="costate-bench-") as tmp:
        tmp_path = Path(tmp)
        out["fresh_first_ms"] = fresh_first_job(tmp_path) * 1e3
        for k, v in in_process_jobs().items():
            out[f"proc/{k}"] = v
        for k, v in service_jobs(tmp_path, "shared").items():
            out[f"svc/{k}"] = v
        for k, v in service_jobs(tmp_path, "unshared", env={"COSTATE_SHARED_NLPS": "false"}).items():
            out[f"cold/{k}"] = v
        if sweep:
            out["sweep/proc"] = in_process_sweep()
            print(f"sweep in process: {out['sweep/proc']:.2f} s", file=sys.stderr)
            for k, v in service_sweep(tmp_path, "sweep").items():
                out[f"sweep/svc/{k}"] = v
            before = {"COSTATE_RELAY_UNLISTENED": "true", "COSTATE_LIVE_DOCUMENT_SECONDS": "0",
                      "COSTATE_UNFOLLOWED_DOCUMENT_SECONDS": "0"}
            for k, v in service_sweep(tmp_path, "sweep-before", env=before).items():
                out[f"sweep/before/{k}"] = v
    return out


def measure(n_submit: int, n_delay: int, n_burst: int, n_fresh: int) -> dict[str, float]:
    out: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="costate-bench-") as tmp:
        # 1. Submit latency: POST /jobs until the 202 (validated, committed), no workers running.
        srv = Server(Path(tmp) / "api", workers=0)
        try:
            with httpx.Client(base_url=srv.url, timeout=30) as c:
                for _ in range(5):
                    c.post("/jobs", json={"spec": TRIVIAL})
                lat_spec, lat_lib = [], []
                for _ in range(n_submit):
                    t = time.perf_counter()
                    assert c.post("/jobs", json={"spec": TRIVIAL}).status_code == 202
                    lat_spec.append(time.perf_counter() - t)
                    t = time.perf_counter()
                    assert c.post("/jobs", json={"problem": "bunt"}).status_code == 202
                    lat_lib.append(time.perf_counter() - t)
                t = time.perf_counter()
                for _ in range(n_submit):
                    c.get("/health")
                out["health_ms"] = (time.perf_counter() - t) / n_submit * 1e3
        finally:
            srv.stop()
        out["submit_spec_ms_p50"] = statistics.median(lat_spec) * 1e3
        out["submit_spec_ms_p95"] = pct(lat_spec, 0.95) * 1e3
        out["submit_bunt_ms_p50"] = statistics.median(lat_lib) * 1e3

        srv = Server(Path(tmp) / "pool", workers=2)
        try:
            with httpx.Client(base_url=srv.url, timeout=30) as c:
                warm = [c.post("/jobs", json={"spec": TRIVIAL}).json()["id"] for _ in range(4)]
                wait_all(c, warm)
                time.sleep(2.0)  # idle workers: their next solve process is loaded and waiting
                # 2. Queue-to-start (submit to claim) and submit-to-done, one job at a time on an idle pool.
                delays, totals, solves = [], [], []
                for _ in range(n_delay):
                    t = time.perf_counter()
                    job = c.post("/jobs", json={"spec": TRIVIAL}).json()
                    done = wait_all(c, [job["id"]])[job["id"]]
                    totals.append(time.perf_counter() - t)
                    delays.append(ts(done["started_at"]) - ts(done["created_at"]))
                    solves.append(done["result"]["seconds"])
                    time.sleep(0.5)  # an idle pool: the next solve process is forked and waiting
                out["queue_to_start_ms_p50"] = statistics.median(delays) * 1e3
                out["queue_to_start_ms_p95"] = pct(delays, 0.95) * 1e3
                out["submit_to_done_ms_p50"] = statistics.median(totals) * 1e3
                out["solve_process_ms_p50"] = statistics.median(solves) * 1e3
            # 3. Throughput: a burst of jobs, first submit to last finish.
            out["burst_jobs"] = n_burst
            out["burst_seconds"], out["jobs_per_second"] = burst(srv, n_burst)
        finally:
            srv.stop()
        if n_fresh:
            # The same without the fork server: a fresh interpreter (imports and all) per solve.
            srv = Server(Path(tmp) / "fresh", workers=2, env={"COSTATE_FORK_SERVER": "false"})
            try:
                burst(srv, 2)
                out["fresh_jobs"] = n_fresh
                out["fresh_seconds"], out["fresh_jobs_per_second"] = burst(srv, n_fresh)
            finally:
                srv.stop()
    return out


def machine() -> str:
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
            f"Python {platform.python_version()}, SQLite (WAL) store in a temporary directory")


def table(r: dict[str, float]) -> str:
    rows = [
        ("submit latency, spec (validate + commit + 202), p50 / p95",
         f"{r['submit_spec_ms_p50']:.1f} / {r['submit_spec_ms_p95']:.1f} ms"),
        ("submit latency, library problem (bunt), p50", f"{r['submit_bunt_ms_p50']:.1f} ms"),
        ("GET /health round trip", f"{r['health_ms']:.2f} ms"),
        ("queue-to-start delay on an idle pool (created -> claimed), p50 / p95",
         f"{r['queue_to_start_ms_p50']:.1f} / {r['queue_to_start_ms_p95']:.1f} ms"),
        ("submit to finished, trivial problem, p50", f"{r['submit_to_done_ms_p50']:.0f} ms"),
        ("  of which the solve process (job received -> result), p50", f"{r['solve_process_ms_p50']:.0f} ms"),
        (f"throughput, {int(r['burst_jobs'])} trivial jobs at once, 2 workers",
         f"{r['jobs_per_second']:.2f} jobs/s ({r['burst_seconds']:.1f} s)"),
    ]
    if "fresh_jobs" in r:
        rows.append((f"  the same, {int(r['fresh_jobs'])} jobs, a fresh interpreter per solve (fork_server=false)",
                     f"{r['fresh_jobs_per_second']:.2f} jobs/s ({r['fresh_seconds']:.1f} s)"))
    if "fresh_first_ms" in r:
        rows.append(("queue-to-start of the first job on a fresh server, submitted once /ready answers 200",
                     f"{r['fresh_first_ms']:.1f} ms"))
    w = max(len(a) for a, _ in rows)
    lines = [f"| {'measure':{w}} | value |", f"|{'-' * (w + 2)}|-------|"]
    lines += [f"| {a:{w}} | {b} |" for a, b in rows]
    return "\n".join(lines)


def jobs_table(r: dict[str, float]) -> str:
    lines = ["| problem | job | in one process | through the service | service / process | NLPs found built "
             "| the service without shared NLPs (/ process) | first job / second job (service) |",
             "|---|---|---|---|---|---|---|---|"]
    for label, _, _ in cases():
        for which in ("first", "second"):
            k = f"{label}/{which}"
            speedup = (f"{r[f'svc/{label}/first'] / r[f'svc/{label}/second']:.2f}x" if which == "second" else
                       f"(then {r.get(f'svc/{label}/learn', 0):.1f} s until the fork server had built it again)")
            lines.append(f"| {label} | {which} | {r['proc/' + k]:.2f} s | {r['svc/' + k]:.2f} s | "
                         f"{r['svc/' + k] / r['proc/' + k]:.2f}x | {r['svc/' + k + '/found']:.0f} | "
                         f"{r['cold/' + k]:.2f} s ({r['cold/' + k] / r['proc/' + k]:.2f}x) | {speedup} |")
    return "\n".join(lines)


def targets_table(r: dict[str, float]) -> str:
    """Issue 20's "must show" rows: wanted, measured, met."""
    rows = []
    for label, _, _ in cases():
        ratio = r[f"svc/{label}/second"] / r[f"proc/{label}/second"]
        rows.append((f"{label}: second job / the same solve in one warm process", "<= 1.15", f"{ratio:.2f}",
                     ratio <= 1.15))
    for label in ("F-8", "Goddard"):
        ratio = r[f"svc/{label}/first"] / r[f"svc/{label}/second"]
        rows.append((f"{label}: first job / second job", ">= 3", f"{ratio:.2f}", ratio >= 3))
    if "sweep/proc" in r:
        ratio = r["sweep/svc/seconds"] / r["sweep/proc"]
        rows.append(("Table 3 sweep: service / one process", "<= 1.15", f"{ratio:.2f}", ratio <= 1.15))
    rows.append(("queued job on an idle pool: created -> claimed, p95", "<= 50 ms",
                 f"{r['queue_to_start_ms_p95']:.1f} ms", r["queue_to_start_ms_p95"] <= 50))
    lines = ["| target (issue 20) | wanted | measured | met |", "|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c} | {'yes' if ok else '**no**'} |" for a, b, c, ok in rows]
    return "\n".join(lines)


def sweep_table(r: dict[str, float]) -> str:
    if "sweep/proc" not in r:
        return ""
    lines = ["| Table 3 sweep (bunt, W = 0 .. 1 step 0.25) | value |", "|---|---|",
             f"| the unit of work in one process (`solve_sweep`, as many processes as the service gives it) | "
             f"{r['sweep/proc']:.2f} s |",
             f"| through the service (1 worker), created -> finished | {r['sweep/svc/seconds']:.2f} s "
             f"({r['sweep/svc/seconds'] / r['sweep/proc']:.2f}x) |",
             f"| the same relaying as before issue 20 | {r['sweep/before/seconds']:.2f} s "
             f"({r['sweep/before/seconds'] / r['sweep/proc']:.2f}x) |"]
    for key, label in (("svc", "relayed to the store, nobody following"),
                       ("before", "relayed to the store as before issue 20")):
        if f"sweep/{key}/messages" in r:
            lines.append(f"| {label}: progress messages (bytes); live documents (bytes) | "
                         f"{r[f'sweep/{key}/messages']:.0f} ({r[f'sweep/{key}/bytes'] / 1e3:.0f} kB); "
                         f"{r[f'sweep/{key}/documents']:.0f} ({r[f'sweep/{key}/document_bytes'] / 1e6:.2f} MB) |")
    return "\n".join(lines)


SECTION = "## Service overhead"
JOBS_TEXT = ("Real problems, one server with 1 worker (a solve gets both cores, as in one process), one job at a "
             "time: the first job of a structure, then a second with other parameters (bunt W 0.5 -> 0.75, F-8 "
             "x1(0) 0.466 -> 0.45, Goddard tf <= 1 -> 0.9), each against the same two solves one after the other "
             "in one process that has loaded and warmed up the solver as the fork server does. Job times are the "
             "server's, created -> finished. The fork server builds again what a job built (`shared_nlps`), in the "
             "background once nothing is queued; the second job is submitted once the worker has replaced its "
             "idle solve process by one forked after that build (the time it took is given). \"NLPs found "
             "built\" is from the job's log: the solve process's cache hits, its own reuse within the job "
             "included (a search's starts run in forked children, whose hits are not counted). The column without it is a second server with "
             "`COSTATE_SHARED_NLPS=false`.")
#: what the numbers say (measured separately, in one process; see the report of issue 20)
READING = ("Reading: the second job does find its models and NLPs built (its document's `timing.build` is 0; in a separate run the bunt's went 0.53 s -> 0.0 s, Goddard's 0.10 s -> 0.0 s), but the build is a small part of these solves (in one process at load 2: bunt 0.32 s of 2.1 s, Goddard 0.045 s of 0.23 s, the rest IPOPT, the search's starts, mesh estimates and verification), so even in one warm process a second solve is not 3x faster than the first (bunt W 0.75 takes longer than W 0.5; F-8 7.0 -> 6.6 s). The service / process ratios above vary between runs by more than the 1.15 asked (a separate run gave Goddard 0.50 s / 0.33 s solver time in the service against 0.23 / 0.15 s in one process, then 0.59 / 0.50 s against 0.52 / 0.40 s when the load rose): on this shared machine they are not settled either way.")
SWEEP_TEXT = ("The Table 3 sweep as one unit of work through a server with 1 worker, against `solve_sweep` in this "
              "process; and what the worker relayed to the store for the unit and its five members (from the "
              "unit's log) with nobody following the sweep, now and with the relaying of before issue 20 "
              "(`COSTATE_RELAY_UNLISTENED=true`, no rate bound on live documents).")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--submits", type=int, default=100)
    ap.add_argument("--delays", type=int, default=15)
    ap.add_argument("--burst", type=int, default=40)
    ap.add_argument("--fresh", type=int, default=16, help="jobs of the burst without the fork server (0: skip)")
    ap.add_argument("--no-sweep", action="store_true", help="leave out the sweep rows (minutes)")
    ap.add_argument("--update", metavar="BENCHMARKS.md", help="rewrite the 'Service overhead' section of this file")
    args = ap.parse_args()
    load = os.getloadavg()
    started = time.perf_counter()
    r = measure(args.submits, args.delays, args.burst, args.fresh)
    r.update(measure_jobs(not args.no_sweep))
    minutes = (time.perf_counter() - started) / 60
    end_load = os.getloadavg()
    t = targets_table(r) + "\n\n" + table(r) + "\n\n" + jobs_table(r) + "\n\n" + sweep_table(r)
    print(t)
    if args.update:
        body = (f"`python bench/service_overhead.py` on {datetime.now().date()} ({minutes:.1f} min): {machine()}. "
                "Servers are real `costate serve` processes over loopback HTTP. In the first table the job is a "
                "trivial spec (one state, 2 x 3 collocation points, no mesh refinement), so the figures are the "
                "service's, not the solver's. Each solve runs in its own OS process, forked by its worker's fork "
                "server. The machine is shared (2 cores, other sessions' tests running): load average "
                f"{load[0]:.2f} {load[1]:.2f} {load[2]:.2f} when the run started, {end_load[0]:.2f} {end_load[1]:.2f} "
                f"{end_load[2]:.2f} at its end; one repetition each, so read the ratios with that in mind.\n\n"
                + targets_table(r) + "\n\n" + READING + "\n\n" + table(r) + "\n\n" + JOBS_TEXT + "\n\n" + jobs_table(r) + "\n\n" + SWEEP_TEXT + "\n\n"
                + sweep_table(r))
        write_section(Path(args.update), f"{SECTION}\n\n{body}")
        print(f"\nwritten to {args.update}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
