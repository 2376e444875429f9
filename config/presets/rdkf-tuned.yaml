# rdkf tuned by imdrive-tune (docs/findings.md): imdrive-tune rdkf --trials 200 --out tune_rdkf
# 200 trials of 20 training runs in 82.1 s.
# Cost (the mean speed-error rms after the pre-flux, an unstable run counting 20 rad/s):
# training 2.605 -> 2.573 rad/s (unstable 2 -> 2); held out (16 runs) 3.027 -> 2.993 rad/s (unstable 2 -> 2).
kind: rdkf
overrides:
  q_current: 0.0009077542705759562
  q_flux: 0.0009653081711868379
  p0: 212.9193801261541
  tls_mu: 0.059137648463167124
  tls_scale_rad_s: 481.3358549843674
made_by: imdrive-tune rdkf --trials 200 --out tune_rdkf
budget: 200 trials of 20 runs
training_cost_rad_s: 2.573185184286926
held_out_cost_rad_s: 2.992546132695071
