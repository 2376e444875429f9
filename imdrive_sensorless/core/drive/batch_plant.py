"""
Many simulated drives stepped at once (in parallel), the same numbers as ``DrivePlant``.

Every drive keeps its own parameters, load profile, sensor errors, saturation and drift and
seeded noise generator; drive ``n`` of a batch is ``DrivePlant(configs[n], rngs[n])`` exactly
(both run :func:`~.plant_step.plant_step`). The drives share the control period.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from . import plant_step as P
from .plant import PlantConfig
from .sensors import bus_noise_generator, fill_noise, NOISE_BLOCK

__all__ = ['BatchPlant', 'BatchSample']


def _column(i: int, doc: str, kind=float) -> property:
    def get(self):
        return self._s[:, i].astype(kind)
    return property(get, doc=doc)


def _complex_column(i: int, doc: str) -> property:
    def get(self):
        return self._s[:, i] + 1j * self._s[:, i + 1]
    return property(get, doc=doc)


class BatchSample:
    """Arrays (one entry per drive, fresh on each read) of the fields of ``PlantSample``."""

    __slots__ = ('_s', '_T_s')

    i_a_meas = _column(P.S.IA, 'Measured phase-a currents (A).')
    i_b_meas = _column(P.S.IB, 'Measured phase-b currents (A).')
    i_s_ab_meas = _complex_column(P.S.IAB_RE, 'Measured current vectors (A, alpha-beta).')
    encoder_count = _column(P.S.COUNT, 'Encoder counts.', np.int64)
    encoder_angle = _column(P.S.THETA_Q, 'Encoder angles (rad).')
    encoder_speed = _column(P.S.W_EST, "Encoder PLLs' speeds (rad/s).")
    i_s = _complex_column(P.S.I_RE, 'True stator currents (A).')
    psi_r = _complex_column(P.S.PSI_RE, 'True rotor fluxes (Wb).')
    w_mech = _column(P.S.W, 'True mechanical speeds (rad/s).')
    theta_mech = _column(P.S.THETA, 'True rotor angles (rad).')
    T_e = _column(P.S.TE, 'Electromagnetic torques (N m).')
    T_L = _column(P.S.TL, 'Load torques over the period that led here (N m).')
    u_applied = _complex_column(P.S.U_RE, 'Voltages applied over that period (V).')
    tripped = _column(P.S.TRIPPED, 'Over-current trips latched.', bool)

    def __init__(self, state: NDArray, T_s: float) -> None:
        self._s = state
        self._T_s = T_s

    @property
    def k(self) -> int:
        """Sample index (shared by the drives)."""
        return int(self._s[0, P.S.K])

    @property
    def t_s(self) -> float:
        """Time of the sample (s)."""
        return self.k * self._T_s


class BatchPlant:
    """``B`` drives stepped together; ``step(u)`` takes a length-``B`` complex array (V)."""

    def __init__(self, configs: Sequence[PlantConfig],
                 rngs: Sequence[np.random.Generator]) -> None:
        if len(configs) == 0 or len(configs) != len(rngs):
            raise ValueError(f'BatchPlant: need one generator per config, got {len(configs)} '
                             f'configs and {len(rngs)} generators')
        T_s = configs[0].T_s
        for n, c in enumerate(configs):
            if c.T_s != T_s:
                raise ValueError(f'BatchPlant: configs[{n}] has T_s={c.T_s!r}; all drives of a '
                                 f'batch share T_s={T_s!r}')
        self.configs = list(configs)
        self.B = B = len(configs)
        self.T_s = T_s
        self._rngs = list(rngs)
        self._bus_rngs = [bus_noise_generator(r, c.dc_link is not None)
                          for r, c in zip(self._rngs, configs)]
        self._c = np.array([P.pack(c) for c in configs])
        width = max(len(c.load.steps) for c in configs)
        tables = [P.load_table(c.load, width) for c in configs]
        self._times = np.array([t for t, _ in tables])
        self._torques = np.array([v for _, v in tables])
        self._s = np.zeros((B, P.N_STATE))
        self._s[:, P.S.NOISE_K] = NOISE_BLOCK
        self._noise = np.zeros((B, NOISE_BLOCK, 3))
        self.sample = BatchSample(self._s, T_s)
        self.reset()

    @property
    def load_scale(self) -> NDArray:
        """Live multipliers on the load profiles (a copy; assign an array to change them)."""
        return self._c[:, P.K.SCALE].copy()

    @load_scale.setter
    def load_scale(self, value) -> None:
        self._c[:, P.K.SCALE] = value

    @property
    def kernel_arrays(self) -> tuple:
        """``(state, constants, load times, load torques, noise)``, one row per drive."""
        return self._s, self._c, self._times, self._torques, self._noise

    def draw_noise(self) -> int:
        """Draw the next noise blocks if the next measurement needs them; return how many last."""
        if self._s[0, P.S.NOISE_K] >= NOISE_BLOCK:
            self._refill()
        return NOISE_BLOCK - int(self._s[0, P.S.NOISE_K])

    def reset(self) -> BatchSample:
        """All drives at rest, demagnetised, trips cleared, ``k = 0``."""
        for b in range(self.B):
            P.plant_reset(self._s[b], self._c[b], 0j, 0j, 0.0, 0.0)
        return self._measure()

    @property
    def k(self) -> int:
        """Index of the present sample."""
        return self.sample.k

    @property
    def t_s(self) -> float:
        """Time of the present sample (s)."""
        return self.k * self.T_s

    def step(self, u_ref_ab: NDArray) -> BatchSample:
        """Apply the voltage commands (V, alpha-beta, one per drive); return samples ``k+1``."""
        u_ref = np.asarray(u_ref_ab, dtype=complex)
        if u_ref.shape != (self.B,):
            raise ValueError(f'BatchPlant.step: expected {self.B} voltage vectors, got shape '
                             f'{u_ref.shape}')
        self.draw_noise()
        P.batch_plant_step(self._s, self._c, self._times, self._torques, self._noise, u_ref)
        return self.sample

    def _refill(self) -> None:
        for b, rng in enumerate(self._rngs):
            fill_noise(self._noise[b], rng, self._bus_rngs[b])
        self._s[:, P.S.NOISE_K] = 0.0

    def _measure(self) -> BatchSample:
        self.draw_noise()
        for b in range(self.B):
            P.plant_measure(self._s[b], self._c[b], self._noise[b])
        return self.sample
