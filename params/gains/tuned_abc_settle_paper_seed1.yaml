name: tuned_abc_settle_paper_seed1
description: ABC-tuned LQR, objective settle, space paper, seed 1
model: model/ur_paper.yaml
axes:
  x:
    Q: [1.4341361615783732, 100.0, 0.0, 0.0]
    R: 0.1
    K: [3.7869990250571464, -31.866201415711398, 5.061924298287622, -2.0637434103139616]
  y:
    Q: [1.4341361615783732, 100.0, 0.0, 0.0]
    R: 0.1
    K: [3.7869990250571464, -31.866201415711398, 5.061924298287622, -2.0637434103139616]
provenance:
  tool: pendulum-companion tune
  version: 0.1.0
  date: '2026-12-12T09:55:53+00:00'
  algorithm: abc
  settings:
    colony_size: 20
    limit: 5
    maxiter: 20
  seed: 1
  space:
    name: paper
    variables:
    - log10_q11
    - log10_q22
    bounds:
    - [-1.0, 2.0]
    - [-1.0, 2.0]
    log10: true
    fixed_q: [0.0, 0.0, 0.0, 0.0]
    fixed_r: 0.1
  objective:
    name: settle
    kind: settle
    file: params/tuning/settle.yaml
    sha256: cbc0b173ce6ecf8dc8bf9ef0331e2a489529c91e2fca75e370a1eeb36591819e
  model_file: model/ur_paper.yaml
  final_cost: 0.10619716451164604
  nfev: 441
  nit: 20
  metrics:
    settling_time: 2.345939571947202
    settling_time_both: 2.3462364108905156
    peak_u: 0.78
    position_excursion: 0.034524386912714644
    position_after: 0.0019951249703805377
    delay_margin: 0.14262893185516543
