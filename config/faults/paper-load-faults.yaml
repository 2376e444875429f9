# Every fault kind of imdrive-sim --faults over the paper-load scenario (15 s, 150 and -150
# rad/s with a 5 N m brake): imdrive-sim --scenario paper-load --faults config/faults/paper-load-faults.yaml
# One second or more between faults, so that each has its own window in the report.
faults:
  # a single sample stamped far in the future (issue 15, case 1), and speed references that
  # break the parameter's rules (case 2)
  - {kind: forge, topic: currents, at_s: 3.0, offset: 24000000000}
  - {kind: reference, at_s: 3.0, value: .nan}
  - {kind: reference, at_s: 3.0, value: 1.0e+9}
  # 200 NaN current + voltage pairs (case 4)
  - {kind: nan, topic: currents, at_s: 4.0, samples: 200}
  - {kind: nan, topic: voltage, at_s: 4.0, samples: 200}
  # 2000 NaN commands from a rogue publisher (case 3)
  - {kind: command, at_s: 5.0, value: .nan, samples: 2000}
  # lost samples: the plant waits for a command that never comes, turns the inverter off
  - {kind: drop, topic: currents, at_s: 7.0, samples: 3}
  # duplicated currents and delayed speed estimates
  - {kind: duplicate, topic: currents, at_s: 8.0, samples: 100}
  - {kind: delay, topic: speed, at_s: 8.0, samples: 50, delay_s: 0.002}
  # the estimator process killed at -150 rad/s under load and started again 2 s later
  - {kind: restart, node: estimator, at_s: 9.5, down_s: 2.0}
  # an over-current trip, reset by the operator half a second later (case 6)
  - {kind: trip, at_s: 11.0, reset_after_s: 0.5}
  # corrupted stamps: three applied-voltage samples stamped 500 samples in the past
  - {kind: stamp, topic: voltage, at_s: 13.8, offset: -500, samples: 3}
