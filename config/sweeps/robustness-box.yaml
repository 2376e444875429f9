# The robustness study's two operating points over a random box of plant deviations
# (docs/findings.md, "Robustness over a random box"): 2 scenarios x 8 estimators x 1250 draws
# = 20 000 runs.   imdrive-sweep robustness-box --out sweep_out
#                  imdrive-sweep report sweep_out --x plant.R_s --y plant.R_r
name: robustness-box
description: >
  Where each kind (the RDKF variants, the DKF, the tuned EKF, the MRAS, the observer) holds at
  150 rad/s with 5 N m and at 3 rad/s with 4 N m,
  over the plant deviations R_s +-20 %, R_r +-30 %, L_m +-10 % (uniform, the mismatch cube of
  imdrive-robustness), one noise seed per draw.
scenarios: [corner-high-speed-load, corner-low-speed-load]
estimators:
  rdkf: rdkf
  rdkf-paper-data: {kind: rdkf, overrides: {data_uncertainty: true, lambda_factor: 1.5}}
  rdkf+rs: rdkf+rs
  dkf: dkf
  ekf-tuned: ekf-tuned
  mras: mras
  rfo: rfo
  rfo+rs-tuned: rfo+rs-tuned
parameters:
  plant.R_s: {uniform: [-0.2, 0.2]}
  plant.R_r: {uniform: [-0.3, 0.3]}
  plant.L_m: {uniform: [-0.1, 0.1]}
draws: 1250
draw_seed: 0
seeds: [0]
batch_size: 64
