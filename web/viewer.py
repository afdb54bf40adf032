"""One open viewer: a viser server on 127.0.0.1 drawing one or several solutions.

A :class:`Viewer` owns a :class:`viser.ViserServer` (its own thread and port, bound to
loopback; the API forwards browsers' websockets to it) and one thread of its own that
plays the trajectory back, polls its :class:`~web.source.Source` members for new
documents (each mesh iteration of a running job replaces the last) and throttles the 2D
panels.  The scene and the GUI are the server's, shared by every browser on the viewer:
a second browser sees the same scene, slider and playback.

Scene tree (names the browser tests look for)::

    /grid                          ground grid, scaled to the scene; /grid/scale its label
    /axes/{x,y,z}                  axis labels at the ends of the box
    /solutions/m{i}                one frame per solution (its checkbox toggles it)
        /path/{phase}              dense path, line segments coloured per phase
        /nodes/{phase}             collocation nodes (point cloud)
        /events/boundary_{k}       phase boundaries (start, joins, end)
        /events/switches           switching times of discrete controls (point cloud)
        /labels/...                phase names and times
        /vehicle                   the moving marker (a frame with attitude when hinted)
    /closed_loop/open_loop/{phase} a closed-loop job's open-loop plan (the flown path is m0's)
    /closed_loop/plan/step_{k}     the plan re-solved at step k (the "plan" slider picks k)
    /closed_loop/plan/measured_{k} the state measured at step k, where that plan starts
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import logging
import math
import threading
import time
from typing import Any, Callable, Sequence

import numpy as np

from .closed_loop import LoopView
from .loop_drawing import OPEN_LOOP_COLOR, LoopDrawing
from .attitude import quaternion
from .colors import PALETTE, hex_color, shade
from .layout import Layout, format_length, stacked
from .panels import PanelData, build_panels, panel_axes, with_cursor
from .scene import DENSE_SAMPLES, Track, build_track
from .source import Source, progress_text
from .text import md, number
from .ticks import slider_range

log = logging.getLogger("costate.web")

SPEEDS = ["0.01x", "0.02x", "0.05x", "0.1x", "0.2x", "0.5x", "1x", "2x", "5x", "10x", "20x", "50x", "100x",
          "200x", "500x", "1000x"]
PLAYBACK_SECONDS = 12.0        # a default speed plays the whole trajectory in about this long
FRAME_SECONDS = 0.05           # playback steps (20 per second)
PANEL_SECONDS = 0.25           # the 2D panels follow the time at most this often
POLL_SECONDS = 0.5             # running jobs are looked at this often


@contextlib.contextmanager
def quiet() -> Any:
    """viser prints a banner and 'Server stopped' with rich on stdout: keep the service's output clean."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def _dart(size: float) -> tuple[np.ndarray, np.ndarray]:
    """A small arrowhead pointing along +x: the vehicle."""
    L, W, H = size, 0.45 * size, 0.18 * size
    v = np.array([[L, 0, 0], [-0.5 * L, W, 0], [-0.5 * L, -W, 0], [-0.3 * L, 0, H], [-0.3 * L, 0, -H]],
                 dtype=np.float32)
    f = np.array([[0, 3, 1], [0, 2, 3], [0, 1, 4], [0, 4, 2], [1, 3, 2], [1, 2, 4]], dtype=np.uint32)
    return v, f


class Viewer:
    """A viser scene of one or more jobs; ``start()``, then browsers connect to ``port``."""

    def __init__(self, key: Any, sources: Sequence[Source], *, title: str = "",
                 csv: Callable[[str], str] | None = None, note: str = ""):
        self.key = key
        self.sources = list(sources)
        self.title = title
        self.csv = csv
        self.note = note
        n = max(1, len(self.sources))
        # Many solutions: fewer samples each, and the panels (sent again as the time moves) less often.
        self.dense_samples = DENSE_SAMPLES if n <= 3 else max(300, 3 * DENSE_SAMPLES // n)
        self.panel_seconds = PANEL_SECONDS * max(1.0, n / 4)
        self.server: Any = None
        self.lock = threading.RLock()
        self.tracks: list[Track | None] = [None] * len(self.sources)
        self.layout: Layout | None = None
        self.panels: list[PanelData] = []
        self.panel_handles: dict[tuple[str, str], Any] = {}
        self.member_nodes: list[set[str]] = [set() for _ in self.sources]
        # Where each member's labels are (before stacking): later members' labels stack above them.
        self.label_spots: list[list[np.ndarray]] = [[] for _ in self.sources]
        self.member_frames: list[Any] = [None] * len(self.sources)
        self.markers: list[Any] = [None] * len(self.sources)
        self.time = 0.0
        self.playing = False
        self.speed = 1.0
        self.updates = 0                 # documents drawn (tests and status read it)
        self.clients = 0                 # browsers connected through the API (the hub counts)
        self.owner: Any = None           # whose it is (the hub caps viewers per owner: a tenant)
        self.created = time.time()
        self.last_active = time.monotonic()
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._panels_dirty = False
        self._panels_at = 0.0
        self._thread: threading.Thread | None = None
        self._setting_time = False
        self.loop_drawing: LoopDrawing | None = None  # a closed-loop job's

    # ------------------------------------------------------------------ lifecycle
    @property
    def port(self) -> int:
        return int(self.server.get_port())

    def start(self) -> "Viewer":
        import viser

        for src in self.sources:
            try:
                src.load()
            except Exception:  # noqa: BLE001 - a store hiccup: poll() tries again
                log.exception("viewer: loading job %s", src.job_id)
        from .viser_guard import install

        install()  # its port answers only the API's forwarder (web.viser_guard)
        with quiet():
            self.server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        try:
            self._build_gui()
            self._redraw_all()
        except Exception:
            self.stop()
            raise
        self._thread = threading.Thread(target=self._run, name=f"costate-viewer-{self.port}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5)
        if self.server is not None:
            with quiet():
                try:
                    self.server.stop()
                except Exception:  # noqa: BLE001
                    log.exception("viewer: stopping the viser server")

    @property
    def stopped(self) -> bool:
        return self._stop.is_set()

    # ------------------------------------------------------------------ GUI
    def _build_gui(self) -> None:
        gui = self.server.gui
        gui.configure_theme(show_share_button=False, control_layout="floating", control_width="large",
                            brand_color=(31, 119, 180))
        gui.set_panel_label(self.title or "costate")
        self.server.scene.set_up_direction("+z")
        self.header = gui.add_markdown(self._header_text())
        with gui.add_folder("Playback"):
            self.slider = gui.add_slider("time", min=0.0, max=1.0, step=0.001, initial_value=0.0)
            self.play_button = gui.add_button("Play", icon=None)
            self.speed_menu = gui.add_dropdown("speed", SPEEDS, initial_value="1x")
            self.readout = gui.add_markdown("")
        self.slider.on_update(lambda _ev: self._on_slider())
        self.play_button.on_click(lambda _ev: self._toggle_play())
        self.speed_menu.on_update(lambda _ev: self._on_speed())
        if len(self.sources) == 1 and self.sources[0].closed_loop is not None:
            self.loop_drawing = LoopDrawing(self)
        with gui.add_folder("Solutions", expand_by_default=len(self.sources) > 1):
            self.figures = gui.add_markdown("")
            self.checkboxes = []
            if len(self.sources) > 1:
                for i, src in enumerate(self.sources):
                    cb = gui.add_checkbox(src.label or f"job {i + 1}", True)
                    cb.on_update(lambda _ev, i=i, cb=cb: self._set_member_visible(i, cb.value))
                    self.checkboxes.append(cb)
        self.tabs = gui.add_tab_group()
        self.tab = {"states": self.tabs.add_tab("States"), "controls": self.tabs.add_tab("Controls"),
                    "costates": self.tabs.add_tab("Costates")}
        with gui.add_folder("Download", expand_by_default=False):
            gui.add_button("Scene snapshot (HTML)").on_click(lambda ev: self._download(ev, "html"))
            gui.add_button("Solution (CSV)").on_click(lambda ev: self._download(ev, "csv"))
            gui.add_button("Solution (JSON)").on_click(lambda ev: self._download(ev, "json"))

    def _header_text(self) -> str:
        lines = []
        src0 = self.sources[0] if self.sources else None
        if len(self.sources) == 1 and src0 is not None:
            title = src0.spec.metadata.title if src0.spec is not None else ""
            lines.append(f"**{md(src0.problem) if src0.problem else 'job'}**" + (f" · {md(title)}" if title else ""))
            lines.append(f"job `{src0.job_id[:12]}` · {progress_text(src0)}")
            if self.loop_drawing is not None and self.loop is not None:
                lines.append(self.loop_drawing.summary())
        else:
            lines.append(f"**{len(self.sources)} solutions**" + (f" · {md(self.note)}" if self.note else ""))
        for i, src in enumerate(self.sources):
            tr = self.tracks[i]
            if tr is not None and tr.warnings:
                lines.append("view hints: " + md("; ".join(tr.warnings[:3])[:600]))
            if tr is not None:
                lines += ["note: " + md(n[:600]) for n in tr.notes[:2]]
            for p in src.problems[-2:]:
                lines.append(md(p[:600]))
        return "\n\n".join(lines)

    def _figures_text(self) -> str:
        """Key figures, one row per solution (a compact table: the control panel is narrow)."""
        sums = [t.summary if t is not None else {} for t in self.tracks]
        switches = any(s.get("switches") for s in sums)
        head = "| job | J | tf | mesh | error | points |" + (" switches |" if switches else "")
        rows = [head, "|" + "---|" * (head.count("|") - 1)]
        for i, src in enumerate(self.sources):
            s = sums[i]
            name = f"`{src.job_id[:8]}`"
            if len(self.sources) > 1:
                name = f"<span style='color:{hex_color(self._member_color(i))}'>■</span> {name}"
            err = "-" if s.get("max_error") is None else format(s["max_error"], ".1e")
            row = (f"| {name} | {number(s.get('objective'))} | {number(s.get('tf'))} | {number(s.get('mesh_iterations'))} "
                   f"| {err} | {number(s.get('points'))} |")
            rows.append(row + (f" {number(s.get('switches'))} |" if switches else ""))
        lines = ["\n".join(rows)]
        if len(self.sources) > 1:
            lines += [f"{md(src.label)}: {progress_text(src)}" for src in self.sources]
        return "\n\n".join(lines)

    # ------------------------------------------------------------------ colours
    def _member_color(self, i: int) -> tuple[int, int, int]:
        return PALETTE[i % len(PALETTE)]

    def _phase_colors(self, i: int, n: int) -> list[tuple[int, int, int]]:
        if len(self.sources) == 1:
            return [PALETTE[k % len(PALETTE)] for k in range(n)]
        return [shade(self._member_color(i), k) for k in range(n)]

    # ------------------------------------------------------------------ drawing
    def _track_of(self, src: Source) -> Track | None:
        if src.solution is None or not src.solution.phases:
            return None
        return build_track(src.solution, src.spec, src.parameters, dense_samples=self.dense_samples)

    def _redraw_all(self) -> None:
        self._redraw(refit=True)

    def _redraw_changed(self) -> None:
        """After new documents: the scene again, refitted only when a track left the world shown."""
        self._redraw(refit=False)

    def _redraw(self, refit: bool) -> None:
        with self.lock:
            for i, src in enumerate(self.sources):
                try:
                    self.tracks[i] = self._track_of(src)
                except Exception as err:  # noqa: BLE001
                    log.exception("viewer: building the scene of job %s", src.job_id)
                    src.problems.append(f"cannot draw this document: {err}")
                    if refit:
                        self.tracks[i] = None
            if self.loop_drawing is not None:
                self.loop_drawing.build()
            refitted = refit or self.layout is None or not all(self.layout.covers(t) for t in self._fitted_tracks())
            if refitted:
                self._fit_layout()
            # The solution first, then the grid and the axis labels, then the 2D panels: a browser
            # that connects is sent the scene in this order, and draws the trajectory first.
            for i in range(len(self.sources)):
                self._draw_member(i)
            if refitted:
                self._draw_static()
            if self.loop_drawing is not None:
                self.loop_drawing.draw()
            self._update_time_range()
            self._rebuild_panels()
            self._update_texts()
            self._move_markers()

    @property
    def loop(self) -> LoopView | None:
        """A closed-loop job's plan, plans and figures (None for other jobs)."""
        return self.loop_drawing.view if self.loop_drawing is not None else None

    def _fitted_tracks(self) -> list[Track]:
        """What the scene must hold: the solutions, and a closed loop's open-loop plan."""
        tracks = [t for t in self.tracks if t is not None]
        if self.loop is not None and self.loop.open_loop is not None:
            tracks.append(self.loop.open_loop)
        return tracks

    def _fit_layout(self) -> None:
        tracks = self._fitted_tracks()
        src = next((s for s in self.sources if s.spec is not None), None)
        scale = src.spec.view.scale if (src is not None and src.spec.view is not None) else None
        self.layout = Layout.fit(tracks, scale) if tracks else None

    def _draw_static(self) -> None:
        scene = self.server.scene
        L = self.layout
        if L is None:
            return
        g = L.grid()
        scene.add_grid("/grid", width=float(g["width"]), height=float(g["height"]), plane="xy",
                       cell_size=float(g["cell_size"]), section_size=float(g["section_size"]),
                       position=tuple(float(v) for v in g["position"]), fade_distance=8 * L.extent,
                       cell_thickness=1.0, section_thickness=1.5, shadow_opacity=0.0)
        tr = next((t for t in self.tracks if t is not None), None)
        gx, gy, gz = g["position"]
        if L.mode == "position":
            unit = tr.axis_units[0] if tr is not None else ""
            scene.add_label("/grid/scale", f"grid cell {format_length(g['real_cell'], unit)}",
                            position=(gx + g["width"] / 2, gy - g["height"] / 2, gz), anchor="bottom-right",
                            font_screen_scale=0.8)
        else:
            scene.remove_by_name("/grid/scale")
        lo, hi = L.world_lo, L.world_hi
        if tr is not None:
            names = tr.axis_labels
            for k, axis in enumerate("xyz"):
                p = (lo + hi) / 2
                p[k] = hi[k] + 0.04 * L.extent
                if k == 2:
                    p[0], p[1] = lo[0], lo[1]
                rng = f"{L.lo[k]:.4g} … {L.hi[k]:.4g}" + (f" {tr.axis_units[k]}" if tr.axis_units[k] else "")
                scene.add_label(f"/axes/{axis}", f"{axis}: {names[k]}  [{rng}]", position=tuple(float(v) for v in p),
                                anchor="center-center", font_screen_scale=0.8)
        pos, look = L.camera()
        cam = self.server.initial_camera
        cam.position = tuple(float(v) for v in pos)
        cam.look_at = tuple(float(v) for v in look)
        cam.up = (0.0, 0.0, 1.0)
        for client in self.server.get_clients().values():
            with contextlib.suppress(Exception):
                client.camera.position = tuple(float(v) for v in pos)
                client.camera.look_at = tuple(float(v) for v in look)

    def _draw_member(self, i: int) -> None:
        scene = self.server.scene
        tr, L = self.tracks[i], self.layout
        root = f"/solutions/m{i}"
        visible = self.checkboxes[i].value if i < len(self.checkboxes) else True
        if self.member_frames[i] is None:
            self.member_frames[i] = scene.add_frame(root, show_axes=False, visible=visible)
        added: set[str] = set()
        if tr is None or L is None:
            for name in self.member_nodes[i]:
                scene.remove_by_name(name)
            self.member_nodes[i] = set()
            self.label_spots[i] = []
            self.markers[i] = None
            return
        colors = self._phase_colors(i, len(tr.phases))
        several = len(self.sources) > 1
        taken = [q for j in range(i) for q in self.label_spots[j]]
        spots: list[np.ndarray] = []

        def place(w: np.ndarray) -> tuple[float, ...]:
            """A label's position: stacked above the labels already near ``w`` (a sweep's members')."""
            p = stacked(w, taken + spots, spacing=0.035 * L.extent, near=0.03 * L.extent)
            spots.append(np.asarray(w, dtype=float))
            return tuple(float(v) for v in p)

        who = f"{self.sources[i].label}: " if several and self.sources[i].label else ""
        for k, ph in enumerate(tr.phases):
            w = L.world(ph.points).astype(np.float32)
            if len(w) >= 2:
                seg = np.stack([w[:-1], w[1:]], axis=1)
                col = np.broadcast_to(np.array(colors[k], dtype=np.uint8), seg.shape).copy()
                name = f"{root}/path/{ph.name}"
                scene.add_line_segments(name, seg, col, thickness=L.line_thickness, thickness_units="world")
                added.add(name)
            nodes = L.world(ph.node_points).astype(np.float32)
            if len(nodes):
                name = f"{root}/nodes/{ph.name}"
                dark = np.array(shade(colors[k], 1), dtype=np.uint8)
                scene.add_point_cloud(name, nodes, np.broadcast_to(dark, nodes.shape).copy(),
                                      point_size=L.point_size, point_shape="circle", precision="float32")
                added.add(name)
        # Phase boundaries: the start, every join, the end.
        bounds = [(tr.phases[0].t0, tr.phases[0].points[0], f"{tr.phases[0].name} starts")]
        for k, ph in enumerate(tr.phases):
            nxt = tr.phases[k + 1].name if k + 1 < len(tr.phases) else None
            bounds.append((ph.tf, ph.points[-1], f"{ph.name} → {nxt}" if nxt else "end"))
        for k, (t, p, text) in enumerate(bounds):
            w = L.world(p)
            name = f"{root}/events/boundary_{k}"
            scene.add_icosphere(name, radius=1.6 * L.point_size, color=(20, 20, 20), position=tuple(float(v) for v in w),
                                subdivisions=2, cast_shadow=False, receive_shadow=False)
            added.add(name)
            if len(self.sources) == 1 or k in (0, len(bounds) - 1):
                lname = f"{root}/labels/boundary_{k}"
                scene.add_label(lname, f"{who}{text} · t = {t:.4g}", position=place(w),
                                anchor="bottom-left", font_screen_scale=0.75)
                added.add(lname)
        if tr.switches:
            pts, texts = [], []
            for t, what in tr.switches:
                p, _, _ = tr.state_at(t)
                pts.append(L.world(p))
                texts.append((t, what, L.world(p)))
            arr = np.asarray(pts, dtype=np.float32)
            name = f"{root}/events/switches"
            scene.add_point_cloud(name, arr, np.broadcast_to(np.array([214, 39, 40], np.uint8), arr.shape).copy(),
                                  point_size=3.5 * L.point_size, point_shape="diamond", precision="float32")
            added.add(name)
            if len(texts) <= 12:
                for k, (t, what, w) in enumerate(texts):
                    lname = f"{root}/labels/switch_{k}"
                    scene.add_label(lname, f"{who}switch {what} · t = {t:.5g}", position=place(w),
                                    anchor="top-left", font_screen_scale=0.7)
                    added.add(lname)
        # The vehicle.
        vname = f"{root}/vehicle"
        size = L.marker_size
        if tr.has_attitude:
            marker = scene.add_frame(vname, show_axes=True, axes_length=size, axes_radius=0.06 * size,
                                     origin_radius=0.12 * size)
            v, f = _dart(1.1 * size)
            scene.add_mesh_simple(f"{vname}/body", v, f, color=self._member_color(i) if len(self.sources) > 1
                                  else (214, 39, 40), flat_shading=True, cast_shadow=False, receive_shadow=False)
            added.add(f"{vname}/body")
        else:
            marker = scene.add_frame(vname, show_axes=False, origin_radius=0.05 * size)
            color = shade(self._member_color(i), 1) if len(self.sources) > 1 else (214, 39, 40)
            scene.add_icosphere(f"{vname}/body", radius=0.22 * size, color=color, subdivisions=3,
                                cast_shadow=False, receive_shadow=False)
            added.add(f"{vname}/body")
        added.add(vname)
        self.markers[i] = marker
        for name in self.member_nodes[i] - added:
            if not any(name.startswith(a + "/") for a in added):
                scene.remove_by_name(name)
        self.member_nodes[i] = added
        self.label_spots[i] = spots

    def _set_member_visible(self, i: int, visible: bool) -> None:
        with self.lock:
            if self.member_frames[i] is not None:
                self.member_frames[i].visible = bool(visible)

    # ------------------------------------------------------------------ time
    def _span(self) -> tuple[float, float]:
        tracks = [t for t in self.tracks if t is not None]
        if not tracks:
            return 0.0, 1.0
        t0, tf = min(t.t0 for t in tracks), max(t.tf for t in tracks)
        return t0, (tf if tf > t0 else t0 + 1.0)

    def _update_time_range(self) -> None:
        t0, tf = self._span()
        lo, hi, step, digits = slider_range(t0, tf)  # the ends rounded to the step: 120, not 119.995987
        self._setting_time = True
        try:
            self.slider.min, self.slider.max = float(lo), float(hi)
            self.slider.step = float(step)
            self.slider.precision = int(digits)
            self.time = float(np.clip(self.time, t0, tf))
            self.slider.value = self.time
        finally:
            self._setting_time = False
        if not getattr(self, "_speed_chosen", False):
            want = (tf - t0) / PLAYBACK_SECONDS
            values = [float(s[:-1]) for s in SPEEDS]
            best = min(range(len(values)), key=lambda k: abs(math.log(values[k] / want)) if want > 0 else k)
            self.speed = values[best]
            self.speed_menu.value = SPEEDS[best]

    def _on_slider(self) -> None:
        if self._setting_time:
            return
        with self.lock:
            self.time = float(np.clip(float(self.slider.value), *self._span()))  # (the ends are rounded)
            self._move_markers()
            self._panels_dirty = True
        self._wake.set()

    def _toggle_play(self) -> None:
        with self.lock:
            self.playing = not self.playing
            self.play_button.label = "Pause" if self.playing else "Play"
            t0, tf = self._span()
            if self.playing and self.time >= tf:
                self.time = t0
        self._wake.set()

    def _on_speed(self) -> None:
        with contextlib.suppress(ValueError):
            self.speed = float(self.speed_menu.value.rstrip("x"))
            self._speed_chosen = True

    def set_time(self, t: float) -> None:
        """Move the time cursor (the slider follows; markers and panels too)."""
        with self.lock:
            t0, tf = self._span()
            self.time = float(np.clip(t, t0, tf))
            self._setting_time = True
            try:
                self.slider.value = self.time
            finally:
                self._setting_time = False
            self._move_markers()
            self._panels_dirty = True
        self._wake.set()

    def _move_markers(self) -> None:
        L = self.layout
        if L is None:
            return
        for i, tr in enumerate(self.tracks):
            m = self.markers[i]
            if tr is None or m is None:
                continue
            p, a, _ = tr.state_at(self.time)
            m.position = tuple(float(v) for v in L.world(p))
            if a is not None and np.all(np.isfinite(a)):
                m.wxyz = tuple(float(v) for v in quaternion(*a))

    # ------------------------------------------------------------------ panels
    def _rebuild_panels(self) -> None:
        tracks = [t for t in self.tracks if t is not None]
        idx = [i for i, t in enumerate(self.tracks) if t is not None]
        if not tracks:
            self.panels = []
            return
        colors = [self._phase_colors(i, len(self.tracks[i].phases)) for i in idx]  # type: ignore[union-attr]
        labels = [self.sources[i].label for i in idx]
        if self.loop is not None and self.loop.open_loop is not None:  # the plan beside the flight
            tracks.append(self.loop.open_loop)
            colors.append([OPEN_LOOP_COLOR] * len(self.loop.open_loop.phases))
            labels = ["flown", "open-loop plan"]
        self.panels = build_panels(tracks, colors, labels)
        gui = self.server.gui
        keep = set()
        for order, panel in enumerate(self.panels):
            key = (panel.group, panel.name)
            keep.add(key)
            data, series = with_cursor(panel, self.time)
            scales = {"x": {"time": False, "range": [float(panel.x[0]), float(panel.x[-1])]},
                      "y": {"range": [float(panel.y_range[0]), float(panel.y_range[1])]}}
            axes = panel_axes(panel)
            handle = self.panel_handles.get(key)
            if handle is None:
                if panel.group not in self.tab:  # a spec's tables: their arguments against the grids
                    self.tab[panel.group] = self.tabs.add_tab(panel.group.capitalize())
                with self.tab[panel.group]:
                    handle = gui.add_uplot(data, tuple(series), title=panel.title, scales=scales, aspect=2.2,
                                           legend={"show": False}, cursor={"show": True}, order=order,
                                           axes=axes, padding=(12, 14, 0, 0))
                self.panel_handles[key] = handle
            else:
                handle.title = panel.title
                handle.series = tuple(series)
                handle.scales = scales
                if handle.axes != axes:  # (new ticks only when the ranges moved: each change redraws the plot)
                    handle.axes = axes
                handle.data = data
        for key in list(self.panel_handles):
            if key not in keep:
                self.panel_handles.pop(key).remove()
        self._panels_at = time.monotonic()
        self._panels_dirty = False

    def _push_panels(self) -> None:
        for panel in self.panels:
            handle = self.panel_handles.get((panel.group, panel.name))
            if handle is not None:
                data, _ = with_cursor(panel, self.time)
                handle.data = data
        self._panels_at = time.monotonic()
        self._panels_dirty = False

    # ------------------------------------------------------------------ texts
    def _update_texts(self) -> None:
        self.header.content = self._header_text()
        self.figures.content = self._figures_text()
        if self.loop_drawing is not None:
            self.loop_drawing.update_text()
        self._update_readout()

    def _update_readout(self) -> None:
        tr = next((t for t in self.tracks if t is not None), None)
        if tr is None:
            self.readout.content = "no trajectory yet"
            return
        _, _, phase = tr.state_at(self.time)
        vals = tr.values_at(self.time)
        cells = " · ".join(f"{md(k)} = {v:.5g}" for k, v in vals.items())
        self.readout.content = f"t = {self.time:.5g} · phase **{md(phase)}**\n\n{cells}"

    # ------------------------------------------------------------------ downloads
    def snapshot_html(self) -> str:
        with self.lock:
            return self.server.scene.as_html()

    def _slug(self) -> str:
        if isinstance(self.key, tuple) and len(self.key) == 3 and self.key[0] == "sweep":
            return f"sweep-{str(self.key[2])[:8]}"
        src = self.sources[0]
        name = src.problem or "job"
        return f"{name}-{src.job_id[:8]}" if len(self.sources) == 1 else f"overlay-{len(self.sources)}"

    def document(self, fmt: str) -> tuple[str, bytes] | None:
        """A download: (filename, content) of the scene or the solution(s) shown."""
        slug = self._slug()
        if fmt == "html":
            return f"{slug}.html", self.snapshot_html().encode()
        bodies = [(s.job_id, s.body) for s in self.sources if s.body is not None]
        if not bodies:
            return None
        if fmt == "json":
            if len(bodies) == 1:
                return f"{slug}.json", bodies[0][1].encode()
            text = "{" + ",".join(f"{json.dumps(j)}:{b}" for j, b in bodies) + "}"
            return f"{slug}.json", text.encode()
        if self.csv is None:
            return None
        if len(bodies) == 1:
            return f"{slug}.csv", self.csv(bodies[0][1]).encode()
        return f"{slug}.csv", joined_csv([(j, self.csv(b)) for j, b in bodies]).encode()

    def _download(self, event: Any, fmt: str) -> None:
        client = getattr(event, "client", None)
        if client is None:
            return
        got = self.document(fmt)
        if got is None:
            client.add_notification("Nothing to download", "this job has no solution document yet",
                                    auto_close_seconds=4.0)
            return
        name, content = got
        client.send_file_download(name, content, save_immediately=True)

    # ------------------------------------------------------------------ loop
    def _run(self) -> None:
        last_poll = time.monotonic()
        last_frame = time.monotonic()
        while not self._stop.is_set():
            wait = FRAME_SECONDS if self.playing else POLL_SECONDS / 2
            self._wake.wait(wait)
            self._wake.clear()
            if self._stop.is_set():
                break
            now = time.monotonic()
            try:
                if self.playing:
                    dt = min(now - last_frame, 0.25)
                    with self.lock:
                        t0, tf = self._span()
                        t = self.time + dt * self.speed
                        if t > tf:
                            t = t0
                    self.set_time(t)
                last_frame = now
                if now - last_poll >= POLL_SECONDS and not all(s.done for s in self.sources):
                    last_poll = now
                    self._poll()
                if self._panels_dirty and now - self._panels_at >= self.panel_seconds:
                    with self.lock:
                        self._push_panels()
                        self._update_readout()
                elif self._panels_dirty:
                    self._wake.set() if self.playing else None
            except Exception:  # noqa: BLE001 - keep the viewer alive; the log says what went wrong
                log.exception("viewer loop")
                time.sleep(0.5)

    def _poll(self) -> None:
        changed = False
        for src in self.sources:
            try:
                changed |= src.poll()
            except Exception:  # noqa: BLE001 - the store is busy or restarting: next time
                log.exception("viewer: polling job %s", src.job_id)
        if changed:
            self.updates += 1
            self._redraw_changed()
        else:
            with self.lock:
                self.header.content = self._header_text()
                self.figures.content = self._figures_text()
                if self.loop_drawing is not None:
                    self.loop_drawing.update_text()

    # ------------------------------------------------------------------ status
    def status(self) -> dict[str, Any]:
        return {"jobs": [s.job_id for s in self.sources], "clients": self.clients, "port": self.port,
                "updates": self.updates, "time": self.time, "playing": self.playing,
                "documents": [s.kind for s in self.sources], "created_at": self.created}


def joined_csv(tables: Sequence[tuple[str, str]]) -> str:
    """Several jobs' tidy CSV tables (each with its own header) as one, a ``job`` column first and
    the union of their columns (in the order first met; a cell empty where a job has no such column)."""
    rows: list[tuple[str, dict[str, str]]] = []
    columns: dict[str, None] = {}
    for job, text in tables:
        reader = csv.DictReader(io.StringIO(text))
        columns.update(dict.fromkeys(reader.fieldnames or []))
        rows += [(job, row) for row in reader]
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(["job", *columns])
    for job, row in rows:
        writer.writerow([job, *(row.get(c, "") for c in columns)])
    return out.getvalue()
