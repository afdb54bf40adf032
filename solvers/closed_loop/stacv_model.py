"""The STACV spec (``problems/library/stacv.yaml``) as CasADi functions for its controllers.

The controllers of the semi-track air-cushion vehicle need more of the model than the rates: the
generalized forces (Fx, Fy, Mz, Mxc, Myc, Fcz), the track loads, the power (eqs. 24-26), the fan
speed and the load ratio, all of them phase expressions of the spec.  They are lowered here from
the spec's own text (the same lowering as :mod:`solvers.model`), so the controllers use exactly
the plant's equations and the spec stays the one place the vehicle is written.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

import casadi as ca
import numpy as np

from problems import expressions as ex
from problems import tables as tb
from problems.closed_loop import STACV_EXPRESSIONS
from problems.spec import Spec

from ..model import parameter_vector
from ..symbolic import lower_names

#: Phase expressions the controllers and the document read (the list the closed-loop validation
#: checks a spec for).
OUTPUTS = STACV_EXPRESSIONS


@dataclass
class StacvModel:
    """The spec's dynamics ``f(x, u, P)`` and named outputs ``y(x, u, P)`` as CasADi functions."""

    spec: Spec
    states: list[str]
    controls: list[str]
    parameters: list[str]
    f: ca.Function
    y: ca.Function
    outputs: tuple[str, ...]
    x: ca.SX
    u: ca.SX
    P: ca.SX
    rates: ca.SX
    values: ca.SX

    def p(self, overrides: Mapping[str, float] | None = None) -> np.ndarray:
        """The parameter vector of the spec with ``overrides``."""
        return np.asarray(parameter_vector(self.spec, dict(overrides or {}))[0], float)

    def rate(self, x: np.ndarray, u: np.ndarray, P: np.ndarray) -> np.ndarray:
        return np.asarray(self.f(x, u, P), float).ravel()

    def output(self, x: np.ndarray, u: np.ndarray, P: np.ndarray) -> dict[str, float]:
        v = np.asarray(self.y(x, u, P), float).ravel()
        return dict(zip(self.outputs, v.tolist()))

    def index(self, name: str) -> int:
        return self.states.index(name)


def build(spec: Spec, outputs: tuple[str, ...] = OUTPUTS) -> StacvModel:
    """Lower the single phase of ``spec`` (states, controls, expressions, dynamics) to SX."""
    ph = spec.resolved_phase(0)
    ar = tb.arities(spec)
    states, controls, pars = list(ph.states), list(ph.controls), list(spec.parameters)
    x, u, P = ca.SX.sym("x", len(states)), ca.SX.sym("u", len(controls)), ca.SX.sym("P", len(pars))
    sym: dict[str, Any] = dict(ex.BUILTIN_CONSTANTS)
    sym.update(spec.constants)
    sym.update({n: P[i] for i, n in enumerate(pars)})
    for name, text in spec.expressions.items():
        sym[name] = lower_names(ex.parse(text, ar), sym)
    sym.update({"t": 0.0, "t0": 0.0, "tf": 1.0})
    sym.update({s: x[k] for k, s in enumerate(states)})
    sym.update({c: u[k] for k, c in enumerate(controls)})
    for name, text in ph.expressions.items():
        sym[name] = lower_names(ex.parse(text, ar), sym)
    rates = ca.vertcat(*[ca.SX(lower_names(ex.parse(ph.dynamics[s], ar), sym)) for s in states])
    values = ca.vertcat(*[ca.SX(sym[n]) for n in outputs])
    return StacvModel(spec, states, controls, pars, ca.Function("stacv_f", [x, u, P], [rates]),
                      ca.Function("stacv_y", [x, u, P], [values]), tuple(outputs), x, u, P, rates, values)
