"""The viewer in a real browser (Debian's chromium, headless, WebGL on SwiftShader) against a
real ``costate serve`` solving for real: the job list, a finished bunt, a running bunt whose
mesh iterations land while the page is open, two browsers on one job, downloads, overlays,
and the viewer's resources released when the last browser leaves."""

from __future__ import annotations

import io
import json
import time

import httpx
import pytest

from .helpers import (assert_panel_titles, close_toasts, node_bytes, open_viewer, port_open, pose, scene_names,
                      submit, wait_for, wait_for_nodes)

VEHICLE = "/solutions/m0/vehicle"
BUNT_NODES = ["/solutions/m0/path/cruise", "/solutions/m0/path/bunt", "/solutions/m0/nodes/cruise",
              "/solutions/m0/nodes/bunt", VEHICLE, "/grid"]


@pytest.fixture(scope="module")
def bunt(server) -> str:
    """A bunt job, solved (a few seconds of solve time)."""
    with server.client() as c:
        job_id = submit(c, {"problem": "bunt"})
        job = wait_for(c, job_id, timeout=240)
    assert job["status"] == "succeeded", job
    return job_id


def _viewer_status(server) -> list[dict]:
    return httpx.get(server.url + "/viewer/status", timeout=10).json()["viewers"]


def _status_of(server, job_id: str) -> list[dict]:
    return [v for v in _viewer_status(server) if v["jobs"] == [job_id]]


def _moved(a: list[float] | None, b: list[float] | None, tol: float = 1e-3) -> bool:
    return a is not None and b is not None and max(abs(x - y) for x, y in zip(a[:3], b[:3])) > tol


def _wait_pose_change(page, before, timeout: float = 20.0) -> list[float]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        now = pose(page, VEHICLE)
        if _moved(before, now):
            return now
        page.wait_for_timeout(200)
    raise AssertionError(f"the marker did not move from {before}")


# ----------------------------------------------------------------------- the job list
def test_index_lists_jobs_and_follows_them(server, new_context):
    ctx, _ = new_context()
    page = ctx.new_page()
    page.goto(server.url + "/")
    page.wait_for_function("() => document.body.dataset.updated !== undefined", timeout=20000)
    with server.client() as c:
        job_id = submit(c, {"problem": "brachistochrone"})
        # The page polls: the new job shows up, then its end, without a reload.
        row = page.locator(f"tr[data-job='{job_id}']")
        row.wait_for(timeout=20000)
        page.wait_for_selector(f"tr[data-job='{job_id}'][data-status='succeeded']", timeout=120000)
        job = c.get(f"/jobs/{job_id}").json()
    text = row.inner_text()
    assert "brachistochrone" in text and "succeeded" in text
    assert f"{job['result']['objective']:.6f}"[:6] in text  # objective shown
    hrefs = row.locator("a").evaluate_all("els => els.map(e => e.getAttribute('href'))")
    assert f"/jobs/{job_id}/viewer/" in hrefs and f"/jobs/{job_id}/solution" in hrefs
    assert f"/jobs/{job_id}/events" in hrefs
    # The problem menu of the submit form comes from GET /problems.
    assert page.locator("#problem option[value='bunt']").count() == 1


# ----------------------------------------------------------------------- a finished job
def test_finished_bunt_scene_slider_playback_and_screenshot(server, bunt, new_context):
    from PIL import Image
    import numpy as np

    ctx, _ = new_context()
    page = ctx.new_page()
    open_viewer(page, f"{server.url}/jobs/{bunt}/viewer/")
    wait_for_nodes(page, BUNT_NODES)
    names = scene_names(page)
    for n in BUNT_NODES + ["/solutions/m0/events/boundary_1", "/axes/x"]:
        assert n in names, (n, names)
    body = page.locator("body").inner_text()
    assert "succeeded" in body and "bunt" in body

    # The slider moves the marker: to the end, and back to the start.
    page.wait_for_function("(n) => window.__viserMutable.nodePoseData[n] !== undefined", arg=VEHICLE)
    start = pose(page, VEHICLE)
    slider = page.get_by_role("slider").first
    # Its ends are rounded to its step (issue 21: it ended at 119.995987).
    assert slider.get_attribute("aria-valuemax") == "120"
    assert page.locator(".mantine-Slider-markLabel").all_inner_texts() == ["0", "120"]
    slider.focus()
    page.keyboard.press("End")
    end = _wait_pose_change(page, start)
    page.keyboard.press("Home")
    back = _wait_pose_change(page, end)
    assert max(abs(x - y) for x, y in zip(back[:3], start[:3])) < 1e-6
    # Attitude: the marker turns with the trajectory (yaw psi, pitch gamma + alpha).
    assert max(abs(x - y) for x, y in zip(end[3:], start[3:])) > 1e-2

    # Play moves it by itself; pause stops it.
    page.get_by_role("button", name="Play").click()
    playing = _wait_pose_change(page, back)
    page.get_by_role("button", name="Pause").click()
    page.get_by_role("button", name="Play").wait_for(timeout=20000)
    # Updates already on their way may still land: paused means the marker comes to rest and stays.
    deadline, paused = time.monotonic() + 20, pose(page, VEHICLE)
    while True:
        page.wait_for_timeout(1000)
        now = pose(page, VEHICLE)
        if not _moved(paused, now, 1e-9):
            break
        assert time.monotonic() < deadline, "the marker keeps moving after Pause"
        paused = now
    assert _moved(back, paused) and playing is not None

    # The 2D panels: every state, control and costate against time.
    expected = {"States": ["x · downrange [m]", "y · crossrange [m]", "z · down [m]", "v [m/s]", "gamma [rad]",
                           "psi [rad]"],
                "Controls": ["alpha [rad]", "beta [rad]", "T [N]", "s [m]"],
                "Costates": ["λ_x · downrange", "λ_v", "λ_gamma", "λ_psi"]}
    assert_panel_titles(page, expected)

    # A screenshot that is not blank: the scene area holds both phases' colours.
    page.get_by_role("tab", name="States", exact=True).click()
    close_toasts(page)
    page.wait_for_timeout(500)
    png = page.screenshot(clip={"x": 0, "y": 0, "width": 950, "height": 900})
    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    bg = a[3, 3]
    assert (np.abs(a - bg).sum(axis=2) > 30).mean() > 0.01
    r, g, b = a[..., 0], a[..., 1], a[..., 2]
    assert ((b - r > 50) & (b >= g)).sum() > 200, "no blue (phase 'cruise') pixels"
    assert ((r - b > 100) & (r > g + 30)).sum() > 200, "no orange (phase 'bunt') pixels"


#: in the page before its own scripts: when the solution's path, the grid and the first 2D plot are
#: first seen (sampled every 5 ms)
FIRST_SEEN = """
window.__seen = {};
const t0 = performance.now();
const look = () => {
  const m = window.__seen, tree = window.__viserSceneTree && window.__viserSceneTree.getState();
  if (tree && m.path === undefined && Object.keys(tree).some(n => n.startsWith('/solutions/m0/path/')))
    m.path = performance.now() - t0;
  if (tree && m.grid === undefined && '/grid' in tree) m.grid = performance.now() - t0;
  if (m.plot === undefined && document.querySelector('.u-title')) m.plot = performance.now() - t0;
  if (m.path === undefined || m.grid === undefined || m.plot === undefined) setTimeout(look, 5);
};
setTimeout(look, 5);
"""


def test_the_solution_is_drawn_before_the_decorations_and_the_panels(server, bunt, new_context):
    """Issue 21: the scene as soon as the page loads, the solution first: its path reaches the browser
    before the grid and the axis labels, and before the first 2D plot."""
    ctx, _ = new_context()
    page = ctx.new_page()
    page.add_init_script(FIRST_SEEN)
    page.goto(f"{server.url}/jobs/{bunt}/viewer/")
    page.wait_for_function("() => ['path', 'grid', 'plot'].every(k => window.__seen[k] !== undefined)",
                           timeout=120_000)
    seen = page.evaluate("() => window.__seen")
    assert seen["path"] <= seen["grid"] and seen["path"] <= seen["plot"], seen
    names = [n for n in scene_names(page) if n != "/WorldAxes"]  # (viser's own, before anything)
    first_path = next(k for k, n in enumerate(names) if n.startswith("/solutions/m0/path/"))
    assert first_path < names.index("/grid") and first_path < names.index("/axes/x"), names


def test_second_browser_sees_the_same_scene_and_leaving_releases_the_viewer(server, bunt, new_context,
                                                                           playwright_sync):
    from .helpers import VIEWPORT, Outside, launch

    url = f"{server.url}/jobs/{bunt}/viewer/"
    ctx1, _ = new_context()
    other = launch(playwright_sync)  # a second browser process of its own
    try:
        ctx2 = other.new_context(viewport=VIEWPORT)
        outside2 = Outside()
        outside2.attach(ctx2)
        _two_browsers(server, bunt, url, ctx1, ctx2)
        assert outside2.requests == [] and outside2.sockets == []
    finally:
        other.close()


def _two_browsers(server, bunt, url, ctx1, ctx2):
    from .helpers import listening_ports

    # an earlier test's viewer of this job, idle, is evicted first (3 s): its port must not count as
    # one that was there before
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and _status_of(server, bunt):
        time.sleep(0.3)
    assert _status_of(server, bunt) == []
    p1, p2 = ctx1.new_page(), ctx2.new_page()
    before = listening_ports(server.proc.pid)
    open_viewer(p1, url)
    wait_for_nodes(p1, BUNT_NODES)
    open_viewer(p2, url)
    wait_for_nodes(p2, BUNT_NODES)

    def ours(names):
        return sorted(n for n in names if n.startswith(("/solutions", "/grid", "/axes")))

    assert ours(scene_names(p1)) == ours(scene_names(p2))
    status = _status_of(server, bunt)
    assert len(status) == 1 and status[0]["clients"] == 2
    assert "port" not in status[0]  # viser's own port is the forwarder's alone (web.viser_guard)
    ports = listening_ports(server.proc.pid) - before
    assert len(ports) == 1 and all(port_open(p) for p in ports)

    # One scene, one time: the slider in the first browser moves the marker in the second.
    before = pose(p2, VEHICLE)
    p1.get_by_role("slider").first.focus()
    p1.keyboard.press("End")
    _wait_pose_change(p1, before)
    after = _wait_pose_change(p2, before)
    p1.wait_for_timeout(300)
    assert max(abs(x - y) for x, y in zip(pose(p1, VEHICLE), pose(p2, VEHICLE))) < 1e-6, after

    # Closing every browser releases the viewer: its thread, its viser server and its port.
    ctx1.close()
    ctx2.close()
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and _status_of(server, bunt):
        time.sleep(0.3)
    assert _status_of(server, bunt) == []
    assert not any(port_open(p) for p in ports)


def test_downloads(server, bunt, new_context):
    with server.client() as c:
        csv_api = c.get(f"/jobs/{bunt}/solution", params={"format": "csv"}).text
        doc_api = c.get(f"/jobs/{bunt}/solution").json()
        snap = c.get(f"/jobs/{bunt}/viewer/snapshot.html")
        doc = c.get(f"/jobs/{bunt}/viewer/solution.json")
        csv = c.get(f"/jobs/{bunt}/viewer/solution.csv")
    assert snap.status_code == 200 and snap.headers["content-type"].startswith("text/html")
    assert "__VISER_EMBED_DATA__" in snap.text and "http://" not in snap.text.split("<script")[0].replace(
        "http://www.w3.org", "")
    assert doc.json() == doc_api
    assert csv.text == csv_api and csv.text.startswith("phase,time,")

    ctx, _ = new_context()
    page = ctx.new_page()
    open_viewer(page, f"{server.url}/jobs/{bunt}/viewer/")
    wait_for_nodes(page, BUNT_NODES)
    close_toasts(page)
    page.get_by_text("Download", exact=True).click()
    with page.expect_download(timeout=30000) as got:
        page.get_by_role("button", name="Solution (CSV)").click()
    path = got.value.path()
    assert got.value.suggested_filename.endswith(".csv")
    assert open(path).read() == csv_api
    with page.expect_download(timeout=60000) as got:
        page.get_by_role("button", name="Scene snapshot (HTML)").click()
    html = open(got.value.path()).read()
    assert "__VISER_EMBED_DATA__" in html and got.value.suggested_filename.endswith(".html")


# ----------------------------------------------------------------------- a running job
def test_running_job_scene_follows_the_mesh_iterations(server, new_context):
    with server.client() as c:
        # A tight mesh tolerance keeps the bunt refining for a while.
        job_id = submit(c, {"problem": "bunt", "options": {"mesh": {"tolerance": 1e-8}}})
        try:
            wait_for(c, job_id, ("running",), timeout=120)
            ctx, _ = new_context()
            page = ctx.new_page()
            open_viewer(page, f"{server.url}/jobs/{job_id}/viewer/")
            page.wait_for_function("() => document.body.innerText.includes('running')", timeout=60000)
            wait_for_nodes(page, ["/solutions/m0/nodes/cruise", VEHICLE], timeout=120)
            first = node_bytes(page, "/solutions/m0/nodes/cruise")
            shown = page.evaluate("() => (document.body.innerText.match(/shown: mesh iteration (\\d+)/) || [])[1]")
            assert first > 0 and shown is not None
            assert "max error" in page.locator("body").inner_text()  # the iteration and its error
            # The next mesh iteration lands: its document replaces the last one in the scene (on a fast
            # machine that may be the final document, the last iteration's).
            page.wait_for_function(
                "([n, b, it]) => { const s = window.__viserSceneTree.getState()[n];"
                " const text = document.body.innerText;"
                " const m = text.match(/shown: mesh iteration (\\d+)/);"
                " return s && s.message.props.points.byteLength !== b &&"
                " ((m && m[1] !== it) || text.includes('succeeded')); }",
                arg=["/solutions/m0/nodes/cruise", first, shown], timeout=150000)
            job = c.get(f"/jobs/{job_id}").json()
            status = [v for v in _viewer_status(server) if v["jobs"] == [job_id]]
            assert status and status[0]["updates"] >= 1
            if job["status"] == "running":
                assert status[0]["documents"] == ["live"]
        finally:
            r = c.post(f"/jobs/{job_id}/cancel")
            assert r.status_code in (202, 409)


# ----------------------------------------------------------------------- several jobs
def test_overlay_of_two_jobs(server, new_context):
    with server.client() as c:
        a = submit(c, {"problem": "brachistochrone"})
        b = submit(c, {"problem": "brachistochrone", "parameters": {"xf": 4.0}})
        for j in (a, b):
            assert wait_for(c, j, timeout=120)["status"] == "succeeded"
        r = c.get("/viewer/", params={"jobs": f"{a},{b}"}, follow_redirects=False)
        assert r.status_code == 307 and r.headers["location"] == f"/jobs/{a},{b}/viewer/"
        doc = c.get(f"/jobs/{a},{b}/viewer/solution.json").json()
        assert set(doc) == {a, b}
    ctx, _ = new_context()
    page = ctx.new_page()
    open_viewer(page, f"{server.url}/viewer/?jobs={a},{b}")
    wait_for_nodes(page, ["/solutions/m0/path/descent", "/solutions/m1/path/descent",
                          "/solutions/m0/vehicle", "/solutions/m1/vehicle"])
    body = page.locator("body").inner_text()
    assert a[:8] in body and b[:8] in body  # the table of key figures names both
    # One checkbox per member: unticking hides that member's frame.
    box = page.get_by_role("checkbox", name=f"brachistochrone {b[:8]}")
    box.click()
    page.wait_for_function("() => window.__viserSceneTree.getState()['/solutions/m1'].visibility === false",
                           timeout=20000)
    assert page.evaluate("() => window.__viserSceneTree.getState()['/solutions/m0'].visibility") is not False


def test_unknown_job_is_404_for_page_and_socket(server):
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    missing = "0123456789abcdef0123456789abcdef"
    r = httpx.get(f"{server.url}/jobs/{missing}/viewer/")
    assert r.status_code == 404 and r.headers["content-type"].startswith("application/problem+json")
    with pytest.raises(InvalidStatus) as err:
        connect(f"ws://127.0.0.1:{server.port}/jobs/{missing}/viewer", subprotocols=["viser-v1.1.1"])
    assert err.value.response.status_code == 404
    assert json.loads(err.value.response.body)["detail"] == f"no job {missing}"


def test_sweep_viewer_overlays_its_members(server, new_context):
    with server.client() as c:
        r = c.post("/sweeps", json={"problem": "brachistochrone", "grid": {"xf": [1.0, 2.0, 3.0]}})
        assert r.status_code == 202, r.text
        sweep_id = r.json()["id"]
        deadline = time.monotonic() + 180
        while (sweep := c.get(f"/sweeps/{sweep_id}").json())["status"] not in ("succeeded", "failed", "cancelled"):
            assert time.monotonic() < deadline, sweep["status"]
            time.sleep(0.3)
        assert sweep["status"] == "succeeded", sweep
        members = [m["id"] for m in sweep["members"]]
        doc = c.get(f"/sweeps/{sweep_id}/viewer/solution.json").json()
        assert set(doc) == set(members)
        missing = "0123456789abcdef0123456789abcdef"
        assert c.get(f"/sweeps/{missing}/viewer/").status_code == 404
    ctx, _ = new_context()
    page = ctx.new_page()
    open_viewer(page, f"{server.url}/sweeps/{sweep_id}/viewer/")
    wait_for_nodes(page, [f"/solutions/m{i}/path/descent" for i in range(3)] +
                   [f"/solutions/m{i}/vehicle" for i in range(3)])
    body = page.locator("body").inner_text()
    assert f"sweep {sweep_id[:8]} of brachistochrone" in body
    for label in ("xf=1", "xf=2", "xf=3"):
        assert page.get_by_role("checkbox", name=label).count() == 1
    # The members' start labels (one point for all three) say whose they are and stack, not overprint.
    starts = [f"/solutions/m{i}/labels/boundary_0" for i in range(3)]
    wait_for_nodes(page, starts)
    texts = page.evaluate("(ns) => ns.map(n => window.__viserSceneTree.getState()[n].message.props.text)", starts)
    assert texts == [f"xf={k}: descent starts · t = 0" for k in (1, 2, 3)]
    heights = [pose(page, n)[2] for n in starts]
    assert heights[0] < heights[1] < heights[2], heights


def test_a_ringing_control_shows_as_a_note(server, new_context):
    # flight-level-climb without its control regularization: theta zigzags on its singular arc. A single
    # start (search.strategy local) returns the zigzag and the viewer's header says so with the remedy;
    # the default search repairs the arc and the header says how
    with server.client() as c:
        options = {"nlp.control_regularization": 0, "mesh.tolerance": 1e-5}
        local = submit(c, {"problem": "flight-level-climb", "options": {**options, "search.strategy": "local"}})
        robust = submit(c, {"problem": "flight-level-climb", "options": options})
        assert wait_for(c, local, timeout=240)["status"] == "succeeded"
        assert wait_for(c, robust, timeout=240)["status"] == "succeeded"
    ctx, _ = new_context()
    page = ctx.new_page()
    open_viewer(page, f"{server.url}/jobs/{local}/viewer/")
    page.wait_for_function("() => document.body.innerText.includes('zigzags')", timeout=30000)
    body = page.locator("body").inner_text()
    assert "note: control theta of phase climb zigzags" in body and "control_regularization" in body
    open_viewer(page, f"{server.url}/jobs/{robust}/viewer/")
    page.wait_for_function("() => document.body.innerText.includes('singular arc')", timeout=30000)
    body = page.locator("body").inner_text()
    assert "zigzags" not in body and "solved with nlp.control_regularization" in body
