"""Mesh error estimate and hp refinement (the Patterson-Rao / Liu-Hager-Rao family).

Error of an interval with ``n`` points, as in GPOPS-II: on ``n+1`` LGR points
of the same interval compare the state polynomial with the integral of the
dynamics evaluated along it, relative to ``1 + max |x|`` per state; for the
phase's integrals, compare the ``n``- and ``n+1``-point quadratures, relative to
``1 + |integral|``.  State
bounds and every path constraint are checked on the same finer points (the
controls there from the interval's control polynomial, the one that dense output
and re-simulation fly), so a solution that satisfies them only at the nodes is
not accepted.  A polynomial through a control's jump overshoots by a fixed
fraction of the jump however short the interval, so a constraint on controls
that halving does not relieve (the violation at least OVERSHOOT_KEPT of the
halved parent's, twice in a row) is an overshoot at a discontinuity: that interval is not
halved again for it, and the solve names it (``IntervalErrors.overshoot``).

Refinement per interval with error ratio ``r = e / tol > 1``: when a bound or
constraint is what fails, halve the interval (a junction); otherwise, on a smooth interval
(geometrically decaying Legendre coefficients), raise the degree by
``ceil(log_n r) + 1`` when it stays within ``max_points`` and the
interval's error did not stall on the previous degree increase, or past the
degree limit halve it at the largest degree; anything else (an interval that is
not smooth: a higher degree does not help there, Liu, Hager & Rao) is split into
``max(2, ceil((n+P)/min_points))`` intervals of ``min_points``.  (Raising the
degree of non-smooth intervals too left F-8's relaxation at 2e-6 after 12
refinements with tolerance 1e-6; splitting them meets it.)
Neighbours whose errors are both far below tolerance are merged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca
import numpy as np
from numpy.polynomial import legendre as L

from problems import radau
from problems.options import MeshOptions

from .transcription import PhaseMesh

#: Degrees added beyond the estimate ceil(log_n r): with none, intervals that end just above
#: tolerance took one more mesh each (Lotka-Volterra hit the mesh iteration limit; F-8 12 meshes, 10 now).
DEGREE_MARGIN = 1
MERGE_BELOW = 1e-3  # merge neighbours whose error ratios are both below this
#: a halved interval whose violation of constraints on controls is at least this fraction of its
#: parent's did not gain from halving (a smooth violation falls like h^n, one at a kink like h: the
#: bunt's slack s >= |h - h_max1| where h crosses h_max1; an overshoot at a jump stays)
OVERSHOOT_KEPT = 0.75
#: half the length (a fraction of its interval) of the piece cut around a control's kink or jump
KINK_PIECE = 0.05


@lru_cache(maxsize=64)
def integration_matrix(m: int) -> np.ndarray:
    """``I`` (m x m): integrals from -1 to nodes[1:], +1 of the interpolant through m LGR points."""
    x = radau.lgr(m)[0]
    V = L.legvander(x, m - 1)  # V[j, k] = P_k(x_j)
    C = np.linalg.inv(V)  # column i: Legendre coefficients of the i-th Lagrange basis polynomial
    targets = np.append(x[1:], 1.0)
    out = np.zeros((m, m))
    for i in range(m):
        integral = L.legint(C[:, i], lbnd=-1)
        out[:, i] = L.legval(targets, integral)
    return out


@lru_cache(maxsize=64)
def _estimate_matrices(n: int) -> tuple[np.ndarray, np.ndarray]:
    """The state polynomial of degree n at the n+1 LGR points and +1, the control one at the n+1 points."""
    tau_hat = radau.lgr(n + 1)[0]
    return (radau.interpolation_matrix(radau.state_nodes(n), np.append(tau_hat, 1.0)),
            radau.interpolation_matrix(radau.lgr(n)[0], tau_hat))


@dataclass
class IntervalErrors:
    ratio: np.ndarray  # per interval: max over states/constraints of error / tolerance
    dynamics: np.ndarray  # per interval: max relative dynamics error
    path: np.ndarray  # per interval: max scaled path/bound violation between nodes
    by_path: np.ndarray  # per interval: the ratio comes from a violation, not from the dynamics
    smooth: np.ndarray  # per failing interval: the state polynomials' Legendre coefficients decay fast
    #: per interval: the violation of path constraints that involve controls, over the tolerance
    control_ratio: np.ndarray
    #: per interval: where in it (0 .. 1) that violation is largest
    control_worst: np.ndarray
    #: per interval: that violation is a control polynomial's overshoot at a jump (not counted in ratio)
    overshoot: np.ndarray
    #: per interval where that violation fails: the control polynomials' Legendre coefficients decay fast
    control_smooth: np.ndarray
    #: per interval: where in it (0 .. 1) an argument of a table crosses one of the table's kinks
    crossings: list[list[float]] = field(default_factory=list)
    #: per interval whose estimate is not finite: the first function that is not finite between its
    #: nodes, as (``"dynamics"`` | ``"path"`` | ``"integrand"``, its row): an expression that leaves
    #: its domain there (the square root of a pressure that dips below zero)
    nonfinite: dict[int, tuple[str, int]] = field(default_factory=dict)


@dataclass
class PhaseSnapshot:
    """What the error estimate needs of a solved phase."""

    X: np.ndarray  # nx x (N+1), unscaled
    U: np.ndarray  # nu x N
    t0: float
    tf: float
    x_lo: np.ndarray
    x_hi: np.ndarray
    g_lo: np.ndarray
    g_hi: np.ndarray
    g_scale: np.ndarray
    g_control: np.ndarray  # per path constraint: it involves a control
    integrals: np.ndarray  # the phase's integral values, as the scale of their quadrature error
    tolerances: np.ndarray  # per state
    #: largest violation between nodes to keep (of the constraint's scale); None: the smallest tolerance
    path_tolerance: float | None = None


def phase_errors(node: ca.Function, mesh: PhaseMesh, snap: PhaseSnapshot, S: np.ndarray,
                 P: np.ndarray, classify: bool = True, memo: RefineState | None = None,
                 kinks: tuple[ca.Function, list[np.ndarray]] | None = None) -> IntervalErrors:
    """The error estimate of every interval; ``classify``: also whether the failing ones are smooth
    (only a refinement asks, so the last mesh a solve may use skips it); ``memo``: the phase's
    refinement memory (which intervals were halved for a violation on controls).  The intervals of
    one degree are estimated together (arrays of states x intervals x points)."""
    offsets = mesh.offsets()
    K = mesh.intervals
    ratio = np.zeros(K)
    dyn = np.zeros(K)
    pth = np.zeros(K)
    by_path = np.zeros(K, dtype=bool)
    smooth = np.zeros(K, dtype=bool)
    ctrl = np.zeros(K)
    ctrl_smooth = np.zeros(K, dtype=bool)
    worst = np.full(K, 0.5)
    overshoot = np.zeros(K, dtype=bool)
    fr = np.asarray(mesh.fractions, float)
    pts = np.asarray(mesh.points, int)
    crossings: list[list[float]] = [[] for _ in range(K)]
    nonfinite: dict[int, tuple[str, int]] = {}
    tol_min = float(np.min(snap.tolerances)) if snap.tolerances.size else 1.0
    tol_path = snap.path_tolerance or tol_min
    nx, nu = snap.X.shape[0], snap.U.shape[0]
    for n in sorted(set(mesh.points)):
        ks = np.flatnonzero(pts == n)
        J, m = len(ks), n + 1
        tau_hat, w_hat = radau.lgr(m)
        Ms, Mu = _estimate_matrices(n)
        idx = offsets[ks][:, None] + np.arange(n + 1)[None, :]  # J x (n+1) state nodes
        Xh = snap.X[:, idx] @ Ms.T  # nx x J x (m+1): at tau_hat and +1
        Uh = snap.U[:, idx[:, :n]] @ Mu.T if nu else np.zeros((0, J, m))
        a, b = fr[ks], fr[ks + 1]
        T = snap.t0 + (snap.tf - snap.t0) * (a[:, None] + (b - a)[:, None] * (tau_hat[None, :] + 1) / 2)
        F, G, Q = node.map(m * J)(Xh[:, :, :m].reshape(nx, J * m), Uh.reshape(nu, J * m), T.reshape(1, J * m),
                                  snap.t0, snap.tf, S, P)
        F, G, Q = np.asarray(F), np.asarray(G), np.asarray(Q)
        for label, values in (("dynamics", F), ("path", G), ("integrand", Q)):
            if values.size:
                rows, cols = np.nonzero(~np.isfinite(values.reshape(-1, J, m)).all(axis=2))
                for row, col in zip(rows, cols):
                    nonfinite.setdefault(int(ks[col]), (label, int(row)))
        h = (snap.tf - snap.t0) * (b - a) / 2  # J
        integrated = Xh[:, :, :1] + h[None, :, None] * (F.reshape(-1, J, m) @ integration_matrix(m).T)
        scale = 1.0 + np.max(np.abs(Xh), axis=2, keepdims=True)  # nx x J x 1
        e_state = (np.abs(integrated - Xh[:, :, 1:]) / scale).max(axis=2) if nx else np.zeros((0, J))
        r = (e_state / snap.tolerances[:, None]).max(axis=0) if nx else np.zeros(J)
        if Q.shape[0]:
            # Integrals: the n-point quadrature against the (n+1)-point one along the solution.
            cidx = (offsets[ks][:, None] + np.arange(n)[None, :]).ravel()
            Tc = snap.t0 + (snap.tf - snap.t0) * (a[:, None] + (b - a)[:, None] * (radau.lgr(n)[0][None, :] + 1) / 2)
            Qc = np.asarray(node.map(n * J)(snap.X[:, cidx], snap.U[:, cidx] if nu else np.zeros((0, n * J)),
                                            Tc.reshape(1, n * J), snap.t0, snap.tf, S, P)[2])
            fine = h[None, :] * (Q.reshape(-1, J, m) @ w_hat)
            coarse = h[None, :] * (Qc.reshape(-1, J, n) @ radau.lgr(n)[1])
            e_q = np.abs(fine - coarse) / (1.0 + np.abs(snap.integrals))[:, None]  # nq x J
            r = np.maximum(r, e_q.max(axis=0) / tol_min)
            e_state = np.vstack([e_state, e_q])
        # Path constraints and state bounds between the nodes.
        v = np.zeros(J)
        vc = np.zeros(J)
        if G.shape[0]:
            Gk = G.reshape(-1, J, m)
            over = (np.maximum(Gk - snap.g_hi[:, None, None], 0) + np.maximum(snap.g_lo[:, None, None] - Gk, 0)) \
                / snap.g_scale[:, None, None]
            if (~snap.g_control).any():
                v = np.maximum(v, over[~snap.g_control].max(axis=(0, 2)))
            if snap.g_control.any():
                oc = over[snap.g_control].max(axis=0)  # J x m
                vc = oc.max(axis=1)
                worst[ks] = (tau_hat[np.argmax(oc, axis=1)] + 1) / 2
        if nx:
            xb = np.maximum(Xh - snap.x_hi[:, None, None], 0) + np.maximum(snap.x_lo[:, None, None] - Xh, 0)
            v = np.maximum(v, (xb / scale).max(axis=(0, 2)))
        parents = memo.halved if memo is not None else {}
        ctrl[ks] = vc / tol_path
        kept = np.array([_no_gain(parents.get((fr[k], fr[k + 1])), ctrl[k]) for k in ks], dtype=bool)
        overshoot[ks] = kept & (vc / tol_path > 1.0)
        v = np.maximum(v, np.where(overshoot[ks], 0.0, vc))
        dyn[ks] = e_state.max(axis=0) if e_state.shape[0] else 0.0
        pth[ks] = v
        ratio[ks] = np.maximum(r, v / tol_path)
        by_path[ks] = v / tol_path > r
        if classify and kinks is not None:
            failing = ks[ratio[ks] > 1.0]
            if failing.size:
                for k, where in zip(failing, _crossings(kinks, snap, fr, offsets, failing, n, S, P)):
                    crossings[k] = where
        if classify:
            for k in ks[ratio[ks] > 1.0]:
                smooth[k] = decays(snap.X[:, offsets[k]:offsets[k] + n + 1], n)
                if ctrl[k] > 1.0 and nu:
                    ctrl_smooth[k] = decays(snap.U[:, offsets[k]:offsets[k] + n], n - 1, radau.lgr(n)[0])
    return IntervalErrors(ratio, dyn, pth, by_path, smooth, ctrl, worst, overshoot, ctrl_smooth, crossings,
                          dict(sorted(nonfinite.items())))


#: samples per interval degree where table arguments are followed for crossings of their kinks
CROSSING_SAMPLES = 4
#: a crossing closer than this (a fraction of the interval) to an end is at that end already
CROSSING_AT_END = 1e-3


def _crossings(kinks: tuple[ca.Function, list[np.ndarray]], snap: PhaseSnapshot, fr: np.ndarray,
               offsets: np.ndarray, ks: np.ndarray, n: int, S: np.ndarray, P: np.ndarray) -> list[list[float]]:
    """For each interval in ``ks`` (all of degree ``n``): where (0 .. 1) a table's argument, followed
    along the state and control polynomials, crosses one of that table's kinks (linear
    interpolation between CROSSING_SAMPLES * n + 1 samples)."""
    fn, points = kinks
    J = len(ks)
    s = np.linspace(-1.0, 1.0, CROSSING_SAMPLES * n + 1)
    Ms = radau.interpolation_matrix(radau.state_nodes(n), s)
    Mu = radau.interpolation_matrix(radau.lgr(n)[0], s)
    idx = offsets[ks][:, None] + np.arange(n + 1)[None, :]
    Xs = snap.X[:, idx] @ Ms.T  # nx x J x len(s)
    nu = snap.U.shape[0]
    Us = snap.U[:, idx[:, :n]] @ Mu.T if nu else np.zeros((0, J, len(s)))
    a, b = fr[ks], fr[ks + 1]
    T = snap.t0 + (snap.tf - snap.t0) * (a[:, None] + (b - a)[:, None] * (s[None, :] + 1) / 2)
    M = len(s) * J
    A = np.asarray(fn.map(M)(Xs.reshape(-1, M), Us.reshape(nu, M), T.reshape(1, M), snap.t0, snap.tf, S, P))
    A = A.reshape(-1, J, len(s))
    frac = (s + 1) / 2
    out: list[list[float]] = []
    for j in range(J):
        found: set[float] = set()
        for r, kink_at in enumerate(points):
            v = A[r, j]
            for p in kink_at:
                d = v - p
                cross = np.flatnonzero(np.sign(d[:-1]) * np.sign(d[1:]) < 0)
                for c in cross:
                    w = float(frac[c] + (frac[c + 1] - frac[c]) * d[c] / (d[c] - d[c + 1]))
                    if CROSSING_AT_END < w < 1 - CROSSING_AT_END:
                        found.add(round(w, 9))
        out.append(sorted(found))
    return out


def _no_gain(parent: tuple[float, int] | None, ratio: float) -> bool:
    """Whether an interval's violation of constraints on controls (over the tolerance) has not fallen
    in two halvings in a row: its parent's (ratio, halvings without gain before it) in ``parent``.  (One
    is not enough: the solution moves between meshes, and the bunt's last interval went 2.8 -> 965 as its
    final descent was resolved.)"""
    return parent is not None and parent[1] >= 1 and ratio >= OVERSHOOT_KEPT * parent[0]


def decays(values: np.ndarray, n: int, nodes: np.ndarray | None = None) -> bool:
    """Whether the Legendre coefficients of every polynomial of degree ``n`` through ``values`` (one row
    each) at ``nodes`` (default: an interval's n+1 state nodes) decay geometrically (rate below 1/e per
    degree): the mark of a smooth solution (Liu, Hager & Rao)."""
    if n < 3:
        return False
    nodes = radau.state_nodes(n) if nodes is None else nodes
    C = np.linalg.solve(L.legvander(nodes, n), values.T)  # (n+1) x rows
    k = np.arange(1, n + 1)
    for col in C.T:
        a = np.abs(col[1:])
        top = a.max()
        if top < 1e-14 * (1 + abs(col[0])):
            continue  # (nearly) constant
        slope = np.polyfit(k, np.log(a + 1e-16 * top), 1)[0]
        if slope > -1.0:
            return False
    return True


@dataclass
class RefineState:
    """Memory between refinements: which intervals had their degree raised, and their ratio then;
    which were made by halving one for a violation of constraints on controls, with that violation
    over the tolerance and how many halvings before it had not reduced it (kept for the whole solve:
    an overshoot stays one)."""

    raised: dict[tuple[float, float], float] = field(default_factory=dict)
    halved: dict[tuple[float, float], tuple[float, int]] = field(default_factory=dict)
    #: the pieces cut around a table argument's crossing of a kink (not merged again)
    kinked: set[tuple[float, float]] = field(default_factory=set)


def refine(mesh: PhaseMesh, errors: IntervalErrors, opts: MeshOptions, memo: RefineState) -> PhaseMesh:
    fr = list(mesh.fractions)
    new_fr: list[float] = [fr[0]]
    new_pts: list[int] = []
    raised: dict[tuple[float, float], float] = {}
    k = 0
    K = mesh.intervals
    while k < K:
        n = mesh.points[k]
        r = errors.ratio[k]
        a, b = fr[k], fr[k + 1]
        if r <= 1.0:
            # Merge two quiet neighbours into one of the larger degree (not the pieces cut around a
            # control's kink or jump: merged, they would be cut again).
            if (k + 1 < K and r < MERGE_BELOW and errors.ratio[k + 1] < MERGE_BELOW and mesh.points[k + 1] == n
                    and (a, b) not in memo.halved and (fr[k + 1], fr[k + 2]) not in memo.halved
                    and (a, b) not in memo.kinked and (fr[k + 1], fr[k + 2]) not in memo.kinked):
                new_fr.append(fr[k + 2])
                new_pts.append(n)
                k += 2
                continue
            new_fr.append(b)
            new_pts.append(n)
            k += 1
            continue
        cross = errors.crossings[k] if errors.crossings else []
        if cross:
            # A table's argument crosses a kink of the table (a linear table's breakpoint, a clamped
            # table's edge) inside the interval: the dynamics have a kink there, which no degree
            # resolves.  A short piece around each crossing, of the interval's degree (the crossing
            # moves a little from mesh to mesh; the piece shrinks with each cut).
            cuts: list[float] = []
            for w in cross:
                c = a + (b - a) * w
                half = KINK_PIECE * (b - a)
                lo, hi = max(c - half, cuts[-1] if cuts else a), c + half
                if lo > (cuts[-1] if cuts else a):
                    cuts.append(lo)
                if hi < b:
                    cuts.append(hi)
            cuts.append(b)
            for lo, hi in zip([a] + cuts[:-1], cuts):
                memo.kinked.add((lo, hi))
            new_fr += cuts
            new_pts += [n] * len(cuts)
            k += 1
            continue
        if errors.by_path[k]:
            # A constraint or bound crossed between nodes: a junction, where only smaller
            # intervals help.  Halve, keeping the degree; where a constraint on controls is what
            # fails, split around its worst point instead: that is a kink or a jump of a control
            # (the bunt's slack s >= |h - h_max1| where h crosses h_max1), which then sits in a
            # piece a tenth as long (halving gained 2x a mesh there: 13 meshes against 6).
            r_c = float(errors.control_ratio[k])
            p = max(1, math.ceil(math.log(r_c) / math.log(max(n, 2)))) + DEGREE_MARGIN if r_c > 1.0 else 0
            if r_c > 1.0 and errors.control_smooth[k] and n + p <= opts.max_points and not (
                    (a, b) in memo.raised and r_c > 0.5 * memo.raised[(a, b)]):
                # smooth controls whose polynomials leave a constraint between nodes (a thrust direction
                # on the unit circle): a higher degree follows them, as for a smooth state
                new_fr.append(b)
                new_pts.append(n + p)
                raised[(a, b)] = r_c
                k += 1
                continue
            if r_c > 1.0:
                c = a + (b - a) * float(np.clip(errors.control_worst[k], 2 * KINK_PIECE, 1 - 2 * KINK_PIECE))
                cuts = [c - KINK_PIECE * (b - a), c + KINK_PIECE * (b - a), b]
                before = memo.halved.get((a, b))
                stalls = before[1] + 1 if before is not None and r_c >= OVERSHOOT_KEPT * before[0] else 0
                for lo, hi in zip([a] + cuts[:-1], cuts):
                    memo.halved[(lo, hi)] = (r_c, stalls)
            else:
                cuts = [0.5 * (a + b), b]
            new_fr += cuts
            new_pts += [n] * len(cuts)
            k += 1
            continue
        p = max(1, math.ceil(math.log(r) / math.log(max(n, 2)))) + DEGREE_MARGIN
        stalled = (a, b) in memo.raised and r > 0.5 * memo.raised[(a, b)]
        if n + p <= opts.max_points and errors.smooth[k] and not stalled:
            new_fr.append(b)
            new_pts.append(n + p)
            raised[(a, b)] = r
        elif errors.smooth[k] and not stalled:
            # Smooth but beyond the degree limit: halve, at the largest degree.
            new_fr += [0.5 * (a + b), b]
            new_pts += [opts.max_points, opts.max_points]
        else:
            parts = max(2, math.ceil((n + p) / opts.min_points))
            for j in range(1, parts + 1):
                new_fr.append(a + (b - a) * j / parts)
                new_pts.append(opts.min_points)
        k += 1
    memo.raised = raised
    new_fr[-1] = 1.0
    return PhaseMesh(np.asarray(new_fr), new_pts)


def initial_mesh(intervals: int, points: int) -> PhaseMesh:
    return PhaseMesh(np.linspace(0.0, 1.0, intervals + 1), [points] * intervals)
