# The estimator node's default (core.param_specs.DEFAULT_ESTIMATOR): the paper's RDKF + TLS with
# the online R_s law, chosen by measurement on a 1 kW IGBT inverter (docs/findings.md, "Low speed
# on a real motor"). The paper's filter alone is kind:=rdkf.
kind: rdkf
overrides:
  rs_adaptation: true
  # the TLS's speed scaling: at 300 el. rad/s (kind rdkf) the TLS assumes as much noise in the
  # regressor as in the flux increment and over-corrects, 0.19 rad/s of speed error at 150 rad/s
  # under load on the nominal plant; at 3000 it is nearly the normalised LS on the filter's
  # smooth flux (docs/findings.md, "The slip bound and the filter's own bias")
  tls_scale_rad_s: 3000.0
