"""
The simulated drive: motor + inverter + sensors + encoder + load, stepped at the control rate.

Sample timing (the DSP convention every block of this package follows): at sample ``k`` the
plant is measured (currents, encoder); the controller computes ``u_k``; the inverter applies it
over ``[k T_s, (k+1) T_s)`` (or ``u_{k-1}`` with the one-sample delay); the plant is measured
again at ``k+1``. ``DrivePlant.step(u_k)`` does the last two and returns the sample ``k+1``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import math
from typing import Any, Mapping

import numpy as np

from .inverter import Inverter, InverterConfig
from .load import LoadProfile
from .motor import InductionMotor, MotorState, Saturation, ThermalDrift
from .sensors import (CurrentSensorConfig, CurrentSensors, Encoder, EncoderConfig,
                      phase_currents_to_ab)
from ..params import CONTROL_PERIOD_S, MotorParams, SUBSTITUTE_750W
from ..validation import dataclass_from, require_positive

__all__ = ['PlantConfig', 'PlantSample', 'DrivePlant']


@dataclass(frozen=True)
class PlantConfig:
    """Everything that defines a simulated drive (the truth the estimators are judged on)."""

    motor: MotorParams = SUBSTITUTE_750W
    T_s: float = CONTROL_PERIOD_S
    inverter: InverterConfig = field(default_factory=InverterConfig)
    sensors: CurrentSensorConfig = field(default_factory=CurrentSensorConfig)
    encoder: EncoderConfig = field(default_factory=EncoderConfig)
    load: LoadProfile = field(default_factory=LoadProfile)
    saturation: Saturation | None = None
    thermal: ThermalDrift | None = None
    motor_iterations: int = 2

    def __post_init__(self) -> None:
        require_positive('PlantConfig', T_s=self.T_s)
        if not self.T_s < 0.01:
            raise ValueError(f'PlantConfig.T_s must be < 0.01 s (a control period), got '
                             f'{self.T_s!r}')

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, where: str = 'plant') -> PlantConfig:
        """Build from plain data: ``{motor, T_s, inverter, sensors, encoder, load, ...}``."""
        if not isinstance(data, Mapping):
            raise ValueError(f'{where}: expected a mapping, got {type(data).__name__}')
        allowed = {'motor', 'T_s', 'inverter', 'sensors', 'encoder', 'load', 'saturation',
                   'thermal', 'motor_iterations'}
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise ValueError(f'{where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}')
        kwargs: dict[str, Any] = {}
        if 'motor' in data:
            kwargs['motor'] = MotorParams.from_mapping(data['motor'], where=f'{where}.motor')
        if 'T_s' in data:
            kwargs['T_s'] = float(data['T_s'])
        for key, typ in (('inverter', InverterConfig), ('sensors', CurrentSensorConfig),
                         ('encoder', EncoderConfig), ('saturation', Saturation),
                         ('thermal', ThermalDrift)):
            if key in data and data[key] is not None:
                kwargs[key] = dataclass_from(typ, data[key], f'{where}.{key}',
                                             lists_to_tuples=True)
        if 'load' in data:
            kwargs['load'] = LoadProfile.from_mapping(data['load'], where=f'{where}.load')
        if 'motor_iterations' in data:
            kwargs['motor_iterations'] = data['motor_iterations']
        return cls(**kwargs)


class PlantSample:
    """One sample of the plant: measurements and (labelled) simulation truth. Reused in place."""

    __slots__ = ('k', 't_s', 'i_a_meas', 'i_b_meas', 'i_s_ab_meas', 'encoder_count',
                 'encoder_angle', 'encoder_speed', 'i_s', 'psi_r', 'w_mech', 'theta_mech',
                 'T_e', 'T_L', 'u_applied', 'tripped')

    def __init__(self) -> None:
        self.k = 0
        self.t_s = 0.0
        self.i_a_meas = self.i_b_meas = 0.0
        self.i_s_ab_meas = 0j
        self.encoder_count = 0
        self.encoder_angle = self.encoder_speed = 0.0
        self.i_s = self.psi_r = self.u_applied = 0j
        self.w_mech = self.theta_mech = self.T_e = self.T_L = 0.0
        self.tripped = False


class DrivePlant:
    """
    Single simulated drive; deterministic for a given seed.

    Parameters
    ----------
    config : PlantConfig
        The drive.
    rng : numpy.random.Generator
        Source of the sensor noise (seed it for reproducible runs).

    """

    def __init__(self, config: PlantConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.motor = InductionMotor(config.motor, config.T_s, saturation=config.saturation,
                                    thermal=config.thermal, iterations=config.motor_iterations)
        self.inverter = Inverter(config.inverter)
        self.sensors = CurrentSensors(config.sensors, rng)
        self.encoder = Encoder(config.encoder, config.T_s)
        self.sample = PlantSample()
        self.k = 0
        self.load_scale = 1.0          # live multiplier on the load profile (set by the node)
        self.load_offset = 0.0         # live extra load torque (N m)
        self._measure()

    def set_resistance_scales(self, R_s_scale: float, R_r_scale: float) -> None:
        """Scale the true resistances from the configured ones (drift), between steps."""
        m = self.config.motor
        self.motor.set_params(m.replace(R_s=m.R_s * R_s_scale, R_r=m.R_r * R_r_scale))

    def set_sensor_noise(self, noise_std_a: float) -> None:
        """Change the current-sensor noise between steps (same generator)."""
        self.sensors.config = dataclasses.replace(self.sensors.config, noise_std_a=noise_std_a)

    @property
    def t_s(self) -> float:
        """Time of the present sample (s)."""
        return self.k * self.config.T_s

    def reset(self, state: MotorState | None = None) -> PlantSample:
        """Restart at ``k = 0`` from ``state`` (default: at rest), trip cleared."""
        self.motor.reset(state)
        self.inverter.reset()
        self.encoder.reset(self.motor.state.theta_mech)
        self.k = 0
        return self._measure()

    def step(self, u_ref_ab: complex) -> PlantSample:
        """Apply ``u_ref_ab`` (V, alpha-beta) over one period; return the sample ``k+1``."""
        st = self.motor.state
        t = self.t_s
        u = self.inverter.apply(u_ref_ab, st.i_s)
        load = self.config.load
        scale, offset = self.load_scale, self.load_offset
        self.sample.T_L = scale * load.torque(t, st.w_mech) + offset
        self.motor.step(u, lambda w: scale * load.torque(t, w) + offset, t_s=t)
        self.k += 1
        self.inverter.check_trip(self.motor.state.i_s)
        return self._measure()

    def _measure(self) -> PlantSample:
        st = self.motor.state
        smp = self.sample
        i_a, i_b = self.sensors.measure(st.i_s)
        count, angle, speed = self.encoder.measure(st.theta_mech)
        smp.k = self.k
        smp.t_s = self.t_s
        smp.i_a_meas, smp.i_b_meas = i_a, i_b
        smp.i_s_ab_meas = phase_currents_to_ab(i_a, i_b)
        smp.encoder_count, smp.encoder_angle, smp.encoder_speed = count, angle, speed
        smp.i_s, smp.psi_r, smp.w_mech, smp.theta_mech = st.i_s, st.psi_r, st.w_mech, \
            st.theta_mech
        smp.T_e = self.motor.T_e
        smp.u_applied = self.inverter.u_applied
        smp.tripped = self.inverter.tripped
        return smp


def rated_voltage_vector(f_hz: float, t_s: float, V_peak: float) -> complex:
    """Balanced supply space vector ``V_peak exp(j 2 pi f t)`` (V), amplitude-invariant."""
    return V_peak * complex(math.cos(2.0 * math.pi * f_hz * t_s),
                            math.sin(2.0 * math.pi * f_hz * t_s))
