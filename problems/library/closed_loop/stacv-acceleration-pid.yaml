# STACV Case 1 (see stacv-acceleration) with the feedback module replaced by PIDs.  The gains
# (error -> generalized force), chosen once from rules, not tuned against the MPC:
#   speed u -> Fx:   kp = m / 0.5 s = 2400 N per m/s (a closed-loop time constant of ~0.5 s for the
#                    1200 kg vehicle), ki = kp / 2 s = 1200;
#   yaw rate r -> Mz: kp = Izz / 1 s = 1300 N m per rad/s;
#   roll phi -> Mx,c, pitch theta -> My,c: kp = I w^2, kd = 2 zeta I w at w = 6 rad/s (zeta 0.7 in
#                    roll, 0.9 in pitch), ki = kp / 6 s (roll) and kp / 5 s (pitch); kd acts on the
#                    measured rate.
title: "STACV Case 1, acceleration on soft terrain: PID feedback"
description: >-
  Case 1 (0 to 2.5 m/s in 5 s on soft terrain, held to 10 s) with the same optimal-power
  feedforward and force distribution as the hierarchy, the MPC replaced by four PIDs (speed ->
  Fx, yaw rate -> Mz, roll -> Mx,c, pitch -> My,c) with the gains below.
problem: stacv
parameters: {x_soft: -100}
closed_loop:
  period: 0.05
  duration: 10.0
  max_steps: 200
  driver: {initial_speed: 0.0, speed: 2.5, ramp: 5.0}
  controller:
    kind: pid
    pid:
      u: {kp: 2400, ki: 1200, kd: 0}
      r: {kp: 1300, ki: 0, kd: 0}
      phi: {kp: 12000, ki: 2000, kd: 3000}
      theta: {kp: 40000, ki: 8000, kd: 12000}
    force_bounds: {Fx: 4000, Mz: 2000, Mxc: 4000, Myc: 8000}
