"""Helpers of the viewer's tests: a real ``costate serve`` on a free port, Debian's chromium
through Playwright (never ``playwright install``), and readers of viser's scene in the page."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import httpx

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]
TERMINAL = ("succeeded", "failed", "cancelled")
LOCAL_HOSTS = {"127.0.0.1", "localhost", "[::1]", "::1"}
VIEWPORT = {"width": 1400, "height": 900}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def listening_ports(pid: int) -> set[int]:
    """The TCP ports a process listens on (its socket inodes in /proc/net/tcp*): viser's own ports
    are not shown by /viewer/status."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(target[8:-1])
    ports = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            rows = open(table).read().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            cols = row.split()
            if cols[3] == "0A" and cols[9] in inodes:
                ports.add(int(cols[1].rsplit(":", 1)[1], 16))
    return ports


def port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex(("127.0.0.1", port)) == 0


class Server:
    """``costate serve`` as a child process in its own process group (all of it is killed at the end)."""

    def __init__(self, data_dir: Path, *, workers: int = 2, args: list[str] | None = None,
                 env: dict[str, str] | None = None):
        self.data_dir = Path(data_dir)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.workers, self.args = workers, args or []
        self.env = {"COSTATE_LOG_LEVEL": "warning", **(env or {})}
        self.log_path = self.data_dir / "server.log"
        self.proc: subprocess.Popen | None = None

    def start(self, timeout: float = 60.0) -> "Server":
        self.data_dir.mkdir(parents=True, exist_ok=True)
        exe = shutil.which("costate")
        cmd = [exe] if exe else [sys.executable, "-m", "service.cli"]
        with open(self.log_path, "ab") as log:
            self.proc = subprocess.Popen(
                [*cmd, "serve", "--port", str(self.port), "--data-dir", str(self.data_dir),
                 "--workers", str(self.workers), *self.args],
                stdout=log, stderr=subprocess.STDOUT, env={**os.environ, **self.env}, start_new_session=True)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"server exited with {self.proc.returncode}:\n{self.log()}")
            try:
                if httpx.get(self.url + "/ready", timeout=2).status_code == 200:
                    return self
            except httpx.TransportError:
                pass
            time.sleep(0.2)
        raise RuntimeError(f"server not ready after {timeout} s:\n{self.log()}")

    def log(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")[-6000:]
        except FileNotFoundError:
            return ""

    def stop(self) -> None:
        if self.proc is None:
            return
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)  # leftovers of the group (workers, solves)
        except ProcessLookupError:
            pass
        self.proc.wait(timeout=10)

    def client(self, **kw: Any) -> httpx.Client:
        return httpx.Client(base_url=self.url, timeout=30, **kw)


def submit(client: httpx.Client, body: dict[str, Any]) -> str:
    r = client.post("/jobs", json=body)
    assert r.status_code == 202, r.text
    return r.json()["id"]


def wait_for(client: httpx.Client, job_id: str, statuses: tuple[str, ...] = TERMINAL, timeout: float = 180.0,
              check: Any = None) -> dict[str, Any]:
    deadline = time.monotonic() + timeout
    while True:
        job = client.get(f"/jobs/{job_id}").json()
        if job["status"] in statuses and (check is None or check(job)):
            return job
        if time.monotonic() > deadline:
            raise AssertionError(f"job {job_id} still {job['status']} ({job.get('progress')}) after {timeout} s")
        time.sleep(0.2)


# ------------------------------------------------------------------ the page
class Outside:
    """Playwright request interception: anything not for this machine is recorded and aborted."""

    def __init__(self) -> None:
        self.requests: list[str] = []
        self.sockets: list[str] = []

    def attach(self, context: Any) -> None:
        context.route("**/*", self._route)
        context.on("page", lambda page: page.on("websocket", self._socket))
        for page in context.pages:
            page.on("websocket", self._socket)

    def _route(self, route: Any) -> None:
        url = route.request.url
        if url.startswith(("data:", "blob:", "about:")) or urlsplit(url).hostname in LOCAL_HOSTS:
            route.continue_()
        else:
            self.requests.append(url)
            route.abort()

    def _socket(self, ws: Any) -> None:
        host = urlsplit(ws.url).hostname
        if host not in LOCAL_HOSTS:
            self.sockets.append(ws.url)


def open_viewer(page: Any, url: str, timeout: float = 90.0) -> None:
    """Load a viewer and wait until it is connected and has a scene (WebGL via SwiftShader)."""
    page.goto(url)
    page.wait_for_function(
        "() => window.__viserSceneTree !== undefined && document.body.innerText.length > 0 &&"
        " !document.body.innerText.includes('Connecting')", timeout=timeout * 1000)
    page.wait_for_function("() => Object.keys(window.__viserSceneTree.getState()).some(n => n.startsWith('/'))",
                           timeout=timeout * 1000)


def scene_names(page: Any) -> list[str]:
    return page.evaluate("() => Object.keys(window.__viserSceneTree.getState())")


def wait_for_nodes(page: Any, names: list[str], timeout: float = 60.0) -> None:
    page.wait_for_function("(names) => { const s = window.__viserSceneTree.getState();"
                           " return names.every(n => n in s); }", arg=names, timeout=timeout * 1000)


def pose(page: Any, name: str) -> list[float] | None:
    """Position of a scene node as the page holds it (viser keeps poses outside the tree)."""
    return page.evaluate("(n) => { const p = window.__viserMutable.nodePoseData[n];"
                         " return p ? [...p.position, ...p.wxyz] : null; }", name)


def node_bytes(page: Any, name: str) -> int:
    """Size of a node's points (a stand-in for 'its geometry'), -1 if absent."""
    return page.evaluate("(n) => { const s = window.__viserSceneTree.getState()[n];"
                         " if (!s) return -1; const p = s.message.props.points;"
                         " return p ? (p.byteLength ?? p.length) : 0; }", name)


def close_toasts(page: Any) -> None:
    """Close notifications ('Software WebGL rendering detected') so they stay out of screenshots."""
    for _ in range(5):
        buttons = page.locator(".mantine-Notification-closeButton")
        if buttons.count() == 0:
            return
        try:
            buttons.first.click(timeout=2000)
        except Exception:  # noqa: BLE001 - gone meanwhile
            pass
        page.wait_for_timeout(300)


def launch(playwright: Any) -> Any:
    assert Path(CHROMIUM).exists(), "Debian's chromium is missing (scripts/test.sh installs it)"
    return playwright.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)


def assert_panel_titles(page: Any, expected: dict[str, list[str]]) -> None:
    """Each 2D-panel tab (``"States"``) shows at least these plot titles once clicked."""
    for tab, titles in expected.items():
        page.get_by_role("tab", name=tab, exact=True).click()
        page.wait_for_timeout(300)
        shown = page.locator(".u-title").evaluate_all(
            "els => els.filter(e => e.offsetParent !== null).map(e => e.textContent)")
        assert set(titles) <= set(shown), (tab, shown)
