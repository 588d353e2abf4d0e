name: slung_1kg_3m
description: 'LQR for a 1 kg payload on a 3 m line (payload source): damps an 8 deg
  swing below 10% of its peak within one period'
model: model/slung_1kg_3m.yaml
axes:
  x:
    Q: [1.0, 300.0, 3.0, 3.0]
    R: 1.0
    K: [0.9999999999999987, -16.465385413227526, 2.8914153519329253, -3.441541680843248]
  y:
    Q: [1.0, 300.0, 3.0, 3.0]
    R: 1.0
    K: [0.9999999999999987, -16.465385413227526, 2.8914153519329253, -3.441541680843248]
provenance:
  source: companion.design.lqr(load_model('params/model/slung_1kg_3m.yaml'), Q, R)
  command: pendulum-companion design --q 1 300 3 3 --r 1 --model params/model/slung_1kg_3m.yaml
  Q: [1, 300, 3, 3]
  R: 1.0
  choice: grid over Q = diag(pos {0.1,0.3,1}, phi {30,100,300}, vel {1,3,6}, phi_dot
    {3,10,30,60}), R = 1; each design simulated (companion.simulate, nonlinear, 3
    m/s^2 clamp) from an 8 deg swing engaged at 16 phases of the swing, with 0.05
    s and 0.15 s loop delay; picked the smallest worst-case time to 10% of the peak
    with the vehicle moving under 0.55 m
  simulated_worst_case:
    t_below_10pct_of_peak_s: 2.36
    vehicle_travel_m: 0.45
    peak_accel_mps2: 2.46
  closed_loop_poles:
  - [-1.2861798439228451, 1.9291238638309447]
  - [-1.2861798439228451, -1.9291238638309447]
  - [-0.7331181121841578, 0.2649563649430241]
  - [-0.7331181121841578, -0.2649563649430241]
  delay_margin_s: 0.2634182989558038
