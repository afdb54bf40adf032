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
  pitch -> My,c; gains in :data:`PID_GAINS`), the same feedforward and distribution.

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

from problems.spec import Spec

from ..stdio import stdout_to_stderr
from .linear_mpc import discretise
from .stacv_model import StacvModel, build
from .stacv_power import OptimalPower, WorkingPoint

Kind = Literal["mpc", "pid", "opt"]
FORCES = ("Fx", "Fy", "Mz", "Mxc", "Myc", "Fcz")
#: The MPC's inputs: generalized-force corrections (F_y,FB and F_z,FB,c are zero).
FB = ("Fx", "Mz", "Mxc", "Myc")
#: Outputs of eq. 33 (yaw rate in place of the yaw angle, as eq. 35's reference is a rate).
OUTPUTS = ("u", "v", "phi", "theta", "r")
#: Gauss-Newton passes of the force distribution per period (two leave the roll loop poorly realised).
PASSES = 3
#: The prediction model's states (eq. 31 without the dropped unsprung masses).
MPC_STATES = ("u", "v", "r", "phi", "p", "theta", "q", "zb", "w")

#: PID gains (kp, ki, kd) per loop, error -> generalized force: speed [N per m/s], yaw rate [N m per
#: rad/s], roll and pitch [N m per rad].  Speed: kp = m / 0.5 s (a closed-loop time constant of about
#: 0.5 s for the 1200 kg vehicle), ki = kp / 2 s.  Yaw rate: kp = Izz / 1 s.  Roll and pitch: kp = I w^2
#: and kd = 2 zeta I w at w = 6 rad/s (zeta 0.7 in roll, 0.9 in pitch), ki = kp / 6 s and kp / 5 s.
#: Hand-chosen once from those rules, not tuned against the MPC.
PID_GAINS = {"u": (2400.0, 1200.0, 0.0), "r": (1300.0, 0.0, 0.0),
             "phi": (12000.0, 2000.0, 3000.0), "theta": (40000.0, 8000.0, 12000.0)}


@dataclass
class Experiment:
    """A driver command, a terrain layout and a run."""

    name: str
    duration: float
    period: float = 0.05
    u0: float = 0.0                # initial speed [m/s]
    u_target: float = 2.5          # speed after the ramp
    ramp: float = 5.0              # ramp duration [s] (0: a constant speed u0)
    x_soft: float = -100.0         # the terrain is soft beyond this position [m]
    start_soft: bool = True        # the initial state: at rest/equilibrium on the soft terrain (else hard)

    def reference(self, t: float) -> tuple[float, float, float]:
        """Reference speed, acceleration and position at ``t`` (eq. 35's u_0 + a_x,d t, held)."""
        if self.ramp > 0 and t < self.ramp:
            a = (self.u_target - self.u0) / self.ramp
            return self.u0 + a * t, a, self.u0 * t + 0.5 * a * t * t
        u = self.u_target if self.ramp > 0 else self.u0
        x_ramp = (self.u0 + self.u_target) / 2 * self.ramp if self.ramp > 0 else 0.0
        return u, 0.0, x_ramp + u * (t - (self.ramp if self.ramp > 0 else 0.0))


#: The paper's two experiments (section 4).
EXPERIMENTS = {
    "acceleration": Experiment("acceleration", duration=10.0, u0=0.0, u_target=2.5, ramp=5.0),
    "joint-road": Experiment("joint-road", duration=8.0, u0=1.0, u_target=1.0, ramp=0.0, x_soft=3.0,
                             start_soft=False),
}


@dataclass
class Run:
    """One flight: samples at the period boundaries and the figures of merit."""

    experiment: str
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

    def __init__(self, kind: Kind, model: StacvModel, P: np.ndarray, exp: Experiment,
                 steps: int = 15, weights: Mapping[str, Any] | None = None):
        self.kind, self.M, self.P, self.exp = kind, model, P, exp
        self.ff = _Feedforward(model, P)
        M = model
        w = dict(weights or {})
        # Eq. 36's weights (squared in the cost), by hand: outputs [u, v, roll, pitch, yaw rate],
        # increments and controls [Fx, Mz, Mx,c, My,c].  The speed weight was raised (from 3e3) and the
        # Fx increment and control weights lowered after a first Case 2 run lost to the PID on the
        # speed dip; the change that decided it was the linearisation at the measured state.
        self.Wy = np.diag(w.get("outputs", [1e5, 300.0, 3e4, 3e4, 300.0]))
        self.Wdu = np.diag(w.get("increments", [1e-5, 1e-3, 1e-3, 1e-4]))
        self.Wu = np.diag(w.get("controls", [1e-6, 1e-4, 1e-4, 1e-5]))
        self.ub = np.array(w.get("bounds", [4000.0, 2000.0, 4000.0, 8000.0]))
        self.N = steps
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
        self.integral = {k: 0.0 for k in PID_GAINS}
        self.qp = None
        # Offset-free MPC: a constant disturbance on the predicted states, estimated from the
        # one-step prediction error (the paper's MPC follows Lee & Ricker's EKF-based MPC).
        self.d = np.zeros(len(MPC_STATES))
        self.predicted: np.ndarray | None = None
        self.gain = float(w.get("estimator_gain", 0.5))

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
        for k in ("u", "r", "phi", "theta"):
            kp, ki, kd = PID_GAINS[k]
            self.integral[k] += err[k] * h
            out.append(kp * err[k] + ki * self.integral[k] + kd * rate[k])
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
        if self.uc is None:
            self.uc = wp.u.copy()
        G_ff = np.array([wp.outputs[k] for k in FORCES])
        ufb = self._mpc(x, G_ff, t, h) if self.kind == "mpc" else self._pid(x, t, h)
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

    def step(self, t: float, x: np.ndarray, h: float) -> np.ndarray:
        ur, ax, xr = self.exp.reference(t)
        return self.ff.at(ur, ax, xr).u


def run(spec: Spec, experiment: str | Experiment, controller: Kind,
        progress: Callable[[dict[str, Any]], None] | None = None) -> Run:
    """Fly one experiment under one controller on the full nonlinear plant."""
    exp = EXPERIMENTS[experiment] if isinstance(experiment, str) else experiment
    M = build(spec)
    P = M.p({"x_soft": exp.x_soft})
    # The initial state: at rest on the soft terrain, or rolling on the hard road at u0.
    P0 = M.p({"x_soft": -100.0 if exp.start_soft else 100.0})
    x = equilibrium(M, P0, exp.u0)
    plant = Plant(M, P, exp.period)
    ctl: Any = OptController(M, P, exp) if controller == "opt" else HierarchyController(controller, M, P, exp)
    n = int(round(exp.duration / exp.period))
    T, X, U, Y, R, seconds = [0.0], [x], [], [], [], []
    energy = 0.0
    for k in range(n):
        t = k * exp.period
        started = time.perf_counter()
        u = ctl.step(t, x, exp.period)
        seconds.append(time.perf_counter() - started)
        Y.append(M.output(x, u, P))
        R.append(exp.reference(t)[0])
        x, e = plant.fly(x, u)
        energy += e
        T.append(t + exp.period)
        X.append(x)
        U.append(u)
        if progress:
            progress({"kind": "step", "step": k, "steps": n, "t": t})
    U.append(U[-1])
    Y.append(M.output(x, U[-1], P))
    R.append(exp.reference(T[-1])[0])
    Xa, Ua = np.array(X).T, np.array(U).T
    outputs = {k: np.array([y[k] for y in Y]) for k in Y[0]}
    out = Run(exp.name, controller, spec, np.array(T), {s: Xa[j] for j, s in enumerate(M.states)},
              {c: Ua[j] for j, c in enumerate(M.controls)}, outputs, np.array(R), energy,
              step_seconds=seconds)
    out.metrics = metrics(out, exp)
    return out


def metrics(r: Run, exp: Experiment) -> dict[str, Any]:
    """RMS speed error, energy, attitude, load ratio and speed dip: the paper's findings' measures."""
    du = r.states["u"] - r.reference
    settled = r.time >= 2.0
    m: dict[str, Any] = {
        "rms_speed_error": float(np.sqrt(np.mean(du ** 2))), "energy": r.energy,
        "max_abs_roll": float(np.max(np.abs(r.states["phi"]))),
        "max_abs_pitch": float(np.max(np.abs(r.states["theta"]))),
        # After the first 2 s (Case 1 starts nose-down in the snow at rest).
        "max_abs_roll_after_2s": float(np.max(np.abs(r.states["phi"][settled]))),
        "max_abs_pitch_after_2s": float(np.max(np.abs(r.states["theta"][settled]))),
        "real_time_factor": exp.period / float(np.median(r.step_seconds)),
        "final_speed": float(r.states["u"][-1]),
        "bounds_violated": bounds_violated(r),
    }
    soft = r.outputs["soft"] > 0.5
    if soft.any() and (~soft).any():
        m["load_ratio_hard"] = float(np.max(np.abs(r.outputs["load_ratio"][~soft])))
        late = soft & (r.time > r.time[np.argmax(soft)] + 1.0)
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
