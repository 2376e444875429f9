name: rs-adaptation-region
description: >-
  The operating point of the R_s adaptation's stable-region map (config/sweeps/rs-adaptation-region.yaml):
  the speed ramps to its value at 1.5 s, an active load steps in at 2.5 s (scaled by the sweep:
  of the speed's sign it brakes, against it it drives the machine, regenerating)
duration_s: 8.0
speed_reference: [[0.0, 0.0], [0.5, 0.0], [1.5, 3.0], [8.0, 3.0]]
load: {steps: [[2.5, 1.0]], mode: constant}
estimator:
  overrides: {q_flux: 2.0e-2}          # the simulation tuning of the paper scenarios
windows:
  steady: [5.0, 8.0]
