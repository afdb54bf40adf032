# The semi-track air-cushion vehicle (STACV) of Ma, He, Xie, Yu & Luo, "Controller design for a
# semi-track air-cushion vehicle" (Int. J. Automotive Technology, c. 2015; PROBLEMS.md C): a body on a
# front guide wheel and two rear semi-tracks, lifted in part by four air-cushion chambers.
#
# REDUCED MODEL (see metadata.notes): the paper's 8-DOF body keeps here the DOF its controllers act on
# (longitudinal u, lateral v, yaw rate r, roll phi, pitch theta, bounce zb, with the rates) plus the
# path (X, Y, psi); the three unsprung masses z_w1..3 of eq. 6 are dropped (suspension taken rigid:
# the compliance is the terrain's Bekker pressure-sinkage with the paper's soil damping, eq. 18).  The
# neural-network chamber model is replaced by the orifice law of eq. 1 with the skirt gap from the
# sinkage (eq. 5) and a quadratic fan curve (eq. 4); chamber pressures and track slips are the controls
# (the paper's u_c, eq. 43: the fan/valve inverse model and the slip PID of eq. 54 taken as ideal).
# Every number the paper does not give is ASSUMED (labelled so below); terrain values as sourced.
spec_version: 1
name: stacv
constants:
  g: 9.81
  m: 1200          # kg, vehicle mass (assumed: a small prototype)
  Ixx: 350         # kg m^2, roll inertia (assumed)
  Iyy: 1100        # kg m^2, pitch inertia (assumed)
  Izz: 1300        # kg m^2, yaw inertia (assumed)
  h0: 0.45         # m, CG height above the ground contact plane (assumed)
  a: 1.8           # m, CG to the front guide wheel (assumed)
  b: 0.5           # m, CG to the semi-track centres (assumed)
  Br: 1.5          # m, distance between the semi-track centres (assumed)
  ey: 0.03         # m, lateral CG offset to the left (assumed: payload; makes roll a real control task)
  Bt: 0.3          # m, semi-track width (assumed)
  Lt: 1.2          # m, semi-track contact length (assumed)
  Bg: 0.3          # m, guide-wheel width (assumed)
  D: 0.7           # m, guide-wheel diameter (assumed)
  Sc: 0.9          # m^2, projected area of each of the 4 chambers (assumed)
  lc: 3.8          # m, skirt perimeter of each chamber (assumed)
  Dc: 0.6          # -, discharge coefficient of the skirt gap (assumed, typical orifice value)
  Lcf: 0.8         # m, CG to the front chambers' force points (assumed)
  Lcr: 0.6         # m, CG to the rear chambers' force points (assumed)
  Bc: 1.0          # m, lateral distance between left and right chamber force points (assumed)
  hc0: 0.06        # m, skirt hem above the track contact plane (assumed)
  hmin: 0.0005     # m, leak gap of a skirt in contact with the ground (assumed)
  rho: 1.2         # kg/m^3, air density
  Csk: 0.02        # -, skirt contact resistance coefficient, eq. 10 (assumed)
  kf1: 0.0507      # Pa s^2, fan curve P_q = kf1 n_f^2 - kf2 Q^2: 5 kPa shut-off at 314 rad/s (assumed)
  kf2: 1250        # Pa s^2/m^6, fan curve: no pressure at 2 m^3/s at that speed (assumed)
  ueps: 0.05       # m/s, width of the smooth sign of the speed in the resistances (numerical)
parameters:
  # Soft terrain: Snow (U.S.) of Wong, Theory of Ground Vehicles (3rd edn, 2001), Table 2.3 (Bekker values).
  soft_n: {default: 1.6, description: "soft terrain exponent n (Wong 2001 Table 2.3, snow U.S.)"}
  soft_kc: {default: 4370, description: "soft terrain cohesive modulus k_c [N/m^(n+1)] (Wong: 4.37 kN/m^(n+1))"}
  soft_kphi: {default: 196720, description: "soft terrain frictional modulus k_phi [N/m^(n+2)] (Wong: 196.72 kN/m^(n+2))"}
  soft_c: {default: 1030, description: "soft terrain cohesion c [Pa] (Wong: 1.03 kPa)"}
  soft_phi: {default: 0.3438, description: "soft terrain friction angle [rad] (Wong: 19.7 deg)"}
  soft_K: {default: 0.025, description: "soft terrain shear deformation modulus K [m] (assumed, snow-like)"}
  soft_gamma: {default: 3000, description: "soft terrain weight density [N/m^3] (assumed: snow ~300 kg/m^3)"}
  soft_damping: {default: 5000, description: "soil damping per contact c_soil [N s/m] (assumed; paper: from experiments)"}
  # Hard road: not a Bekker soil; a stiff elastic ground with road friction (all assumed).
  hard_n: {default: 1.0, description: "hard road exponent (assumed: linear elastic ground)"}
  hard_kc: {default: 0, description: "hard road k_c (assumed 0)"}
  hard_kphi: {default: 2.0e7, description: "hard road stiffness k_phi [N/m^3] (assumed: under 1 mm static track sinkage)"}
  hard_c: {default: 0, description: "hard road cohesion [Pa] (assumed 0)"}
  hard_phi: {default: 0.6109, description: "hard road friction angle [rad] (assumed 35 deg, mu = 0.7)"}
  hard_K: {default: 0.005, description: "hard road shear deformation modulus [m] (assumed)"}
  hard_gamma: {default: 20000, description: "hard road weight density [N/m^3] (assumed)"}
  hard_damping: {default: 80000, description: "hard road damping per contact [N s/m] (assumed)"}
  x_soft: {default: -100, unit: m, description: "the terrain is soft for X beyond this (default: soft everywhere)"}
  horizon: {default: 2, unit: s, lower: 0.1, description: duration of the open-loop problem}
  u_final: {default: 0.5, unit: m/s, description: speed at the end of the open-loop problem}
  zb0: {default: -0.210394, unit: m, description: initial bounce (static equilibrium on the soft terrain)}
  theta0: {default: 0.0780051, unit: rad, description: initial pitch (static equilibrium on the soft terrain)}
  phi0: {default: -0.0083738, unit: rad, description: initial roll (static equilibrium on the soft terrain)}
phases:
  - name: run
    time: {t0: 0, tf: horizon}
    states:
      X: {initial: 0, lower: -10, upper: 200, unit: m, description: longitudinal position}
      Y: {initial: 0, lower: -50, upper: 50, unit: m, description: lateral position}
      psi: {initial: 0, lower: -3.2, upper: 3.2, unit: rad, description: yaw angle}
      u: {initial: 0, final: u_final, lower: -1, upper: 6, unit: m/s, description: longitudinal speed}
      v: {initial: 0, lower: -2, upper: 2, unit: m/s, description: lateral speed}
      r: {initial: 0, lower: -2, upper: 2, unit: rad/s, description: yaw rate}
      phi: {initial: phi0, lower: -0.3, upper: 0.3, unit: rad, description: roll angle (right side down)}
      p: {initial: 0, lower: -3, upper: 3, unit: rad/s, description: roll rate}
      theta: {initial: theta0, lower: -0.3, upper: 0.3, unit: rad, description: pitch angle (nose down)}
      q: {initial: 0, lower: -3, upper: 3, unit: rad/s, description: pitch rate}
      zb: {initial: zb0, lower: -0.4, upper: 0.2, unit: m, description: bounce (0 at zero sinkage)}
      w: {initial: 0, lower: -3, upper: 3, unit: m/s, description: bounce rate}
    controls:
      sL: {lower: -0.5, upper: 0.9, guess: 0.05, description: left semi-track longitudinal slip s_L2}
      sR: {lower: -0.5, upper: 0.9, guess: 0.05, description: right semi-track longitudinal slip s_L3}
      P1: {lower: 0, upper: 5, guess: 0.5, description: front-left chamber pressure in kPa}
      P2: {lower: 0, upper: 5, guess: 0.5, description: front-right chamber pressure in kPa}
      P3: {lower: 0, upper: 5, guess: 0.5, description: rear-left chamber pressure in kPa}
      P4: {lower: 0, upper: 5, guess: 0.5, description: rear-right chamber pressure in kPa}
    expressions:
      # The terrain under the vehicle: hard below x_soft, soft beyond (a 5 cm smooth blend).
      soft: smooth_step(X - x_soft, 0.05)
      n: hard_n + soft*(soft_n - hard_n)
      kc: hard_kc + soft*(soft_kc - hard_kc)
      kphi: hard_kphi + soft*(soft_kphi - hard_kphi)
      coh: hard_c + soft*(soft_c - hard_c)
      fric: hard_phi + soft*(soft_phi - hard_phi)
      Ks: hard_K + soft*(soft_K - hard_K)
      gam: hard_gamma + soft*(soft_gamma - hard_gamma)
      csoil: hard_damping + soft*(soft_damping - hard_damping)
      # Bulldozing factors, eq. 16, with Terzaghi's local-shear bearing factors at phi' (Vesic's N_gamma).
      tphl: 2*tan(fric)/3
      phl: atan(tphl)
      NqB: exp(2*(3*pi/4 - phl/2)*tphl)/(2*cos(pi/4 + phl/2)^2)
      NcB: (NqB - 1)/tphl
      NgB: 2*(NqB + 1)*tphl
      Kpc: (NcB - tphl)*cos(phl)^2
      Kpg: (2*NgB/tphl + 1)*cos(phl)^2
      # Contact points (body axes from the CG: x forward, y left): wheel (a, -ey), tracks (-b, +-Br/2 - ey).
      y1: -ey
      y2: Br/2 - ey
      y3: -Br/2 - ey
      z1: -(zb + y1*phi - a*theta)
      z2: -(zb + y2*phi + b*theta)
      z3: -(zb + y3*phi + b*theta)
      zd1: -(w + y1*p - a*q)
      zd2: -(w + y2*p + b*q)
      zd3: -(w + y3*p + b*q)
      zp1: smooth_max(z1, 0, 1e-4)
      zp2: smooth_max(z2, 0, 1e-4)
      zp3: smooth_max(z3, 0, 1e-4)
      # Vertical support, eqs. 18-19 (damping only in contact).
      ksf: (1 - n/3)*(kc + Bg*kphi)*sqrt(D)
      ksr: (kc + Bt*kphi)*Lt
      Fz1: ksf*zp1^((2*n + 1)/2) + csoil*zd1*smooth_step(z1, 1e-4)
      Fz2: ksr*zp2^n + csoil*zd2*smooth_step(z2, 1e-4)
      Fz3: ksr*zp3^n + csoil*zd3*smooth_step(z3, 1e-4)
      # Compaction (eqs. 13-14) and bulldozing (eqs. 15-16) resistances, longitudinal and lateral.
      R1: (kc + Bg*kphi)/(n + 1)*zp1^(n + 1) + 0.67*Bg*coh*Kpc*zp1 + 0.5*Bg*gam*Kpg*zp1^2
      R2: (kc + Bt*kphi)/(n + 1)*zp2^(n + 1) + 0.67*Bt*coh*Kpc*zp2 + 0.5*Bt*gam*Kpg*zp2^2
      R3: (kc + Bt*kphi)/(n + 1)*zp3^(n + 1) + 0.67*Bt*coh*Kpc*zp3 + 0.5*Bt*gam*Kpg*zp3^2
      RS1: (kc + 0.5*D*kphi)/(n + 1)*zp1^(n + 1) + 0.67*D/2*coh*Kpc*zp1 + 0.5*D/2*gam*Kpg*zp1^2
      RS2: (kc + Lt*kphi)/(n + 1)*zp2^(n + 1) + 0.67*Lt*coh*Kpc*zp2 + 0.5*Lt*gam*Kpg*zp2^2
      RS3: (kc + Lt*kphi)/(n + 1)*zp3^(n + 1) + 0.67*Lt*coh*Kpc*zp3 + 0.5*Lt*gam*Kpg*zp3^2
      sx: tanh(u/ueps)
      # Slip angles (eqs. 22-23) and the STEP of eq. 12 (its cubic, clamped: C1), in degrees.
      alpha1: -atan2(v + a*r, smooth_abs(u, 0.2))
      alphar: -atan2(v - b*r, smooth_abs(u, 0.2))
      D1: min(max((alpha1*180/pi + 10)/20, 0), 1)
      Dr: min(max((alphar*180/pi + 10)/20, 0), 1)
      STEP1: -1 + 2*D1^2*(3 - 2*D1)
      STEPr: -1 + 2*Dr^2*(3 - 2*Dr)
      # Tractive effort from slip, eq. 17 (sgn(s) g(|s|) made smooth with a smooth |s|).
      xL: sL*Lt/Ks
      xR: sR*Lt/Ks
      xS: tan(alphar)*Lt/Ks
      aL: smooth_abs(xL, 1e-3)
      aR: smooth_abs(xR, 1e-3)
      aS: smooth_abs(xS, 1e-3)
      Ft2: (Bt*Lt*coh + Fz2*tan(fric))*xL/aL*(1 - (1 - exp(-aL))/aL)
      Ft3: (Bt*Lt*coh + Fz3*tan(fric))*xR/aR*(1 - (1 - exp(-aR))/aR)
      FtS2: (Bt*Lt*coh + Fz2*tan(fric))*xS/aS*(1 - (1 - exp(-aS))/aS)
      FtS3: (Bt*Lt*coh + Fz3*tan(fric))*xS/aS*(1 - (1 - exp(-aS))/aS)
      # Air cushion: forces P S (eq. 6), skirt gap from the sinkage at each chamber (eq. 5), orifice flow (eq. 1).
      yc1: Bc/2 - ey
      yc2: -Bc/2 - ey
      Fc1: 1000*P1*Sc
      Fc2: 1000*P2*Sc
      Fc3: 1000*P3*Sc
      Fc4: 1000*P4*Sc
      gap1: smooth_max(hc0 + zb + yc1*phi - Lcf*theta, 0, 1e-3) + hmin
      gap2: smooth_max(hc0 + zb + yc2*phi - Lcf*theta, 0, 1e-3) + hmin
      gap3: smooth_max(hc0 + zb + yc1*phi + Lcr*theta, 0, 1e-3) + hmin
      gap4: smooth_max(hc0 + zb + yc2*phi + Lcr*theta, 0, 1e-3) + hmin
      Q1: gap1*lc*Dc*sqrt(2000*smooth_abs(P1, 1e-3)/rho)
      Q2: gap2*lc*Dc*sqrt(2000*smooth_abs(P2, 1e-3)/rho)
      Q3: gap3*lc*Dc*sqrt(2000*smooth_abs(P3, 1e-3)/rho)
      Q4: gap4*lc*Dc*sqrt(2000*smooth_abs(P4, 1e-3)/rho)
      Qt: Q1 + Q2 + Q3 + Q4
      # Fan speed from the fan curve at the largest chamber pressure (eq. 4; valves lossless), rad/s.
      fan: sqrt(smooth_max(1000*max(P1, P2, P3, P4) + kf2*Qt^2, 0, 1)/kf1)*smooth_step(max(P1, P2, P3, P4) - 0.01, 0.003)
      Fcz: Fc1 + Fc2 + Fc3 + Fc4
      Frs: Csk*Fcz
      spd: sqrt(u^2 + v^2 + 1e-4)
      # Longitudinal and lateral forces of wheel and tracks (eq. 11; lateral resistances oppose the slip angle).
      FL1: -R1*sx
      FL2: Ft2 - R2*sx
      FL3: Ft3 - R3*sx
      FS1: RS1*STEP1
      FS2: FtS2 + RS2*STEPr
      FS3: FtS3 + RS3*STEPr
      # Generalised forces, eq. 8 (steering angle 0) and the roll, pitch and bounce balances of eq. 6.
      Fx: FL1 + FL2 + FL3 - Frs*u/spd
      Fy: FS1 + FS2 + FS3 - Frs*v/spd
      Mz: a*FS1 - b*(FS2 + FS3) - y1*FL1 - y2*FL2 - y3*FL3
      Mxc: yc1*(Fc1 + Fc3) + yc2*(Fc2 + Fc4)
      Myc: -Lcf*(Fc1 + Fc2) + Lcr*(Fc3 + Fc4)
      Mx: y1*Fz1 + y2*Fz2 + y3*Fz3 + Mxc + h0*Fy + m*g*h0*sin(phi)
      My: -a*Fz1 + b*(Fz2 + Fz3) + Myc - h0*Fx + m*g*h0*sin(theta)
      Fz: Fz1 + Fz2 + Fz3 + Fcz - m*g
      # Power, eqs. 24-26: cushion P Q plus the tracks' tractive effort times the speed.
      # P Q = gap lc Dc sqrt(2/rho) P^1.5, with 1 Pa under the root so that its derivatives exist at P = 0
      # (and a smooth |P|: between collocation nodes an interpolated pressure may dip below 0).
      Nc: lc*Dc*sqrt(2/rho)*1000*(gap1*P1*sqrt(smooth_abs(1000*P1, 1) + 1) + gap2*P2*sqrt(smooth_abs(1000*P2, 1) + 1) + gap3*P3*sqrt(smooth_abs(1000*P3, 1) + 1) + gap4*P4*sqrt(smooth_abs(1000*P4, 1) + 1))
      Nq: (Ft2 + Ft3)*u
      load_ratio: Fcz/(m*g)
    dynamics:
      X: u*cos(psi) - v*sin(psi)
      Y: u*sin(psi) + v*cos(psi)
      psi: r
      u: Fx/m + v*r
      v: Fy/m - u*r
      r: Mz/Izz
      phi: p
      p: Mx/Ixx
      theta: q
      q: My/Iyy
      zb: w
      w: Fz/m
    integrals:
      energy: {expr: Nc + Nq, description: "energy, eqs. 24-26 [J]"}
      attitude: 100*(phi^2 + theta^2) + v^2
objective:
  minimize: energy/1000 + attitude
view:
  position: [X, Y, zb]
  attitude: {yaw: psi, pitch: theta, roll: phi}
metadata:
  title: Semi-track air-cushion vehicle (reduced model, assumed prototype parameters)
  source: >-
    Ma, He, Xie, Yu & Luo, "Controller design for a semi-track air-cushion vehicle", Int. J. Automotive
    Technology (c. 2015), eqs. 1-26; terrain: Wong, Theory of Ground Vehicles, 3rd edn (2001), Table 2.3
    (snow, U.S.: n 1.6, k_c 4.37 kN/m^(n+1), k_phi 196.72 kN/m^(n+2), c 1.03 kPa, phi 19.7 deg; values as
    commonly tabulated from that table, not re-read from the book in this work); bulldozing factors:
    Terzaghi local shear (Bekker 1969), Vesic's N_gamma.
  description: >-
    The open-loop problem accelerates the vehicle from rest (static equilibrium on the soft terrain) to
    u_final in `horizon` seconds with the least energy (eqs. 24-26) and level attitude.  The closed-loop
    experiments (MPC hierarchy, PID, OPT) fly this model as the plant: solvers/closed_loop/stacv.py.
  tags: [vehicle, terramechanics, air-cushion, closed-loop, assumed-parameters]
  notes: >-
    REDUCED: DOF kept u, v, r, roll, pitch, bounce (with rates) and the path X, Y, psi; the unsprung
    masses z_w1..3 and the suspension springs of eq. 6 are dropped (rigid suspension: each contact's
    sinkage follows the body, the compliance is the terrain's); the h0 couplings of eq. 6 are kept as
    moments of the ground forces about the CG (h0 Fy, -h0 Fx) and gravity's m g h0 sin(angle).  The
    NN air-cushion model is replaced by eq. 1 with gap = smooth max(hc0 - sinkage at the chamber, 0) +
    hmin and a quadratic fan law; chamber pressures and slips are the controls (ideal fan/valves and slip
    loop).  The paper's eq. 13 writes z_1 for every contact: z_i is used.  Eq. 11's lateral resistances
    are read as opposing the slip angle through STEP; eq. 17's sgn(s) g(|s|) uses a smooth |s|;
    resistances change sign with a smooth sign of u (tanh(u/0.05)), so the vehicle is not held at rest
    by them.  ASSUMED: mass, inertias, geometry, chamber areas and perimeters, discharge coefficient,
    skirt clearance and leak, fan curve, skirt resistance coefficient, soil damping, soft K and gamma, and
    the whole hard road (a stiff elastic ground, n = 1, k_phi = 5e6 N/m^3, 35 deg friction).  The
    default initial bounce, pitch and roll are the static equilibrium at rest on the soft terrain with no
    cushion pressure (tests/problems/test_stacv.py checks it).
