# Parameters of the estimator node. Values left out take the scenario's estimator design (or the
# paper's defaults without a scenario).
/**/estimator:                        # any namespace (-r __ns:=/drive1)
  ros__parameters:
    kind: rdkf+rs                     # read-only: rdkf | dkf | ekf | mras | rfo, or a preset (config/presets/)
    speed_law: tls                    # read-only: tls | rls
    scenario: paper-step-detuned      # read-only
    sample_period_s: 8.333333333333333e-05
    # a value set here replaces the kind's or preset's own (estimator:=rdkf+rs-tuned would lose
    # its tuned Q and TLS step to a q_flux or tls_mu here), so the tuning is left to the
    # scenario and the preset; for example (the scenario's and the defaults' values):
    #   q_flux: 0.02
    #   lambda_factor: 3.0            # RDKF: lambda = 3 lambda_l (the paper: 1.5)
    #   data_uncertainty: false       # RDKF: exact data, N_b = 0 (the paper's eq. (32): true)
    #   tls_mu: 0.05
