# The semi-track air-cushion vehicle, Case 1 of Ma, He, Xie, Yu & Luo (section 4): accelerate from
# rest to 2.5 m/s in 5 s on soft terrain, then hold, under the paper's hierarchy.  The same
# experiment under PID feedback and under the optimal-power module alone: stacv-acceleration-pid,
# stacv-acceleration-opt (the three differ in closed_loop.controller only).
title: "STACV Case 1, acceleration on soft terrain: the hierarchy (MPC)"
description: >-
  From rest in the snow (Wong's U.S. snow, the spec's soft terrain everywhere: x_soft = -100 m)
  the driver asks for 0 to 2.5 m/s in 5 s, then 2.5 m/s to t = 10 s.  The hierarchy: the
  optimal-power load distribution at the reference speed and acceleration (feedforward), an MPC
  on the model linearised at the measured state over 15 periods of 0.05 s correcting the
  generalized forces [Fx, Mz, Mx,c, My,c] (eq. 36's weights below), and their distribution to
  track slips and chamber pressures through J_cob.  The plant is the full nonlinear spec.
problem: stacv
parameters: {x_soft: -100}
closed_loop:
  period: 0.05
  duration: 10.0
  max_steps: 200
  driver: {initial_speed: 0.0, speed: 2.5, ramp: 5.0}
  controller:
    kind: hierarchy
    hierarchy:
      steps: 15
      outputs: {u: 1.0e+5, v: 300, phi: 3.0e+4, theta: 3.0e+4, r: 300}
      increments: {Fx: 1.0e-5, Mz: 1.0e-3, Mxc: 1.0e-3, Myc: 1.0e-4}
      controls: {Fx: 1.0e-6, Mz: 1.0e-4, Mxc: 1.0e-4, Myc: 1.0e-5}
      estimator_gain: 0.5
    force_bounds: {Fx: 4000, Mz: 2000, Mxc: 4000, Myc: 8000}
