"""
Two-level voltage-source inverter, average model, and the amplitude-invariant Clarke transform.

Average model over one period: the applied voltage vector is the reference limited to the
inscribed circle of the hexagon (``V_dc / sqrt(3)`` in the amplitude-invariant frame, the paper's
``0.866 V_bus`` in its non-normalised frame), plus the dead-time and device-drop error voltage
``-(V_dc t_d f_sw + V_drop) sign(i_x)`` of each phase (the sign is smoothed over a small current
band so the average model does not chatter). An optional one-sample computation delay applies the
voltage computed at sample k over period k+1, as on a DSP. The over-current trip latches and turns
the gates off: this model's applied voltage is then zero, and the plant (``plant_step``) opens
the stator, so the machine coasts.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ..jit import kernel
from ..validation import require_positive

__all__ = ['InverterConfig', 'Inverter', 'clarke', 'inverse_clarke', 'inverter_voltage',
           'compensated_voltage', 'bus_error_voltage', 'A_PHASOR', 'REALISTIC_1KW']

A_PHASOR = complex(-0.5, math.sqrt(3.0) / 2.0)       # a = exp(j 2 pi / 3)
_SQRT3 = math.sqrt(3.0)


@kernel
def clarke(x_a, x_b, x_c):
    """Amplitude-invariant Clarke transform ``(2/3)(x_a + a x_b + a^2 x_c)`` (arrays too)."""
    return (2.0 * x_a - x_b - x_c) / 3.0 + 1j * ((x_b - x_c) / _SQRT3)


@kernel
def inverse_clarke(x_ab):
    """Phase quantities ``(x_a, x_b, x_c)`` of a space vector, zero-sequence free (arrays too)."""
    x_a = x_ab.real
    x_b = -0.5 * x_ab.real + 0.5 * _SQRT3 * x_ab.imag
    return x_a, x_b, -x_a - x_b


@dataclass(frozen=True)
class InverterConfig:
    """
    Inverter settings.

    Parameters
    ----------
    V_dc : float
        DC-bus voltage (V).
    dead_time_s : float
        Dead time per switching event (s); 0 disables the dead-time error.
    switching_frequency_hz : float
        PWM frequency (Hz), used with the dead time.
    device_drop_v : float
        Forward drop of a conducting device (V).
    current_band_a : float
        Phase-current band over which the error voltage changes sign linearly (A).
    delay_samples : int
        0: voltage computed at k applied over period k; 1: applied over period k+1.
    trip_current_a : float
        Over-current trip level on the stator-current vector magnitude (A, peak).
    model : str
        ``'average'`` (this module: the period's mean voltage) or ``'switching'``
        (:mod:`.pwm`: the carrier comparison, the legs' edges with dead time and drop, the motor
        integrated across them; the current sampled at the carrier's peak). The switching
        model needs a whole number of carrier periods per control period.
    pwm_levels : int
        The switching model's PWM counter steps (duty ratios quantised to them; 0: exact).

    """

    V_dc: float = 325.0
    dead_time_s: float = 0.0
    switching_frequency_hz: float = 12000.0
    device_drop_v: float = 0.0
    current_band_a: float = 0.05
    delay_samples: int = 0
    trip_current_a: float = 20.0
    model: str = 'average'
    pwm_levels: int = 4096

    MODELS = ('average', 'switching')

    def __post_init__(self) -> None:
        require_positive('InverterConfig', V_dc=self.V_dc,
                         switching_frequency_hz=self.switching_frequency_hz,
                         current_band_a=self.current_band_a, trip_current_a=self.trip_current_a)
        for name in ('dead_time_s', 'device_drop_v'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0.0):
                raise ValueError(f'InverterConfig.{name} must be finite and >= 0, got {value!r}')
        if self.dead_time_s * self.switching_frequency_hz >= 0.5:
            raise ValueError(f'InverterConfig.dead_time_s={self.dead_time_s!r} is not small '
                             f'against the PWM period 1/{self.switching_frequency_hz!r} s')
        if self.model not in self.MODELS:
            raise ValueError(f'InverterConfig.model must be one of {list(self.MODELS)}, got '
                             f'{self.model!r}')
        if not (isinstance(self.pwm_levels, int) and 0 <= self.pwm_levels <= 2 ** 24):
            raise ValueError(f'InverterConfig.pwm_levels must be an integer in [0, 2**24], got '
                             f'{self.pwm_levels!r}')
        if self.delay_samples not in (0, 1):
            raise ValueError(f'InverterConfig.delay_samples must be 0 or 1, got '
                             f'{self.delay_samples!r}')

    @property
    def u_max(self) -> float:
        """Largest voltage vector in the linear range, ``V_dc / sqrt(3)`` (V)."""
        return self.V_dc / _SQRT3

    def carriers_per_period(self, T_s: float) -> int:
        """Return the carrier periods in a control period ``T_s`` (switching model)."""
        n = round(T_s * self.switching_frequency_hz)
        if n < 1 or abs(T_s * self.switching_frequency_hz - n) > 1e-6:
            raise ValueError(f'inverter.model switching needs a whole number of carrier periods '
                             f'in the control period: T_s={T_s!r} s at '
                             f'switching_frequency_hz={self.switching_frequency_hz!r} is '
                             f'{T_s * self.switching_frequency_hz:.6g}')
        return n

    @property
    def error_voltage(self) -> float:
        """Per-phase dead-time plus device-drop error amplitude (V)."""
        return self.V_dc * self.dead_time_s * self.switching_frequency_hz + self.device_drop_v


# A 1 kW IGBT inverter as the low-speed studies run it (docs/findings.md): a 2 us dead time, the
# dead time the 600 V / 5 A intelligent power modules of that size are driven with (onsemi
# FSBS5CH60 and Infineon AIM5D05K060M2S datasheets: recommended minimum input dead time 2 us,
# IGBT V_CE(sat) and diode V_F about 1.5-2 V at a few amperes), and a 1.5 V device drop: 9.3 V a
# phase at 12 kHz on 325 V, more than the stator voltage at 3 rad/s
REALISTIC_1KW = InverterConfig(dead_time_s=2.0e-6, device_drop_v=1.5)


@kernel
def inverter_voltage(u_ref, i_s, off, u_max, e_dt, band):
    """
    Return the voltage vector (V) the inverter applies for the command ``u_ref`` (V, alpha-beta).

    Off (``off``: tripped or disabled) or a NaN command give the zero vector; the command is
    limited to ``u_max``, then the error voltage ``e_dt`` (V per phase) opposes each phase
    current of ``i_s`` (A), its sign smoothed over ``band`` (A).
    """
    if off or math.isnan(u_ref.real) or math.isnan(u_ref.imag):
        return 0j
    mag = abs(u_ref)
    if mag > u_max:
        u_ref = u_ref * (u_max / mag)
    if e_dt > 0.0:
        i_a, i_b, i_c = inverse_clarke(i_s)
        s_a = max(-1.0, min(1.0, i_a / band))
        s_b = max(-1.0, min(1.0, i_b / band))
        s_c = max(-1.0, min(1.0, i_c / band))
        u_ref = u_ref - e_dt * clarke(s_a, s_b, s_c)
    return u_ref


@kernel
def compensated_voltage(u_ref, i_s, e_dt, band):
    """
    Return what a drive without voltage sensing knows it applied for the reference ``u_ref``.

    The dead-time and device-drop compensation: :func:`inverter_voltage` with the error voltage
    ``e_dt`` (V per phase) and ``band`` (A) of the inverter it is designed on, and the current
    ``i_s`` the drive measured when it set the period (no limit: the controller limits its
    command to the same circle). A reference of exactly zero is the gates off (the inverter
    applied nothing) and stays zero; a non-finite one stays as it is (the estimator rejects
    it). ``e_dt = 0`` returns ``u_ref`` itself.
    """
    if u_ref == 0j or not (math.isfinite(u_ref.real) and math.isfinite(u_ref.imag)):
        return u_ref
    return inverter_voltage(u_ref, i_s, False, math.inf, e_dt, band)


@kernel
def bus_error_voltage(e_dt, dead_time_ratio, u_dc, V_dc):
    """
    Return the error voltage ``e_dt`` (V per phase, on the bus ``V_dc``) on the bus ``u_dc``.

    The dead time's part, ``V_dc t_d f_sw``, scales with the bus (``dead_time_ratio = t_d
    f_sw``), the device drop does not. An absurd ``u_dc`` is held to [0, 2] times ``V_dc``.
    """
    u_dc = min(max(u_dc, 0.0), 2.0 * V_dc)
    return e_dt + dead_time_ratio * (u_dc - V_dc)


class Inverter:
    """Inverter state: the delayed command, the trip latch and the last applied voltage."""

    def __init__(self, config: InverterConfig) -> None:
        self.config = config
        self._pending = 0j
        self.tripped = False
        self.enabled = True
        self.u_applied = 0j
        self.trip_count = 0

    def reset(self) -> None:
        """Clear the delay line and the trip latch."""
        self._pending = 0j
        self.tripped = False
        self.u_applied = 0j

    def apply(self, u_ref: complex, i_s: complex) -> complex:
        """
        Return the voltage vector (V) applied over the coming period.

        ``u_ref`` is the controller's command (V, alpha-beta), ``i_s`` the present stator
        current (A), which sets the polarity of the dead-time error.
        """
        cfg = self.config
        if cfg.delay_samples:
            u_ref, self._pending = self._pending, u_ref
        self.u_applied = inverter_voltage(complex(u_ref), complex(i_s),
                                          self.tripped or not self.enabled, cfg.u_max,
                                          cfg.error_voltage, cfg.current_band_a)
        return self.u_applied

    def clear_trip(self) -> bool:
        """Clear a latched trip (an operator's fault reset); return whether one was latched."""
        was = self.tripped
        self.tripped = False
        return was

    def check_trip(self, i_s: complex) -> bool:
        """Latch the trip when ``|i_s|`` exceeds the trip level; return the latch."""
        if not self.tripped and abs(i_s) > self.config.trip_current_a:
            self.tripped = True
            self.trip_count += 1
        return self.tripped
