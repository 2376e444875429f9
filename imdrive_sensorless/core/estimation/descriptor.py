"""
Descriptor model of the electrical subsystem and its uncertainty bounds (paper Sections II-III).

State ``x = [i_sa, i_sb, psi_ra, psi_rb]``, input ``u = [u_sa, u_sb]``, output
``z = [i_sa, i_sb]``;
Euler discretisation, eqs. (9)-(10)::

    E x_{k+1} = F_k x_k + B u_k + w_k,     z_k = H x_k + v_k
    E = E~,  F_k = E~ + T_s F~(w_el,k),  B = T_s B~

or (``discretisation='second-order'``, not the paper's) the same descriptor form of the
second-order Taylor expansion of the exact hold, ``E^-1 F_k = I + A T_s + (A T_s)^2 / 2``::

    F_k = E~ + T_s F~ + T_s^2/2 F~ E~^-1 F~,   B = T_s B~ + T_s^2/2 F~ E~^-1 B~,   A = E~^-1 F~

Euler's local error ``(A T_s)^2 / 2`` makes a steady-state error of first order in ``T_s``: at
150 rad/s the flux magnitude comes out 1.5 % high and the speed 0.12 rad/s high on the nominal
plant (docs/findings.md, the slip bound); the second-order form leaves neither.

with (docs/paper.md section 4; ``E~`` holds ``L_m/L_r``, stacked in the extraction)::

    E~ = [[sL, 0, k_r, 0], [0, sL, 0, k_r], [0, 0, 1, 0], [0, 0, 0, 1]],  sL = sigma L_s,
    F~ = [[-R_s, 0, 0, 0], [0, -R_s, 0, 0], [L_m/T_r, 0, -1/T_r, -w], [0, L_m/T_r, w, -1/T_r]]

Uncertainty, eqs. (11)-(14): ``dF = M_f Delta N_f``, ``||Delta|| <= 1``, with the paper's
approximation ``E + dE ~ E`` (``N_e = 0``). The structured bound (docs/paper.md section 4,
correction) has one signed channel per uncertain parameter (``R_s``, ``R_r``, ``L_m``; ``L_m``
varied with the leakage inductances held), derived from ``F~`` at the box bounds and scaled by
the smallest ``kappa`` that covers the box; the element-wise reading ``N_f = T_s max |dF~|``
with ``M_f = I`` is kept for comparison only (it is no valid bound).

Every matrix commutes with the 90-degree rotation ``J`` of each 2-vector block (the machine is
isotropic in the stationary frame), so each real 4x4 matrix is also given as a complex 2x2
matrix acting on ``[i_s, psi_r]`` (:meth:`DescriptorModel.complex_form`), which the fast filters
use.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import functools

import numpy as np
from numpy.typing import NDArray

from .uncertainty import UncertaintyBox
from ..params import detune, MotorParams

__all__ = ['DescriptorModel', 'UncertaintyBound', 'uncertainty_bound', 'UNCERTAINTY_FORMS',
           'complex_to_real', 'DISCRETISATIONS']

DISCRETISATIONS = ('euler', 'second-order')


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
    """
    Discrete descriptor model of nominal motor parameters at period ``T_s``.

    ``discretisation``: ``'euler'``, eqs. (9)-(10), or ``'second-order'`` (module docstring).
    """

    params: MotorParams
    T_s: float
    discretisation: str = 'euler'

    def __post_init__(self) -> None:
        if self.discretisation not in DISCRETISATIONS:
            raise ValueError(f'discretisation must be one of {list(DISCRETISATIONS)}, got '
                             f'{self.discretisation!r}')

    @property
    def E(self) -> NDArray[np.float64]:
        """``E = E~`` (4x4), eq. (9)."""
        return _E_tilde(self.params)

    def F(self, w_el: float) -> NDArray[np.float64]:
        """``F_k`` (4x4) at electrical speed ``w_el`` (rad/s): ``E~ + T_s F~(w_el)`` (Euler)."""
        E, Ft = _E_tilde(self.params), _F_tilde(self.params, w_el)
        F = E + self.T_s * Ft
        if self.discretisation == 'second-order':
            F = F + 0.5 * self.T_s ** 2 * Ft @ np.linalg.solve(E, Ft)
        return F

    @property
    def B(self) -> NDArray[np.float64]:
        """``B`` (4x2): ``T_s B~`` (Euler)."""
        Bt = np.vstack([np.eye(2), np.zeros((2, 2))])
        B = self.T_s * Bt
        if self.discretisation == 'second-order':
            Ft = _F_tilde(self.params, 0.0)          # F~ B~-column terms carry no speed
            B = B + 0.5 * self.T_s ** 2 * Ft @ np.linalg.solve(_E_tilde(self.params), Bt)
        return B

    @property
    def H(self) -> NDArray[np.float64]:
        """``H = [I2 0]`` (2x4)."""
        return np.hstack([np.eye(2), np.zeros((2, 2))])

    def complex_form(self) -> dict[str, float]:
        """
        Real coefficients of ``E``, ``F(w)`` and ``B`` on ``[i_s, psi_r]``.

        ``E = [[e11, e12], [0, 1]]``, ``B = [b1, b2]``, ``H = [1, 0]``, and::

            F(w) = [[f11,            f12 + j w f12w],
                    [f21 + j w f21w, f22 + g2 w^2 + j w g1]]

        Euler: ``f12 = e12``, ``g1 = b1 = T_s``, ``f12w = f21w = g2 = b2 = 0``. ``f11_2`` is the
        part of ``f11`` beyond ``sigma L_s - T_s R_s`` (0 for Euler), which an adapted R_s keeps.
        """
        p, T = self.params, self.T_s
        e11, e12 = p.sigma_L_s, p.L_m / p.L_r
        a, c0, R = p.L_m / p.T_r, -1.0 / p.T_r, p.R_s
        out = {'e11': e11, 'e12': e12, 'f11_2': 0.0, 'f12': e12, 'f12w': 0.0, 'f21': T * a,
               'f21w': 0.0, 'f22': 1.0 + T * c0, 'g1': T, 'g2': 0.0, 'b1': T, 'b2': 0.0}
        if self.discretisation == 'second-order':
            # F~ E~^-1 F~ with F~ = [[-R, 0], [a, c0 + j w]], E~^-1 = [[1/e11, -e12/e11], [0, 1]]
            h, rho = 0.5 * T * T, (R + e12 * a) / e11
            out.update(f11_2=h * R * rho, f12=e12 + h * R * e12 / e11 * c0,
                       f12w=h * R * e12 / e11, f21=T * a + h * a * (c0 - rho), f21w=h * a,
                       f22=1.0 + T * c0 + h * (c0 * c0 - a * e12 * c0 / e11), g2=-h,
                       g1=T + h * (2.0 * c0 - a * e12 / e11), b1=T - h * R / e11,
                       b2=h * a / e11)
        out['f11'] = e11 - T * R + out['f11_2']
        return out

    def complex_matrices(self, w_el: float) -> tuple[NDArray[np.complex128], ...]:
        """Return ``(E, F(w_el), B)`` as complex 2x2, 2x2 and 2-vector (:meth:`complex_form`)."""
        c = self.complex_form()
        E = np.array([[c['e11'], c['e12']], [0.0, 1.0]], complex)
        F = np.array([[c['f11'], c['f12'] + 1j * w_el * c['f12w']],
                      [c['f21'] + 1j * w_el * c['f21w'],
                       c['f22'] + c['g2'] * w_el * w_el + 1j * w_el * c['g1']]])
        return E, F, np.array([c['b1'], c['b2']], complex)


UNCERTAINTY_FORMS = ('structured', 'elementwise')
PARAMETERS = ('R_s', 'R_r', 'L_m')


def _F_complex(p: MotorParams) -> NDArray[np.float64]:
    """``F~(0)`` on ``[i_s, psi_r]``: the isotropic real 4x4 at its even rows and columns."""
    return _F_tilde(p, 0.0)[0::2, 0::2]


@dataclass(frozen=True)
class UncertaintyBound:
    """
    A bound ``dF = M_f Delta N_f`` (``N_e = 0``), ``||Delta|| <= 1``, in complex 2x2 form.

    ``M_f`` (2 x k) says which equations each of the ``k`` channels enters, ``N_f`` (k x 2)
    how it acts on ``[i_s, psi_r]``; ``N_e`` (k x 2) is zero in both forms (the paper's
    approximation ``E + dE ~ E``). The real 4x4 forms are the Kronecker products with ``I2``
    (:meth:`real`). ``kappa`` is the factor ``N_f`` carries so that every point of the box is
    representable (structured form; 1 for the element-wise one, which is no valid bound).
    """

    form: str
    channels: tuple[str, ...]
    M_f: NDArray[np.float64]
    N_e: NDArray[np.float64]
    N_f: NDArray[np.float64]
    kappa: float

    @property
    def robust(self) -> bool:
        """Whether there is any uncertainty (else the RDKF is the DKF, Remark 4)."""
        return bool(np.any(self.N_f) or np.any(self.N_e))

    @property
    def MMt(self) -> NDArray[np.float64]:
        """``M_f M_f'`` (2x2): what ``Q^ = Q - M_f M_f' / lambda`` subtracts."""
        return self.M_f @ self.M_f.T

    def lambda_lower(self, q_i: float, q_psi: float) -> float:
        """``lambda_l = ||M_f' Q^-1 M_f||_2`` with ``Q = diag{q_i, q_psi}`` (M_h = 0)."""
        if not self.robust:
            return 0.0
        return float(np.linalg.norm(self.M_f.T @ np.diag([1.0 / q_i, 1.0 / q_psi]) @ self.M_f,
                                    2))

    def real(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """``(M_f, N_e, N_f)`` of the real 4-state model (Kronecker products with ``I2``)."""
        i2 = np.eye(2)
        return np.kron(self.M_f, i2), np.kron(self.N_e, i2), np.kron(self.N_f, i2)

    def min_norm_delta(self, params: MotorParams, T_s: float,
                       deviation: dict[str, float]) -> NDArray[np.float64]:
        """
        Return the smallest ``Delta`` with ``M_f Delta N_f = T_s (F~(p + dp) - F~(p))``.

        ``pinv(M_f) dF pinv(N_f)`` is the minimum in the spectral norm (the projections
        ``pinv(M) M`` and ``N pinv(N)`` shrink any solution to it); ``ValueError`` when ``dF``
        is not representable at all (outside the channels' span).
        """
        dF = T_s * (_F_complex(detune(params, **deviation)) - _F_complex(params))
        if not self.robust:
            if np.any(np.abs(dF) > 0.0):
                raise ValueError(f'deviation {deviation} is not representable: no uncertainty')
            return np.zeros((0, 0))
        D = np.linalg.pinv(self.M_f) @ dF @ np.linalg.pinv(self.N_f)
        err = np.max(np.abs(self.M_f @ D @ self.N_f - dF))
        if err > 1e-9 * max(np.max(np.abs(dF)), 1e-300):
            raise ValueError(f'deviation {deviation} is not representable by the channels '
                             f'{self.channels} (residual {err:.3g})')
        return D


def _channels(params: MotorParams, box: UncertaintyBox, T_s: float
              ) -> tuple[list[str], list[NDArray], list[NDArray]]:
    """One signed rank-1 channel per uncertain parameter and equation, from ``F~`` itself."""
    F0 = _F_complex(params)
    names, cols, rows = [], [], []
    for name in PARAMETERS:
        span = getattr(box, name)
        if span == 0.0:
            continue
        dF = T_s * (_F_complex(detune(params, **{name: span})) - F0)
        U, S, Vt = np.linalg.svd(dF)
        for j in range(S.size):
            if S[j] <= 1e-12 * S[0]:
                continue
            m, n = np.where(np.abs(U[:, j]) < 1e-12, 0.0, U[:, j]), S[j] * Vt[j]
            sign = np.sign(m[np.argmax(np.abs(m))])           # m points into its equation
            names.append(name if S[1] <= 1e-12 * S[0] else f'{name}.{j}')
            cols.append(sign * m)
            rows.append(sign * n)
    return names, cols, rows


def _grid(box: UncertaintyBox, n: int = 5) -> list[dict[str, float]]:
    ticks = np.linspace(-1.0, 1.0, n)
    return [{'R_s': a * box.R_s, 'R_r': b * box.R_r, 'L_m': c * box.L_m}
            for a in ticks for b in ticks for c in ticks]


@functools.lru_cache(maxsize=64)
def uncertainty_bound(params: MotorParams, box: UncertaintyBox, T_s: float,
                      form: str = 'structured') -> UncertaintyBound:
    """
    Return the uncertainty bound of the box for the filter designed on ``params``.

    Memoised (a pure function of its arguments, ~25 ms of norms; an estimator is built often,
    e.g. per replayed estimator); the bound's arrays are read-only.

    ``form='structured'`` (the default; docs/paper.md section 4, correction): one signed
    channel per uncertain parameter, ``n_p = T_s (F~(p at its upper bound) - F~(p))`` with the
    other parameters nominal, ``M_f`` the equation it enters (for the motor
    ``M_f = [[1, 0, 0], [0, 1, 1]]``, ``n_Rs = T_s [-dR_s, 0]``,
    ``n_Rr = T_s [d(L_m/T_r), -d(1/T_r)]``, ``n_Lm`` likewise), all of ``N_f`` scaled by the
    smallest ``kappa`` for which every corner of the box and a 5^3 grid inside it have a
    min-norm ``||Delta|| <= 1``. ``form='elementwise'`` is the first reading of eq. (12),
    ``M_f = I``, ``N_f = T_s max |dF~|`` entry by entry over the corners: kept for the
    comparison; it is NOT a valid bound (the box corners need ``||Delta|| ~ 1.76``) and it
    loses the signs (its penalty pulls the flux toward zero).
    """
    if form not in UNCERTAINTY_FORMS:
        raise ValueError(f'uncertainty form must be one of {UNCERTAINTY_FORMS}, got {form!r}')
    bound = _bound(params, box, T_s, form)
    for a in (bound.M_f, bound.N_e, bound.N_f):
        a.setflags(write=False)
    return bound


def _bound(params: MotorParams, box: UncertaintyBox, T_s: float,
           form: str) -> UncertaintyBound:
    if form == 'elementwise':
        F0 = _F_complex(params)
        dF = np.zeros((2, 2))
        for corner in box.corners():
            dF = np.maximum(dF, np.abs(_F_complex(detune(params, **corner)) - F0))
        N_f = T_s * dF
        return UncertaintyBound('elementwise', ('i_s', 'psi_r'), np.eye(2), np.zeros((2, 2)),
                                N_f, 1.0)
    names, cols, rows = _channels(params, box, T_s)
    if not names:
        return UncertaintyBound('structured', (), np.zeros((2, 0)), np.zeros((0, 2)),
                                np.zeros((0, 2)), 0.0)
    unit = UncertaintyBound('structured', tuple(names), np.array(cols).T,
                            np.zeros((len(rows), 2)), np.array(rows), 1.0)
    points = list(box.corners()) + _grid(box)
    kappa = max(float(np.linalg.norm(unit.min_norm_delta(params, T_s, d), 2)) for d in points)
    return dataclasses.replace(unit, N_f=kappa * unit.N_f, kappa=kappa)
