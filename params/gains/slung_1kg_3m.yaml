name: slung_1kg_3m
description: 'LQR for a 1 kg payload on a 3 m line (payload source): damps an 8 deg
  swing below 10% within one period'
model: model/slung_1kg_3m.yaml
axes:
  x:
    Q: [1.0, 10.0, 3.0, 100.0]
    R: 1.0
    K: [0.9999999999999954, -13.77887530457888, 2.794998276972878, -6.703850447215578]
  y:
    Q: [1.0, 10.0, 3.0, 100.0]
    R: 1.0
    K: [0.9999999999999954, -13.77887530457888, 2.794998276972878, -6.703850447215578]
provenance:
  source: companion.design.lqr(load_model('params/model/slung_1kg_3m.yaml'), Q, R)
  command: pendulum-companion design --q 1 10 3 100 --r 1 --model params/model/slung_1kg_3m.yaml
  Q: [1, 10, 3, 100]
  R: 1.0
  choice: swept Q over pos {0.3,1,3} x phi {0,10,30} x vel {0.3,1,3,10} x phi_dot
    {30,100,300,1000}, R = 1, on the nonlinear model from 8 deg with a 3 m/s^2 clamp
    and 0 / 0.15 s delay; picked the set with the 10% time near 3 s at both delays
    with the vehicle moving under 0.4 m and |u| under 2 m/s^2
  simulated:
    t_below_10pct_s: 2.96
    vehicle_travel_m: 0.36
    peak_accel_mps2: 1.92
    with_0.15s_delay:
      t_below_10pct_s: 2.98
      vehicle_travel_m: 0.28
  closed_loop_poles:
  - [-2.9469294798959145, 0.0]
  - [-0.6069231312968455, 0.0]
  - [-0.7378812407593216, 1.132234233702118]
  - [-0.7378812407593216, -1.132234233702118]
  delay_margin_s: 0.2505357686758252
