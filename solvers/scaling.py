"""Default scale factors of a transcription: every variable and constraint of the NLP to O(1).

States and controls by their bounds and the guess (:func:`auto_scale`), times by the guess's phase
times, path constraints and events by their bounds, the objective by its value at the guess; a
scale given in the spec wins.  Scaling is what made the bunt solvable in one shot.
"""

from __future__ import annotations

import numpy as np

from problems.solution import NLPState
from problems.spec import Spec

from . import guess as guesses
from .bounds import Bounds, magnitude
from .model import Model
from .transcription import Scales


def default_scales(spec: Spec, model: Model, bounds: Bounds, guess: list[guesses.PhaseGuess], P: list[float]) -> Scales:
    xs, us, ts, gs = [], [], [], []
    auto = spec.options.scaling == "auto"
    for i, pm in enumerate(model.phases):
        ph = spec.resolved_phase(i)
        b = bounds.phases[i]
        g = guess[i]
        x = []
        for j, name in enumerate(pm.states):
            st = ph.states[name]
            x.append(st.scale if st.scale else (auto_scale(b.x_lo[j], b.x_hi[j], g.X[j]) if auto else 1.0))
        u = []
        for k, name in enumerate(pm.controls):
            c = ph.controls.get(name)
            if c is not None and c.scale:
                u.append(c.scale)
            else:
                u.append(auto_scale(b.u_lo[k], b.u_hi[k], g.U[k]) if auto else 1.0)
        xs.append(np.array(x))
        us.append(np.array(u))
        ts.append(max(abs(g.t0), abs(g.tf), abs(g.tf - g.t0), 1e-6) if auto else 1.0)
        gsc = [pc.scale if pc.scale else (magnitude(lo, hi) if auto else 1.0)
               for pc, lo, hi in zip([ph.path[n] for n in pm.spec_path], b.g_lo, b.g_hi)]
        # the solver's own constraints: sums of weights (0), table arguments kept on their grids
        gsc += [magnitude(lo, hi) if auto and (lo, hi) != (0.0, 0.0) else 1.0 for lo, hi in pm.extra_path_bounds]
        gs.append(np.array(gsc))
    sp = list(spec.static_parameters.values())
    ss = np.array([s.scale if s.scale else (magnitude(lo, hi, gv) if auto else 1.0)
                   for s, lo, hi, gv in zip(sp, bounds.s_lo, bounds.s_hi, bounds.s_guess)])
    es = np.array([ev.scale if ev.scale else (magnitude(lo, hi) if auto else 1.0)
                   for ev, lo, hi in zip(spec.events.values(), bounds.e_lo, bounds.e_hi)])
    J = spec.objective.scale or 1.0
    if not spec.objective.scale and auto:
        J = float(np.clip(abs(_objective_at(model, guess, np.asarray(P), bounds)), 1.0, 1e8))
    return Scales(xs, us, ts, gs, ss, es, J)


#: A guess whose largest entry is below this fraction of the bounds' magnitude (or of 1 with no bounds)
#: is rounding noise (0.1 + 0.2 - 0.3 is 5.6e-17), not a size: it scales like a guess of exactly zero.
GUESS_NOISE = 1e-9


def auto_scale(lo: float, hi: float, values: np.ndarray) -> float:
    """A variable's scale from its bounds and its guess: the guess's size, within [0.1, 1] of the bounds'."""
    gm = float(np.max(np.abs(values))) if values.size else 0.0
    bm = max([abs(v) for v in (lo, hi) if np.isfinite(v)] or [0.0])
    if gm <= GUESS_NOISE * (bm or 1.0):
        return bm or 1.0
    if bm == 0.0:
        return gm
    return min(bm, max(gm, 0.1 * bm))


def _objective_at(model: Model, guess: list[guesses.PhaseGuess], P: np.ndarray, bounds: Bounds) -> float:
    """The objective at the guess (integrals by the guess's quadrature), for its scale."""
    args = []
    for pm, g in zip(model.phases, guess):
        N = g.U.shape[1]
        s = np.linspace(0, 1, N + 1)[:-1]
        T = g.t0 + s * (g.tf - g.t0)
        S = np.array([v if v is not None else 0.0 for v in bounds.s_guess])
        _, _, Q = pm.node.map(N)(g.X[:, :N], g.U, T[None, :], g.t0, g.tf, S, P)
        q = np.asarray(Q).sum(axis=1) * (g.tf - g.t0) / N if N else np.zeros(0)
        args += [g.X[:, 0], g.X[:, -1], g.t0, g.tf, q]
    S = np.array([v if v is not None else 0.0 for v in bounds.s_guess])
    try:
        J = float(model.endpoint(*args, S, P)[0])
    except RuntimeError:
        return 1.0
    return J if np.isfinite(J) else 1.0


def scales_record(sc: Scales) -> dict:
    """Scale factors as a solution's NLP point records them (JSON)."""
    return {"x": [v.tolist() for v in sc.x], "u": [v.tolist() for v in sc.u], "t": [float(v) for v in sc.t],
            "g": [v.tolist() for v in sc.g], "s": sc.s.tolist(), "e": sc.e.tolist(), "J": float(sc.J)}


def scales_of(state: NLPState) -> Scales:
    """The scale factors an NLP point is expressed in (a restart keeps them)."""
    d = state.scales
    return Scales([np.asarray(v, float) for v in d["x"]], [np.asarray(v, float) for v in d["u"]],
                  [float(v) for v in d["t"]], [np.asarray(v, float) for v in d["g"]],
                  np.asarray(d["s"], float), np.asarray(d["e"], float), float(d["J"]))
