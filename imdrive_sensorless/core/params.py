"""
Induction-motor parameters, the identifiable set, and the control and estimation period.

The T-equivalent parameters ``R_s, R_r, L_s, L_r, L_m`` and the mechanics ``n_p, J, f_v`` are
held in a frozen dataclass with derived quantities as properties (paper eqs. (1)-(5)). The
identifiable set ``{R_s, L_s, sigma_L_s, T_r}`` of Section VI maps back to the T-model with the
paper's rule ``sigma_r = 2 sigma_s``, eqs. (45)-(48) with the square root restored (reading
notes section 8).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math
from typing import Any, Mapping

import numpy as np

from .validation import as_float, as_int, require_positive

__all__ = ['MotorParams', 'SUBSTITUTE_750W', 'detune', 'motor_from', 'CONTROL_PERIOD_S']

CONTROL_PERIOD_S = 1.0 / 12000.0      # the paper's 12 kHz control and estimation rate


@dataclass(frozen=True)
class MotorParams:
    """
    Induction machine, T-equivalent circuit, per-phase values, amplitude-invariant frame.

    Parameters
    ----------
    R_s, R_r : float
        Stator and rotor resistance (ohm).
    L_s, L_r, L_m : float
        Stator, rotor and mutual inductance (H); ``L_m < L_s`` and ``L_m < L_r``.
    n_p : int
        Pole pairs (-); electrical speed ``w_el = n_p * w_mech``.
    J : float
        Rotor (and coupled load) inertia (kg m^2).
    f_v : float
        Viscous friction coefficient (N m s / rad).
    label : str
        Free text naming where the numbers come from.

    """

    R_s: float
    R_r: float
    L_s: float
    L_r: float
    L_m: float
    n_p: int
    J: float
    f_v: float
    label: str = ''

    def __post_init__(self) -> None:
        require_positive('MotorParams', R_s=self.R_s, R_r=self.R_r, L_s=self.L_s,
                         L_r=self.L_r, L_m=self.L_m, J=self.J, f_v=self.f_v)
        if isinstance(self.n_p, bool) or not isinstance(self.n_p, (int, np.integer)) \
                or self.n_p < 1:
            raise ValueError(f'MotorParams.n_p must be an integer >= 1, got {self.n_p!r}')
        if not self.L_m < self.L_s:
            raise ValueError(f'MotorParams.L_m must be < L_s (positive stator leakage), '
                             f'got L_m={self.L_m!r} >= L_s={self.L_s!r}')
        if not self.L_m < self.L_r:
            raise ValueError(f'MotorParams.L_m must be < L_r (positive rotor leakage), '
                             f'got L_m={self.L_m!r} >= L_r={self.L_r!r}')

    # -- derived quantities -------------------------------------------------------------------
    @property
    def sigma(self) -> float:
        """Total leakage factor ``1 - L_m^2 / (L_s L_r)`` (-)."""
        return 1.0 - self.L_m * self.L_m / (self.L_s * self.L_r)

    @property
    def sigma_L_s(self) -> float:
        """Transient stator inductance ``sigma L_s`` (H)."""
        return self.sigma * self.L_s

    @property
    def T_r(self) -> float:
        """Rotor time constant ``L_r / R_r`` (s)."""
        return self.L_r / self.R_r

    @property
    def k_t(self) -> float:
        """Torque constant of eq. (5), amplitude-invariant: ``3 n_p L_m / (2 L_r)``."""
        return 1.5 * self.n_p * self.L_m / self.L_r

    @property
    def L_sigma_s(self) -> float:
        """Stator leakage inductance ``L_s - L_m`` (H), eq. (14)."""
        return self.L_s - self.L_m

    @property
    def L_sigma_r(self) -> float:
        """Rotor leakage inductance ``L_r - L_m`` (H), eq. (13)."""
        return self.L_r - self.L_m

    # -- identifiable set, Section VI -----------------------------------------------------------
    def identified(self) -> dict[str, float]:
        """Return the identifiable set ``{R_s, L_s, sigma_L_s, T_r}`` of eqs. (41)-(43)."""
        return {'R_s': self.R_s, 'L_s': self.L_s, 'sigma_L_s': self.sigma_L_s, 'T_r': self.T_r}

    @classmethod
    def from_identified(cls, R_s: float, L_s: float, sigma_L_s: float, T_r: float, *,
                        n_p: int, J: float, f_v: float, label: str = '') -> MotorParams:
        """
        Build the T-model from the identifiable set with ``sigma_r = 2 sigma_s``.

        Eqs. (44)-(48) with the square root the extraction lost (docs/paper.md section 8)::

            sigma   = sigma_L_s / L_s
            sigma_s = sqrt(9/16 + sigma / (2 (1 - sigma))) - 3/4        (45)
            sigma_r = 2 sigma_s                                         (46)
            L_m = L_s / (1 + sigma_s),  L_r = L_m (1 + sigma_r)         (47), (48)
            R_r = L_r / T_r
        """
        require_positive('MotorParams.from_identified', R_s=R_s, L_s=L_s,
                         sigma_L_s=sigma_L_s, T_r=T_r)
        if not sigma_L_s < L_s:
            raise ValueError(f'MotorParams.from_identified: sigma_L_s must be < L_s, got '
                             f'sigma_L_s={sigma_L_s!r}, L_s={L_s!r}')
        sigma = sigma_L_s / L_s
        sigma_s = math.sqrt(9.0 / 16.0 + sigma / (2.0 * (1.0 - sigma))) - 0.75
        sigma_r = 2.0 * sigma_s
        L_m = L_s / (1.0 + sigma_s)
        L_r = L_m * (1.0 + sigma_r)
        return cls(R_s=R_s, R_r=L_r / T_r, L_s=L_s, L_r=L_r, L_m=L_m, n_p=n_p, J=J, f_v=f_v,
                   label=label)

    # -- plain-data round trip ------------------------------------------------------------------
    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, where: str = 'motor') -> MotorParams:
        """
        Build from a mapping (e.g. parsed YAML); T-model keys or the identifiable set.

        Accepted forms: ``{R_s, R_r, L_s, L_r, L_m, n_p, J, f_v}`` or
        ``{R_s, L_s, sigma_L_s, T_r, n_p, J, f_v}``; ``label`` optional. Unknown keys raise
        ``ValueError`` naming them.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f'{where}: expected a mapping of motor parameters, got '
                             f'{type(data).__name__}')
        t_keys = {'R_s', 'R_r', 'L_s', 'L_r', 'L_m'}
        id_keys = {'R_s', 'L_s', 'sigma_L_s', 'T_r'}
        mech = {'n_p', 'J', 'f_v'}
        keys = set(data)
        allowed = t_keys | id_keys | mech | {'label'}
        unknown = sorted(keys - allowed)
        if unknown:
            raise ValueError(f'{where}: unknown motor parameter(s) {unknown}; allowed: '
                             f'{sorted(allowed)}')
        missing_mech = sorted(mech - keys)
        if missing_mech:
            raise ValueError(f'{where}: missing motor parameter(s) {missing_mech}')
        kwargs = {k: data[k] for k in mech}
        kwargs['n_p'] = as_int(data['n_p'], f'{where}.n_p')
        for k in ('J', 'f_v'):
            kwargs[k] = as_float(data[k], f'{where}.{k}')
        label = str(data.get('label', ''))
        if t_keys <= keys and not ({'sigma_L_s', 'T_r'} & keys):
            return cls(**{k: as_float(data[k], f'{where}.{k}') for k in t_keys}, **kwargs,
                       label=label)
        if id_keys <= keys and not ({'R_r', 'L_r', 'L_m'} & keys):
            return cls.from_identified(**{k: as_float(data[k], f'{where}.{k}')
                                          for k in id_keys}, **kwargs, label=label)
        raise ValueError(f'{where}: give either the T-model {sorted(t_keys)} or the '
                         f'identifiable set {sorted(id_keys)}, not a mix; got {sorted(keys)}')

    def to_mapping(self) -> dict[str, Any]:
        """Plain-data form (T-model keys) that :meth:`from_mapping` reads back."""
        return dataclasses.asdict(self)

    def replace(self, **changes: Any) -> MotorParams:
        """Return a copy with fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)


# The paper's Tables I/II were lost in the text extraction. This is a SUBSTITUTE: motulator's
# 2.2 kW benchmark motor rescaled per unit to 0.75 kW, 230 V, converted with sigma_r = 2 sigma_s
# (docs/paper.md section 3). J, f_v are assumptions.
SUBSTITUTE_750W = MotorParams.from_identified(
    R_s=3.60, L_s=0.2375, sigma_L_s=0.0205, T_r=0.1059, n_p=2, J=0.006, f_v=0.002,
    label='SUBSTITUTE 750 W, 2 pole pairs (docs/paper.md section 3), not the paper Table II')


def detune(params: MotorParams, *, R_s: float = 0.0, R_r: float = 0.0,
           L_m: float = 0.0) -> MotorParams:
    """
    Return ``params`` with relative deviations applied, leakage inductances held.

    ``detune(p, R_s=0.3, R_r=0.3, L_m=-0.2)`` is the paper's Figs. 15-16 estimator design.
    """
    for name, value in (('R_s', R_s), ('R_r', R_r), ('L_m', L_m)):
        if not (math.isfinite(value) and value > -1.0):
            raise ValueError(f'detune: {name} deviation must be finite and > -1, got {value!r}')
    L_m_new = params.L_m * (1.0 + L_m)
    return dataclasses.replace(
        params, R_s=params.R_s * (1.0 + R_s), R_r=params.R_r * (1.0 + R_r), L_m=L_m_new,
        L_s=params.L_sigma_s + L_m_new, L_r=params.L_sigma_r + L_m_new)


def motor_from(data: Any, where: str) -> MotorParams:
    """Return ``MotorParams.from_mapping(data, where=where)`` (a ``nested`` builder)."""
    return MotorParams.from_mapping(data, where=where)
