# The semi-track air-cushion vehicle, Case 2 of Ma, He, Xie, Yu & Luo (section 4), the "joint
# road": 1 m/s from a hard surface onto soft terrain at x = 3 m (t = 3 s), under the paper's hierarchy.  The same
# experiment under PID feedback and under the optimal-power module alone: stacv-joint-road-pid,
# stacv-joint-road-opt (the three differ in closed_loop.controller only).
title: "STACV Case 2, joint road: the hierarchy (MPC)"
description: >-
  Rolling at 1 m/s on the hard road, the vehicle crosses onto the soft terrain (Wong's U.S. snow)
  at x_soft = 3 m, t = 3 s; the driver holds 1 m/s to t = 8 s.  The hierarchy: the
  optimal-power load distribution at the reference speed and acceleration (feedforward), an MPC
  on the model linearised at the measured state over 15 periods of 0.05 s correcting the
  generalized forces [Fx, Mz, Mx,c, My,c] (eq. 36's weights below), and their distribution to
  track slips and chamber pressures through J_cob.  The plant is the full nonlinear spec.
problem: stacv
parameters: {x_soft: 3}
closed_loop:
  period: 0.05
  duration: 8.0
  max_steps: 160
  driver: {initial_speed: 1.0, speed: 1.0, ramp: 0.0}
  controller:
    kind: hierarchy
    hierarchy:
      steps: 15
      outputs: {u: 1.0e+5, v: 300, phi: 3.0e+4, theta: 3.0e+4, r: 300}
      increments: {Fx: 1.0e-5, Mz: 1.0e-3, Mxc: 1.0e-3, Myc: 1.0e-4}
      controls: {Fx: 1.0e-6, Mz: 1.0e-4, Mxc: 1.0e-4, Myc: 1.0e-5}
      estimator_gain: 0.5
    force_bounds: {Fx: 4000, Mz: 2000, Mxc: 4000, Myc: 8000}
