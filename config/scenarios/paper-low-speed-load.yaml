name: paper-low-speed-load
description: 3 rad/s with a 4 N m powder-brake load from 2 s to 13 s (paper Figs. 13-14)
duration_s: 17.0
speed_reference: [[0.0, 0.0], [1.0, 0.0], [1.0, 3.0], [15.0, 3.0], [15.0, 0.0], [17.0, 0.0]]
load: {steps: [[2.0, 4.0], [13.0, 0.0]], mode: brake}
estimator:
  # Simulation tuning: Q = diag{2e-2 x4}. With the paper's q_flux = 2e-3 the detuned 70 rad/s
  # step loses the loop in this simulator, RDKF and DKF alike (docs/design.md: scenarios); the paper's
  # value is one override away: imdrive-sim ... --estimator-set q_flux=0.002
  overrides: {q_flux: 2.0e-2}
windows:
  low_speed_load: [4.0, 12.5]
paper:
  rdkf: error in [-2, 2] rad/s, mean about -1
  dkf: worse than the RDKF under load (no figure given in the text)
