name: hot-rotor-load
description: >-
  70 rad/s with a 4 N m load from 1.2 s on the hot-rotor plant (R_r +40 %): an estimator on the
  nominal motor misses the slip; replay it with the parameters identified from
  identification-hot-rotor
duration_s: 2.5
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.5, 70.0], [2.5, 70.0]]
load: {steps: [[1.2, 4.0]], mode: brake}
plant:
  overrides: {R_r: +40%}
  sensors: {noise_std_a: 0.02, adc_bits: 12}
estimator:
  overrides: {q_flux: 2.0e-2}
windows:
  loaded: [1.5, 2.5]
