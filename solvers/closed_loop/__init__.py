"""Closed-loop jobs: a plan flown against a plant under a re-planning controller.

    from solvers.closed_loop import run_closed_loop
    flown = run_closed_loop(spec, validate_closed_loop(data, spec))

``plant`` integrates the real system, ``ocp`` re-solves the spec from each measured
state (with ``horizon`` writing the re-solve spec), ``linear_mpc`` is the QP controller on
the linearised spec, and ``loop`` runs the periods and writes the document.  The semi-track
air-cushion vehicle's hierarchy (``stacv``: optimal-power feedforward, MPC or PID feedback, force
distribution) flies in ``stacv_flight``, which writes the same document without plans.
"""

from .loop import run_closed_loop

__all__ = ["run_closed_loop"]
