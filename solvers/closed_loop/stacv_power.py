"""The optimal-power module of the STACV hierarchy (paper section 3.2): a static NLP.

At a working point (speed ``u``, target acceleration ``a_x``, straight running) the chamber
pressures P1..P4 and the track slips sL, sR minimise the total power N = Nc + Nq (eqs. 24-26)
subject to the quasi-steady balance of the spec's own equations: the longitudinal rate equals
``a_x``, the lateral, yaw, roll, pitch and bounce rates vanish (with the rates of the body zero),
the body's bounce, pitch and roll free.  The paper's constraint (3), sinkages as equal as can
be, is a penalty on pitch and roll (``attitude_weight``); (1) contact and (4) ranges are the
spec's bounds.  The paper searches with HGEO (a stochastic global method); here IPOPT from a
few starts (no cushion, half, full) keeps the best: the problem has six controls and three body
coordinates, so a handful of local solves covers it.

Why a solvers-level function and not a spec: the spec format has no form for a problem without
dynamics, and the NLP is read straight off the STACV spec's equations (``stacv_model``), so
nothing is written twice.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..stdio import stdout_to_stderr
from .stacv_model import StacvModel

BODY = ("zb", "theta", "phi")
BALANCE = ("u", "v", "r", "p", "q", "w")


@dataclass
class WorkingPoint:
    """The optimal-power solution: the body's trim, the controls, their power and forces."""

    x: np.ndarray          # full state at the working point
    u: np.ndarray          # controls (sL, sR, P1..P4)
    power: float           # N = Nc + Nq [W]
    outputs: dict[str, float]
    status: str


class OptimalPower:
    """The static NLP, built once per model; solved for a parameter vector and a working point."""

    def __init__(self, model: StacvModel, attitude_weight: float = 1e5):
        self.model = model
        M = model
        z = ca.SX.sym("z", len(BODY))
        uc = ca.SX.sym("uc", len(M.controls))
        speed, ax = ca.SX.sym("speed"), ca.SX.sym("ax")
        x = ca.SX.zeros(len(M.states))
        for k, n in enumerate(BODY):
            x[M.index(n)] = z[k]
        x[M.index("u")] = speed
        x[M.index("X")] = ca.SX.sym("X")
        X = x[M.index("X")]
        f = M.f(x, uc, M.P)
        y = dict(zip(M.outputs, ca.vertsplit(M.y(x, uc, M.P))))
        g = ca.vertcat(f[M.index("u")] - ax, *[f[M.index(n)] for n in BALANCE[1:]])
        N = y["Nc"] + y["Nq"]
        J = N / 1000.0 + attitude_weight * (z[1] ** 2 + z[2] ** 2) / 1000.0
        p = ca.vertcat(speed, ax, X, M.P)
        opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-9, "ipopt.max_iter": 500,
                "ipopt.sb": "yes"}
        with stdout_to_stderr():
            self.solver = ca.nlpsol("stacv_power", "ipopt", {"x": ca.vertcat(z, uc), "p": p, "f": J, "g": g}, opts)
        b = model.spec.resolved_phase(0)
        lo, hi = [], []
        for c in M.controls:
            lo.append(float(b.controls[c].lower))
            hi.append(float(b.controls[c].upper))
        self.lbx = np.array([-0.4, -0.3, -0.3] + lo)
        self.ubx = np.array([0.2, 0.3, 0.3] + hi)

    def solve(self, P: np.ndarray, speed: float, ax: float = 0.0, X: float = 0.0,
              cushion: bool = True, warm: WorkingPoint | None = None) -> WorkingPoint:
        """The least-power working point; ``cushion=False`` fixes the pressures at zero; ``warm``: a
        nearby working point (the last period's), solved from alone when it converges."""
        M = self.model
        ub = self.ubx.copy()
        if not cushion:
            ub[3 + 2:] = 0.0
        best = None
        fallback = None
        starts = [np.concatenate([[zb, 0.0, 0.0], [0.05, 0.05], np.full(4, frac * ub[5:].min())])
                  for zb in (-0.003, -0.06, -0.2) for frac in ((0.0, 0.5) if cushion else (0.0,))]
        if warm is not None:
            w0 = np.concatenate([[warm.x[M.index(n)] for n in BODY], warm.u])
            starts = [w0] + starts
        for k, x0 in enumerate(starts):
            if best is not None and warm is not None and k >= 1:
                break
            with stdout_to_stderr():
                res = self.solver(x0=x0, p=np.concatenate([[speed, ax, X], P]), lbx=self.lbx, ubx=ub,
                                  lbg=0.0, ubg=0.0)
            ok = self.solver.stats()["success"]
            val = float(res["f"])
            if ok and (best is None or val < best[0]):
                best = (val, np.asarray(res["x"], float).ravel())
            elif fallback is None and not ok:
                fallback = (np.inf, np.asarray(res["x"], float).ravel())
        status = "optimal" if best is not None else "failed"
        assert best is not None or fallback is not None
        w = best[1] if best is not None else fallback[1]
        x = np.zeros(len(M.states))
        for k, n in enumerate(BODY):
            x[M.index(n)] = w[k]
        x[M.index("u")] = speed
        x[M.index("X")] = X
        u = w[3:]
        out = M.output(x, u, P)
        return WorkingPoint(x=x, u=u, power=out["Nc"] + out["Nq"], outputs=out, status=status)
