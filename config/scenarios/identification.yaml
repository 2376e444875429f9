name: identification
description: >-
  Excitation for offline identification (imdrive-identify): flux build-up from rest, speed steps
  both ways through zero and a load step, with realistic current-sensor noise (20 mA, 12-bit ADC)
  and the 1024 ppr encoder
duration_s: 2.5
speed_reference: [[0.0, 0.0], [0.4, 0.0], [0.4, 60.0], [0.9, 60.0], [0.9, 120.0], [1.4, 120.0],
                  [1.4, -60.0], [2.0, -60.0], [2.0, 30.0], [2.5, 30.0]]
load: {steps: [[1.1, 3.0], [1.7, 0.0]], mode: brake}
plant:
  sensors: {noise_std_a: 0.02, adc_bits: 12}
estimator:
  overrides: {q_flux: 2.0e-2}
windows:
  excitation: [0.0, 2.5]
