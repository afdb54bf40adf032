# Body attitude of a hovering vehicle driven by thrust differentials: a small, linear-ish
# model for the closed-loop linear MPC case (issue 10), in the style of the semi-track
# air-cushion vehicle paper (PROBLEMS.md C: a linearised MPC with soft output constraints
# and input rate limits).  That paper publishes no parameters; every number here is
# INVENTED for this problem (documented in metadata.notes) and is not a benchmark.
spec_version: 1
name: hover-attitude
constants:
  Ix: 0.42      # kg m^2, roll inertia (invented)
  Iy: 0.55      # kg m^2, pitch inertia (invented)
  Iz: 0.80      # kg m^2, yaw inertia (invented)
  arm: 0.35     # m, lever arm of the roll and pitch thrust differentials (invented)
  kyaw: 0.06    # m, yaw torque per newton of the yaw differential (rotor drag, invented)
  cp: 0.12      # N m s, roll rate damping (invented)
  cq: 0.15      # N m s, pitch rate damping (invented)
  cr: 0.30      # N m s, yaw rate damping (invented)
  ks: 0.9       # N m / rad, pendulum (hover) restoring stiffness in roll and pitch (invented)
parameters:
  horizon: {default: 6, unit: s, lower: 0.5, description: manoeuvre duration tf}
  effort: {default: 0.05, lower: 0, description: weight of the input-effort term}
phases:
  - name: hover
    time: {t0: 0, tf: horizon}
    states:
      phi: {initial: 0.25, final: 0, lower: deg(-45), upper: deg(45), unit: rad, description: roll angle}
      theta: {initial: -0.15, final: 0, lower: deg(-45), upper: deg(45), unit: rad, description: pitch angle}
      psi: {initial: 0.4, final: 0, lower: deg(-180), upper: deg(180), unit: rad, description: yaw angle}
      p: {initial: 0, final: 0, lower: -4, upper: 4, unit: rad/s, description: roll rate}
      q: {initial: 0, final: 0, lower: -4, upper: 4, unit: rad/s, description: pitch rate}
      r: {initial: 0, final: 0, lower: -4, upper: 4, unit: rad/s, description: yaw rate}
    controls:
      u_roll: {lower: -4, upper: 4, guess: 0, unit: N, description: roll thrust differential}
      u_pitch: {lower: -4, upper: 4, guess: 0, unit: N, description: pitch thrust differential}
      u_yaw: {lower: -6, upper: 6, guess: 0, unit: N, description: yaw (drag) differential}
    dynamics:
      phi: p + (sin(phi)*q + cos(phi)*r)*tan(theta)
      theta: cos(phi)*q - sin(phi)*r
      psi: (sin(phi)*q + cos(phi)*r)/cos(theta)
      p: ((Iy - Iz)*q*r + arm*u_roll - cp*p - ks*sin(phi))/Ix
      q: ((Iz - Ix)*p*r + arm*u_pitch - cq*q - ks*sin(theta))/Iy
      r: ((Ix - Iy)*p*q + kyaw*u_yaw - cr*r)/Iz
    integrals:
      attitude: phi^2 + theta^2 + psi^2 + 0.1*(p^2 + q^2 + r^2)
      input_effort: (u_roll^2 + u_pitch^2 + u_yaw^2)/16
objective:
  minimize: attitude + effort*input_effort
view:
  attitude: {yaw: psi, pitch: theta, roll: phi}
  phase_space: [phi, theta, psi]
metadata:
  title: Hover attitude by thrust differentials (invented parameters)
  source: "costate's own model for issue 10, after Ma, He, Xie, Yu & Luo (c. 2015), semi-track air-cushion vehicle controller (PROBLEMS.md C)"
  description: >-
    Roll, pitch and yaw angles and body rates of a hovering vehicle with Euler kinematics, gyroscopic
    coupling, rate damping and a pendulum restoring moment, driven by two thrust differentials and a
    yaw drag differential.  Brought from a tilted, yawed attitude to level hover in tf seconds.
  tags: [attitude, mpc, invented-parameters]
  notes: >-
    INVENTED PARAMETERS: the air-cushion vehicle paper that motivates this problem publishes no
    numbers (PROBLEMS.md C), so the inertias (0.42, 0.55, 0.80 kg m^2), lever arm (0.35 m), yaw
    coefficient (0.06 m), damping (0.12, 0.15, 0.30 N m s), restoring stiffness (0.9 N m/rad) and input
    bounds (4, 4, 6 N) were chosen here to give a well-damped vehicle of about a kilogram with second-
    scale dynamics.  No published optimum exists; the problem serves the closed-loop linear MPC case
    problems/library/closed_loop/attitude-mpc.yaml and as a smooth test problem.
