"""
The README's open-loop table: every estimator on the V/f plant run of the estimator tests.

12 V DC pre-flux 0.5 s, V/f ramp to 40 Hz in 1.5 s, 3 N m at 2.5 s, current noise 0.02 A,
12-bit ADC, seed 0; speed error (estimated - true, mechanical rad/s) for t >= 1.5 s.
Run: ``.venv/bin/python bench/openloop_table.py``.
"""

from imdrive_sensorless.core.drive.load import LoadProfile
from imdrive_sensorless.core.drive.openloop import vf_run, VfProfile
from imdrive_sensorless.core.drive.plant import PlantConfig
from imdrive_sensorless.core.drive.sensors import CurrentSensorConfig
from imdrive_sensorless.core.estimation.estimator_config import EstimatorConfig
from imdrive_sensorless.core.estimation.factory import make_estimator
import numpy as np

ROWS = [
    ('DKF + TLS', {'kind': 'dkf'}),
    ('DKF + RLS', {'kind': 'dkf', 'speed_law': 'rls'}),
    ('RDKF + TLS', {'kind': 'rdkf'}),
    ('RDKF + RLS', {'kind': 'rdkf', 'speed_law': 'rls'}),
    ('RDKF + TLS, data uncertainty of eq. (32), lambda = 1.5 lambda_l',
     {'kind': 'rdkf', 'data_uncertainty': True, 'lambda_factor': 1.5}),
    ('EKF', {'kind': 'ekf'}),
    ('MRAS', {'kind': 'mras'}),
    ('reduced-order observer', {'kind': 'rfo'}),
]


def main() -> None:
    """Print the table."""
    cfg = PlantConfig(sensors=CurrentSensorConfig(noise_std_a=0.02, adc_bits=12),
                      load=LoadProfile(steps=((2.5, 3.0),)))
    d = vf_run(cfg, VfProfile(), np.random.default_rng(0))
    m = d.t_s >= 1.5
    print('| estimator | RMS (rad/s) | max (rad/s) | mean (rad/s) |')
    print('|---|---|---|---|')
    for label, kw in ROWS:
        s = make_estimator(EstimatorConfig(**kw)).run(d.u_s_ab, d.i_s_ab_meas, i0=0j)
        e = s.w_mech[m] - d.w_mech[m]
        print(f'| {label} | {np.sqrt(np.mean(e ** 2)):.2f} | {np.max(np.abs(e)):.1f} | '
              f'{np.mean(e):+.2f} |')


if __name__ == '__main__':
    main()
