# ekf tuned by imdrive-tune (docs/findings.md): imdrive-tune ekf --trials 200 --out tune_ekf
# 200 trials of 20 training runs in 98.3 s.
# Cost (the mean speed-error rms after the pre-flux, an unstable run counting 20 rad/s):
# training 11.689 -> 3.025 rad/s (unstable 11 -> 2); held out (16 runs) 15.277 -> 1.986 rad/s (unstable 12 -> 1).
kind: ekf
overrides:
  ekf_q_current: 0.0031874028831032717
  ekf_q_flux: 3.972785729643651e-06
  ekf_q_speed: 1.3298445446529588
  ekf_r: 0.04735652441768227
  ekf_p0_speed: 380.42461505039756
made_by: imdrive-tune ekf --trials 200 --out tune_ekf
budget: 200 trials of 20 runs
training_cost_rad_s: 3.025166690701524
held_out_cost_rad_s: 1.9857062253290874
