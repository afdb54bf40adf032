# STACV Case 1 (see stacv-acceleration) under the optimal-power module alone (the paper's OPT):
# the least-power slips and pressures at the reference, no feedback.
title: "STACV Case 1, acceleration on soft terrain: optimal power alone (OPT)"
description: >-
  Case 1 (0 to 2.5 m/s in 5 s on soft terrain, held to 10 s): every period the static
  optimal-power NLP at the reference speed, acceleration and position gives the slips and chamber
  pressures; the measured state is not used.
problem: stacv
parameters: {x_soft: -100}
closed_loop:
  period: 0.05
  duration: 10.0
  max_steps: 200
  driver: {initial_speed: 0.0, speed: 2.5, ramp: 5.0}
  controller:
    kind: optimal-power
