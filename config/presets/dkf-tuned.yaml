# dkf tuned by imdrive-tune (docs/findings.md): imdrive-tune dkf --trials 200 --out tune_dkf
# 200 trials of 20 training runs in 68.3 s.
# Cost (the mean speed-error rms after the pre-flux, an unstable run counting 20 rad/s):
# training 2.567 -> 2.522 rad/s (unstable 2 -> 2); held out (16 runs) 4.234 -> 4.154 rad/s (unstable 3 -> 3).
kind: dkf
overrides:
  q_current: 0.00034922130545235805
  q_flux: 0.0005822313893897639
  p0: 7.654183511921855
  tls_mu: 0.0499624208123975
  tls_scale_rad_s: 2488.450322236972
made_by: imdrive-tune dkf --trials 200 --out tune_dkf
budget: 200 trials of 20 runs
training_cost_rad_s: 2.5220666901943654
held_out_cost_rad_s: 4.153579147825575
