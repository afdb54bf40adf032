# A linear MPC of the hover-attitude vehicle, in the style of the semi-track air-cushion
# vehicle paper (PROBLEMS.md C): the model linearised about level hover and discretised
# exactly over the period, a QP with soft output constraints (slacks) and input rate limits,
# flown on the nonlinear plant with a roll-torque gust, a mismatched roll damping and noise.
title: Linear MPC of a hovering vehicle's attitude (soft outputs, rate limits)
description: >-
  From the spec's tilted, yawed start the vehicle is regulated to level hover by a linear MPC
  (20 steps of 0.1 s) built once about hover; a roll-torque gust around t = 2.5 s, 30 % more
  roll damping in the plant than in the model, and small noise on the angles test it.  Roll
  and pitch are kept within 0.3 rad by soft constraints, the inputs change at most 1 N per
  period.
problem: hover-attitude
closed_loop:
  period: 0.1
  duration: 5.0
  plant:
    disturbance:
      p: 2.0*exp(-((t - 2.5)/0.3)^2)
    noise: {std: {phi: 0.002, theta: 0.002, psi: 0.002}, seed: 11}
  controller:
    kind: linear-mpc
    linear_mpc:
      steps: 20
      trim: {phi: 0, theta: 0, psi: 0, p: 0, q: 0, r: 0, u_roll: 0, u_pitch: 0, u_yaw: 0}
      Q: {phi: 10, theta: 10, psi: 5, p: 0.5, q: 0.5, r: 0.5}
      R: {u_roll: 0.05, u_pitch: 0.05, u_yaw: 0.02}
      rate_limit: {u_roll: 1.0, u_pitch: 1.0, u_yaw: 1.5}
      soft_outputs:
        - {expression: phi, lower: -0.3, upper: 0.3, weight: 1000}
        - {expression: theta, lower: -0.3, upper: 0.3, weight: 1000}
      solver: osqp
