name: identification-hot-rotor
description: >-
  The identification excitation on a plant whose rotor resistance is 40 % above nominal (a hot
  rotor): imdrive-identify should find the plant's R_r, not the nominal one
duration_s: 2.5
speed_reference: [[0.0, 0.0], [0.4, 0.0], [0.4, 60.0], [0.9, 60.0], [0.9, 120.0], [1.4, 120.0],
                  [1.4, -60.0], [2.0, -60.0], [2.0, 30.0], [2.5, 30.0]]
load: {steps: [[1.1, 3.0], [1.7, 0.0]], mode: brake}
plant:
  overrides: {R_r: +40%}
  sensors: {noise_std_a: 0.02, adc_bits: 12}
estimator:
  overrides: {q_flux: 2.0e-2}
windows:
  excitation: [0.0, 2.5]
