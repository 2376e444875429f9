name: corner-high-speed-load
description: 150 rad/s with a 5 N m brake; the plant is set to a corner of the mismatch cube by imdrive-robustness
duration_s: 6.0
speed_reference: [[0.0, 0.0], [0.5, 0.0], [2.0, 150.0], [6.0, 150.0]]
load: {steps: [[2.5, 5.0]], mode: brake}
estimator:
  overrides: {q_flux: 2.0e-2}          # the simulation tuning of the paper scenarios
windows:
  high_speed_load: [3.5, 6.0]
