name: field-weakening-2x
description: Ramp to twice base speed (300 rad/s) under 50 % rated load (2.5 N m brake) and back, field weakening on
duration_s: 9.0
# base speed: the inverter's 187.6 V (V_dc / sqrt(3)) is the rated 230 V at 50 Hz, ~150 rad/s
# at rated flux; above it the cascade lowers the flux reference (controller.field_weakening)
speed_reference: [[0.0, 0.0], [0.5, 0.0], [3.5, 300.0], [5.0, 300.0], [8.0, 0.0], [9.0, 0.0]]
load: {steps: [[0.5, 2.5]], mode: brake}
controller: {field_weakening: true}
estimator:
  overrides: {q_flux: 2.0e-2}
windows:
  ramp_up: [1.5, 3.5]
  high_speed: [3.8, 5.0]
  ramp_down: [5.0, 8.0]
