"""
Hall current sensors with an ADC, and the incremental encoder with its PLL speed estimate.

Current sensors measure phases a and b (phase c follows from a balanced, isolated star):
``i_meas = (1 + gain_error) i + offset + noise``, then quantised to the ADC step
``2 full_scale / 2^bits`` and clipped to the ADC range.

Encoder: ``ppr`` lines read in quadrature give ``4 ppr`` counts per revolution; the count is
the floor of the angle over the count step. The speed is estimated by a type-2 phase-locked loop
on the quantised angle (critically damped, natural frequency ``2 pi pll_bandwidth_hz``), as the
paper filters its 1024-ppr encoder; it is the "measured" reference speed, never used by the
sensorless loop.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np
from numpy.typing import NDArray

from .inverter import inverse_clarke
from ..jit import kernel
from ..validation import require_positive

__all__ = ['CurrentSensorConfig', 'CurrentSensors', 'NoiseBlock', 'EncoderConfig', 'Encoder',
           'quantise', 'sensor_reading', 'pll_step', 'phase_currents_to_ab',
           'bus_noise_generator', 'fill_noise']

NOISE_BLOCK = 4096                       # samples drawn per refill (single and batched alike)
_SQRT3 = math.sqrt(3.0)


@kernel
def quantise(x, lsb, full_scale):
    """ADC model: round to the nearest multiple of ``lsb``, clip to +-``full_scale``."""
    return min(max(math.floor(x / lsb + 0.5) * lsb, -full_scale), full_scale)


@kernel
def sensor_reading(i, gain, offset, noise_std, noise, adc, lsb, full_scale):
    """One sensor's reading (A) of the phase current ``i``: ``gain i + offset + noise``, ADC."""
    m = gain * i + offset + noise_std * noise
    return quantise(m, lsb, full_scale) if adc else m


@kernel
def pll_step(theta_q, theta_est, w_est, T_s, kp, ki):
    """Advance the encoder's type-2 PLL one period on the angle ``theta_q``: ``(theta, w)``."""
    e = theta_q - theta_est
    e -= 2.0 * math.pi * round(e / (2.0 * math.pi))          # wrap to [-pi, pi]
    w_est += T_s * ki * e
    th = theta_est + T_s * (w_est + kp * e)
    return th - 2.0 * math.pi * round(th / (2.0 * math.pi)), w_est


@kernel
def phase_currents_to_ab(i_a, i_b):
    """Alpha-beta vector from phases a and b of a star with no neutral (amplitude-invariant)."""
    return i_a + 1j * (i_a + 2.0 * i_b) / _SQRT3


@dataclass(frozen=True)
class CurrentSensorConfig:
    """
    Hall-effect current sensors on phases a and b.

    Parameters
    ----------
    gain_error : tuple of float
        Relative gain error of the a and b sensors (-).
    offset_a : tuple of float
        Offsets of the a and b sensors (A).
    noise_std_a : float
        Standard deviation of the white measurement noise (A).
    adc_bits : int
        ADC resolution (bits); 0 disables quantisation.
    full_scale_a : float
        ADC range +-full_scale (A).

    """

    gain_error: tuple[float, float] = (0.0, 0.0)
    offset_a: tuple[float, float] = (0.0, 0.0)
    noise_std_a: float = 0.0
    adc_bits: int = 12
    full_scale_a: float = 25.0

    def __post_init__(self) -> None:
        for name in ('gain_error', 'offset_a'):
            value = getattr(self, name)
            if len(value) != 2 or not all(isinstance(v, (int, float)) and math.isfinite(v)
                                          for v in value):
                raise ValueError(f'CurrentSensorConfig.{name} must be two finite numbers '
                                 f'(phases a, b), got {value!r}')
        if not all(abs(g) < 0.5 for g in self.gain_error):
            raise ValueError(f'CurrentSensorConfig.gain_error must be within +-0.5, got '
                             f'{self.gain_error!r}')
        if not (math.isfinite(self.noise_std_a) and self.noise_std_a >= 0.0):
            raise ValueError(f'CurrentSensorConfig.noise_std_a must be finite and >= 0, got '
                             f'{self.noise_std_a!r}')
        if not (isinstance(self.adc_bits, int) and 0 <= self.adc_bits <= 24):
            raise ValueError(f'CurrentSensorConfig.adc_bits must be an integer in [0, 24], got '
                             f'{self.adc_bits!r}')
        require_positive('CurrentSensorConfig', full_scale_a=self.full_scale_a)

    @property
    def lsb_a(self) -> float:
        """ADC step (A); 0 when quantisation is off."""
        return 2.0 * self.full_scale_a / (1 << self.adc_bits) if self.adc_bits else 0.0


def bus_noise_generator(rng: np.random.Generator, enabled: bool) -> np.random.Generator | None:
    """
    Return the bus-voltage sensor's generator, spawned from ``rng`` (``None`` if not ``enabled``).

    Its own stream: the current sensors' draws are the same with or without a DC link.
    """
    return rng.spawn(1)[0] if enabled else None


def fill_noise(block: NDArray[np.float64], rng: np.random.Generator,
               bus_rng: np.random.Generator | None) -> None:
    """Fill a plant's noise block: current-sensor pairs, then the bus sensor's column (or 0)."""
    block[:, :2] = rng.standard_normal((block.shape[0], 2))
    if bus_rng is not None:
        block[:, 2] = bus_rng.standard_normal(block.shape[0])


class NoiseBlock:
    """Standard-normal pairs drawn from a seeded generator in blocks of ``NOISE_BLOCK`` rows."""

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self._block = np.empty((0, 2))
        self._k = NOISE_BLOCK

    def next_block(self) -> NDArray[np.float64]:
        """Draw the next block (shape ``(NOISE_BLOCK, 2)``)."""
        return self._rng.standard_normal((NOISE_BLOCK, 2))

    def pair(self) -> tuple[float, float]:
        """Return the next pair."""
        if self._k >= NOISE_BLOCK:
            self._block = self.next_block().tolist()
            self._k = 0
        row = self._block[self._k]
        self._k += 1
        return row[0], row[1]


class CurrentSensors:
    """Two phase-current sensors; ``measure`` returns the ADC readings of phases a and b (A)."""

    def __init__(self, config: CurrentSensorConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._noise = NoiseBlock(rng)
        self._ga = 1.0 + config.gain_error[0]
        self._gb = 1.0 + config.gain_error[1]

    def measure(self, i_s_ab: complex) -> tuple[float, float]:
        """Sample the true current vector; return the measured ``(i_a, i_b)`` (A)."""
        cfg = self.config
        i_a, i_b, _ = inverse_clarke(complex(i_s_ab))
        n_a, n_b = self._noise.pair()
        adc, lsb, fs = bool(cfg.adc_bits), cfg.lsb_a, cfg.full_scale_a
        return (sensor_reading(i_a, self._ga, float(cfg.offset_a[0]), cfg.noise_std_a, n_a, adc,
                               lsb, fs),
                sensor_reading(i_b, self._gb, float(cfg.offset_a[1]), cfg.noise_std_a, n_b, adc,
                               lsb, fs))


@dataclass(frozen=True)
class EncoderConfig:
    """
    Incremental encoder and PLL speed estimator.

    Parameters
    ----------
    ppr : int
        Lines per revolution (quadrature: ``4 ppr`` counts per revolution).
    pll_bandwidth_hz : float
        PLL natural frequency (Hz), critically damped.

    """

    ppr: int = 1024
    pll_bandwidth_hz: float = 40.0

    def __post_init__(self) -> None:
        if not (isinstance(self.ppr, int) and self.ppr >= 1):
            raise ValueError(f'EncoderConfig.ppr must be an integer >= 1, got {self.ppr!r}')
        require_positive('EncoderConfig', pll_bandwidth_hz=self.pll_bandwidth_hz)

    @property
    def counts_per_rev(self) -> int:
        """Quadrature counts per revolution."""
        return 4 * self.ppr

    @property
    def count_step_rad(self) -> float:
        """Angle of one count (rad)."""
        return 2.0 * math.pi / self.counts_per_rev


@dataclass
class Encoder:
    """Quantised angle and PLL speed; ``measure`` returns ``(count, angle, speed)``."""

    config: EncoderConfig
    T_s: float
    theta_est: float = 0.0
    w_est: float = 0.0
    _kp: float = field(init=False)
    _ki: float = field(init=False)

    def __post_init__(self) -> None:
        require_positive('Encoder', T_s=self.T_s)
        w_n = 2.0 * math.pi * self.config.pll_bandwidth_hz
        self._kp = 2.0 * w_n
        self._ki = w_n * w_n

    def reset(self, theta_mech: float = 0.0) -> None:
        """Lock the PLL on ``theta_mech`` at rest."""
        self.theta_est = self.angle_of(self.count_of(theta_mech))
        self.w_est = 0.0

    def count_of(self, theta_mech: float) -> int:
        """Return the encoder count of the mechanical angle (rad, in [-pi, pi])."""
        return math.floor(theta_mech / self.config.count_step_rad)

    def angle_of(self, count: int) -> float:
        """Return the angle (rad) of a count."""
        return count * self.config.count_step_rad

    def measure(self, theta_mech: float) -> tuple[int, float, float]:
        """Read the encoder and advance the PLL by one period."""
        count = self.count_of(theta_mech)
        theta_q = count * self.config.count_step_rad
        self.theta_est, self.w_est = pll_step(theta_q, self.theta_est, self.w_est, self.T_s,
                                              self._kp, self._ki)
        return count, theta_q, self.w_est
