# Where the R_s laws hold (issue 30, item 1): the stable region over speed, torque and the plant's
# R_s error, measured. 4 estimators x 6 speeds x 5 loads x 3 R_s = 360 runs of 8 s.
#   imdrive-sweep rs-adaptation-region --out rs_region
#   imdrive-sweep report rs_region --x speed.max_rad_s --y load.max_n_m
name: rs-adaptation-region
description: >
  The RDKF with and without its R_s law, the tuned RDKF with its R_s law up to 60 rad/s and the
  tuned observer with its R_s law, at +-1.5, 3 and 6 rad/s under active loads of -5 .. 5 N m
  (motoring where the load's sign is the speed's, regenerating where it is not), the plant's
  R_s -20 %, 0 and +20 % against the design.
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
seeds: [0]
batch_size: 45
