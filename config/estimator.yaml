# Parameters of the estimator node. Values left out take the scenario's estimator design (or the
# paper's defaults without a scenario).
estimator:
  ros__parameters:
    kind: rdkf                        # read-only: rdkf | dkf | ekf | mras
    speed_law: tls                    # read-only: tls | rls
    scenario: paper-step-detuned      # read-only
    sample_period_s: 8.333333333333333e-05
    q_flux: 0.02
    tls_mu: 0.05
