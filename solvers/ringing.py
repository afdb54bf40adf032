"""A solved control that zigzags from collocation point to collocation point.

On a singular arc the NLP is nearly indifferent to a control's node-to-node pattern, and
LGR collocation lets it alternate there; mesh refinement then chases the alternation (the
unregularised flight-level-climb: 6431 points, theta swinging +-0.1 rad around 0.2).  The
states and the objective converge all the same, so nothing fails: the solution says where it
happened and what damps it (``options.nlp.control_regularization``).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from problems.solution import Solution

#: a difference counts when it exceeds this fraction of the control's size over the phase (the larger of
#: its range and its largest magnitude: a thrust on its bound that wobbles by 1 N of 120 kN does not ring)
SIGNIFICANT = 1e-3
#: a node rings when the differences around it (WINDOW of them) change sign at least CHANGES times
#: (a smooth control changes direction at its extrema alone; a jump's overshoot gives two or three)
WINDOW, CHANGES = 12, 4
#: and a stretch of ringing nodes counts from this many on
MIN_NODES = 24


def find(sol: Solution, regularization: float) -> list[dict[str, Any]]:
    """One diagnostic per phase and control whose values zigzag on a stretch of nodes."""
    out = []
    for ph in sol.phases:
        N = int(sum(ph.mesh.points))
        t = np.asarray(ph.time[:N], float)
        for c, values in ph.controls.items():
            u = np.asarray(values[:N], float)
            stretch = _zigzag(u)
            if stretch is None:
                continue
            a, b, amplitude = stretch
            hint = ("raise options.nlp.control_regularization" if regularization
                    else "options.nlp.control_regularization (e.g. 1e-6) damps it")
            out.append({
                "kind": "ringing", "phase": ph.name, "item": f"controls.{c}", "from": float(t[a]),
                "to": float(t[b]), "amplitude": amplitude,
                "message": f"control {c} of phase {ph.name} zigzags from collocation point to collocation point "
                           f"on [{t[a]:.6g}, {t[b]:.6g}] (amplitude {amplitude:.2g}): the mark of a singular arc, "
                           f"where the NLP is nearly indifferent to it; {hint}"})
    return out


def _zigzag(u: np.ndarray) -> tuple[int, int, float] | None:
    """(first node, last node, half the typical difference) of the ringing stretches taken
    together, or None.  The zigzag need not alternate at every node: on LGR meshes of three points
    an interval it repeats per interval (flight-level-climb: 0.231, 0.195, 0.095, 0.231, ...)."""
    if u.size < MIN_NODES or not np.all(np.isfinite(u)):
        return None
    d = np.diff(u)
    size = max(float(np.ptp(u)), float(np.abs(u).max()), 1e-300)
    sign = np.where(np.abs(d) > SIGNIFICANT * size, np.sign(d), 0.0)
    nz = np.flatnonzero(sign)
    change = np.zeros(d.size)
    change[nz[1:][sign[nz[1:]] != sign[nz[:-1]]]] = 1.0  # where a significant difference turns
    near = np.convolve(change, np.ones(WINDOW), mode="same")
    ringing = near >= CHANGES
    runs, start = [], None
    for j, on in enumerate(np.append(ringing, False)):
        if on and start is None:
            start = j
        elif not on and start is not None:
            if j - start >= MIN_NODES:
                runs.append((start, j))
            start = None
    if not runs:
        return None
    # (a percentile: a jump into or out of the stretch is no part of the zigzag)
    amplitude = float(np.percentile(np.abs(np.concatenate([d[a:b] for a, b in runs])), 90)) / 2
    return runs[0][0], runs[-1][1], amplitude
