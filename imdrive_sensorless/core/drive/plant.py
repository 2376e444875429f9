"""
The simulated drive: motor + inverter + sensors + encoder + load, stepped at the control rate.

Sample timing (the DSP convention every block of this package follows): at sample ``k`` the
plant is measured (currents, encoder); the controller computes ``u_k``; the inverter applies it
over ``[k T_s, (k+1) T_s)`` (or ``u_{k-1}`` with the one-sample delay); the plant is measured
again at ``k+1``. ``DrivePlant.step(u_k)`` does the last two and returns the sample ``k+1``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Mapping

import numpy as np

from . import plant_step as P
from .dc_link import DCLinkConfig
from .inverter import InverterConfig
from .load import LoadProfile
from .motor import MotorState, Saturation, ThermalDrift
from .sensors import bus_noise_generator, CurrentSensorConfig, EncoderConfig, fill_noise, \
    NOISE_BLOCK
from ..jit import array_slot, complex_slot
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
    dc_link: DCLinkConfig | None = None

    def __post_init__(self) -> None:
        require_positive('PlantConfig', T_s=self.T_s)
        if not self.T_s < 0.01:
            raise ValueError(f'PlantConfig.T_s must be < 0.01 s (a control period), got '
                             f'{self.T_s!r}')
        if self.inverter.model == 'switching':
            self.inverter.carriers_per_period(self.T_s)
        if self.dc_link is not None:
            self.dc_link.chopper_check(self.inverter.V_dc)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, where: str = 'plant') -> PlantConfig:
        """Build from plain data: ``{motor, T_s, inverter, sensors, encoder, load, ...}``."""
        if not isinstance(data, Mapping):
            raise ValueError(f'{where}: expected a mapping, got {type(data).__name__}')
        allowed = {'motor', 'T_s', 'inverter', 'sensors', 'encoder', 'load', 'saturation',
                   'thermal', 'motor_iterations', 'dc_link'}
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
                         ('thermal', ThermalDrift), ('dc_link', DCLinkConfig)):
            if key in data and data[key] is not None:
                kwargs[key] = dataclass_from(typ, data[key], f'{where}.{key}',
                                             lists_to_tuples=True)
        if 'load' in data:
            kwargs['load'] = LoadProfile.from_mapping(data['load'], where=f'{where}.load')
        if 'motor_iterations' in data:
            kwargs['motor_iterations'] = data['motor_iterations']
        return cls(**kwargs)


class PlantSample:
    """
    The present sample of a plant: measurements and (labelled) simulation truth.

    A view of the plant's state array (:mod:`.plant_step`): it always shows the latest sample.
    """

    __slots__ = ('_s', '_T_s')

    k = array_slot('_s', P.S.K, 'Sample index.', int)
    i_a_meas = array_slot('_s', P.S.IA, 'Measured phase-a current (A).')
    i_b_meas = array_slot('_s', P.S.IB, 'Measured phase-b current (A).')
    i_s_ab_meas = complex_slot('_s', P.S.IAB_RE, 'Measured current vector (A, alpha-beta).')
    encoder_count = array_slot('_s', P.S.COUNT, 'Encoder count.', int)
    encoder_angle = array_slot('_s', P.S.THETA_Q, 'Encoder angle (rad).')
    encoder_speed = array_slot('_s', P.S.W_EST, "Encoder PLL's speed (rad/s).")
    i_s = complex_slot('_s', P.S.I_RE, 'True stator current (A).')
    psi_r = complex_slot('_s', P.S.PSI_RE, 'True rotor flux (Wb).')
    w_mech = array_slot('_s', P.S.W, 'True mechanical speed (rad/s).')
    theta_mech = array_slot('_s', P.S.THETA, 'True rotor angle (rad).')
    T_e = array_slot('_s', P.S.TE, 'Electromagnetic torque (N m).')
    T_L = array_slot('_s', P.S.TL, 'Load torque over the period that led here (N m).')
    u_applied = complex_slot('_s', P.S.U_RE, 'Voltage applied over that period (V).')
    u_dc_meas = array_slot('_s', P.S.UDCM, 'Measured DC-bus voltage (V; the ideal bus: V_dc).')
    u_dc = array_slot('_s', P.S.UDC, 'True DC-bus voltage (V).')
    i_dc = array_slot('_s', P.S.IDC, "Inverter's DC current over that period (A).")
    i_choke = array_slot('_s', P.S.IL, 'DC choke current (A).')
    tripped = array_slot('_s', P.S.TRIPPED, 'Over-current trip latched.', bool)

    def __init__(self, state: np.ndarray, T_s: float) -> None:
        self._s = state
        self._T_s = T_s

    @property
    def t_s(self) -> float:
        """Time of the sample (s)."""
        return self.k * self._T_s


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

    load_scale = array_slot('_c', P.K.SCALE, 'Live multiplier on the load profile.')
    load_offset = array_slot('_c', P.K.OFFSET, 'Live extra load torque (N m).')
    trip_count = array_slot('_s', P.S.TRIPS, 'Over-current trips since the start.', int)

    def __init__(self, config: PlantConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self._bus_rng = bus_noise_generator(rng, config.dc_link is not None)
        self._c = P.pack(config)
        self._times, self._torques = P.load_table(config.load)
        self._s = np.zeros(P.N_STATE)
        self._s[P.S.NOISE_K] = NOISE_BLOCK
        self._s[[P.S.UDC, P.S.UDCM]] = self._c[P.K.UDC0]          # the bus at rest
        self._noise = np.zeros((NOISE_BLOCK, 3))
        self.sample = PlantSample(self._s, config.T_s)
        self._measure()
        # load (or compile) the step now, not at the first sample of a running loop
        P.plant_step(self._s.copy(), self._c, self._times, self._torques, self._noise.copy(),
                     0j)

    @property
    def kernel_arrays(self) -> tuple:
        """``(state, constants, load times, load torques, noise)`` of :mod:`.plant_step`."""
        return self._s, self._c, self._times, self._torques, self._noise

    def draw_noise(self) -> int:
        """Draw the next noise block if the next measurement needs it; return how many it lasts."""
        if self._s[P.S.NOISE_K] >= NOISE_BLOCK:
            self._refill()
        return NOISE_BLOCK - int(self._s[P.S.NOISE_K])

    def set_resistance_scales(self, R_s_scale: float, R_r_scale: float) -> None:
        """Scale the true resistances from the configured ones (drift), between steps."""
        m = self.config.motor
        P.set_motor(self._c, m.replace(R_s=m.R_s * R_s_scale, R_r=m.R_r * R_r_scale))

    def set_sensor_noise(self, noise_std_a: float) -> None:
        """Change the current-sensor noise between steps (same generator)."""
        self._c[P.K.NSTD] = noise_std_a

    @property
    def k(self) -> int:
        """Index of the present sample."""
        return int(self._s[P.S.K])

    @property
    def t_s(self) -> float:
        """Time of the present sample (s)."""
        return self.k * self.config.T_s

    @property
    def tripped(self) -> bool:
        """Whether the over-current trip is latched (the inverter is off)."""
        return bool(self._s[P.S.TRIPPED])

    def trip(self) -> None:
        """Latch the trip now (a fault injected from outside), counted like an over-current."""
        if not self.tripped:
            self._s[P.S.TRIPPED] = 1.0
            self._s[P.S.TRIPS] += 1.0

    def clear_trip(self) -> bool:
        """Clear a latched trip (an operator's fault reset); return whether one was latched."""
        was = self.tripped
        self._s[P.S.TRIPPED] = 0.0
        return was

    def reset(self, state: MotorState | None = None) -> PlantSample:
        """Restart at ``k = 0`` from ``state`` (default: at rest), trip cleared."""
        st = state if state is not None else MotorState()
        P.plant_reset(self._s, self._c, complex(st.i_s), complex(st.psi_r), float(st.w_mech),
                      float(st.theta_mech))
        return self._measure()

    def step(self, u_ref_ab: complex) -> PlantSample:
        """Apply ``u_ref_ab`` (V, alpha-beta) over one period; return the sample ``k+1``."""
        self.draw_noise()
        P.plant_step(self._s, self._c, self._times, self._torques, self._noise,
                     complex(u_ref_ab))
        return self.sample

    def _refill(self) -> None:
        fill_noise(self._noise, self._rng, self._bus_rng)
        self._s[P.S.NOISE_K] = 0.0

    def _measure(self) -> PlantSample:
        self.draw_noise()
        P.plant_measure(self._s, self._c, self._noise)
        return self.sample


def rated_voltage_vector(f_hz: float, t_s: float, V_peak: float) -> complex:
    """Balanced supply space vector ``V_peak exp(j 2 pi f t)`` (V), amplitude-invariant."""
    return V_peak * complex(math.cos(2.0 * math.pi * f_hz * t_s),
                            math.sin(2.0 * math.pi * f_hz * t_s))
