# The EKF tuned by imdrive-tune (docs/findings.md): imdrive-tune ekf --trials 200 --out tune_ekf
# 200 trials of 20 training runs in 438.5 s here. Cost (the mean speed-error rms
# after the pre-flux, an unstable run counting 20 rad/s): training 10.683 -> 2.618
# rad/s; held out (15 runs) 13.874 -> 1.000 rad/s, unstable 10 -> 0.
kind: ekf
overrides:
  ekf_q_current: 0.0022438980399117087
  ekf_q_flux: 4.436198690578159e-05
  ekf_q_speed: 4.9454653149229495
  ekf_r: 0.4087138853377256
  ekf_p0_speed: 9.8482887536583
made_by: imdrive-tune ekf --trials 200 --out tune_ekf
budget: 200 trials of 20 runs
training_cost_rad_s: 2.618
held_out_cost_rad_s: 1.0
