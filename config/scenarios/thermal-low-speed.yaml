name: thermal-low-speed
description: >-
  3 rad/s with a 4 N m brake while the winding warms: the plant's R_s and R_r drift from 20 %
  below the design to 30 % above it over 60 s (a cold start to a hot machine); design nominal
duration_s: 62.0
speed_reference: [[0.0, 0.0], [1.0, 0.0], [1.0, 3.0], [62.0, 3.0]]
load: {steps: [[2.0, 4.0]], mode: brake}
plant:
  overrides: {R_s: -20%, R_r: -20%}
  # the scale factors ramp from 1 at t = 0 to 1.3 / 0.8 at 60 s: -20 % -> +30 % of the design
  thermal: {R_s_scale_final: 1.625, R_r_scale_final: 1.625, ramp_time_s: 60.0}
estimator:
  overrides: {q_flux: 2.0e-2}          # the simulation tuning of the paper scenarios
windows:
  warming: [12.0, 62.0]                 # the last 50 s
