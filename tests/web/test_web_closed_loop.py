"""A closed-loop job in the viewer, in a real browser against a real ``costate serve`` flying for
real: the flown path beside the open-loop plan, the plan slider scrubbing through the re-solved
plans (each drawn from the state measured at its step), the loop's figures, and the steps and
the flight so far while the loop runs."""

from __future__ import annotations

import re
import time

import pytest

from .helpers import (assert_panel_titles, close_toasts, node_bytes, open_viewer, pose, scene_names, submit, wait_for,
                      wait_for_nodes)

FLOWN = "/solutions/m0/path/track"
FLOWN_NODES = "/solutions/m0/nodes/track"  # a flight's nodes: the LGR points of the periods flown
OPEN_LOOP = "/closed_loop/open_loop/track"
STEPS = 5  # flight-level-gust for 10 s: five periods of 2 s


@pytest.fixture(scope="module")
def flight(server) -> tuple[str, dict]:
    """A closed-loop job of a library case, flown to the end, and its document."""
    with server.client() as c:
        job_id = submit(c, {"case": "flight-level-gust", "closed_loop": {"duration": 2.0 * STEPS}})
        job = wait_for(c, job_id, timeout=300)
        assert job["status"] == "succeeded", job
        doc = c.get(f"/jobs/{job_id}/solution").json()
    assert [s["step"] for s in doc["closed_loop"]["steps"]] == list(range(STEPS))
    return job_id, doc


def plan_nodes(page) -> list[str]:
    return sorted(n for n in scene_names(page) if n.startswith("/closed_loop/plan/"))


def test_flown_path_open_loop_plan_and_plan_slider(server, flight, new_context):
    job_id, doc = flight
    plans = [p["step"] for p in doc["closed_loop"]["plans"]]
    assert plans == list(range(STEPS))
    ctx, _ = new_context()
    page = ctx.new_page()
    open_viewer(page, f"{server.url}/jobs/{job_id}/viewer/")
    first = [f"/closed_loop/plan/step_{plans[0]}", f"/closed_loop/plan/measured_{plans[0]}"]
    wait_for_nodes(page, [FLOWN, OPEN_LOOP, *first])
    assert plan_nodes(page) == sorted(first)  # one plan at a time

    body = page.locator("body").inner_text()
    assert "closed loop (ocp)" in body and f"{STEPS} steps of 2 s" in body
    assert "real-time factor" in body and "median re-solve" in body
    assert "tracking error" in body
    loop = doc["closed_loop"]
    violated = sorted((k for k, v in loop["violations"].items() if v and k not in loop["auxiliary_constraints"]),
                      key=lambda k: -loop["violations"][k])
    assert ("largest violations: " + violated[0] if violated else "no constraint violated on the flight") in body
    assert "plan of step 0 from t = 0" in body

    # The plan slider (the second slider: the first is the time) picks the last plan: its line and
    # its measured state replace the first's, and the time cursor goes to its step.
    marker = "/solutions/m0/vehicle"
    page.wait_for_function("(n) => window.__viserMutable.nodePoseData[n] !== undefined", arg=marker)
    start_marker = pose(page, marker)
    start_measured = pose(page, first[1])
    page.get_by_role("slider").nth(1).focus()
    page.keyboard.press("End")
    last = [f"/closed_loop/plan/step_{plans[-1]}", f"/closed_loop/plan/measured_{plans[-1]}"]
    wait_for_nodes(page, last)
    page.wait_for_function("(names) => names.every(n => !(n in window.__viserSceneTree.getState()))",
                           arg=first, timeout=20000)
    assert plan_nodes(page) == sorted(last)
    assert f"plan of step {plans[-1]} from t = {doc['closed_loop']['plans'][-1]['t']:.6g}" in \
        page.locator("body").inner_text()
    end_measured = pose(page, last[1])
    assert max(abs(a - b) for a, b in zip(start_measured[:3], end_measured[:3])) > 1e-3
    deadline = time.monotonic() + 20
    while max(abs(a - b) for a, b in zip(pose(page, marker)[:3], start_marker[:3])) < 1e-3:
        assert time.monotonic() < deadline, "the time cursor did not follow the plan slider"
        page.wait_for_timeout(200)

    # And back to the first plan.
    page.keyboard.press("Home")
    wait_for_nodes(page, first)
    page.wait_for_function("(names) => names.every(n => !(n in window.__viserSceneTree.getState()))",
                           arg=last, timeout=20000)


def test_running_loop_shows_the_steps_and_the_flight_so_far(server, new_context):
    with server.client() as c:
        # 4000 periods of 0.01 s (a warm step takes ~10 ms on a quiet machine, so the loop runs for tens
        # of seconds): long enough to watch, cancelled at the end.
        job_id = submit(c, {"case": "flight-level-gust", "closed_loop": {"period": 0.01, "max_steps": 4000}})
        ctx, _ = new_context()
        page = ctx.new_page()
        open_viewer(page, f"{server.url}/jobs/{job_id}/viewer/")
        pattern = re.compile(r"steps so far: (\d+) of (\d+)")
        counts, flown = [], []
        deadline = time.monotonic() + 240
        while len(set(counts)) < 2 or len(set(flown)) < 2:
            assert time.monotonic() < deadline, page.locator("body").inner_text()
            found = pattern.search(page.locator("body").inner_text())
            if found:
                counts.append(int(found.group(1)))
                assert int(found.group(2)) == 4000
            if node_bytes(page, FLOWN_NODES) > 0:
                flown.append(node_bytes(page, FLOWN_NODES))
            page.wait_for_timeout(300)
        assert counts == sorted(counts)  # the count grows as steps land
        assert flown == sorted(flown)  # and the flight drawn grows with it, about once a second
        assert c.get(f"/jobs/{job_id}").json()["status"] == "running"
        names = scene_names(page)
        assert FLOWN in names and OPEN_LOOP in names  # the flight so far beside the open-loop plan
        body = page.locator("body").inner_text()
        assert "running" in body and "shown: the flight so far" in body
        assert "closed loop (ocp)" in body  # the figures of the flight so far, under the steps
        listing = ctx.new_page()  # the job list says where the loop is
        listing.goto(server.url + "/")
        listing.wait_for_function(
            "(id) => { const r = document.querySelector(`tr[data-job='${id}']`);"
            " return r && /step \\d+\\/4000/.test(r.innerText); }", arg=job_id, timeout=30000)
        assert c.post(f"/jobs/{job_id}/cancel").status_code == 202
        assert wait_for(c, job_id, timeout=60)["status"] == "cancelled"


def test_index_submits_a_closed_loop_case_and_marks_its_row(server, new_context):
    from problems import library

    ctx, _ = new_context()
    page = ctx.new_page()
    page.goto(server.url + "/")
    page.wait_for_function("() => document.body.dataset.updated !== undefined", timeout=20000)
    for name in library.closed_loop_cases():
        page.locator(f"#problem option[value='case:{name}']").wait_for(state="attached", timeout=20000)
    with server.client() as c:
        before = {j["id"] for j in c.get("/jobs", params={"limit": 200}).json()["items"]}
    page.select_option("#problem", "case:flight-level-gust")
    page.get_by_role("button", name="Submit").click()
    deadline, new = time.monotonic() + 240, []
    while not new:
        assert time.monotonic() < deadline, "the submitted case did not show up as a finished closed-loop row"
        page.wait_for_timeout(500)
        rows = page.locator("tr[data-kind='closed-loop'][data-status='succeeded']").evaluate_all(
            "els => els.map(e => [e.dataset.job, e.innerText])")
        new = [(j, text) for j, text in rows if j not in before]
    job_id, text = new[0]
    assert "flight-level-tracking (closed loop)" in text
    with server.client() as c:
        job = c.get(f"/jobs/{job_id}").json()
    assert job["kind"] == "closed-loop" and job["closed_loop"]["controller"]["horizon"]["kind"] == "receding"


def test_the_three_stacv_controllers_of_an_experiment_overlay(server, new_context, tmp_path):
    """Case 2 (the joint road, shortened to 4 s: past the terrain change at t = 3 s) under the
    hierarchy, PID and OPT as one overlay: three flown paths, members named by their controller, the
    attitude, pressures and the recorded outputs (load ratio, fan speed, the driver's command) as panels."""
    import io

    import numpy as np
    from PIL import Image

    with server.client() as c:
        ids = [submit(c, {"case": f"stacv-joint-road{s}", "closed_loop": {"duration": 4.0}})
               for s in ("", "-pid", "-opt")]
        for j in ids:
            assert wait_for(c, j, timeout=300)["status"] == "succeeded"
    ctx, _ = new_context()
    page = ctx.new_page()
    open_viewer(page, f"{server.url}/jobs/{','.join(ids)}/viewer/")
    wait_for_nodes(page, [f"/solutions/m{k}/path/run" for k in range(3)])
    for kind, j in zip(("hierarchy", "pid", "optimal-power"), ids):
        assert page.get_by_role("checkbox", name=f"stacv {kind} {j[:8]}").count() == 1
    expected = {"States": ["phi [rad]", "theta [rad]", "zb [m]", "X [m]", "Y [m]"],
                "Controls": ["P1", "P2", "P3", "P4"],
                "Outputs": ["load_ratio · load distribution ratio: the cushion's share of the weight",
                            "fan · fan speed (fan curve, eq. 4) [rad/s]",
                            "u_ref · the driver's speed command [m/s]"]}
    assert_panel_titles(page, expected)
    close_toasts(page)
    page.get_by_role("slider").first.focus()  # the time to the end: on the soft terrain, the fan running
    page.keyboard.press("End")
    page.wait_for_timeout(1500)
    png = page.screenshot(full_page=True)
    (tmp_path / "stacv-overlay.png").write_bytes(png)
    fan = page.locator(".u-title", has_text="fan · fan speed").locator("xpath=..")
    fan.scroll_into_view_if_needed()
    page.wait_for_timeout(500)
    (tmp_path / "stacv-panels.png").write_bytes(page.screenshot(full_page=True))
    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    assert len(np.unique(a.reshape(-1, 3), axis=0)) > 50  # not blank

    # One of them alone: its "Closed loop" folder says what the tracking is against, and its figures.
    page = ctx.new_page()
    open_viewer(page, f"{server.url}/jobs/{ids[0]}/viewer/")
    wait_for_nodes(page, ["/solutions/m0/path/run"])
    page.wait_for_function("() => document.body.innerText.includes('figures: ')", timeout=30000)
    body = page.locator("body").inner_text()
    assert "closed loop (hierarchy): 80 steps of 0.05 s" in body and "real-time factor" in body
    assert "tracking error (rms, flown − driver): u" in body
    assert "load_ratio_soft" in body and "fan_hard" in body and "energy" in body
    assert "no constraint violated on the flight" in body and "this controller makes no plans" in body
    page.get_by_role("tab", name="States", exact=True).click()
    page.locator(".u-title", has_text="theta").first.scroll_into_view_if_needed()
    page.wait_for_timeout(500)
    (tmp_path / "stacv-single.png").write_bytes(page.screenshot(full_page=True))
