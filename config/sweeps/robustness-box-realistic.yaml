# The robustness box on a real inverter (docs/findings.md, "Robustness over a random box"): the
# plant's inverter a 1 kW IGBT one (2 us dead time, 1.5 V device drop: core.drive.inverter.
# REALISTIC_1KW), the estimator's dead-time compensation off by a uniform -20 .. +20 % per draw.
# 2 scenarios x 4 estimators x 1250 draws = 10 000 runs.
#   imdrive-sweep robustness-box-realistic --out sweep_realistic
#   imdrive-sweep report sweep_realistic --x plant.R_s --y compensation.error
name: robustness-box-realistic
description: >
  The candidates for the estimator node's default (the RDKF with and without its R_s law, the
  tuned RDKF + R_s, the tuned observer + R_s) at 150 rad/s with 5 N m and at 3 rad/s with 4 N m
  over the plant deviations R_s +-20 %, R_r +-30 %, L_m +-10 % (uniform), on a 1 kW IGBT
  inverter whose compensation errs by -20 .. +20 % (uniform), one noise seed per draw.
scenarios: [corner-high-speed-load, corner-low-speed-load]
estimators:
  rdkf: rdkf
  rdkf+rs: rdkf+rs
  rdkf+rs-tuned: rdkf+rs-tuned
  rfo+rs-tuned: rfo+rs-tuned
parameters:
  plant.R_s: {uniform: [-0.2, 0.2]}
  plant.R_r: {uniform: [-0.3, 0.3]}
  plant.L_m: {uniform: [-0.1, 0.1]}
  inverter.dead_time_s: [2.0e-6]
  inverter.device_drop_v: [1.5]
  compensation.error: {uniform: [-0.2, 0.2]}
draws: 1250
draw_seed: 0
seeds: [0]
batch_size: 64
