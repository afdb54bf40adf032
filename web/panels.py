"""The viewer's 2D panels: every state, control and costate against time, for one or several
solutions on one time axis, with the time cursor and the bounds; and every argument of a table
call, with the table's grid range as its bounds."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .colors import hex_color
from .scene import Track
from .ticks import axis_width, ticks

#: The time axis's label: times are in seconds (problems.units).
TIME_LABEL = "t [s]"

#: Samples per solution in the 2D panels (sent again when the time cursor moves).
PANEL_SAMPLES = 240


@dataclass
class PanelData:
    """One 2D panel: a variable against time, one series per (member, phase), plus bounds."""

    group: str
    name: str
    title: str
    x: np.ndarray
    ys: list[np.ndarray]
    series: list[dict[str, Any]]
    y_range: tuple[float, float]


def _resample(tt: np.ndarray, vv: np.ndarray, x: np.ndarray) -> np.ndarray:
    out = np.full(len(x), np.nan)
    ok = np.isfinite(vv)
    if ok.sum() < 1:
        return out
    tt, vv = tt[ok], vv[ok]
    inside = (x >= tt[0]) & (x <= tt[-1])
    out[inside] = np.interp(x[inside], tt, vv)
    return out


def panel_times(tracks: Sequence[Track], samples: int = PANEL_SAMPLES, most: int = 3 * PANEL_SAMPLES) -> np.ndarray:
    """Shared x values of the panels: uniform per phase, phase ends included; about ``samples`` per
    solution, at most ``most`` in all (they are sent again whenever the time cursor moves)."""
    parts = []
    span = sum(max(ph.tf - ph.t0, 0.0) for tr in tracks for ph in tr.phases) or 1.0
    total = min(samples * len(tracks), most)
    for tr in tracks:
        for ph in tr.phases:
            n = max(8, int(total * max(ph.tf - ph.t0, 0.0) / span))
            parts.append(np.linspace(ph.t0, ph.tf, n))
    if not parts:
        return np.array([0.0, 1.0])
    return np.unique(np.concatenate(parts))


def build_panels(tracks: Sequence[Track], colors: Sequence[Sequence[tuple[int, int, int]]],
                 member_labels: Sequence[str]) -> list[PanelData]:
    """Panels of every state, control and costate; ``colors[m][k]`` is phase k of member m."""
    x = panel_times(tracks)
    out = []
    several = len(tracks) > 1
    for group in ("states", "controls", "costates", "tables", "outputs"):
        names: list[str] = []
        for tr in tracks:
            for n in tr.names.get(group, []):
                if n not in names:
                    names.append(n)
        for name in names:
            ys, series = [], []
            data_lo, data_hi = math.inf, -math.inf
            bound_vals: list[float] = []
            for m, tr in enumerate(tracks):
                for k, ph in enumerate(tr.phases):
                    if name not in ph.series.get(group, {}):
                        continue
                    tt, vv = ph.series[group][name]
                    # Each phase holds only its own interval: NaN elsewhere.
                    inside = (x >= ph.t0) & (x <= ph.tf)
                    y = np.full(len(x), np.nan)
                    y[inside] = _resample(tt, vv, x[inside])
                    fin = vv[np.isfinite(vv)]
                    if len(fin):
                        data_lo, data_hi = min(data_lo, float(fin.min())), max(data_hi, float(fin.max()))
                    label = f"{member_labels[m]} {ph.name}" if several else ph.name
                    ys.append(y)
                    series.append({"label": label, "stroke": hex_color(colors[m][k]), "width": 2})
                    if group != "costates" and m == 0:
                        lo, hi = ph.bounds.get(name, (None, None))
                        for b, what in ((lo, "lower"), (hi, "upper")):
                            if b is None:
                                continue
                            yb = np.where(inside, b, np.nan)
                            ys.append(yb)
                            bound_vals.append(b)
                            series.append({"label": f"{what} ({ph.name})", "stroke": "#888888", "width": 1,
                                           "dash": [6, 4]})
            if not ys:
                continue
            if not math.isfinite(data_lo):
                data_lo, data_hi = -1.0, 1.0
            span = data_hi - data_lo
            span = span if span > 0 else max(abs(data_hi), 1.0)
            lo, hi = data_lo, data_hi
            for b in bound_vals:  # bounds near the data are shown; far ones would flatten it
                if data_lo - 0.5 * span <= b <= data_hi + 0.5 * span:
                    lo, hi = min(lo, b), max(hi, b)
            pad = 0.05 * (hi - lo if hi > lo else span)
            title_bits = [("λ_" + name) if group == "costates" else name]
            labels = tracks[0].labels if tracks else {}
            if name in labels:
                title_bits.append(labels[name])
            unit = (tracks[0].units.get(name, "") if tracks else "")
            title = " · ".join(title_bits) + (f" [{unit}]" if unit and group != "costates" else "")
            out.append(PanelData(group=group, name=name, title=title, x=x, ys=ys, series=series,
                                 y_range=(lo - pad, hi + pad)))
    return out


def with_cursor(panel: PanelData, t: float) -> tuple[tuple[np.ndarray, ...], list[dict[str, Any]]]:
    """The panel's data with a vertical line at time ``t`` (two points inserted at ``t``)."""
    x = panel.x
    t = float(np.clip(t, x[0], x[-1]))
    i = int(np.searchsorted(x, t))
    xs = np.insert(x, i, [t, t])
    ys = []
    for y in panel.ys:
        ok = np.isfinite(y)
        if ok.any() and x[ok][0] <= t <= x[ok][-1]:
            v = float(np.interp(t, x[ok], y[ok]))
        else:
            v = math.nan
        ys.append(np.insert(y, i, [v, v]))
    cursor = np.full(len(xs), np.nan)
    cursor[i], cursor[i + 1] = panel.y_range
    series = [{"label": "t"}, *panel.series, {"label": "now", "stroke": "#d62728", "width": 1}]
    return (xs, *ys, cursor), series


def panel_axes(panel: PanelData) -> tuple[dict[str, Any], dict[str, Any]]:
    """uPlot's x and y axes of a panel: ticks and labels from :mod:`.ticks` (digits from the span,
    never two labels alike), the time axis labelled, the y axis as wide as its labels."""
    xs, xl = ticks(float(panel.x[0]), float(panel.x[-1]), target=6)
    ys, yl = ticks(*panel.y_range)
    return ({"splits": tuple(xs), "values": tuple(xl), "label": TIME_LABEL, "labelSize": 18, "labelGap": 0},
            {"splits": tuple(ys), "values": tuple(yl), "size": axis_width(yl)})
