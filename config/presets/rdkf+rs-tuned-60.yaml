# rdkf+rs-tuned (imdrive-tune's values) with its R_s law adapting up to 60 rad/s instead of 20 (docs/findings.md)
kind: rdkf
overrides:
  rs_adaptation: true
  q_current: 0.00016227679635251222
  q_flux: 0.0001873363308250633
  p0: 25.126325562936483
  tls_mu: 0.1067511050460771
  tls_scale_rad_s: 151.68465765051812
  rs_adaptation_time_s: 1.0855474060603971
  rs_adaptation_speed_max_rad_s: 60.0
