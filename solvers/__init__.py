"""Solvers: a spec in, a verified solution document out.

    from solvers import solve
    solution = solve(library.get("bunt"), parameters={"W": 0.75})

See :func:`solvers.solve.solve` for the contract, and
:func:`solvers.closed_loop.run_closed_loop` for closed-loop jobs.
"""

from .closed_loop import run_closed_loop
from .solve import solve

__all__ = ["run_closed_loop", "solve"]
