name: paper-load
description: The trapezoid with a 5 N m powder-brake load from 2 s to 13 s (paper Figs. 7-8)
duration_s: 15.0
speed_reference: [[0.0, 0.0], [0.5, 0.0], [2.5, 150.0], [6.0, 150.0], [9.0, -150.0],
                  [12.0, -150.0], [13.5, 0.0], [15.0, 0.0]]
load: {steps: [[2.0, 5.0], [13.0, 0.0]], mode: brake}
estimator:
  # Simulation tuning: Q = diag{2e-2 x4}. With the paper's q_flux = 2e-3 the detuned 70 rad/s
  # step loses the loop in this simulator, RDKF and DKF alike (docs/design.md: scenarios); the paper's
  # value is one override away: imdrive-sim ... --estimator-set q_flux=0.002
  overrides: {q_flux: 2.0e-2}
windows:
  high_speed_load: [3.5, 5.5]
  negative_speed_load: [9.5, 11.5]
paper:
  rdkf: error (measured - estimated) in [-2.5, 0] rad/s, mean about -1
  dkf: error in [-5, -3] rad/s, mean about -4
