"""
The estimator's parameter files: ROS parameter names <-> ``EstimatorConfig`` fields.

One table (``param_specs.ESTIMATOR``) serves ``estimator_node`` (declared parameters, live
``ros2 param set``), ``imdrive-replay --params`` and ``imdrive-identify --out`` (the parameter
YAML both load), so a file written by one is read the same way by the others.
"""

from __future__ import annotations

from .estimation.estimator_config import EstimatorConfig
from .param_specs import apply_values, ESTIMATOR, live, names, structural
from .params import MotorParams

__all__ = ['LIVE_NAMES', 'MOTOR_PARAMETERS', 'STRUCTURAL_NAMES', 'config_from_values',
           'motor_values']


def config_from_values(base: EstimatorConfig, values: dict) -> EstimatorConfig:
    """Return the core configuration of the values (``ValueError`` names the field)."""
    return apply_values(base, ESTIMATOR, values)


LIVE_NAMES = names(live(ESTIMATOR))
# read-only node parameters (set at start only): a parameter file may carry them
STRUCTURAL_NAMES = names(structural(ESTIMATOR))
# MotorParams field -> node parameter, for the motor rows (R_s, R_r, L_s, L_r, L_m)
MOTOR_PARAMETERS = {s.field[len('motor.'):]: s.name for s in ESTIMATOR
                    if s.field and s.field.startswith('motor.')}


def motor_values(motor: MotorParams) -> dict[str, float]:
    """Return the node parameters of a motor's nominal T-model values."""
    return {name: float(getattr(motor, field)) for field, name in MOTOR_PARAMETERS.items()}
