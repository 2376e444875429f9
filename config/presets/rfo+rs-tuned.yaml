# rfo tuned by imdrive-tune (docs/findings.md): imdrive-tune rfo --rs-adaptation --trials 200 --out tune_rfo_rs
# 200 trials of 20 training runs in 51.6 s.
# Cost (the mean speed-error rms after the pre-flux, an unstable run counting 20 rad/s):
# training 0.819 -> 0.806 rad/s (unstable 0 -> 0); held out (16 runs) 1.755 -> 1.681 rad/s (unstable 1 -> 1).
kind: rfo
overrides:
  rs_adaptation: true
  rfo_zeta: 0.17716281538214632
  rfo_speed_bandwidth_hz: 45.90520268004124
  rs_adaptation_time_s: 0.5507776844013451
made_by: imdrive-tune rfo --rs-adaptation --trials 200 --out tune_rfo_rs
budget: 200 trials of 20 runs
training_cost_rad_s: 0.8062888885688878
held_out_cost_rad_s: 1.6806329475515183
