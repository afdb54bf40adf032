"""The benchmark problems written out by hand, for the peers (no costate imports).

Each problem is the library spec (problems/library/*.yaml) read by a person:
states, controls, bounds, boundary values, the objective, and the initial
guess costate's ``solvers/guess.py`` builds from that spec (states linear in
the phase fraction between their initial and final values or guesses, each
control constant at its guess or at the middle of its bounds, tf at its guess).
The scale factors are costate's automatic ones (``solvers/scaling.py``
``default_scales``/``_auto``, written again here on purpose: no costate imports), so the
baseline is the same NLP, variable for variable.

Plain Python and NumPy only: it is imported by the CasADi baseline, by rockit
and by pycollo, which may run in another virtual environment.  ``dynamics``
takes the math functions of the caller's symbolic library.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

INF = float("inf")


@dataclass
class Problem:
    name: str
    states: list[str]
    controls: list[str]
    x0: list[float]  # fixed initial values
    xf: list[float | None]  # fixed final values (None: free)
    xf_guess: list[float | None]  # guesses of free final values
    x_lo: list[float]
    x_hi: list[float]
    u_lo: list[float]
    u_hi: list[float]
    u_guess: list[float | None]
    tf_lo: float
    tf_hi: float
    tf_guess: float
    #: dynamics(x, u, ops) -> list of derivatives; ops has sin, cos, exp
    dynamics: Callable[[list[Any], list[Any], Any], list[Any]]
    #: objective(xf, tf) -> value to minimise (a maximisation is negated here)
    objective: Callable[[list[Any], Any], Any]
    sense: str = "minimize"
    reference: float | None = None
    parameters: dict[str, float] = field(default_factory=dict)

    @property
    def nx(self) -> int:
        return len(self.states)

    @property
    def nu(self) -> int:
        return len(self.controls)

    # ------------------------------------------------------------ the guess
    def end_values(self) -> tuple[np.ndarray, np.ndarray]:
        a = np.array(self.x0, float)
        z = np.array([f if f is not None else g for f, g in zip(self.xf, self.xf_guess)], float)
        return a, z

    def state_guess(self, s: np.ndarray) -> np.ndarray:
        """nx x len(s): linear in the phase fraction between the end values, clipped to the bounds."""
        a, z = self.end_values()
        X = a[:, None] + (z - a)[:, None] * np.asarray(s)[None, :]
        return np.clip(X, np.array(self.x_lo)[:, None], np.array(self.x_hi)[:, None])

    def control_guess(self) -> np.ndarray:
        return np.array([g if g is not None else 0.5 * (lo + hi)
                         for g, lo, hi in zip(self.u_guess, self.u_lo, self.u_hi)], float)

    # ------------------------------------------------------------ the scales
    def scales(self, s_nodes: np.ndarray) -> dict[str, Any]:
        X = self.state_guess(s_nodes)
        u = self.control_guess()
        xs = np.array([_auto(lo, hi, X[j]) for j, (lo, hi) in enumerate(zip(self.x_lo, self.x_hi))])
        us = np.array([_auto(lo, hi, np.array([u[k]])) for k, (lo, hi) in enumerate(zip(self.u_lo, self.u_hi))])
        ts = max(abs(self.tf_guess), 1e-6)
        a, z = self.end_values()
        J = abs(float(self.objective(list(z), self.tf_guess)))
        return {"x": xs, "u": us, "t": ts, "J": float(np.clip(J, 1.0, 1e8))}


def _auto(lo: float, hi: float, values: np.ndarray) -> float:
    """costate's automatic scale: the guess's magnitude, at least a tenth of the bound's."""
    gm = float(np.max(np.abs(values))) if values.size else 0.0
    bm = max([abs(v) for v in (lo, hi) if math.isfinite(v)] or [0.0])
    if gm == 0.0:
        return bm or 1.0
    if bm == 0.0:
        return gm
    return min(bm, max(gm, 0.1 * bm))


# ------------------------------------------------------------------ problems
def brachistochrone(g: float = 9.81, xf: float = 2.0, yf: float = 2.0) -> Problem:
    def f(x, u, ops):
        _, _, v = x
        th = u[0]
        return [v * ops.sin(th), v * ops.cos(th), g * ops.cos(th)]

    return Problem("brachistochrone", ["x", "y", "v"], ["theta"], [0.0, 0.0, 0.0], [xf, yf, None],
                   [None, None, 6.0], [0.0, 0.0, 0.0], [100.0, 100.0, 100.0], [0.0], [math.pi], [1.0],
                   0.01, 20.0, 1.0, f, lambda xf_, tf: tf, reference=0.8243387)


def goddard(Tc: float = 3.5) -> Problem:
    h0, v0, m0, g0, hc, vc, mc = 1.0, 0.0, 1.0, 1.0, 500.0, 620.0, 0.6
    Dc, c, Tmax, mf = 0.5 * vc * m0 / g0, 0.5 * math.sqrt(g0 * h0), Tc * g0 * m0, mc * m0

    def f(x, u, ops):
        h, v, m = x
        T = u[0]
        D = Dc * v ** 2 * ops.exp(-hc * (h - h0) / h0)
        return [v, (T - D) / m - g0 * (h0 / h) ** 2, -T / c]

    return Problem("goddard", ["h", "v", "m"], ["T"], [h0, v0, m0], [None, None, mf], [1.01, 0.05, None],
                   [h0, 0.0, mf], [2.0, 2.0, m0], [0.0], [Tmax], [1.75], 0.01, 1.0, 0.2, f,
                   lambda xf_, tf: -xf_[0], sense="maximize", reference=1.01284, parameters={"Tc": Tc})


def f8(x1_0: float = 0.46600291028248597, xi: float = 0.05236) -> Problem:
    def f(x, u, ops):
        x1, x2, x3 = x
        w = u[0]
        return [
            -0.877 * x1 + x3 - 0.088 * x1 * x3 + 0.47 * x1 ** 2 - 0.019 * x2 ** 2 - x1 ** 2 * x3
            + 3.846 * x1 ** 3 - 0.215 * w + 0.28 * x1 ** 2 * w + 0.47 * x1 * w ** 2 + 0.63 * w ** 3,
            x3,
            -4.208 * x1 - 0.396 * x3 - 0.47 * x1 ** 2 - 3.564 * x1 ** 3
            - 20.967 * w + 6.265 * x1 ** 2 * w + 46 * x1 * w ** 2 + 61.4 * w ** 3,
        ]

    return Problem("f8", ["x1", "x2", "x3"], ["u"], [x1_0, 0.0, 0.0], [0.0, 0.0, 0.0], [None, None, None],
                   [-2.0, -2.0, -3.0], [2.0, 2.0, 3.0], [-xi], [xi], [None], 0.1, 12.0, 4.0, f,
                   lambda xf_, tf: tf, parameters={"x1_0": x1_0})


PROBLEMS = {"brachistochrone": brachistochrone, "goddard": goddard, "f8": f8}


def get(name: str, **parameters: float) -> Problem:
    return PROBLEMS[name](**parameters)


# ------------------------------------------------------------------ LGR
def lgr(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n Legendre-Gauss-Radau points on [-1, 1) (-1 included) and their weights."""
    if n == 1:
        return np.array([-1.0]), np.array([2.0])
    c = np.zeros(n + 1)
    c[n - 1] = c[n] = 1.0
    x = np.sort(np.real(np.polynomial.legendre.legroots(c)))
    x[0] = -1.0
    p = np.polynomial.legendre.legval(x, np.eye(n)[n - 1])
    w = (1.0 - x) / (n * n * p * p)
    w[0] = 2.0 / (n * n)
    return x, w


def lgr_differentiation(n: int) -> np.ndarray:
    """n x (n+1): derivative at the n LGR points of the polynomial through them and +1."""
    x = np.append(lgr(n)[0], 1.0)
    m = len(x)
    diff = x[:, None] - x[None, :]
    np.fill_diagonal(diff, 1.0)
    bw = 1.0 / np.prod(diff, axis=1)
    D = np.zeros((m, m))
    for i in range(m):
        for j in range(m):
            if i != j:
                D[i, j] = (bw[j] / bw[i]) / (x[i] - x[j])
        D[i, i] = -np.sum(D[i, :])
    return D[:n, :]


def node_fractions(K: int, n: int) -> np.ndarray:
    """Phase fractions of the K*n collocation nodes of K equal intervals, and of the end (K*n+1)."""
    tau = lgr(n)[0]
    s = [(k + (tau + 1) / 2) / K for k in range(K)]
    return np.concatenate(s + [np.array([1.0])])
