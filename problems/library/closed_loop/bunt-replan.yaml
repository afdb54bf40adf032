# The bunt (PROBLEMS.md B1) re-planned in flight: the missile is knocked off its plan
# during the dive and a shrinking-horizon OCP re-solves the rest of the bunt phase (same
# terminal conditions, free final time) from the measured state every period.
title: Bunt re-planned from a perturbed mid-course state (shrinking horizon)
description: >-
  The two-phase bunt's plan, flown from t = 85 s (in the bunt phase) after a perturbation of
  +100 m in altitude and -0.02 rad in flight-path angle; each period a
  shrinking-horizon OCP of the remaining bunt phase (terminal position, speed and dive
  angle as in the spec, free final time) is re-solved from the measured state until less than
  6 s remain; the last plan is flown from there.
problem: bunt
closed_loop:
  period: 1.0
  start: 85.0
  plant:
    perturbation: {z: -100.0, gamma: -0.02}
  controller:
    kind: ocp
    horizon: {kind: shrinking, min_length: 6.0}
