# STACV Case 2 (see stacv-joint-road) with the feedback module replaced by PIDs.  The gains
# (error -> generalized force), chosen once from rules, not tuned against the MPC:
#   speed u -> Fx:   kp = m / 0.5 s = 2400 N per m/s (a closed-loop time constant of ~0.5 s for the
#                    1200 kg vehicle), ki = kp / 2 s = 1200;
#   yaw rate r -> Mz: kp = Izz / 1 s = 1300 N m per rad/s;
#   roll phi -> Mx,c, pitch theta -> My,c: kp = I w^2, kd = 2 zeta I w at w = 6 rad/s (zeta 0.7 in
#                    roll, 0.9 in pitch), ki = kp / 6 s (roll) and kp / 5 s (pitch); kd acts on the
#                    measured rate.
title: "STACV Case 2, joint road: PID feedback"
description: >-
  Case 2 (1 m/s, hard road, soft terrain from x = 3 m, i.e. t = 3 s, to 8 s) with the same optimal-power
  feedforward and force distribution as the hierarchy, the MPC replaced by four PIDs (speed ->
  Fx, yaw rate -> Mz, roll -> Mx,c, pitch -> My,c) with the gains below.
problem: stacv
parameters: {x_soft: 3}
closed_loop:
  period: 0.05
  duration: 8.0
  max_steps: 160
  driver: {initial_speed: 1.0, speed: 1.0, ramp: 0.0}
  controller:
    kind: pid
    pid:
      u: {kp: 2400, ki: 1200, kd: 0}
      r: {kp: 1300, ki: 0, kd: 0}
      phi: {kp: 12000, ki: 2000, kd: 3000}
      theta: {kp: 40000, ki: 8000, kd: 12000}
    force_bounds: {Fx: 4000, Mz: 2000, Mxc: 4000, Myc: 8000}
