# rdkf tuned by imdrive-tune (docs/findings.md): imdrive-tune rdkf --rs-adaptation --trials 200 --out tune_rdkf_rs
# 200 trials of 20 training runs in 56.8 s.
# Cost (the mean speed-error rms after the pre-flux, an unstable run counting 20 rad/s):
# training 0.699 -> 0.649 rad/s (unstable 0 -> 0); held out (16 runs) 5.342 -> 4.189 rad/s (unstable 4 -> 3).
kind: rdkf
overrides:
  rs_adaptation: true
  q_current: 0.00016227679635251222
  q_flux: 0.0001873363308250633
  p0: 25.126325562936483
  tls_mu: 0.1067511050460771
  tls_scale_rad_s: 151.68465765051812
  rs_adaptation_time_s: 1.0855474060603971
made_by: imdrive-tune rdkf --rs-adaptation --trials 200 --out tune_rdkf_rs
budget: 200 trials of 20 runs
training_cost_rad_s: 0.6489415690720571
held_out_cost_rad_s: 4.188843925901632
