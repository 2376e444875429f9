"""
The estimator's tunable parameters: ROS parameter names <-> ``EstimatorConfig`` fields.

One table serves ``estimator_node`` (declared parameters, live ``ros2 param set``),
``imdrive-replay --params`` and ``imdrive-identify --out`` (the parameter YAML both load), so a
file written by one is read the same way by the others.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from .estimator_config import EstimatorConfig
from .params import MotorParams

__all__ = ['LIVE', 'LIVE_NAMES', 'MOTOR_PARAMETERS', 'STRUCTURAL_NAMES', 'live_default',
           'config_from_values', 'motor_values']

# (parameter, EstimatorConfig field or motor field, description, lo, hi)
LIVE = [
    ('q_current', 'q_current', 'Q entry of the current equations (flux^2 units)', 1e-9, 1e3),
    ('q_flux', 'q_flux', 'Q entry of the flux equations (Wb^2)', 1e-9, 1e3),
    ('r_current_a2', 'r', 'R, measurement noise variance assumed (A^2)', 1e-9, 1e3),
    ('p0', 'p0', 'Initial covariance P0 = p0 I4', 1e-9, 1e6),
    ('uncertainty_stator_resistance', 'uncertainty.R_s', 'Design box: R_s +- fraction', 0.0,
     0.95),
    ('uncertainty_rotor_resistance', 'uncertainty.R_r', 'Design box: R_r +- fraction', 0.0,
     0.95),
    ('uncertainty_mutual_inductance', 'uncertainty.L_m', 'Design box: L_m +- fraction', 0.0,
     0.95),
    ('lambda_factor', 'lambda_factor', 'RDKF lambda = this x lambda_l, eq. (36) (-)', 1.01,
     100.0),
    ('data_uncertainty', 'data_uncertainty', 'RDKF: model uncertainty also on the data, '
     'db = dF x^ as eq. (32) (biased toward zero rotor current)', None, None),
    ('rs_adaptation', 'rs_adaptation', 'Online stator-resistance adaptation (rdkf/dkf)', None,
     None),
    ('rs_adaptation_time_s', 'rs_adaptation_time_s', 'R_s adaptation time constant (s)', 0.01,
     60.0),
    ('tls_mu', 'tls_mu', 'TLS EXIN normalised step per sample (-)', 1e-6, 0.99),
    ('rls_forgetting', 'rls_forgetting', 'RLS forgetting factor tau (-)', 0.5, 1.0),
    ('psi_min_wb', 'psi_min_wb', 'Speed adaptation frozen below this flux (Wb)', 1e-4, 2.0),
    ('adapt_after_s', 'adapt_after_s', 'Speed adaptation frozen this long after a reset (s)',
     0.0, 60.0),
    ('i_max_a', 'i_max_a', 'Current vector beyond this is rejected as absurd (A)', 0.1, 1e4),
    ('auto_reset', 'auto_reset', 'Reset automatically on divergence', None, None),
    ('stator_resistance_ohm', 'motor.R_s', 'Nominal R_s (ohm)', 1e-4, 1e3),
    ('rotor_resistance_ohm', 'motor.R_r', 'Nominal R_r (ohm)', 1e-4, 1e3),
    ('stator_inductance_h', 'motor.L_s', 'Nominal L_s (H)', 1e-6, 10.0),
    ('rotor_inductance_h', 'motor.L_r', 'Nominal L_r (H)', 1e-6, 10.0),
    ('mutual_inductance_h', 'motor.L_m', 'Nominal L_m (H)', 1e-6, 10.0),
]


def live_default(cfg: EstimatorConfig, path: str) -> Any:
    """Return the value of the config field ``path`` (``motor.R_s``, ``tls_mu``)."""
    obj = cfg
    for part in path.split('.'):
        obj = getattr(obj, part)
    return obj


def config_from_values(base: EstimatorConfig, values: dict) -> EstimatorConfig:
    """Return the core configuration of the values (``ValueError`` names the field)."""
    top, motor, box = {}, {}, {}
    for name, path, *_ in LIVE:
        if name not in values:
            continue
        if path.startswith('motor.'):
            motor[path[6:]] = values[name]
        elif path.startswith('uncertainty.'):
            box[path[12:]] = values[name]
        else:
            top[path] = values[name]
    m = base.motor.replace(**motor) if motor else base.motor
    u = dataclasses.replace(base.uncertainty, **box) if box else base.uncertainty
    return base.replace(motor=m, uncertainty=u, **top)


LIVE_NAMES = frozenset(name for name, *_ in LIVE)
# read-only node parameters (set at start only): a parameter file may carry them
STRUCTURAL_NAMES = frozenset({'kind', 'speed_law', 'scenario', 'sample_period_s', 'flying_start',
                              'flying_start_window', 'flying_start_speed_max',
                              'flying_start_speed_step'})
# MotorParams field -> node parameter, for the motor rows of LIVE (R_s, R_r, L_s, L_r, L_m)
MOTOR_PARAMETERS = {path[len('motor.'):]: name for name, path, *_ in LIVE
                    if path.startswith('motor.')}


def motor_values(motor: MotorParams) -> dict[str, float]:
    """Return the node parameters of a motor's nominal T-model values."""
    return {name: float(getattr(motor, field)) for field, name in MOTOR_PARAMETERS.items()}
