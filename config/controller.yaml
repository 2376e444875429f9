# Parameters of the controller node.
/**/controller:                       # any namespace (-r __ns:=/drive1)
  ros__parameters:
    scenario: paper-step-detuned      # read-only: speed profile, overrides, nominal motor
    feedback: sensorless              # read-only: sensorless | sensored
    sample_period_s: 8.333333333333333e-05
    current_limit_a: 10.0
    speed_bandwidth_hz: 10.0
