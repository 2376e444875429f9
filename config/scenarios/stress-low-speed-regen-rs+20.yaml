name: stress-low-speed-regen-rs+20
description: Low-speed regenerating mode, 3 rad/s with a 5 N m driving load from 2.5 s; the plant's R_s +20 % against the design
duration_s: 10.0
speed_reference: [[0.0, 0.0], [0.5, 0.0], [1.5, 3.0], [10.0, 3.0]]
plant:
  overrides: {R_s: +20%}
load: {steps: [[2.5, -5.0]], mode: constant}
estimator:
  # Simulation tuning: Q = diag{2e-2 x4}. With the paper's q_flux = 2e-3 the detuned 70 rad/s
  # step loses the loop in this simulator, RDKF and DKF alike (docs/design.md: scenarios); the paper's
  # value is one override away: imdrive-sim ... --estimator-set q_flux=0.002
  overrides: {q_flux: 2.0e-2}
windows:
  regenerating: [4.0, 10.0]
