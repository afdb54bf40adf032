"""The STACV experiments: the paper's hierarchy (MPC), a PID and the optimal-power module alone (OPT).

All three controllers drive the same plant, the full nonlinear STACV spec
(``problems/library/stacv.yaml``) integrated by CVODES over each sampling period with the
controls (track slips sL, sR and chamber pressures P1..P4, the paper's u_c of eq. 43) held,
the terrain switching with the vehicle's position where the experiment says (``x_soft``).

- **OPT** (section 3.2 alone): every period the static optimal-power NLP
  (:mod:`.stacv_power`) at the *reference* (speed, acceleration and the terrain at the
  reference position) gives u_c; no measurement is used.
- **MPC** (the hierarchy, sections 3.2-3.4): the same feedforward u_c^FF (at the reference speed
  and acceleration, on the terrain under the vehicle) and its generalized forces u^FF (eq. 27);
  a feedback MPC on the model linearised each period at the measured state with the last
  controls (the paper's MPC principle (4), "another current prediction model at k+1"; the
  feedforward's forces enter the prediction as a known input offset), made offset-free by a
  constant disturbance on the predicted states estimated from the one-step prediction error
  (in the spirit of the EKF-based MPC of Lee & Ricker the paper cites), whose inputs are the
  generalized-force corrections u^FB = [Fx, Mz, Mx,c, My,c] (eq. 32 with F_y,FB = 0: no
  steering here, and F_z,FB,c = 0 as the paper sets), with the paper's cost (eq. 36: weights on
  the output errors [u, v, roll, pitch, yaw rate] against the reference of eq. 35, on the
  increments and on u^FB itself) and bounds on u^FB, solved as a QP (qpOASES) over the horizon;
  then the generalized-force distribution (eqs. 39-52) maps u* = u^FF + u^FB to slips and
  pressures with the Jacobian J_cob = d u / d u_c of the spec's own force expressions.
- **PID**: the feedback module replaced by PIDs (speed -> Fx, yaw rate -> Mz, roll -> Mx,c,
  pitch -> My,c; gains in the case, ``closed_loop.controller.pid``), the same feedforward and
  distribution.

The experiments are library cases (``problems/library/closed_loop/stacv-*.yaml``, validated by
:func:`problems.closed_loop.validate_closed_loop`); :func:`run` flies one, :mod:`.stacv_flight`
writes its closed-loop document.

The paper's lowest layer (the inverse air-cushion NN model to fan speed and valve diameters;
the slip PID of eq. 54 to motor torques) is taken as ideal: pressures and slips reach the plant
as commanded; the fan speed the plant would need is reported from the fan curve (spec
expression ``fan``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, Callable, Literal, Mapping

import casadi as ca
import numpy as np

from problems.closed_loop import PID, ClosedLoop, Controller, Hierarchy
from problems.spec import Spec

from ..stdio import stdout_to_stderr
from .linear_mpc import discretise
from .stacv_model import StacvModel, build
from .stacv_power import OptimalPower, WorkingPoint

Kind = Literal["hierarchy", "pid", "optimal-power"]
FORCES = ("Fx", "Fy", "Mz", "Mxc", "Myc", "Fcz")
#: The MPC's inputs: generalized-force corrections (F_y,FB and F_z,FB,c are zero).
FB = ("Fx", "Mz", "Mxc", "Myc")
#: Outputs of eq. 33 (yaw rate in place of the yaw angle, as eq. 35's reference is a rate).
OUTPUTS = ("u", "v", "phi", "theta", "r")
#: Gauss-Newton passes of the force distribution per period (two leave the roll loop poorly realised).
PASSES = 3
#: The prediction model's states (eq. 31 without the dropped unsprung masses).
MPC_STATES = ("u", "v", "r", "phi", "p", "theta", "q", "zb", "w")

#: The PID loops: error -> the generalized-force correction it drives (the order of :data:`FB`).
PID_LOOPS = ("u", "r", "phi", "theta")


@dataclass
class Experiment:
    """The driver's command and the run of a STACV closed loop (``closed_loop.driver``, ``period``,
    ``duration``; the terrain layout is the spec's parameter ``x_soft``)."""

    duration: float
    period: float
    u0: float                      # initial speed [m/s]
    u_target: float                # speed after the ramp
    ramp: float                    # ramp duration [s] (0: u_target from the start)

    @classmethod
    def of(cls, loop: ClosedLoop) -> "Experiment":
        d = loop.driver
        assert d is not None and loop.duration is not None, "validate_closed_loop requires both"
        return cls(loop.duration, loop.period, d.initial_speed, d.speed, d.ramp)

    def reference(self, t: float) -> tuple[float, float, float]:
        """Reference speed, acceleration and position at ``t`` (eq. 35's u_0 + a_x,d t, held)."""
        if self.ramp > 0 and t < self.ramp:
            a = (self.u_target - self.u0) / self.ramp
            return self.u0 + a * t, a, self.u0 * t + 0.5 * a * t * t
        x_ramp = (self.u0 + self.u_target) / 2 * self.ramp
        return self.u_target, 0.0, x_ramp + self.u_target * (t - self.ramp)


@dataclass
class Run:
    """One flight: samples at the period boundaries and the figures of merit."""

    controller: str
    spec: Spec
    time: np.ndarray
    states: dict[str, np.ndarray]
    controls: dict[str, np.ndarray]
    outputs: dict[str, np.ndarray]
    reference: np.ndarray
    energy: float
    metrics: dict[str, float] = field(default_factory=dict)
    step_seconds: list[float] = field(default_factory=list)
    statuses: list[str] = field(default_factory=list)
    period: float = 0.05


class Plant:
    """The spec's dynamics by CVODES with the control held; the energy (eqs. 24-26) as a quadrature."""

    def __init__(self, model: StacvModel, P: np.ndarray, h: float):
        M = model
        y = dict(zip(M.outputs, ca.vertsplit(M.values)))
        dae = {"x": M.x, "p": ca.vertcat(M.u, M.P), "ode": M.rates, "quad": y["Nc"] + y["Nq"]}
        with stdout_to_stderr():
            self.F = ca.integrator("stacv_plant", "cvodes", dae, 0.0, h,
                                   {"reltol": 1e-8, "abstol": 1e-10, "max_num_steps": 100000})
        self.P = P

    def fly(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, float]:
        res = self.F(x0=x, p=np.concatenate([u, self.P]))
        xn = np.asarray(res["xf"], float).ravel()
        if not np.all(np.isfinite(xn)):
            raise RuntimeError("the plant's state left the finite numbers")
        return xn, float(res["qf"])


def equilibrium(model: StacvModel, P: np.ndarray, speed: float = 0.0) -> np.ndarray:
    """The state at rest (or rolling at ``speed`` with the least-power controls) on the terrain of
    ``P``: bounce, pitch and roll from the optimal-power NLP, the cushion off at rest."""
    op = OptimalPower(model)
    wp = op.solve(P, speed, 0.0, X=0.0, cushion=speed > 0)
    return wp.x


class _Feedforward:
    """The optimal-power module at the reference, warm-started along the run."""

    def __init__(self, model: StacvModel, P: np.ndarray):
        self.model, self.P = model, P
        self.op = OptimalPower(model)
        self.last: WorkingPoint | None = None
        self.key: tuple[float, ...] | None = None
        self.x_soft = float(P[model.parameters.index("x_soft")])

    def at(self, speed: float, ax: float, X: float) -> WorkingPoint:
        """The working point; the last one again when the NLP's data did not change (the position
        enters only through the terrain blend of the spec, 0.5 (1 + tanh((X - x_soft)/0.05)))."""
        key = (max(speed, 0.0), ax, round(float(np.tanh((X - self.x_soft) / 0.05)), 9))
        if self.last is not None and key == self.key:
            return self.last
        wp = self.op.solve(self.P, max(speed, 0.0), ax, X, warm=self.last)
        if wp.status == "optimal":
            self.last, self.key = wp, key
        return wp


class HierarchyController:
    """MPC or PID feedback over the optimal-power feedforward, with the force distribution."""

    def __init__(self, kind: Kind, model: StacvModel, P: np.ndarray, exp: Experiment, c: Controller):
        self.kind, self.M, self.P, self.exp = kind, model, P, exp
        self.ff = _Feedforward(model, P)
        M = model
        # Eq. 36's weights (squared in the cost), from the case (defaults in problems.closed_loop):
        # outputs [u, v, roll, pitch, yaw rate], increments and controls [Fx, Mz, Mx,c, My,c].  The
        # speed weight was raised (from 3e3) and the Fx increment and control weights lowered after a
        # first Case 2 run lost to the PID on the speed dip; the change that decided it was the
        # linearisation at the measured state.
        w = c.hierarchy or Hierarchy()
        self.Wy = np.diag([getattr(w.outputs, k) for k in OUTPUTS])
        self.Wdu = np.diag([getattr(w.increments, k) for k in FB])
        self.Wu = np.diag([getattr(w.controls, k) for k in FB])
        self.ub = np.array([getattr(c.force_bounds, k) for k in FB])
        self.gains = {k: getattr(c.pid or PID(), k) for k in PID_LOOPS}
        self.N = w.steps
        self.iy = [M.index(s) for s in OUTPUTS]
        self.ix = [M.index(s) for s in MPC_STATES]
        x, u = M.x, M.u
        f = M.f(x, u, M.P)
        G = dict(zip(M.outputs, ca.vertsplit(M.y(x, u, M.P))))
        Gv = ca.vertcat(*[G[k] for k in FORCES])
        self.jac = ca.Function("stacv_lin", [x, u, M.P], [ca.jacobian(f, x), ca.jacobian(f, u), Gv,
                                                          ca.jacobian(Gv, u), f])
        self.forces = ca.Function("stacv_forces", [x, u, M.P], [Gv, ca.jacobian(Gv, u)])
        self.uc_lo = np.array([float(M.spec.resolved_phase(0).controls[c].lower) for c in M.controls])
        self.uc_hi = np.array([float(M.spec.resolved_phase(0).controls[c].upper) for c in M.controls])
        self.uc: np.ndarray | None = None
        self.ufb = np.zeros(len(FB))
        self.integral = {k: 0.0 for k in PID_LOOPS}
        self.status = "optimal"
        self.qp = None
        # Offset-free MPC: a constant disturbance on the predicted states, estimated from the
        # one-step prediction error (the paper's MPC follows Lee & Ricker's EKF-based MPC).
        self.d = np.zeros(len(MPC_STATES))
        self.predicted: np.ndarray | None = None
        self.gain = w.estimator_gain

    # --------------------------------------------------------------- the MPC
    def _mpc(self, x: np.ndarray, G_ff: np.ndarray, t: float, h: float) -> np.ndarray:
        """u^FB by the QP of eq. 36 on the model linearised at this period's point (the paper's MPC
        principle (4): a new prediction model every step): the measured state with the last
        controls, the feedforward's force target G^FF entering as a known input offset."""
        M, N, nfb = self.M, self.N, len(FB)
        A, B, G0, J, f0 = (np.asarray(v, float) for v in self.jac(x, self.uc, self.P))
        rows = [FORCES.index(k) for k in FB]
        Jfb = J[rows, :]
        # A generalized-force change dG is realised by du_c = J^+ dG (the distribution, linearised).
        Bg = B @ np.linalg.pinv(Jfb)
        ix = self.ix
        Ar = A[np.ix_(ix, ix)]
        Br = Bg[ix, :]
        # Drift: the rates now, plus moving the forces from where they are to the feedforward's.
        c = f0.ravel()[ix] + Br @ (G_ff[rows] - G0.ravel()[rows])
        Ad, Bd, cd = discretise(Ar, Br, c, h)
        if self.predicted is not None:
            self.d += self.gain * (x[ix] - self.predicted)
        cd = cd + self.d
        base = x.copy()
        dx0 = np.zeros(len(ix))
        C = np.zeros((len(OUTPUTS), len(ix)))
        for k, s in enumerate(OUTPUTS):
            C[k, MPC_STATES.index(s)] = 1.0
        # Condensed prediction: Y = Phi dx0 + Gam U + Cst (U the stacked u^FB).
        nx = len(ix)
        Phi = np.zeros((N * len(OUTPUTS), nx))
        Gam = np.zeros((N * len(OUTPUTS), N * nfb))
        Cst = np.zeros(N * len(OUTPUTS))
        Ak = np.eye(nx)
        cs = np.zeros(nx)
        powers = [np.eye(nx)]
        for k in range(1, N + 1):
            powers.append(Ad @ powers[-1])
        for k in range(1, N + 1):
            cs = Ad @ cs + cd
            rows = slice((k - 1) * len(OUTPUTS), k * len(OUTPUTS))
            Phi[rows] = C @ powers[k]
            Cst[rows] = C @ cs
            for j in range(k):
                Gam[rows, j * nfb:(j + 1) * nfb] = C @ powers[k - 1 - j] @ Bd
        # Reference (eq. 35) relative to the working point, over the horizon.
        ref = np.zeros(N * len(OUTPUTS))
        for k in range(1, N + 1):
            ur, _, _ = self.exp.reference(t + k * h)
            r = np.array([ur, 0.0, 0.0, 0.0, 0.0]) - base[[M.index(s) for s in OUTPUTS]]
            ref[(k - 1) * len(OUTPUTS):k * len(OUTPUTS)] = r
        Wy = np.kron(np.eye(N), self.Wy)
        Wu = np.kron(np.eye(N), self.Wu)
        D = np.eye(N * nfb) - np.eye(N * nfb, k=-nfb)  # increments U_k - U_{k-1}
        Wd = np.kron(np.eye(N), self.Wdu)
        e0 = Phi @ dx0 + Cst - ref
        prev = np.zeros(N * nfb)
        prev[:nfb] = self.ufb
        H = Gam.T @ Wy @ Gam + Wu + D.T @ Wd @ D
        g = Gam.T @ Wy @ e0 - D.T @ Wd @ prev
        H = 0.5 * (H + H.T)
        if self.qp is None:
            with stdout_to_stderr():
                self.qp = ca.conic("stacv_mpc", "qpoases", {"h": ca.Sparsity.dense(N * nfb, N * nfb),
                                                            "a": ca.Sparsity(0, N * nfb)},
                                   {"printLevel": "none", "error_on_fail": False})
        lbx = np.tile(-self.ub, N)
        res = self.qp(h=H, g=g, lbx=lbx, ubx=-lbx)
        U = np.asarray(res["x"], float).ravel()
        if not self.qp.stats().get("success", False):
            self.status = f"qp: {self.qp.stats().get('return_status', 'failed')}"
        self.predicted = base[ix] + Ad @ dx0 + Bd @ U[:nfb] + cd
        return U[:nfb]

    # --------------------------------------------------------------- the PID
    def _pid(self, x: np.ndarray, t: float, h: float) -> np.ndarray:
        M = self.M
        ur, _, _ = self.exp.reference(t)
        err = {"u": ur - x[M.index("u")], "r": -x[M.index("r")], "phi": -x[M.index("phi")],
               "theta": -x[M.index("theta")]}
        rate = {"u": 0.0, "r": 0.0, "phi": -x[M.index("p")], "theta": -x[M.index("q")]}
        out = []
        for k in PID_LOOPS:
            g = self.gains[k]
            self.integral[k] += err[k] * h
            out.append(g.kp * err[k] + g.ki * self.integral[k] + g.kd * rate[k])
        # Roll and pitch: a positive angle needs a negative moment (positive M_x, M_y raise phi, theta).
        Fx, Mz, Mx, My = out
        return np.clip(np.array([Fx, Mz, Mx, My]), -self.ub, self.ub)

    # --------------------------------------------------------------- the distribution
    def _distribute(self, x: np.ndarray, wp: WorkingPoint, target: np.ndarray) -> np.ndarray:
        """Eq. 52: du_c = (W_uc + W_duc + J' W_E J)^-1 (J' W_E E - W_uc (u_c - u_c^FF)), a few
        Gauss-Newton passes (:data:`PASSES`) at the measured state (W_uc on the deviation from the optimal-power
        controls, so the distribution does not fight the feedforward)."""
        uc = self.uc.copy()
        WE = np.diag([1.0, 0.0, 1.0, 1.0, 1.0, 1.0]) / np.array([1e3, 1e3, 1e3, 1e3, 1e3, 1e4]) ** 2
        scale = np.array([0.05, 0.05, 1.0, 1.0, 1.0, 1.0])
        Wuc = np.diag(1e-4 / scale ** 2)
        Wduc = np.diag(1e-3 / scale ** 2)
        for _ in range(PASSES):
            G, J = (np.asarray(v, float) for v in self.forces(x, uc, self.P))
            E = target - G.ravel()
            H = Wuc + Wduc + J.T @ WE @ J
            du = np.linalg.solve(H, J.T @ WE @ E - Wuc @ (uc - wp.u))
            uc = np.clip(uc + du, self.uc_lo, self.uc_hi)
        return uc

    def step(self, t: float, x: np.ndarray, h: float) -> np.ndarray:
        M = self.M
        ur, ax, xr = self.exp.reference(t)
        # The feedforward at the reference speed and acceleration, on the terrain under the vehicle.
        wp = self.ff.at(ur, ax, x[M.index("X")])
        self.status = wp.status
        if self.uc is None:
            self.uc = wp.u.copy()
        G_ff = np.array([wp.outputs[k] for k in FORCES])
        ufb = self._mpc(x, G_ff, t, h) if self.kind == "hierarchy" else self._pid(x, t, h)
        self.ufb = ufb
        target = G_ff.copy()
        for k, name in enumerate(FB):
            target[FORCES.index(name)] += ufb[k]
        self.uc = self._distribute(x, wp, target)
        return self.uc


class OptController:
    """The optimal-power module alone: u_c^FF at the reference, no feedback (the paper's OPT)."""

    def __init__(self, model: StacvModel, P: np.ndarray, exp: Experiment):
        self.M, self.exp = model, exp
        self.ff = _Feedforward(model, P)
        self.status = "optimal"

    def step(self, t: float, x: np.ndarray, h: float) -> np.ndarray:
        ur, ax, xr = self.exp.reference(t)
        wp = self.ff.at(ur, ax, xr)
        self.status = wp.status
        return wp.u


def run(spec: Spec, loop: ClosedLoop, parameters: Mapping[str, float] | None = None,
        progress: Callable[[int, int, Callable[[], "Run"]], None] | None = None) -> Run:
    """Fly a validated STACV closed loop (``loop.controller.kind`` one of
    :data:`problems.closed_loop.STACV_KINDS`) on the full nonlinear plant.  ``progress(k, n, so_far)``
    after each period; ``so_far()`` assembles the flight so far (only when a listener wants it)."""
    exp = Experiment.of(loop)
    controller: Kind = loop.controller.kind  # type: ignore[assignment]
    M = build(spec)
    params = dict(parameters or {})
    P = M.p(params)
    # The plant: the same model with the plant's parameter values (mismatch when they differ).
    Pp = M.p({**params, **loop.plant.parameters})
    # The initial state: the equilibrium at the initial speed on the terrain under the vehicle (X = 0).
    x = equilibrium(M, Pp, exp.u0)
    plant = Plant(M, Pp, exp.period)
    ctl: Any = OptController(M, P, exp) if controller == "optimal-power" else \
        HierarchyController(controller, M, P, exp, loop.controller)
    n = min(int(round(exp.duration / exp.period)), loop.max_steps)
    T, X, U, Y, R, seconds, statuses = [0.0], [x], [], [], [], [], []
    energy = 0.0
    for k in range(n):
        t = k * exp.period
        started = time.perf_counter()
        u = ctl.step(t, x, exp.period)
        seconds.append(time.perf_counter() - started)
        statuses.append(ctl.status)
        Y.append(M.output(x, u, P))
        R.append(exp.reference(t)[0])
        x, e = plant.fly(x, u)
        energy += e
        T.append(t + exp.period)
        X.append(x)
        U.append(u)
        if progress:
            progress(k, n, lambda: _assemble(controller, spec, M, P, exp, T, X, U, Y, R, energy, seconds, statuses))
    return _assemble(controller, spec, M, P, exp, T, X, U, Y, R, energy, seconds, statuses)


def _assemble(controller: str, spec: Spec, M: StacvModel, P: np.ndarray, exp: Experiment, T: list, X: list,
              U: list, Y: list, R: list, energy: float, seconds: list, statuses: list) -> Run:
    """The flight so far as a :class:`Run`: the last control held to the last sample."""
    U, Y, R = U + [U[-1]], Y + [M.output(X[-1], U[-1], P)], R + [exp.reference(T[-1])[0]]
    Xa, Ua = np.array(X).T, np.array(U).T
    outputs = {k: np.array([y[k] for y in Y]) for k in Y[0]}
    out = Run(controller, spec, np.array(T), {s: Xa[j] for j, s in enumerate(M.states)},
              {c: Ua[j] for j, c in enumerate(M.controls)}, outputs, np.array(R), energy,
              step_seconds=list(seconds), statuses=list(statuses), period=exp.period)
    out.metrics = metrics(out)
    return out


def metrics(r: Run) -> dict[str, Any]:
    """RMS speed error, energy, attitude, load ratio and speed dip: the paper's findings' measures."""
    du = r.states["u"] - r.reference
    settled = r.time >= 2.0
    m: dict[str, Any] = {
        "rms_speed_error": float(np.sqrt(np.mean(du ** 2))), "energy": r.energy,
        "max_abs_roll": float(np.max(np.abs(r.states["phi"]))),
        "max_abs_pitch": float(np.max(np.abs(r.states["theta"]))),
        # After the first 2 s (Case 1 starts nose-down in the snow at rest).
        "max_abs_roll_after_2s": float(np.max(np.abs(r.states["phi"][settled]), initial=0.0)),
        "max_abs_pitch_after_2s": float(np.max(np.abs(r.states["theta"][settled]), initial=0.0)),
        "real_time_factor": r.period / float(np.median(r.step_seconds)),
        "final_speed": float(r.states["u"][-1]),
        "bounds_violated": bounds_violated(r),
    }
    soft = r.outputs["soft"] > 0.5
    if soft.any() and (~soft).any():
        m["load_ratio_hard"] = float(np.max(np.abs(r.outputs["load_ratio"][~soft])))
        late = soft & (r.time > r.time[np.argmax(soft)] + 1.0)
        late = late if late.any() else soft
        m["load_ratio_soft"] = float(np.mean(r.outputs["load_ratio"][late]))
        m["fan_hard"] = float(np.mean(r.outputs["fan"][~soft]))
        m["fan_soft"] = float(np.mean(r.outputs["fan"][late]))
        m["speed_dip"] = float(np.max(r.reference[soft] - r.states["u"][soft]))
    return m


#: Slack on a bound before the flight counts as violating it (relative to the bound's range).
BOUND_TOLERANCE = 1e-6


def bounds_violated(r: Run) -> list[str]:
    """The spec's state and control bounds the flight leaves, by name (empty: all held)."""
    ph = r.spec.resolved_phase(0)
    out = []
    for group, values in (("states", r.states), ("controls", r.controls)):
        items = ph.states if group == "states" else ph.controls
        for name, v in values.items():
            lo, hi = items[name].lower, items[name].upper
            lo = -np.inf if lo is None else float(lo)
            hi = np.inf if hi is None else float(hi)
            slack = BOUND_TOLERANCE * (hi - lo if np.isfinite(hi - lo) else 1.0)
            if np.min(v) < lo - slack or np.max(v) > hi + slack:
                out.append(f"{group}.{name}")
    return out
