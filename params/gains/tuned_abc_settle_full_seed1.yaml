name: tuned_abc_settle_full_seed1
description: ABC-tuned LQR, objective settle, space full, seed 1
model: model/ur_paper.yaml
axes:
  x:
    Q: [0.16760553060222996, 12.396397198019223, 0.2377584224781148, 0.05751370617466693]
    R: 0.047502508822647053
    K: [1.8783905686294504, -15.556360196153344, 3.242096897087219, -2.0404099698190747]
  y:
    Q: [0.16760553060222996, 12.396397198019223, 0.2377584224781148, 0.05751370617466693]
    R: 0.047502508822647053
    K: [1.8783905686294504, -15.556360196153344, 3.242096897087219, -2.0404099698190747]
provenance:
  tool: pendulum-companion tune
  version: 0.1.0
  date: '2026-12-12T09:55:56+00:00'
  algorithm: abc
  settings:
    colony_size: 20
    limit: 5
    maxiter: 20
  seed: 1
  space:
    name: full
    variables:
    - log10_q11
    - log10_q22
    - log10_q33
    - log10_q44
    - log10_R
    bounds:
    - [-2.0, 3.0]
    - [-2.0, 3.0]
    - [-4.0, 2.0]
    - [-4.0, 2.0]
    - [-3.0, 1.0]
    log10: true
    fixed_q: [0.0, 0.0, 0.0, 0.0]
    fixed_r: null
  objective:
    name: settle
    kind: settle
    file: params/tuning/settle.yaml
    sha256: cbc0b173ce6ecf8dc8bf9ef0331e2a489529c91e2fca75e370a1eeb36591819e
  model_file: model/ur_paper.yaml
  final_cost: 0.059755720179122604
  nfev: 434
  nit: 20
  metrics:
    settling_time: 1.7140404272685237
    settling_time_both: 1.7142341148119158
    peak_u: 0.7778180098076672
    position_excursion: 0.04044762519452001
    position_after: 0.0011614141913239662
    delay_margin: 0.20339072517482082
