# The default tuning objective: a fixed criterion that does not depend on the
# weights being tuned, on the NONLINEAR two-axis model (companion.model) with
# the vehicle's limits inside the simulation.  Lower is better.
# Formula and rationale: companion/tuning/objectives.py and docs/tuning.md.
name: settle
description: >-
  Time-weighted swing and position error plus a small control-energy term,
  nonlinear model, |u| clamped at 0.78 m/s^2 (the peak of Table IV's gains),
  from a 0.05 rad swing on one axis and on both axes at once; penalties for
  an angle above 0.3 rad, a position excursion above 5 cm, a position error
  above 1 cm after 6 s and a delay margin below 0.1 s.
kind: settle
model: model/ur_paper.yaml       # relative to params/

simulation:
  duration: 6.5        # [s] horizon (past the 6 s position check)
  dt: 0.02             # [s] RK4 step (the command is held over each step)
  accel_max: 0.78      # [m/s^2] per-axis command clamp

scenarios:             # 8-state x0 = [x, phi_x, x_dot, phi_x_dot, y, phi_y, y_dot, phi_y_dot]
  - {name: one_axis, x0: [0, 0.05, 0, 0, 0, 0, 0, 0], weight: 1.0}
  - {name: both_axes, x0: [0, 0.05, 0, 0, 0, 0.05, 0, 0], weight: 1.0}

criterion:
  time_power: 1.0          # terms weighted by (t / T)^p: late errors cost more
  outside_weight: 1.0      # time the swing spends outside its settling band
  angle_band: 0.00098      # [rad] settling band: 2 % inside the 1 mrad acceptance band (margin for dt)
  angle_weight: 0.01       # log(1 + |phi| / angle_band): ranks designs inside the same band time
  position_weight: 0.01    # log(1 + |pos| / position_band)
  position_band: 0.01      # [m]
  control_weight: 0.01     # int u^2 / control_ref^2 dt
  control_ref: 0.78        # [m/s^2]

limits:
  angle_max: 0.3             # [rad] swing never above this
  position_max: 0.05         # [m] position excursion from the hover point
  final_position_max: 0.01   # [m] position error allowed from final_after on
  final_after: 6.0           # [s]
  delay_margin_min: 0.1      # [s] telemetry latency the gains must survive

penalties:
  limit: 10.0            # cost per unit relative violation of a limit
  failure_cost: 1.0e+6   # LQR design failure or non-finite simulation
