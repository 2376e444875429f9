name: corner-low-speed-load
description: 3 rad/s with a 4 N m brake; the plant is set to a corner of the mismatch cube by imdrive-robustness
duration_s: 8.0
speed_reference: [[0.0, 0.0], [1.0, 0.0], [1.0, 3.0], [8.0, 3.0]]
load: {steps: [[2.0, 4.0]], mode: brake}
estimator:
  overrides: {q_flux: 2.0e-2}          # the simulation tuning of the paper scenarios
windows:
  low_speed_load: [4.0, 8.0]
