"""Mixed-integer optimal control: relax, find the switching structure, optimise switching times.

Strategies (``options.minlp.strategy``):

* ``two-phase``: the dissertation's scheme (Huang & Tseng 2006): Phase I the
  relaxation chosen by ``minlp.relaxation``; its switching structure; Phase II
  switching-time optimisation; then a branch and bound over neighbouring arc
  sequences (arcs removed where they collapsed, split where the relaxed
  control was fractional), bounded below by the relaxed value where the
  relaxation is exact.
* ``global`` (default): both relaxations, the structures they give, and a
  multi-start over alternating structures of 1..``max_switches+1`` arcs; every
  candidate optimised, the best verified one kept, the others reported.
* ``bonmin``: a direct MINLP solved by Bonmin (:mod:`.bonmin`): the convexified
  transcription on a fixed grid, the weights of each interval binary, or
  (``minlp.bonmin_grid=free``) arcs of free durations with binary values; its
  structure then polished by switching-time optimisation (``minlp.polish``).

The switching-time solves of a search are independent: they run on
``minlp.parallel`` processes (:mod:`solvers.parallel`), with the same result as serially.
"""

from .pipeline import solve_minlp

__all__ = ["solve_minlp"]
