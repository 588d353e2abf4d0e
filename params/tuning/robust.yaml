# The robust tuning objective: the settle criterion averaged and worst-cased
# over declared model variations.  Lower is better.
# Formula: companion/tuning/objectives.py; results: docs/tuning.md.
name: robust
description: >-
  The settle criterion (nonlinear model, |u| <= 0.78 m/s^2, 0.05 rad swing on
  one and on both axes) over pendulum length and mass +-30 %, damping +-50 %,
  actuator lag up to 0.1 s and telemetry delay up to 40 ms; cost = 0.5 mean +
  0.5 worst case, plus the nominal delay-margin penalty.
kind: robust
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

# Model variations, one batch of trajectories each (length and mass of the
# pendulum scale Table I; damping scales all four eq. 9 terms).  The pendulum
# mass does not enter an acceleration-driven pendulum; it is varied anyway so
# that the claim is checked, not assumed.
variations:
  - {}                                   # nominal
  - {length_scale: 0.7}
  - {length_scale: 1.3}
  - {mass_scale: 0.7}
  - {mass_scale: 1.3}
  - {damping_scale: 0.5}
  - {damping_scale: 1.5}
  - {actuator_lag: 0.1}                  # [s] first-order lag, command to acceleration
  - {delay: 0.04}                        # [s] telemetry delay
  - {length_scale: 1.3, damping_scale: 0.5, actuator_lag: 0.1, delay: 0.04}   # all bad at once

combine:
  mean_weight: 0.5
  worst_weight: 0.5
