"""rockit-meco 0.6.7 on the benchmark problems: DirectCollocation, Radau, degree 3.

Same grid as the baseline (K intervals of 3 Radau collocation points), same
bounds, boundary values, initial guess (states linear in t/tf between their
end values, controls constant, tf at its guess), the same scale factors
(rockit's ``scale=`` of states, controls and time) and the same IPOPT options.
What rockit does not allow: its controls are piecewise constant per interval
(one value per interval, where LGR has one per collocation point), so the NLP
is rockit's own, close to but not identical with the LGR one, and its
objective differs from the baseline's in the digits that the grid decides.

Run by ``bench/run.py`` as a subprocess (see ``protocol.py``).
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any

import casadi as ca

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import problems_def as pd  # noqa: E402
import protocol  # noqa: E402
from casadi_lgr import IPOPT  # noqa: E402


def run_case(case: dict[str, Any]) -> dict[str, Any]:
    import rockit
    prob = pd.get(case["problem"], **case.get("params", {}))
    K, n = int(case["K"]), int(case.get("n", 3))
    t_start = time.perf_counter()
    sc = prob.scales(pd.node_fractions(K, n))
    ocp = rockit.Ocp(t0=0, T=rockit.FreeTime(prob.tf_guess), scale=sc["t"])
    xs = [ocp.state(scale=float(sc["x"][i])) for i in range(prob.nx)]
    us = [ocp.control(scale=float(sc["u"][k])) for k in range(prob.nu)]
    for x, rhs in zip(xs, prob.dynamics(xs, us, ca)):
        ocp.set_der(x, rhs)
    a, z = prob.end_values()
    for i, x in enumerate(xs):
        ocp.subject_to(prob.x_lo[i] <= (x <= prob.x_hi[i]))
        ocp.subject_to(ocp.at_t0(x) == prob.x0[i])
        if prob.xf[i] is not None:
            ocp.subject_to(ocp.at_tf(x) == prob.xf[i])
        # linear in t (within the bounds: both ends are); rockit 0.6.7's numeric-matrix path of
        # DirectCollocation.set_initial is broken (NameError kron, then DM has no .value)
        ocp.set_initial(x, ca.fmin(ca.fmax(a[i] + (z[i] - a[i]) * ocp.t / prob.tf_guess, prob.x_lo[i]), prob.x_hi[i]))
    ug = prob.control_guess()
    for k, u in enumerate(us):
        ocp.subject_to(prob.u_lo[k] <= (u <= prob.u_hi[k]))
        ocp.set_initial(u, float(ug[k]))
    ocp.subject_to(prob.tf_lo <= (ocp.T <= prob.tf_hi))
    ocp.add_objective(prob.objective([ocp.at_tf(x) for x in xs], ocp.T) / sc["J"])
    ocp.solver("ipopt", {"ipopt": dict(IPOPT), "print_time": False, "error_on_fail": False})
    ocp.method(rockit.DirectCollocation(N=K, M=1, degree=n, scheme="radau"))
    try:
        sol = ocp.solve()
    except Exception as err:  # IPOPT did not converge (or rockit failed before it ran)
        if "Solve_Succeeded" in str(err) or not hasattr(ocp, "non_converged_solution"):
            raise
        try:
            sol = ocp.non_converged_solution
            sol.value(ocp.T)
        except Exception:
            raise err from None
    wall = time.perf_counter() - t_start
    st = sol.stats
    obj = float(sol.value(ocp.at_tf(xs[0]))) if prob.sense == "maximize" else float(sol.value(ocp.T))
    return {"objective": obj, "tf": float(sol.value(ocp.T)), "wall": wall,
            "iterations": int(st.get("iter_count", 0)), "status": st.get("return_status"),
            "t_wall": {k: v for k, v in st.items() if k.startswith("t_wall_")}}


if __name__ == "__main__":
    protocol.main(run_case)
