# Flight-level tracking (Case I, PROBLEMS.md A4) flown under a vertical gust: the gust adds
# to the flight-path angle's rate for a few seconds and a receding-horizon OCP re-plans from
# the measured state every period.
title: Flight-level tracking under a gust (receding horizon)
description: >-
  The flight-level-tracking plan (40 s) flown with a Gaussian gust of peak 0.02 rad/s on the
  flight-path angle's rate around t = 10 s, small measurement noise on the speed, and a 20 s
  receding-horizon OCP re-solved every 2 s from the measured state.
problem: flight-level-tracking
parameters: {horizon: 40}
options:
  mesh: {tolerance: 1.0e-5}
closed_loop:
  period: 2.0
  plant:
    disturbance:
      gamma: 0.02*exp(-((t - 10)/2)^2)
    noise: {std: {V: 0.05}, seed: 7}
  controller:
    kind: ocp
    horizon: {kind: receding, length: 20}
