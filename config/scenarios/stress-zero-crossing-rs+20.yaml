name: stress-zero-crossing-rs+20
description: Slow zero-speed crossing +10 -> -10 rad/s in 10 s under a rated (5 N m) active load; the plant's R_s +20 % against the design
duration_s: 14.0
speed_reference: [[0.0, 0.0], [0.5, 0.0], [1.5, 10.0], [3.0, 10.0], [13.0, -10.0], [14.0, -10.0]]
plant:
  overrides: {R_s: +20%}
load: {steps: [[2.0, 5.0]], mode: constant}
estimator:
  # Simulation tuning: Q = diag{2e-2 x4}. With the paper's q_flux = 2e-3 the detuned 70 rad/s
  # step loses the loop in this simulator, RDKF and DKF alike (docs/design.md: scenarios); the paper's
  # value is one override away: imdrive-sim ... --estimator-set q_flux=0.002
  overrides: {q_flux: 2.0e-2}
windows:
  crossing: [7.0, 9.0]
  negative_regenerating: [10.0, 13.0]
