# Valid, but the control jumps inside a mesh interval, where its polynomial dips below 0 and sqrt(u)
# is not finite between the nodes (tests/solvers/test_hostile_numerics.py).
spec_version: 1
name: sqrt-of-a-jumping-control
phases:
  - name: main
    time: {t0: 0, tf: 2}
    states:
      x: {initial: 0}
    controls:
      u: {lower: 0, upper: 1}
    dynamics:
      x: sqrt(u)
    integrals:
      cost: if(t < 1.07, 0, 10*u)
objective:
  minimize: cost - x(tf)
