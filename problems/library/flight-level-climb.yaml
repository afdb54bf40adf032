# Flight-level control, Case II: minimum time to climb 500 m (PROBLEMS.md A4, Lygeros model).
spec_version: 1
name: flight-level-climb
constants:
  aL: 65.3
  aD: 3.18
  m: 160.0e3
  g: 9.81
  c: 6.0
parameters:
  h_f: {default: 500, unit: m, description: altitude to reach}
phases:
  - name: climb
    time:
      t0: 0
      tf: {lower: 1, upper: 300, guess: 75}
    states:
      V: {initial: 100, lower: 92, upper: 170, unit: m/s}
      gamma: {initial: 0, lower: deg(-20), upper: deg(25), unit: rad}
      h: {initial: 0, final: h_f, lower: -150, upper: 2000, unit: m}
    controls:
      T: {lower: 60.0e3, upper: 120.0e3, guess: 120.0e3, unit: N}
      theta: {lower: deg(-20), upper: deg(25), guess: 0.05, unit: rad}
    dynamics:
      V: -aD*V^2/m - g*sin(gamma) + T/m
      gamma: aL*V*(1 - c*gamma)/m - g*cos(gamma)/V + (aL*c*V/m)*theta
      h: V*sin(gamma)
objective:
  minimize: tf
options:
  # theta's arc between its bounds is singular: without a penalty on its node-to-node differences it
  # rings there, and refinement chases the ringing to 6431 points (9 s, tf 74.01173); with it, 258
  # points (0.4 s, tf 74.01193).
  nlp: {control_regularization: 1.0e-6}
view:
  phase_space: [V, gamma, h]
metadata:
  title: Flight-level climb (Case II)
  source: "Lygeros (2004), Automatica 40:917-927; the dissertation's section 6.1 (b = 0, small-angle form)"
  tags: [minimum-time, aircraft]
  references:
    - {quantity: objective, value: 74.011, tolerance: 0.05, setting: "V(tf), gamma(tf) free"}
  notes: The envelope's h <= 150 m is dropped (it contradicts h(tf) = 500 m).
