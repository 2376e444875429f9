# Where the R_s laws hold on a 1 kW IGBT inverter (REALISTIC_1KW), its compensation 20 % low and
# 20 % high (issue 30): the stable region over speed, torque, the plant's R_s error and the
# compensation error, measured. 4 estimators x 6 speeds x 5 loads x 3 R_s x 2 compensation
# errors = 720 runs of 8 s.
#   imdrive-sweep rs-adaptation-region-realistic --out rs_region_realistic
#   imdrive-sweep report rs_region_realistic --x speed.max_rad_s --y load.max_n_m
name: rs-adaptation-region-realistic
description: >
  The RDKF with and without its R_s law, the tuned RDKF with its R_s law up to 60 rad/s and the
  tuned observer with its R_s law, at +-1.5, 3 and 6 rad/s under active loads of -5 .. 5 N m
  (motoring where the load's sign is the speed's, regenerating where it is not), the plant's
  R_s -20 %, 0 and +20 % against the design, on a 1 kW IGBT inverter whose dead-time
  compensation errs by -20 % or +20 %.
scenarios: [rs-adaptation-region]
estimators:
  rdkf: rdkf
  rdkf+rs: rdkf+rs
  rdkf+rs-tuned-60: rdkf+rs-tuned-60
  rfo+rs-tuned: rfo+rs-tuned
parameters:
  speed.max_rad_s: [-6.0, -3.0, -1.5, 1.5, 3.0, 6.0]
  load.max_n_m: [-5.0, -2.5, 0.0, 2.5, 5.0]
  plant.R_s: [-0.2, 0.0, 0.2]
  inverter.dead_time_s: [2.0e-6]
  inverter.device_drop_v: [1.5]
  compensation.error: [-0.2, 0.2]
seeds: [0]
batch_size: 45
