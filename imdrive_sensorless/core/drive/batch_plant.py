"""
Many simulated drives stepped at once (vectorised over plants), same numbers as ``DrivePlant``.

Every plant keeps its own parameters, load profile, sensor errors and seeded noise generator, so
plant ``n`` of a batch reproduces ``DrivePlant(configs[n], rngs[n])`` to floating-point
round-off. The plants share the control period and the motor-step settings; the optional
saturation and thermal-drift effects are single-plant only.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from .inverter import clarke, inverse_clarke
from .motor import advance, ElectricalCoefficients, TWO_PI
from .plant import PlantConfig
from .sensors import NOISE_BLOCK, NoiseBlock, phase_currents_to_ab, quantise

__all__ = ['BatchPlant', 'BatchSample']


class BatchSample:
    """Arrays (one entry per plant) of the fields of :class:`~.plant.PlantSample`."""

    __slots__ = ('k', 't_s', 'i_a_meas', 'i_b_meas', 'i_s_ab_meas', 'encoder_count',
                 'encoder_angle', 'encoder_speed', 'i_s', 'psi_r', 'w_mech', 'theta_mech',
                 'T_e', 'T_L', 'u_applied', 'tripped')


def _stack(configs: Sequence[PlantConfig], get) -> NDArray:
    return np.array([get(c) for c in configs], dtype=float)


class BatchPlant:
    """``B`` drives stepped together; ``step(u)`` takes a length-``B`` complex array (V)."""

    def __init__(self, configs: Sequence[PlantConfig],
                 rngs: Sequence[np.random.Generator]) -> None:
        if len(configs) == 0 or len(configs) != len(rngs):
            raise ValueError(f'BatchPlant: need one generator per config, got {len(configs)} '
                             f'configs and {len(rngs)} generators')
        T_s = configs[0].T_s
        iters = configs[0].motor_iterations
        for n, c in enumerate(configs):
            if c.T_s != T_s or c.motor_iterations != iters:
                raise ValueError(f'BatchPlant: configs[{n}] has T_s={c.T_s!r}, '
                                 f'motor_iterations={c.motor_iterations!r}; all plants of a '
                                 f'batch share T_s={T_s!r} and motor_iterations={iters!r}')
            if c.saturation is not None or c.thermal is not None:
                raise ValueError(f'BatchPlant: configs[{n}] has saturation or thermal drift, '
                                 f'which only DrivePlant models')
        self.configs = list(configs)
        self.B = len(configs)
        self.T_s = T_s
        self.iterations = iters
        m = [c.motor for c in configs]
        self._n_p = np.array([p.n_p for p in m], dtype=float)
        self._J = np.array([p.J for p in m])
        self._f_v = np.array([p.f_v for p in m])
        self._k_t = np.array([p.k_t for p in m])
        self._coef = ElectricalCoefficients.from_params(
            np.array([p.R_s for p in m]), np.array([p.L_s for p in m]),
            np.array([p.L_r for p in m]), np.array([p.L_m for p in m]),
            np.array([p.R_r for p in m]))
        inv = [c.inverter for c in configs]
        self._u_max = np.array([i.u_max for i in inv])
        self._e_dt = np.array([i.error_voltage for i in inv])
        self._band = np.array([i.current_band_a for i in inv])
        self._delay = np.array([i.delay_samples == 1 for i in inv])
        self._trip = np.array([i.trip_current_a for i in inv])
        sen = [c.sensors for c in configs]
        self._ga = np.array([1.0 + s.gain_error[0] for s in sen])
        self._gb = np.array([1.0 + s.gain_error[1] for s in sen])
        self._oa = np.array([s.offset_a[0] for s in sen])
        self._ob = np.array([s.offset_a[1] for s in sen])
        self._nstd = np.array([s.noise_std_a for s in sen])
        self._adc = np.array([s.adc_bits > 0 for s in sen])
        self._lsb = np.array([s.lsb_a if s.adc_bits else 1.0 for s in sen])
        self._fs = np.array([s.full_scale_a for s in sen])
        self._noise = [NoiseBlock(r) for r in rngs]
        self._noise_block = np.empty((0, self.B, 2))
        self._noise_k = NOISE_BLOCK
        enc = [c.encoder for c in configs]
        self._cstep = np.array([e.count_step_rad for e in enc])
        w_n = 2.0 * np.pi * np.array([e.pll_bandwidth_hz for e in enc])
        self._kp, self._ki = 2.0 * w_n, w_n * w_n
        loads = [c.load for c in configs]
        self._brake = np.array([ld.mode == 'brake' for ld in loads])
        self._smooth = np.array([ld.brake_smooth_rad_s for ld in loads])
        self._visc = np.array([ld.viscous_n_m_s for ld in loads])
        self._events = sorted({t for ld in loads for t, _ in ld.steps})
        self.load_scale = np.ones(self.B)
        self.sample = BatchSample()
        self.reset()

    def reset(self) -> BatchSample:
        """All plants at rest, demagnetised, trips cleared, ``k = 0``."""
        B = self.B
        self.k = 0
        self.i_s = np.zeros(B, complex)
        self.psi_r = np.zeros(B, complex)
        self.w_mech = np.zeros(B)
        self.theta_mech = np.zeros(B)
        self.T_e = np.zeros(B)
        self._acc = (np.zeros(B), np.zeros(B), np.zeros(B))
        self._has_prev = False
        self._pending = np.zeros(B, complex)
        self.tripped = np.zeros(B, bool)
        self.u_applied = np.zeros(B, complex)
        self._theta_est = np.floor(self.theta_mech / self._cstep) * self._cstep
        self._w_est = np.zeros(B)
        self._next_event = 0
        self._set_torque = np.zeros(B)
        return self._measure()

    @property
    def t_s(self) -> float:
        """Time of the present sample (s)."""
        return self.k * self.T_s

    def _update_set_torque(self, t: float) -> None:
        ev = self._events
        if self._next_event < len(ev) and ev[self._next_event] <= t:
            while self._next_event < len(ev) and ev[self._next_event] <= t:
                self._next_event += 1
            self._set_torque = np.array([c.load.set_torque(t) for c in self.configs])

    def _load(self, w: NDArray) -> NDArray:
        base = self.load_scale * self._set_torque
        base = np.where(self._brake, base * np.tanh(w / self._smooth), base)
        return base + self.load_scale * self._visc * w

    def step(self, u_ref_ab: NDArray) -> BatchSample:
        """Apply the voltage commands (V, alpha-beta, one per plant); return samples ``k+1``."""
        u_ref = np.asarray(u_ref_ab, dtype=complex)
        if u_ref.shape != (self.B,):
            raise ValueError(f'BatchPlant.step: expected {self.B} voltage vectors, got shape '
                             f'{u_ref.shape}')
        t = self.t_s
        u = self._inverter(u_ref)
        self._update_set_torque(t)
        self.sample.T_L = self._load(self.w_mech)
        i1, psi1, w1, dtheta, T_e1, self._acc = advance(
            self._coef, self._n_p, self._J, self._f_v, self._k_t, self.T_s, self.i_s,
            self.psi_r, self.w_mech, u, self._load, self._acc, self._has_prev, self.iterations,
            np.exp, np.sqrt)
        self._has_prev = True
        th = self.theta_mech + dtheta
        wrap = (th > np.pi) | (th < -np.pi)
        self.theta_mech = np.where(wrap, th - TWO_PI * np.rint(th / TWO_PI), th)
        self.i_s, self.psi_r, self.w_mech, self.T_e = i1, psi1, w1, T_e1
        self.k += 1
        self.tripped |= np.abs(self.i_s) > self._trip
        return self._measure()

    def _inverter(self, u_ref: NDArray) -> NDArray:
        """Vectorised :meth:`~.inverter.Inverter.apply` (delay, limit, dead time, trip)."""
        applied = np.where(self._delay, self._pending, u_ref)
        self._pending = np.where(self._delay, u_ref, self._pending)
        off = self.tripped | np.isnan(applied)
        applied = np.where(off, 0j, applied)
        mag = np.abs(applied)
        over = mag > self._u_max
        u = np.where(over, applied * (self._u_max / np.where(over, mag, 1.0)), applied)
        i_a, i_b, i_c = inverse_clarke(self.i_s)
        s_a = np.clip(i_a / self._band, -1.0, 1.0)
        s_b = np.clip(i_b / self._band, -1.0, 1.0)
        s_c = np.clip(i_c / self._band, -1.0, 1.0)
        err = clarke(s_a, s_b, s_c)
        u = np.where(self._e_dt > 0.0, u - self._e_dt * err, u)
        u = np.where(off, 0j, u)
        self.u_applied = u
        return u

    def _measure(self) -> BatchSample:
        if self._noise_k >= NOISE_BLOCK:
            self._noise_block = np.stack([nb.next_block() for nb in self._noise], axis=1)
            self._noise_k = 0
        n = self._noise_block[self._noise_k]
        self._noise_k += 1
        i_a, i_b, _ = inverse_clarke(self.i_s)
        m_a = self._ga * i_a + self._oa + self._nstd * n[:, 0]
        m_b = self._gb * i_b + self._ob + self._nstd * n[:, 1]
        m_a = np.where(self._adc, quantise(m_a, self._lsb, self._fs, np.floor, np.clip), m_a)
        m_b = np.where(self._adc, quantise(m_b, self._lsb, self._fs, np.floor, np.clip), m_b)
        count = np.floor(self.theta_mech / self._cstep)
        theta_q = count * self._cstep
        e = theta_q - self._theta_est
        e = e - TWO_PI * np.rint(e / TWO_PI)
        self._w_est = self._w_est + self.T_s * self._ki * e
        th = self._theta_est + self.T_s * (self._w_est + self._kp * e)
        self._theta_est = th - TWO_PI * np.rint(th / TWO_PI)
        s = self.sample
        s.k, s.t_s = self.k, self.t_s
        s.i_a_meas, s.i_b_meas = m_a, m_b
        s.i_s_ab_meas = phase_currents_to_ab(m_a, m_b)
        s.encoder_count, s.encoder_angle, s.encoder_speed = count.astype(np.int64), theta_q, \
            self._w_est
        s.i_s, s.psi_r, s.w_mech, s.theta_mech = self.i_s, self.psi_r, self.w_mech, \
            self.theta_mech
        s.T_e, s.u_applied, s.tripped = self.T_e, self.u_applied, self.tripped.copy()
        return s
