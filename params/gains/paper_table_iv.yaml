# Sun & Duan, Table IV: the ABC-optimised weights and the feedback gains as
# printed (u = -K x, state [pos, phi, vel, phi_dot], per axis; the paper
# designs the X subsystem, the Y subsystem is identical by symmetry).
# `pendulum-companion design --q 7.4158 20.2363 0 0 --r 0.1` reproduces this
# K to 4 significant digits; see docs/reproduction.md.
name: paper_table_iv
description: "Sun & Duan, Table IV: ABC-optimised Q with R = 0.1, K as printed"
model: model/ur_paper.yaml
axes:
  x: {Q: [7.4158, 20.2363, 0, 0], R: 0.1, K: [8.6115, -15.6414, 6.0681, 0.5931]}
  y: {Q: [7.4158, 20.2363, 0, 0], R: 0.1, K: [8.6115, -15.6414, 6.0681, 0.5931]}
provenance:
  source: "Sun & Duan, Artificial bee colony optimized controller for unmanned rotorcraft pendulum, Table IV"
  algorithm: "ABC (paper's run; not re-run here)"
  note: "R = 0.1 reproduces the printed K; the text says R = 1 (which gives K = [2.7232, -4.3538, 2.2290, -0.4383])"
