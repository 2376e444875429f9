"""
Descriptor model of the electrical subsystem and its uncertainty bounds (paper Sections II-III).

State ``x = [i_sa, i_sb, psi_ra, psi_rb]``, input ``u = [u_sa, u_sb]``, output
``z = [i_sa, i_sb]``;
Euler discretisation, eqs. (9)-(10)::

    E x_{k+1} = F_k x_k + B u_k + w_k,     z_k = H x_k + v_k
    E = E~,  F_k = E~ + T_s F~(w_el,k),  B = T_s B~

with (reading notes section 2; ``E~`` holds ``L_m/L_r``, stacked in the extraction)::

    E~ = [[sL, 0, k_r, 0], [0, sL, 0, k_r], [0, 0, 1, 0], [0, 0, 0, 1]],  sL = sigma L_s,
    F~ = [[-R_s, 0, 0, 0], [0, -R_s, 0, 0], [L_m/T_r, 0, -1/T_r, -w], [0, L_m/T_r, w, -1/T_r]]

Uncertainty, eqs. (11)-(14): ``N_e = max |dE|`` and ``N_f = max |dF|`` element-wise over the
corners of the uncertainty box (``L_m`` varied with the leakage inductances held). The paper's
approximation sets ``N_e = 0`` and ``N_f = T_s max |dF~|``; the full form keeps
``N_e`` and uses ``N_f = N_e + T_s max |dF~|``.

Every matrix commutes with the 90-degree rotation ``J`` of each 2-vector block (the machine is
isotropic in the stationary frame), so each real 4x4 matrix is also given as a complex 2x2
matrix acting on ``[i_s, psi_r]`` (:meth:`DescriptorModel.complex_form`), which the fast filters
use.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .params import detune, MotorParams, UncertaintyBox

__all__ = ['DescriptorModel', 'uncertainty_bounds', 'UNCERTAINTY_FORMS', 'complex_to_real']

UNCERTAINTY_FORMS = ('paper', 'full')


def _E_tilde(p: MotorParams) -> NDArray[np.float64]:
    k_r = p.L_m / p.L_r
    return np.array([[p.sigma_L_s, 0.0, k_r, 0.0], [0.0, p.sigma_L_s, 0.0, k_r],
                     [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])


def _F_tilde(p: MotorParams, w_el: float) -> NDArray[np.float64]:
    a = p.L_m / p.T_r
    return np.array([[-p.R_s, 0.0, 0.0, 0.0], [0.0, -p.R_s, 0.0, 0.0],
                     [a, 0.0, -1.0 / p.T_r, -w_el], [0.0, a, w_el, -1.0 / p.T_r]])


def complex_to_real(m: NDArray[np.complex128]) -> NDArray[np.float64]:
    """Real ``2n x 2n`` matrix of a complex ``n x n`` one (``a + jb -> a I + b J`` blocks)."""
    m = np.atleast_2d(m)
    out = np.zeros((2 * m.shape[0], 2 * m.shape[1]))
    out[0::2, 0::2] = m.real
    out[1::2, 1::2] = m.real
    out[0::2, 1::2] = -m.imag
    out[1::2, 0::2] = m.imag
    return out


@dataclass(frozen=True)
class DescriptorModel:
    """Discrete descriptor model, eqs. (9)-(10), of nominal motor parameters at period ``T_s``."""

    params: MotorParams
    T_s: float

    @property
    def E(self) -> NDArray[np.float64]:
        """``E = E~`` (4x4), eq. (9)."""
        return _E_tilde(self.params)

    def F(self, w_el: float) -> NDArray[np.float64]:
        """``F_k = E~ + T_s F~(w_el)`` (4x4) at electrical speed ``w_el`` (rad/s)."""
        return _E_tilde(self.params) + self.T_s * _F_tilde(self.params, w_el)

    @property
    def B(self) -> NDArray[np.float64]:
        """``B = T_s B~`` (4x2)."""
        return self.T_s * np.vstack([np.eye(2), np.zeros((2, 2))])

    @property
    def H(self) -> NDArray[np.float64]:
        """``H = [I2 0]`` (2x4)."""
        return np.hstack([np.eye(2), np.zeros((2, 2))])

    def complex_form(self) -> dict[str, complex | float]:
        """
        Entries of ``E``, ``F(w) = F0 + j T_s w e22`` and ``B`` on ``[i_s, psi_r]``.

        ``E = [[e11, e12], [0, 1]]``, ``F = [[f11, e12], [f21, f22 + j T_s w]]``,
        ``B = [T_s, 0]``, ``H = [1, 0]`` (all real except the speed term).
        """
        p, T_s = self.params, self.T_s
        k_r = p.L_m / p.L_r
        return {'e11': p.sigma_L_s, 'e12': k_r, 'f11': p.sigma_L_s - T_s * p.R_s,
                'f21': T_s * p.L_m / p.T_r, 'f22': 1.0 - T_s / p.T_r, 'b1': T_s}


def uncertainty_bounds(params: MotorParams, box: UncertaintyBox, T_s: float,
                       form: Literal['paper', 'full'] = 'paper'
                       ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """
    Return ``(N_e, N_f)`` (4x4, element-wise non-negative) for the uncertainty box.

    ``max |dE|`` and ``T_s max |dF~|`` are taken over the 8 corners of the box (the entries are
    monotonic in each parameter, so the corners hold the extremes). Speed terms carry no
    uncertainty. ``form='paper'``: ``N_e = 0``, ``N_f = T_s max|dF~|``; ``form='full'``:
    ``N_e = max|dE|``, ``N_f = N_e + T_s max|dF~|`` (reading notes section 2).
    """
    if form not in UNCERTAINTY_FORMS:
        raise ValueError(f'uncertainty form must be one of {UNCERTAINTY_FORMS}, got {form!r}')
    E0, F0 = _E_tilde(params), _F_tilde(params, 0.0)
    dE = np.zeros((4, 4))
    dF = np.zeros((4, 4))
    for corner in box.corners():
        q = detune(params, **corner)
        dE = np.maximum(dE, np.abs(_E_tilde(q) - E0))
        dF = np.maximum(dF, np.abs(_F_tilde(q, 0.0) - F0))
    if form == 'paper':
        return np.zeros((4, 4)), T_s * dF
    return dE, dE + T_s * dF
