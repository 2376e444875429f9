name: paper-low-speed
description: 3 rad/s step at 1 s, -3 rad/s step at 15 s back to zero, no load (paper Figs. 9-12)
duration_s: 17.0
speed_reference: [[0.0, 0.0], [1.0, 0.0], [1.0, 3.0], [15.0, 3.0], [15.0, 0.0], [17.0, 0.0]]
load: {steps: [], mode: brake}
estimator:
  # Simulation tuning: Q = diag{2e-2 x4}. With the paper's q_flux = 2e-3 the detuned 70 rad/s
  # step loses the loop in this simulator, RDKF and DKF alike (docs/design.md: scenarios); the paper's
  # value is one override away: imdrive-sim ... --estimator-set q_flux=0.002
  overrides: {q_flux: 2.0e-2}
windows:
  low_speed: [3.0, 14.5]
paper:
  rdkf: mean error about zero; better dynamics, slightly more noise than the DKF
  dkf: mean error about zero
