name: paper-trapezoid
description: Trapezoid to +150 rad/s and reversal to -150 rad/s, no load (paper Figs. 3-6)
duration_s: 15.0
# fluxed at zero reference from t = 0, started at 0.5 s (paper Section VII)
speed_reference: [[0.0, 0.0], [0.5, 0.0], [2.5, 150.0], [6.0, 150.0], [9.0, -150.0],
                  [12.0, -150.0], [13.5, 0.0], [15.0, 0.0]]
load: {steps: [], mode: brake}
estimator:
  # Simulation tuning: Q = diag{2e-2 x4}. With the paper's q_flux = 2e-3 the detuned 70 rad/s
  # step loses the loop in this simulator, RDKF and DKF alike (docs/design.md: scenarios); the paper's
  # value is one override away: imdrive-sim ... --estimator-set q_flux=0.002
  overrides: {q_flux: 2.0e-2}
windows:
  high_speed: [3.5, 5.5]
  reversal: [6.0, 9.0]
  negative_speed: [9.5, 11.5]
paper:
  rdkf: max |error| < 1 rad/s, mean 0 (spikes from the encoder resolution)
  dkf: max |error| < 1 rad/s, mean 0
