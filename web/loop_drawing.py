"""A closed-loop job's part of a viewer (:class:`~web.viewer.Viewer`): its "Closed loop" folder
(the loop's figures, the steps so far, the plan slider), the open-loop plan drawn beside the flown
path, and the plan the slider picks with the state measured at its step."""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import numpy as np

from .closed_loop import LoopView, Plan, build_loop_view
from .text import md, number

if TYPE_CHECKING:
    from .viewer import Viewer

log = logging.getLogger("costate.web")

OPEN_LOOP_COLOR = (150, 150, 150)
PLAN_COLOR = (148, 103, 189)
MEASURED_COLOR = (44, 160, 44)


class LoopDrawing:
    def __init__(self, viewer: "Viewer"):
        self.viewer = viewer
        gui = viewer.server.gui
        with gui.add_folder("Closed loop"):
            self.text = gui.add_markdown("")
            self.slider = gui.add_slider("plan", min=0, max=1, step=1, initial_value=0, disabled=True)
            self.plan_text = gui.add_markdown("")
        self.slider.on_update(lambda _ev: self._on_plan())
        self.view: LoopView | None = None  # the loop's plan, plans and figures
        self.loop_nodes: set[str] = set()
        self.plan_nodes: set[str] = set()
        self._setting = False  # the slider is being set from here: not a user's move

    def build(self) -> None:
        """The loop's figures and plans, from the viewer's one solution and its track."""
        v = self.viewer
        self.view = None
        if v.tracks[0] is None:
            return
        src = v.sources[0]
        try:
            self.view = build_loop_view(src.solution, src.spec, src.parameters, v.tracks[0], v.dense_samples)
        except Exception as err:  # noqa: BLE001 - the flown path is drawn anyway
            log.exception("viewer: the closed loop of job %s", src.job_id)
            src.problems.append(f"cannot draw the closed loop: {err}")

    def draw(self) -> None:
        """The open-loop plan beside the flown path, and the plan slider's range."""
        scene, L, lv = self.viewer.server.scene, self.viewer.layout, self.view
        added: set[str] = set()
        if lv is not None and L is not None and lv.open_loop is not None:
            for ph in lv.open_loop.phases:
                w = L.world(ph.points).astype(np.float32)
                if len(w) >= 2:
                    name = f"/closed_loop/open_loop/{ph.name}"
                    self._line(name, w, OPEN_LOOP_COLOR, 0.6 * L.line_thickness)
                    added.add(name)
        for name in self.loop_nodes - added:
            scene.remove_by_name(name)
        self.loop_nodes = added
        n = len(lv.plans) if lv is not None else 0
        self._setting = True
        try:
            self.slider.max = max(n - 1, 1)
            self.slider.value = min(int(self.slider.value), max(n - 1, 0))
            self.slider.disabled = n < 2
        finally:
            self._setting = False
        self._draw_plan()

    def _line(self, name: str, w: np.ndarray, color: tuple[int, int, int], thickness: float) -> None:
        seg = np.stack([w[:-1], w[1:]], axis=1)
        col = np.broadcast_to(np.array(color, dtype=np.uint8), seg.shape).copy()
        self.viewer.server.scene.add_line_segments(name, seg, col, thickness=thickness, thickness_units="world")

    def _draw_plan(self) -> None:
        """The plan the slider picks, from the state measured at its step."""
        scene, L, lv = self.viewer.server.scene, self.viewer.layout, self.view
        added: set[str] = set()
        text = ""
        if lv is not None and L is not None and lv.plans:
            plan = self._picked()
            w = L.world(plan.points).astype(np.float32)
            if len(w) >= 2:
                name = f"/closed_loop/plan/step_{plan.step}"
                self._line(name, w, PLAN_COLOR, L.line_thickness)
                added.add(name)
            if plan.measured is not None:
                name = f"/closed_loop/plan/measured_{plan.step}"
                # A wire sphere around the vehicle (the time follows the plan slider): the state the
                # controller saw, beside the one the plant had.
                scene.add_icosphere(name, radius=0.35 * L.marker_size, color=MEASURED_COLOR, subdivisions=2,
                                    wireframe=True,
                                    position=tuple(float(v) for v in L.world(plan.measured)),
                                    cast_shadow=False, receive_shadow=False)
                added.add(name)
            r = plan.record
            text = (f"plan of step **{plan.step}** from t = {plan.t:.6g} · {md(str(r.get('status', '-')))} · "
                    f"re-solve {number(r.get('solve_seconds'))} s · {number(r.get('nlp_iterations'))} iterations · "
                    f"J = {number(r.get('objective'))}")
        for name in self.plan_nodes - added:
            scene.remove_by_name(name)
        self.plan_nodes = added
        done = lv is not None and not lv.plans and self.viewer.sources[0].done  # (the STACV kinds plan nothing)
        self.plan_text.content = text or ("this controller makes no plans" if done else "no plans yet")

    def _picked(self) -> Plan:
        assert self.view is not None
        return self.view.plans[int(np.clip(int(self.slider.value), 0, len(self.view.plans) - 1))]

    def _on_plan(self) -> None:
        if self._setting:
            return
        with self.viewer.lock:
            self._draw_plan()
            if self.view is not None and self.view.plans:
                self.viewer.set_time(self._picked().t)

    def summary(self) -> str:
        """One line of the loop's figures (the viewer's header)."""
        assert self.view is not None
        f, lv = self.view.figures, self.view
        every = f" of {lv.period:g} s" if lv.period else ""
        bits = [f"closed loop ({md(lv.controller)}): {f['steps']} steps{every}",
                f"median re-solve {number(f['median_solve_seconds'])} s",
                f"real-time factor {number(f['real_time_factor'])}"]
        track = list(f["tracking"].items())  # each in its state's unit: named, never compared
        if track:
            bits.append("tracking rms " + ", ".join(f"{md(k)} {number(v)}" for k, v in track[:3])
                        + (", …" if len(track) > 3 else ""))
        worst = max(((v, k) for k, v in f["violations"].items() if v), default=None)
        bits.append(f"largest violation {md(worst[1])} {number(worst[0])}" if worst else "no violation")
        return " · ".join(bits)

    def update_text(self) -> None:
        self.text.content = self._text()

    def _text(self) -> str:
        """The loop's figures; while it runs, the steps so far (from the job's step events) above
        the figures of the flight so far (its live document, once a step brought one)."""
        src, lv = self.viewer.sources[0], self.view
        lines: list[str] = []
        if lv is None or not src.done:
            if not src.steps:
                return "no steps yet" if not src.done else "no closed-loop result"
            last = src.steps[max(src.steps)]
            rows = ["| step | t | status | re-solve s | J |", "|---|---|---|---|---|"]
            for k in sorted(src.steps)[-8:]:
                e = src.steps[k]
                rows.append(f"| {k} | {number(e.get('t'))} | {md(str(e.get('status', '-')))} "
                            f"| {number(e.get('solve_seconds'))} | {number(e.get('objective'))} |")
            lines.append(f"steps so far: **{len(src.steps)}** of {last.get('steps')}\n\n" + "\n".join(rows))
            if lv is None:
                return lines[0]
        f = lv.figures
        lines.append(self.summary())
        if f["tracking"]:
            lines.append(f"tracking error (rms, flown − {md(f['tracking_reference'])}): "
                         + " · ".join(f"{md(k)} {number(v)}" for k, v in f["tracking"].items()))
        if f["metrics"]:  # a controller's own figures of merit (the STACV's energy, load ratio, fan speed)
            lines.append("figures: " + " · ".join(f"{md(k)} {number(v)}" for k, v in f["metrics"].items()))
        violated = sorted(((k, v) for k, v in f["violations"].items() if v), key=lambda kv: -kv[1])
        if violated:
            lines.append("largest violations: " + " · ".join(f"{md(k)} {number(v)}" for k, v in violated[:6]))
        elif f["violations"]:
            lines.append(f"no constraint violated on the flight ({len(f['violations'])} checked)")
        for key, what in (("auxiliary", "constraints on controls the plant never sees (not held against the "
                                        "flight)"), ("soft_outputs", "soft output constraints (slack)")):
            if f[key]:
                lines.append(f"{what}: " + " · ".join(f"{md(k)} {number(v)}" for k, v in f[key].items()))
        if f["unsolved_steps"]:
            step, status = f["first_unsolved"]
            lines.append(f"{f['unsolved_steps']} re-solves failed (the first at step {step}: {md(str(status))})")
        return "\n\n".join(lines)
