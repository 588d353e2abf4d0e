name: tuned_abc_robust_paper_seed1
description: ABC-tuned LQR, objective robust, space paper, seed 1
model: model/ur_paper.yaml
axes:
  x:
    Q: [1.6015159635589278, 11.617927905999974, 0.0, 0.0]
    R: 0.1
    K: [4.001894505804634, -11.038280006166683, 3.526333870684122, -0.7318655212115311]
  y:
    Q: [1.6015159635589278, 11.617927905999974, 0.0, 0.0]
    R: 0.1
    K: [4.001894505804634, -11.038280006166683, 3.526333870684122, -0.7318655212115311]
provenance:
  tool: pendulum-companion tune
  version: 0.1.0
  date: '2026-12-12T09:56:01+00:00'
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
    name: robust
    kind: robust
    file: params/tuning/robust.yaml
    sha256: 0b9777c8366b5415d55498e6c61617c38b56ea6721ad7e15894a4bc85cf7382e
  model_file: model/ur_paper.yaml
  final_cost: 0.18936904730888232
  nfev: 447
  nit: 20
  metrics:
    settling_time: 2.826602178842167
    settling_time_both: 2.826659459338579
    peak_u: 0.5519140003083342
    position_excursion: 0.028696199622275625
    position_after: 0.00014101752259858288
    delay_margin: 0.22099837862533936
