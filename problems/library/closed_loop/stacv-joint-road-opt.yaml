# STACV Case 2 (see stacv-joint-road) under the optimal-power module alone (the paper's OPT):
# the least-power slips and pressures at the reference, no feedback.
title: "STACV Case 2, joint road: optimal power alone (OPT)"
description: >-
  Case 2 (1 m/s, hard road, soft terrain from x = 3 m, i.e. t = 3 s, to 8 s): every period the static
  optimal-power NLP at the reference speed, acceleration and position gives the slips and chamber
  pressures; the measured state is not used.
problem: stacv
parameters: {x_soft: 3}
closed_loop:
  period: 0.05
  duration: 8.0
  max_steps: 160
  driver: {initial_speed: 1.0, speed: 1.0, ramp: 0.0}
  controller:
    kind: optimal-power
