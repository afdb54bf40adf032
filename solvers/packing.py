"""A guess and the bounds as IPOPT's vectors for a transcription, scaled."""

from __future__ import annotations

import numpy as np

from . import guess as guesses
from .bounds import Bounds
from .model import Model
from .transcription import NLPResult, Scales, Transcription


def pack(tr: Transcription, model: Model, bounds: Bounds, guess: list[guesses.PhaseGuess],
          sc: Scales) -> tuple[np.ndarray, ...]:
    w0 = np.zeros(tr.nw)
    lbw = np.full(tr.nw, -np.inf)
    ubw = np.full(tr.nw, np.inf)
    lbg = np.zeros(tr.ng)
    ubg = np.zeros(tr.ng)
    for i, lay in enumerate(tr.layouts):
        b, g = bounds.phases[i], guess[i]
        xs, us, ts = sc.x[i][:, None], sc.u[i][:, None], sc.t[i]
        w0[lay.x] = g.X / xs
        lo = np.repeat(b.x_lo[:, None], lay.N + 1, axis=1)
        hi = np.repeat(b.x_hi[:, None], lay.N + 1, axis=1)
        lo[:, 0], hi[:, 0] = b.x0_lo, b.x0_hi
        lo[:, -1], hi[:, -1] = b.xf_lo, b.xf_hi
        lbw[lay.x], ubw[lay.x] = lo / xs, hi / xs
        if lay.nu:
            w0[lay.u] = g.U / us
            lbw[lay.u] = np.repeat(b.u_lo[:, None], lay.N, axis=1) / us
            ubw[lay.u] = np.repeat(b.u_hi[:, None], lay.N, axis=1) / us
        w0[lay.t0], w0[lay.tf] = g.t0 / ts, g.tf / ts
        lbw[lay.t0], ubw[lay.t0] = b.t0[0] / ts, b.t0[1] / ts
        lbw[lay.tf], ubw[lay.tf] = b.tf[0] / ts, b.tf[1] / ts
        if lay.ng:
            gs = sc.g[i][:, None]
            lbg[lay.path] = np.repeat(b.g_lo[:, None], lay.N, axis=1) / gs
            ubg[lay.path] = np.repeat(b.g_hi[:, None], lay.N, axis=1) / gs
        lbg[lay.duration], ubg[lay.duration] = 0.0, np.inf
    if tr.s_index.size:
        w0[tr.s_index] = np.array([v if v is not None else 0.5 * (lo + hi) if np.isfinite(lo + hi) else 0.0
                                   for v, lo, hi in zip(bounds.s_guess, bounds.s_lo, bounds.s_hi)]) / sc.s
        lbw[tr.s_index], ubw[tr.s_index] = bounds.s_lo / sc.s, bounds.s_hi / sc.s
    if tr.event_index.size:
        lbg[tr.event_index], ubg[tr.event_index] = bounds.e_lo / sc.e, bounds.e_hi / sc.e
    w0 = np.clip(w0, lbw, ubw)
    return w0, lbw, ubw, lbg, ubg


def statics(tr: Transcription, res: NLPResult, sc: Scales) -> np.ndarray:
    return res.w[tr.s_index] * sc.s if tr.s_index.size else np.zeros(0)
