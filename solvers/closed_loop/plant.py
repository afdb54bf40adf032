"""The plant of a closed loop: the spec's dynamics as the real system.

The plant differs from the controller's model only as the loop says: its own
parameter values (mismatch), disturbances added to the state rates, an offset
of the initial state and noise on the measurements.  It is integrated with
CVODES over each sampling period with the control held constant, and reports
the state at the period's LGR points (the nodes of the flown document).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from problems import radau
from problems.closed_loop import ClosedLoop
from problems.spec import Spec

from .. import cache
from ..model import Model, parameter_vector

#: Collocation points of each flown period in the document (states between them by interpolation).
POINTS = 4
RTOL = 1e-10


def disturbed_spec(spec: Spec, disturbance: dict[str, str]) -> Spec:
    """``spec`` with each disturbance added to its state's rate, in every phase that has the state.

    Both texts parse on their own (the disturbance was validated in the phase's scope), so
    ``(f) + (d)`` parses to their sum: the plant is built by the same lowering as the model."""
    if not disturbance:
        return spec
    phases = []
    for i, ph in enumerate(spec.phases):
        dyn = {name: text for name, (_, text) in spec.sources(i, "dynamics").items()}
        for name, extra in disturbance.items():
            if name in dyn:
                dyn[name] = f"({dyn[name]}) + ({extra})"
        phases.append(ph.model_copy(update={"dynamics": dyn}))
    return spec.model_copy(update={"phases": phases})


@dataclass
class Period:
    """One flown period: node times, states and controls there (POINTS+1 columns, the end last)."""

    times: np.ndarray
    X: np.ndarray
    U: np.ndarray


class Plant:
    def __init__(self, spec: Spec, loop: ClosedLoop, parameters: dict[str, float], statics: dict[str, float]):
        plant_spec = disturbed_spec(spec, loop.plant.disturbance)
        self.model: Model = cache.model(plant_spec, "continuous")
        P, self.env = parameter_vector(spec, {**parameters, **loop.plant.parameters})
        self.P = np.asarray(P, float)
        self.S = np.array([statics.get(n, 0.0) for n in self.model.static_names])
        self.noise = loop.plant.noise
        self.rng = np.random.default_rng(loop.plant.noise.seed)
        self.perturbation = loop.plant.perturbation
        nodes = radau.lgr(POINTS)[0]
        # The period's LGR points (the first is its start) and its end, in [0, 1].
        self.sigma = np.append((nodes + 1) / 2, 1.0)
        self._integrators: dict[int, ca.Function] = {}

    def integrator(self, phase: int) -> ca.Function:
        """CVODES over one period in normalised time, the control constant, output at the LGR points."""
        fn = self._integrators.get(phase)
        if fn is None:
            pm = self.model.phases[phase]
            x = ca.SX.sym("x", pm.nx)
            u = ca.SX.sym("u", pm.nu)
            a, h, t0, tf = ca.SX.sym("a"), ca.SX.sym("h"), ca.SX.sym("t0"), ca.SX.sym("tf")
            sigma = ca.SX.sym("sigma")
            S = ca.SX.sym("S", pm.node.size1_in(5))
            P = ca.SX.sym("P", pm.node.size1_in(6))
            f = pm.node(x, u, a + sigma * h, t0, tf, S, P)[0] * h
            dae = {"x": x, "t": sigma, "p": ca.vertcat(u, a, h, t0, tf, S, P), "ode": f}
            fn = ca.integrator(f"plant_{pm.name}", "cvodes", dae, 0.0, list(self.sigma[1:]),
                               {"reltol": RTOL, "abstol": RTOL * 1e-2, "max_num_steps": 200000})
            self._integrators[phase] = fn
        return fn

    def start(self, phase: int, x: dict[str, float]) -> np.ndarray:
        """The plant's initial state: the plan's state at the start plus the perturbation."""
        pm = self.model.phases[phase]
        return np.array([x[s] + self.perturbation.get(s, 0.0) for s in pm.states])

    def measure(self, phase: int, x: np.ndarray) -> dict[str, float]:
        pm = self.model.phases[phase]
        return {s: float(x[j] + (self.rng.normal(0.0, self.noise.std[s]) if self.noise.std.get(s) else 0.0))
                for j, s in enumerate(pm.states)}

    def fly(self, phase: int, x: np.ndarray, u: dict[str, float], t: float, h: float,
            t0: float, tf: float) -> Period:
        """Integrate one period [t, t + h] from ``x`` with the control ``u`` held.

        ``t0``/``tf`` are the phase's times, for dynamics that use them.  Raises
        RuntimeError when the integrator fails (the caller reports it)."""
        pm = self.model.phases[phase]
        uv = np.array([u[c] for c in pm.controls])
        p = np.concatenate([uv, [t, h, t0, tf], self.S, self.P])
        out = np.asarray(self.integrator(phase)(x0=x, p=p)["xf"])
        X = np.column_stack([x, out])
        if not np.all(np.isfinite(X)):
            raise RuntimeError(f"the plant's state left the finite numbers on [{t:.6g}, {t + h:.6g}]")
        return Period(times=t + self.sigma * h, X=X, U=np.repeat(uv[:, None], X.shape[1], axis=1))

    def inputs(self, phase: int) -> list[bool]:
        """Per control of the phase: whether it enters the dynamics (only those reach the plant; the
        others, such as slack controls of path constraints, are decision variables of the plan)."""
        pm = self.model.phases[phase]
        x = ca.SX.sym("x", pm.nx)
        u = ca.SX.sym("u", pm.nu)
        args = [ca.SX.sym(n, pm.node.size1_in(i)) for i, n in ((2, "t"), (3, "t0"), (4, "tf"), (5, "S"), (6, "P"))]
        f = pm.node(x, u, *args)[0]
        return [bool(ca.depends_on(f, u[k])) for k in range(pm.nu)]
