# Sun & Duan's step-4 fitness taken literally: f = 1 / (50 J) with
# J = integral (x'Qx + u'Ru) dt over the closed loop, using the very Q and R
# being optimised.  The tuner minimises cost = 50 J (= 1 / f).
# J = x0' P x0 grows with Q, so this is not well posed: see docs/tuning.md.
name: paper
description: >-
  The paper's fitness f = 1/(50 J), J = integral of x'Qx + u'Ru on the
  linear (eq. 9) closed loop from x0 = [0, 0.05, 0, 0], Q and R those being
  optimised; cost = 50 J.
kind: paper
model: model/ur_paper.yaml

paper:
  x0: [0, 0.05, 0, 0]   # per-axis [pos, phi, vel, phi_dot] (Simulation results)
  scale: 50.0           # the 50 of f = 1 / (50 J)
  duration: 20.0        # [s] stands in for the infinite horizon
  dt: 0.01              # [s]

penalties:
  failure_cost: 1.0e+6  # LQR design failure or non-finite simulation
