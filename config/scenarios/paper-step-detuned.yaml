name: paper-step-detuned
description: 70 rad/s step at 0.5 s, estimator designed on R_s, R_r +30 % and L_m -20 % (paper Figs. 15-16)
duration_s: 4.0
speed_reference: [[0.0, 0.0], [0.5, 0.0], [0.5, 70.0], [4.0, 70.0]]
load: {steps: [], mode: brake}
estimator:
  # Simulation tuning: Q = diag{2e-2 x4}. With the paper's q_flux = 2e-3 the detuned 70 rad/s
  # step loses the loop in this simulator, RDKF and DKF alike (docs/design.md: scenarios); the paper's
  # value is one override away: imdrive-sim ... --set q_flux=0.002. The design motor: R_s, R_r
  # +30 %, L_m -20 % (leakage inductances held).
  overrides: {q_flux: 2.0e-2, R_s: +30%, R_r: +30%, L_m: -20%}
windows:
  transient: [0.5, 1.5]
  steady: [2.0, 4.0]
paper:
  rdkf: better than the DKF, particularly during the transient
  dkf: worse during the transient
