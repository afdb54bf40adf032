"""Legendre-Gauss-Radau collocation of a model on a mesh, as one IPOPT NLP.

Built for speed: the phase's node function (SX: states, controls -> dynamics,
path values, integrands) is ``map``-ped over all collocation nodes at once, and
the LGR differentiation and quadrature are constant sparse matrices of the
mesh, so the MX graph has a handful of nodes whatever the mesh, and the node
function's derivatives are generated once per model, not once per mesh.  Everything numeric that may
change between solves of the same structure is an NLP *parameter* or a bound:
problem parameters, the mesh's interval fractions and all scale factors.  A
built :class:`Transcription` therefore serves every solve whose structure
(model, per-phase sequence of degrees) is the same; it holds one IPOPT instance
per option set (cold start, primal warm start, primal-dual warm start).

Decision vector, per phase: scaled states at the ``N+1`` state nodes (column
major), scaled controls at the ``N`` collocation nodes, scaled ``t0``, ``tf``;
then the scaled static parameters.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Callable

import casadi as ca
import numpy as np

from problems import radau

from .model import Model


@dataclass
class PhaseMesh:
    """A phase's mesh: interval boundaries as fractions of the phase (0 .. 1) and degrees."""

    fractions: np.ndarray
    points: list[int]

    @property
    def intervals(self) -> int:
        return len(self.points)

    @property
    def nodes(self) -> int:
        return int(sum(self.points))

    def node_fractions(self) -> np.ndarray:
        """Phase fractions of the N collocation nodes and the final point (N+1 values)."""
        out = []
        for k, n in enumerate(self.points):
            a, b = self.fractions[k], self.fractions[k + 1]
            out.append(a + (b - a) * (radau.lgr(n)[0] + 1) / 2)
        out.append([1.0])
        return np.concatenate(out)

    def offsets(self) -> np.ndarray:
        return np.concatenate([[0], np.cumsum(self.points)]).astype(int)


@dataclass
class Scales:
    x: list[np.ndarray]
    u: list[np.ndarray]
    t: list[float]
    g: list[np.ndarray]
    s: np.ndarray
    e: np.ndarray
    J: float


@dataclass
class PhaseLayout:
    nx: int
    nu: int
    ng: int
    nq: int
    N: int
    x: np.ndarray  # indices into w, nx x (N+1)
    u: np.ndarray  # nu x N
    t0: int
    tf: int
    defect: np.ndarray  # indices into g, nx x N
    path: np.ndarray  # ng x N
    duration: int


@dataclass
class NLPResult:
    w: np.ndarray
    lam_w: np.ndarray
    lam_g: np.ndarray
    g: np.ndarray
    f: float
    status: str
    return_status: str
    iterations: int
    seconds: float
    success: bool


class _Progress(ca.Callback):
    """IPOPT iteration callback: reports objective and primal infeasibility."""

    def __init__(self, nw: int, ng: int, np_: int):
        ca.Callback.__init__(self)
        self.nw, self.ng, self.np_ = nw, ng, np_
        self.report: Callable[[dict[str, Any]], None] | None = None
        self.deadline = float("inf")
        self.lbg = np.zeros(ng)
        self.ubg = np.zeros(ng)
        self.J_scale = 1.0
        self.sign = 1.0
        self.iteration = 0
        self.construct("progress", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = ca.nlpsol_out(i)
        if n in ("f",):
            return ca.Sparsity.dense(1)
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nw)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity.dense(self.np_) if n == "lam_p" else ca.Sparsity(0, 0)

    def eval(self, arg: list[Any]) -> list[Any]:
        self.iteration += 1
        if time.perf_counter() > self.deadline:
            return [1]  # IPOPT stops: User_Requested_Stop
        if self.report is not None:
            g = np.asarray(arg[ca.nlpsol_out().index("g")]).ravel()
            viol = np.maximum(self.lbg - g, 0) + np.maximum(g - self.ubg, 0)
            f = float(arg[ca.nlpsol_out().index("f")]) * self.J_scale * self.sign
            self.report({"kind": "nlp", "nlp_iteration": self.iteration, "objective": f,
                         "infeasibility": float(viol.max()) if viol.size else 0.0})
        return [0]


class Transcription:
    """The NLP of a model on a mesh structure (per-phase degree sequences)."""

    def __init__(self, model: Model, degrees: list[list[int]]):
        t_start = time.perf_counter()
        self.model = model
        self.degrees = degrees
        spec_phases = model.phases
        ns = len(model.static_names)
        npar = len(model.parameter_names)

        # ---- parameters of the NLP
        p_parts: list[ca.MX] = []

        def param(n: int, name: str) -> ca.MX:
            sym = ca.MX.sym(name, n)
            p_parts.append(sym)
            return sym

        P = param(npar, "P")
        fracs = [param(len(d) + 1, f"frac{i}") for i, d in enumerate(degrees)]
        xs = [param(pm.nx, f"xs{i}") for i, pm in enumerate(spec_phases)]
        us = [param(pm.nu, f"us{i}") for i, pm in enumerate(spec_phases)]
        ts = [param(1, f"ts{i}") for i in range(len(spec_phases))]
        gs = [param(pm.node.size1_out(1), f"gs{i}") for i, pm in enumerate(spec_phases)]
        ss = param(ns, "ss")
        es = param(len(model.event_names), "es")
        Js = param(1, "Js")

        # ---- decision variables
        w_parts: list[ca.MX] = []
        self.layouts: list[PhaseLayout] = []
        n_w = 0

        def var(n: int, name: str) -> tuple[ca.MX, np.ndarray]:
            nonlocal n_w
            sym = ca.MX.sym(name, n)
            w_parts.append(sym)
            idx = np.arange(n_w, n_w + n)
            n_w += n
            return sym, idx

        g_parts: list[ca.MX] = []
        n_g = 0

        def con(expr: ca.MX) -> np.ndarray:
            nonlocal n_g
            expr = ca.vec(expr)
            g_parts.append(expr)
            idx = np.arange(n_g, n_g + expr.numel())
            n_g += expr.numel()
            return idx

        ends = []
        phase_vars = []
        for i, pm in enumerate(spec_phases):
            pts = degrees[i]
            N = int(sum(pts))
            Xw, xi = var(pm.nx * (N + 1), f"X{i}")
            Uw, ui = var(pm.nu * N, f"U{i}")
            T0w, t0i = var(1, f"t0_{i}")
            TFw, tfi = var(1, f"tf_{i}")
            phase_vars.append((Xw, Uw, T0w, TFw, xi, ui, t0i, tfi, N))
        Sw, self.s_index = var(ns, "S")
        S = Sw * ss

        for i, pm in enumerate(spec_phases):
            Xw, Uw, T0w, TFw, xi, ui, t0i, tfi, N = phase_vars[i]
            pts = tuple(degrees[i])
            nx, nu = pm.nx, pm.nu
            ng = pm.node.size1_out(1)
            nq = pm.node.size1_out(2)
            Xs = ca.reshape(Xw, nx, N + 1)
            Us = ca.reshape(Uw, nu, N) if nu else ca.MX(0, N)
            t0 = T0w * ts[i]
            tf = TFw * ts[i]
            ops = _mesh_operators(pts)
            X = Xs * ca.repmat(xs[i], 1, N + 1)
            U = Us * ca.repmat(us[i], 1, N) if nu else ca.MX(0, N)
            frac_nodes = ca.mtimes(ops.A, fracs[i]).T  # 1 x N phase fractions of the nodes
            h = (tf - t0) * ca.mtimes(ops.B, fracs[i]).T  # 1 x N: dt/dtau of each node's interval
            T = t0 + (tf - t0) * frac_nodes
            F, G, Q = pm.node.map(N)(X[:, :N], U, T, t0, tf, S, P)
            defect = (ca.mtimes(X, ops.DT) - F * ca.repmat(h, nx, 1)) / ca.repmat(xs[i], 1, N)
            d_idx = con(defect)
            defect_idx = d_idx.reshape(N, nx).T
            if ng:
                path_idx = con(G / ca.repmat(gs[i], 1, N)).reshape(N, ng).T
            else:
                path_idx = np.zeros((0, N), dtype=int)
            quad = ca.mtimes(Q, (h * ops.w).T) if nq else ca.MX(0, 1)
            dur_idx = con((tf - t0) / ts[i])[0]
            self.layouts.append(PhaseLayout(nx, nu, ng, nq, N, xi.reshape(N + 1, nx).T,
                                            ui.reshape(N, nu).T if nu else np.zeros((0, N), int),
                                            int(t0i[0]), int(tfi[0]), defect_idx, path_idx, int(dur_idx)))
            x0 = Xs[:, 0] * xs[i]
            xf = Xs[:, N] * xs[i]
            ends.append((x0, xf, t0, tf, quad))

        # ---- links
        self.link_index: list[tuple[str, np.ndarray]] = []
        names = [pm.name for pm in spec_phases]
        for link in model.spec.links:
            a, b = names.index(link.from_), names.index(link.to)
            pa, pb = spec_phases[a], spec_phases[b]
            sel = pa.states if link.states == "all" else list(link.states)
            ia = [pa.states.index(s) for s in sel]
            ib = [pb.states.index(s) for s in sel]
            xa = ends[a][1][ia]
            xb = ends[b][0][ib]
            self.link_index.append((f"link {link.from_}->{link.to} states",
                                    con((xa - xb) / xs[b][ib])))
            if link.time:
                self.link_index.append((f"link {link.from_}->{link.to} time",
                                        con((ends[a][3] - ends[b][2]) / ts[b])))

        # ---- endpoint: objective and events
        flat = [v for e in ends for v in e]
        J, E = model.endpoint(*flat, S, P)
        self.event_index = con(E / es) if len(model.event_names) else np.zeros(0, int)

        self.quad_fun = ca.Function("quad", [ca.vertcat(*w_parts), ca.vertcat(*p_parts)],
                                    [ca.vertcat(*[e[4] for e in ends])]) if any(
            pm.node.size1_out(2) for pm in spec_phases) else None
        w = ca.vertcat(*w_parts)
        p = ca.vertcat(*p_parts)
        g = ca.vertcat(*g_parts)
        self.nw, self.ng, self.np = w.numel(), g.numel(), p.numel()
        self.callback = _Progress(self.nw, self.ng, self.np)
        self._nlp = {"x": w, "p": p, "f": J / Js, "g": g}
        #: one IPOPT instance per option set (cold, warm, warm with multipliers), built on demand
        self._solvers: dict[str, Any] = {}
        self.solver: Any = None  # the instance of the last solve (its stats)
        self.build_seconds = time.perf_counter() - t_start
        self._unbilled = self.build_seconds  # the graph's time, counted with the first instance

    def prepare(self, ipopt: dict[str, Any]) -> float:
        """Select the IPOPT instance for ``ipopt`` (building it when new); the seconds spent building."""
        key = json.dumps(ipopt, sort_keys=True)
        solver = self._solvers.get(key)
        if solver is not None:
            self.solver = solver
            return 0.0
        t0 = time.perf_counter()
        opts = {"ipopt": ipopt, "print_time": False, "iteration_callback": self.callback,
                "error_on_fail": False}
        self.solver = self._solvers[key] = ca.nlpsol("nlp", "ipopt", self._nlp, opts)
        seconds, self._unbilled = time.perf_counter() - t0 + self._unbilled, 0.0
        return seconds

    # ------------------------------------------------------------------ packing
    def parameters(self, P: list[float], meshes: list[PhaseMesh], sc: Scales) -> np.ndarray:
        parts = [np.asarray(P, float)]
        parts += [np.asarray(m.fractions, float) for m in meshes]
        parts += list(sc.x) + list(sc.u) + [np.array([t]) for t in sc.t] + list(sc.g)
        parts += [sc.s, sc.e, np.array([sc.J])]
        return np.concatenate([np.ravel(p) for p in parts])

    def solve(self, w0: np.ndarray, lbw: np.ndarray, ubw: np.ndarray, lbg: np.ndarray, ubg: np.ndarray,
              p: np.ndarray, J_scale: float, sign: float, deadline: float,
              report: Callable[[dict[str, Any]], None] | None = None,
              duals: tuple[np.ndarray, np.ndarray] | None = None) -> NLPResult:
        """Solve with the instance chosen by :meth:`prepare`; ``duals`` = (lam_w0, lam_g0) for an
        instance with IPOPT's ``warm_start_init_point``."""
        cb = self.callback
        cb.report, cb.lbg, cb.ubg, cb.J_scale, cb.sign, cb.iteration = report, lbg, ubg, J_scale, sign, 0
        cb.deadline = deadline
        args: dict[str, Any] = {"x0": w0, "lbx": lbw, "ubx": ubw, "lbg": lbg, "ubg": ubg, "p": p}
        if duals is not None:
            args["lam_x0"], args["lam_g0"] = duals
        t0 = time.perf_counter()
        try:
            out = self.solver(**args)
        finally:
            cb.report = None
        seconds = time.perf_counter() - t0
        stats = self.solver.stats()
        rs = str(stats.get("return_status", "unknown"))
        return NLPResult(
            w=np.asarray(out["x"]).ravel(), lam_w=np.asarray(out["lam_x"]).ravel(),
            lam_g=np.asarray(out["lam_g"]).ravel(), g=np.asarray(out["g"]).ravel(),
            f=float(out["f"]), status=_status(rs), return_status=rs,
            iterations=int(stats.get("iter_count", 0)), seconds=seconds,
            success=bool(stats.get("success", False)))


def _status(return_status: str) -> str:
    if return_status in ("Solve_Succeeded",):
        return "optimal"
    if return_status in ("Solved_To_Acceptable_Level", "Feasible_Point_Found"):
        return "acceptable"
    if return_status in ("Infeasible_Problem_Detected", "Restoration_Failed"):
        return "infeasible"
    if return_status in ("Maximum_Iterations_Exceeded", "Maximum_WallTime_Exceeded",
                         "Maximum_CpuTime_Exceeded", "User_Requested_Stop"):
        return "limit"
    return "failed"


@dataclass
class MeshOperators:
    """Constant sparse matrices of a mesh structure (per-interval degrees).

    ``DT``: transposed block-diagonal LGR differentiation matrix, (N+1) x N;
    ``A``, ``B``: node fraction and half interval length as linear maps of the
    interval fractions (K+1) -> N; ``w``: quadrature weights (1 x N)."""

    DT: ca.DM
    A: ca.DM
    B: ca.DM
    w: ca.DM


@lru_cache(maxsize=256)
def _mesh_operators(points: tuple[int, ...]) -> MeshOperators:
    N = int(sum(points))
    K = len(points)
    rows, cols, vals = [], [], []
    a_r, a_c, a_v, b_r, b_c, b_v = [], [], [], [], [], []
    w = np.zeros(N)
    o = 0
    for k, n in enumerate(points):
        D = radau.differentiation_matrix(n)
        tau, wq = radau.lgr(n)
        for i in range(n):
            for j in range(n + 1):
                rows.append(o + j)
                cols.append(o + i)
                vals.append(D[i, j])
            c = (tau[i] + 1) / 2
            a_r += [o + i, o + i]
            a_c += [k, k + 1]
            a_v += [1 - c, c]
            b_r += [o + i, o + i]
            b_c += [k, k + 1]
            b_v += [-0.5, 0.5]
        w[o:o + n] = wq
        o += n

    def sparse(r: list[int], c: list[int], v: list[float], shape: tuple[int, int]) -> ca.DM:
        return ca.DM.triplet(r, c, ca.DM(v), shape[0], shape[1])

    return MeshOperators(DT=sparse(rows, cols, vals, (N + 1, N)), A=sparse(a_r, a_c, a_v, (N, K + 1)),
                         B=sparse(b_r, b_c, b_v, (N, K + 1)), w=ca.DM(w).T)
