"""
Open-loop V/f runs of the plant: data for estimator studies and the plant demo (no controller).

A DC pre-flux (the paper fluxes the machine before starting), then a linear V/f ramp with an
``I R`` boost, held at the final frequency; the load profile comes with the plant config.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .plant import DrivePlant, PlantConfig

__all__ = ['VfProfile', 'OpenLoopRun', 'vf_run']


@dataclass(frozen=True)
class VfProfile:
    """V/f command: DC pre-flux, ramp, hold (V phase peak, Hz, s)."""

    duration_s: float = 3.5
    preflux_s: float = 0.5
    preflux_v: float = 12.0
    ramp_s: float = 1.5
    frequency_hz: float = 40.0
    v_per_hz: float = 230.0 * math.sqrt(2.0 / 3.0) / 50.0
    boost_v: float = 8.0

    def voltage_magnitude(self, f_hz: float) -> float:
        """Supply amplitude (V) at frequency ``f_hz``."""
        return self.boost_v + self.v_per_hz * f_hz

    def frequency(self, t_s: float) -> float:
        """Return the supply frequency in Hz at time ``t_s`` (0 during the pre-flux)."""
        if t_s < self.preflux_s:
            return 0.0
        return self.frequency_hz * min((t_s - self.preflux_s) / self.ramp_s, 1.0)


class OpenLoopRun(NamedTuple):
    """
    Arrays over the run, one row per control period.

    ``u_s_ab[k]`` is commanded and ``u_applied[k]`` applied over period k (they differ where the
    inverter limits); the other fields are sampled at the end of period k.
    """

    t_s: NDArray[np.float64]
    u_s_ab: NDArray[np.complex128]
    u_applied: NDArray[np.complex128]
    i_s_ab_meas: NDArray[np.complex128]
    i_s_ab: NDArray[np.complex128]
    psi_r_ab: NDArray[np.complex128]
    w_mech: NDArray[np.float64]
    encoder_speed: NDArray[np.float64]
    T_e: NDArray[np.float64]
    T_L: NDArray[np.float64]
    i_a_meas: NDArray[np.float64]


def vf_run(config: PlantConfig, profile: VfProfile, rng: np.random.Generator,
           progress: Callable[[int, int], None] | None = None) -> OpenLoopRun:
    """Simulate the V/f profile on the plant; ``progress(done, total)`` is called now and then."""
    plant = DrivePlant(config, rng)
    T_s = config.T_s
    n = int(round(profile.duration_s / T_s))
    cols = np.empty((n, 6))
    cplx = np.empty((n, 5), complex)
    phase = 0.0
    for k in range(n):
        t = k * T_s
        f = profile.frequency(t)
        if t < profile.preflux_s:
            u = complex(profile.preflux_v, 0.0)
        else:
            phase += 2.0 * math.pi * f * T_s
            V = profile.voltage_magnitude(f)
            u = V * complex(math.cos(phase), math.sin(phase))
        s = plant.step(u)
        cols[k] = (s.t_s, s.w_mech, s.encoder_speed, s.T_e, s.T_L, s.i_a_meas)
        cplx[k] = (u, s.i_s_ab_meas, s.i_s, s.psi_r, s.u_applied)
        if progress is not None and k % 4000 == 0:
            progress(k, n)
    return OpenLoopRun(t_s=cols[:, 0], u_s_ab=cplx[:, 0], u_applied=cplx[:, 4],
                       i_s_ab_meas=cplx[:, 1],
                       i_s_ab=cplx[:, 2], psi_r_ab=cplx[:, 3], w_mech=cols[:, 1],
                       encoder_speed=cols[:, 2], T_e=cols[:, 3], T_L=cols[:, 4],
                       i_a_meas=cols[:, 5])
