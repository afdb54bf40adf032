""":class:`Layout` maps hint units to the world shown (one uniform scale for positions, one per
axis for a phase space) and chooses sizes, grid and camera from the scene's extent, so a 30 km
trajectory and a unit-sized phase portrait look alike."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from .scene import Track
from .ticks import nice_step  # (the grid cell: 1, 2 or 5 x 10^k, as the axes' ticks)

#: Half the side of the cube the scene is scaled into (world units).
WORLD_HALF = 5.0


def stacked(position: np.ndarray, taken: Iterable[np.ndarray], spacing: float, near: float) -> np.ndarray:
    """``position`` raised (world +z, the scene's up) by ``spacing`` for each label already at a
    point within ``near`` of it: the labels of several solutions at one place (a sweep's common
    start) stack one above the other instead of printing over each other."""
    p = np.asarray(position, dtype=float)
    n = sum(1 for q in taken if float(np.linalg.norm(np.asarray(q, dtype=float) - p)) < near)
    return p + np.array([0.0, 0.0, n * spacing])


def format_length(value: float, unit: str) -> str:
    if unit == "m" and abs(value) >= 1000:
        return f"{value / 1000:g} km"
    return f"{value:g} {unit}".strip()


@dataclass
class Layout:
    """Hint units -> world units: ``world = (hint - center) * scale`` (per axis)."""

    mode: str
    center: np.ndarray
    scale: np.ndarray
    lo: np.ndarray                        # bounding box, hint units
    hi: np.ndarray

    @classmethod
    def fit(cls, tracks: Iterable[Track], view_scale: float | None = None) -> "Layout":
        tracks = [t for t in tracks if not t.empty]
        mode = tracks[0].mode if tracks else "position"
        pts = [t.all_points() for t in tracks]
        pts = [p for p in pts if len(p)]
        allp = np.concatenate(pts) if pts else np.zeros((1, 3))
        finite = np.isfinite(allp).all(axis=1)
        allp = allp[finite] if finite.any() else np.zeros((1, 3))
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        span = hi - lo
        if mode == "position":
            big = float(span.max())
            if view_scale is not None:
                s = float(view_scale)
            else:
                s = 2 * WORLD_HALF / big if big > 0 else 1.0
            center = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, 0.0])
            if lo[2] > 0 or hi[2] < 0:  # above (or below) the ground: keep z = 0 as the ground
                center[2] = 0.0
            return cls(mode, center, np.full(3, s), lo, hi)
        scale = np.where(span > 0, 2 * WORLD_HALF / np.where(span > 0, span, 1.0), 1.0)
        return cls(mode, (lo + hi) / 2, scale, lo, hi)

    def world(self, p: np.ndarray) -> np.ndarray:
        return (np.asarray(p, float) - self.center) * self.scale

    def covers(self, track: Track, slack: float = 2.0) -> bool:
        """Whether ``track`` still fits this layout (within a factor ``slack`` of its size)."""
        p = track.all_points()
        if not len(p):
            return True
        lo, hi = p.min(axis=0), p.max(axis=0)
        old, new = self.hi - self.lo, hi - lo
        big_old, big_new = float(old.max()), float(new.max())
        if big_old <= 0:
            return big_new <= 0
        inside = np.all(lo >= self.lo - 0.5 * old.max()) and np.all(hi <= self.hi + 0.5 * old.max())
        return bool(inside and big_new <= slack * big_old and big_new >= big_old / slack)

    @property
    def extent(self) -> float:
        """Size of the scene in world units (largest side of the box)."""
        w = (self.hi - self.lo) * self.scale
        return float(max(w.max(), 1e-9))

    @property
    def world_lo(self) -> np.ndarray:
        return self.world(self.lo)

    @property
    def world_hi(self) -> np.ndarray:
        return self.world(self.hi)

    @property
    def line_thickness(self) -> float:
        return 0.005 * self.extent

    @property
    def point_size(self) -> float:
        return 0.005 * self.extent

    @property
    def marker_size(self) -> float:
        return 0.08 * self.extent

    def grid(self) -> dict[str, Any]:
        """Ground grid: z = 0 (positions) or the bottom of the box (phase space); a round cell size."""
        lo, hi = self.world_lo, self.world_hi
        sx, sy = hi[0] - lo[0], hi[1] - lo[1]
        side = max(sx, sy, 1e-9)
        width, height = max(sx, 0.3 * side) * 1.2, max(sy, 0.3 * side) * 1.2
        if self.mode == "position":
            real = nice_step(side / self.scale[0], 10)
            cell = real * self.scale[0]
            z = float(self.world(np.zeros(3))[2])
        else:
            cell = nice_step(side, 10)
            real = cell
            z = float(lo[2])
        width = math.ceil(width / cell) * cell
        height = math.ceil(height / cell) * cell
        return {"position": ((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, z), "width": width, "height": height,
                "cell_size": cell, "section_size": 5 * cell, "real_cell": real}

    def camera(self) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self.world_lo, self.world_hi
        look = (lo + hi) / 2
        d = 1.4 * self.extent
        direction = np.array([-0.5, -1.0, 0.55])
        direction /= np.linalg.norm(direction)
        # The control panel covers the right of the page: aim a little right of the centre.
        right = np.cross(-direction, np.array([0.0, 0.0, 1.0]))
        right /= np.linalg.norm(right)
        look = look + 0.18 * self.extent * right
        pos = look + d * direction
        return pos, look
