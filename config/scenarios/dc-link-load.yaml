name: dc-link-load
description: The loaded trapezoid (paper-load) on a finite DC link, a six-pulse diode bridge from the 230 V grid
duration_s: 15.0
speed_reference: [[0.0, 0.0], [0.5, 0.0], [2.5, 150.0], [6.0, 150.0], [9.0, -150.0],
                  [12.0, -150.0], [13.5, 0.0], [15.0, 0.0]]
load: {steps: [[2.0, 5.0], [13.0, 0.0]], mode: brake}
plant:
  # 235 uF behind a 2 mH choke (motulator's diode-bridge example) and 0.5 ohm, the bus measured
  # with 0.5 V of noise: the bus sags under load, rises while the machine brakes (a chopper
  # above 390 V) and carries the bridge's 300 Hz ripple. The controller limits its command to
  # the measured bus, the estimator's dead-time compensation scales with it
  # (core/drive/dc_link.py)
  inverter: {dead_time_s: 2.0e-6, device_drop_v: 1.5}
  dc_link: {supply: diode_bridge, capacitance_f: 235.0e-6, inductance_h: 2.0e-3,
            resistance_ohm: 0.5, grid_voltage_v: 230.0, grid_frequency_hz: 50.0,
            noise_std_v: 0.5}
# the sagging bus puts the cascade on its voltage limit at 150 rad/s under load: the current
# loops' anti-windup keeps their integrators from winding up there (core/control/controller.py)
controller: {current_anti_windup: true}
estimator:
  overrides: {q_flux: 2.0e-2}
windows:
  high_speed_load: [3.5, 5.5]
  negative_speed_load: [9.5, 11.5]
