# The estimator node's default (core.param_specs.DEFAULT_ESTIMATOR): the paper's RDKF + TLS with
# the online R_s law, chosen by measurement on a 1 kW IGBT inverter (docs/findings.md, "Low speed
# on a real motor"). The paper's filter alone is kind:=rdkf.
kind: rdkf
overrides:
  rs_adaptation: true
