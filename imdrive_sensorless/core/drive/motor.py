"""
Induction-motor model, eqs. (1)-(5), stationary alpha-beta frame, and its discretisation.

Continuous model (complex space vectors ``i = i_sa + j i_sb``, ``psi = psi_ra + j psi_rb``,
electrical speed ``w_el = n_p w_mech``)::

    sigma_L_s di/dt + (L_m/L_r) dpsi/dt = -R_s i + u                       (1)-(2)
    dpsi/dt = (L_m/T_r) i - (1/T_r) psi + j w_el psi                         (3)-(4)
    J dw_mech/dt = -f_v w_mech + k_t Im(conj(psi) i) - T_L                   (5)

For a frozen speed the electrical part is linear, ``d[i, psi]/dt = A(w_el) [i, psi] + b u``, a
2x2 complex system whose matrix exponential has a closed form (Sylvester's formula over the two
eigenvalues). The discrete step with the voltage held over the period (zero-order hold) is
therefore *exact* at a frozen speed; the speed changes over a step, so :func:`advance` uses the
matrix at the step's mean speed plus the fourth-order Magnus term of the speed change, and
integrates the mechanics' parabolic acceleration by Simpson's rule, predicted and corrected.
The numerics are kernels (:mod:`..jit`): ``zoh_coefficients`` is written with arithmetic
operators and numpy's ``exp``/``sqrt`` only, so it serves complex scalars (the plant's step,
:mod:`.plant_step`) and arrays (the identification's periods); :func:`advance` is the step of
one machine, which :class:`InductionMotor` and the compiled plant both call.
"""

from __future__ import annotations

import cmath
from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import NDArray

from .load import load_torque, LoadProfile
from ..jit import kernel
from ..params import MotorParams
from ..validation import require_positive

__all__ = ['Saturation', 'ThermalDrift', 'ElectricalCoefficients', 'electrical_matrix',
           'zoh_coefficients', 'continuous_rhs', 'torque', 'electromagnetic_torque',
           'predicted_accelerations', 'corrected_accelerations',
           'MotorState', 'InductionMotor']


@dataclass(frozen=True)
class Saturation:
    """
    Main-flux saturation of the plant, ``L_m(psi) = L_m0 / (1 + (|psi_r| / psi_ref)^S)``.

    Applied quasi-statically: ``L_m`` is evaluated from the rotor flux at the start of each step,
    leakage inductances held (eqs. (13)-(14)). Plant-only; the estimator never sees it.

    Parameters
    ----------
    psi_ref_wb : float
        Flux at which ``L_m`` is halved (Wb).
    exponent : float
        Sharpness ``S`` (-).

    """

    psi_ref_wb: float = 1.0
    exponent: float = 6.0

    def __post_init__(self) -> None:
        require_positive('Saturation', psi_ref_wb=self.psi_ref_wb, exponent=self.exponent)

    def L_m(self, L_m0: float, psi_abs: float) -> float:
        """Saturated mutual inductance (H) at rotor-flux magnitude ``psi_abs`` (Wb)."""
        return saturated_L_m(L_m0, psi_abs, self.psi_ref_wb, self.exponent)


@dataclass(frozen=True)
class ThermalDrift:
    """
    Temperature drift of the resistances as linear ramps of scale factors.

    ``R_s(t) = R_s0 * (1 + (R_s_scale_final - 1) * min(t / ramp_time_s, 1))``, and likewise
    ``R_r``. A warm copper winding is about 1.3x its cold resistance (100 K rise).
    """

    R_s_scale_final: float = 1.0
    R_r_scale_final: float = 1.0
    ramp_time_s: float = 1.0

    def __post_init__(self) -> None:
        require_positive('ThermalDrift', R_s_scale_final=self.R_s_scale_final,
                         R_r_scale_final=self.R_r_scale_final, ramp_time_s=self.ramp_time_s)

    def scales(self, t_s: float) -> tuple[float, float]:
        """Return the ``(R_s, R_r)`` scale factors at time ``t_s`` (s)."""
        return thermal_scales(t_s, self.R_s_scale_final, self.R_r_scale_final,
                              self.ramp_time_s)


@kernel
def saturated_L_m(L_m0, psi_abs, psi_ref, exponent):
    """``L_m0 / (1 + (psi_abs / psi_ref)^exponent)`` (H), :class:`Saturation`."""
    return L_m0 / (1.0 + (psi_abs / psi_ref) ** exponent)


@kernel
def thermal_scales(t_s, R_s_final, R_r_final, ramp_s):
    """Return the ``(R_s, R_r)`` scale factors of :class:`ThermalDrift` at ``t_s`` (s)."""
    frac = min(max(t_s / ramp_s, 0.0), 1.0)
    return 1.0 + (R_s_final - 1.0) * frac, 1.0 + (R_r_final - 1.0) * frac


@dataclass(frozen=True)
class ElectricalCoefficients:
    """Speed-independent part of ``A(w_el) = [[a, b0 + b1 w], [c, d0 + j w]]``, ``b = [g, 0]``."""

    a: float
    b0: float
    b1: complex
    c: float
    d0: float
    g: float

    @classmethod
    def from_params(cls, R_s: float, L_s: float, L_r: float, L_m: float,
                    R_r: float) -> ElectricalCoefficients:
        """Coefficients from T-model values (R in ohm, L in H)."""
        return cls(*electrical_coefficients(R_s, L_s, L_r, L_m, R_r))


@kernel
def electrical_coefficients(R_s, L_s, L_r, L_m, R_r):
    """Return ``(a, b0, b1, c, d0, g)`` of :class:`ElectricalCoefficients` (``b1`` complex)."""
    sigma_L_s = L_s - L_m * L_m / L_r
    T_r = L_r / R_r
    k_r = L_m / L_r
    return (-(R_s + k_r * L_m / T_r) / sigma_L_s, k_r / (T_r * sigma_L_s),
            complex(0.0, -k_r / sigma_L_s), L_m / T_r, -1.0 / T_r, 1.0 / sigma_L_s)


def electrical_matrix(coef: ElectricalCoefficients, w_el: float) -> NDArray[np.complex128]:
    """Return the 2x2 complex matrix ``A(w_el)`` (1/s) of the electrical subsystem."""
    return np.array([[coef.a, coef.b0 + coef.b1 * w_el], [coef.c, coef.d0 + 1j * w_el]])


@kernel
def zoh_coefficients(a, b, c, d, g, T_s):
    """
    Exact zero-order-hold discretisation of ``dx/dt = [[a, b], [c, d]] x + [g, 0] u``.

    Returns ``(p11, p12, p21, p22, q1, q2)`` with ``x+ = P x + q u``, ``P = exp(A T_s)``,
    ``q = A^-1 (P - I) [g, 0]``. Sylvester's formula over the eigenvalues
    ``m +- delta``: ``P = e^(m T) [cosh(delta T) I + sinh(delta T)/delta (A - m I)]``.
    Works on complex scalars or elementwise on complex arrays. The eigenvalues of a motor are
    distinct (``delta != 0``).
    """
    m = 0.5 * (a + d)
    h = 0.5 * (a - d)
    delta = np.sqrt(h * h + b * c)
    e_p = np.exp(delta * T_s)
    e_m = 1.0 / e_p
    em = np.exp(m * T_s)
    ch = 0.5 * em * (e_p + e_m)
    shd = 0.5 * em * (e_p - e_m) / delta
    p11 = ch + shd * h
    p22 = ch - shd * h
    p12 = shd * b
    p21 = shd * c
    det = a * d - b * c
    # q = A^-1 (P - I) [g, 0]^T, A^-1 = [[d, -b], [-c, a]] / det
    q1 = (d * (p11 - 1.0) - b * p21) * (g / det)
    q2 = (a * p21 - c * (p11 - 1.0)) * (g / det)
    return p11, p12, p21, p22, q1, q2


@kernel
def speed_profile(w0: float, f0: float, fh: float, f1: float, T_s: float):
    """
    Speed over a step whose acceleration is the parabola through ``f0, fh, f1``.

    ``f0, fh, f1`` are the accelerations (rad/s^2) at the start, middle and end of the step.
    Returns ``(w_half, w_end, mean over first half, mean over second half)``; Simpson-exact.
    """
    beta = (4.0 * fh - 3.0 * f0 - f1) / T_s
    gamma = 2.0 * (f0 - 2.0 * fh + f1) / (T_s * T_s)
    H = 0.5 * T_s
    # integral of (w - w0) over [0, s]: f0 s^2/2 + beta s^3/6 + gamma s^4/12
    int_h = H * H * (0.5 * f0 + H * (beta / 6.0 + H * gamma / 12.0))
    int_1 = T_s * T_s * (0.5 * f0 + T_s * (beta / 6.0 + T_s * gamma / 12.0))
    w_h = w0 + H * (f0 + H * (0.5 * beta + H * gamma / 3.0))
    w1 = w0 + T_s * (f0 + T_s * (0.5 * beta + T_s * gamma / 3.0))
    return w_h, w1, w0 + int_h / H, w0 + (int_1 - int_h) / H


@kernel
def electrical_step(a0, b0, b1, c0, d0, g, n_p, i0, psi0, u, w_mean, dw, H):
    """
    Advance the electrical state over ``H`` (s) with ``u`` held.

    ``a0, b0, b1, c0, d0, g`` are the :class:`ElectricalCoefficients`.
    ``w_mean`` is the mean mechanical speed over the step and ``dw`` its change. The matrix is
    ``A(w_mean)`` plus the fourth-order Magnus term of a linearly varying speed,
    ``(H/12) n_p dw [A1, A0]`` with ``A1 = dA/dw_el``; the discretisation of that matrix is
    exact (:func:`zoh_coefficients`).
    """
    w_el = n_p * w_mean
    kappa = H / 12.0 * n_p * dw
    b1c = b1 * c0
    a = a0 + kappa * b1c
    b = b0 + b1 * w_el + kappa * (b1 * (d0 - a0) - 1j * b0)
    c = c0 + kappa * 1j * c0
    d = d0 + 1j * w_el - kappa * b1c
    p11, p12, p21, p22, q1, q2 = zoh_coefficients(a, b, c, d, g, H)
    return p11 * i0 + p12 * psi0 + q1 * u, p21 * i0 + p22 * psi0 + q2 * u


def electromagnetic_torque(k_t: float, i_s, psi_r):
    """Electromagnetic torque ``k_t Im(conj(psi_r) i_s)`` (N m), eq. (5); arrays element-wise."""
    return k_t * (psi_r.real * i_s.imag - psi_r.imag * i_s.real)


def torque(params: MotorParams, i_s: complex, psi_r: complex) -> float:
    """Electromagnetic torque of the motor ``params`` (N m), eq. (5)."""
    return electromagnetic_torque(params.k_t, i_s, psi_r)


def continuous_rhs(params: MotorParams, x: NDArray, u_s_ab: NDArray, T_L: float,
                   w_mech_fixed: float | None = None) -> NDArray:
    """
    Right-hand side of eqs. (1)-(5), real state ``[i_sa, i_sb, psi_ra, psi_rb, w_mech]``.

    The reference model for validation (``scipy.integrate.solve_ivp``), written from the
    equations independently of the discrete step. With ``w_mech_fixed`` the speed is imposed.
    """
    i_a, i_b, psi_a, psi_b, w_mech = x
    if w_mech_fixed is not None:
        w_mech = w_mech_fixed
    p = params
    w_el = p.n_p * w_mech
    dpsi_a = p.L_m / p.T_r * i_a - psi_a / p.T_r - w_el * psi_b
    dpsi_b = p.L_m / p.T_r * i_b - psi_b / p.T_r + w_el * psi_a
    k_r = p.L_m / p.L_r
    di_a = (-p.R_s * i_a + u_s_ab[0] - k_r * dpsi_a) / p.sigma_L_s
    di_b = (-p.R_s * i_b + u_s_ab[1] - k_r * dpsi_b) / p.sigma_L_s
    T_e = p.k_t * (psi_a * i_b - psi_b * i_a)
    dw = 0.0 if w_mech_fixed is not None else (T_e - p.f_v * w_mech - T_L) / p.J
    return np.array([di_a, di_b, dpsi_a, dpsi_b, dw])


@dataclass
class MotorState:
    """Plant state: stator current, rotor flux (complex, alpha-beta), speed and angle."""

    i_s: complex = 0j
    psi_r: complex = 0j
    w_mech: float = 0.0
    theta_mech: float = 0.0

    def as_array(self) -> NDArray[np.float64]:
        """Return ``[i_sa, i_sb, psi_ra, psi_rb, w_mech, theta_mech]``."""
        return np.array([self.i_s.real, self.i_s.imag, self.psi_r.real, self.psi_r.imag,
                         self.w_mech, self.theta_mech])


@kernel
def drifted_coefficients(R_s, R_r, L_m, L_sigma_s, L_sigma_r, n_p, t_s, psi_abs, thermal,
                         R_s_final, R_r_final, ramp_s, saturation, psi_ref, exponent):
    """
    Electrical coefficients and ``k_t`` under thermal drift and/or saturation.

    The resistances follow :func:`thermal_scales` at ``t_s`` when ``thermal``; ``L_m`` follows
    :func:`saturated_L_m` at the flux magnitude ``psi_abs`` when ``saturation``, the leakage
    inductances held. Returns ``(a, b0, b1, c, d0, g, k_t)``.
    """
    if thermal:
        k_s, k_r = thermal_scales(t_s, R_s_final, R_r_final, ramp_s)
        R_s, R_r = R_s * k_s, R_r * k_r
    if saturation:
        L_m = saturated_L_m(L_m, psi_abs, psi_ref, exponent)
    L_r = L_sigma_r + L_m
    a, b0, b1, c, d0, g = electrical_coefficients(R_s, L_sigma_s + L_m, L_r, L_m, R_r)
    return a, b0, b1, c, d0, g, 1.5 * n_p * L_m / L_r


class InductionMotor:
    """
    Discrete-time induction motor (single machine, Python scalars for speed).

    Parameters
    ----------
    params : MotorParams
        True plant parameters.
    T_s : float
        Step (s), the control period; the voltage is held over it.
    saturation, thermal : optional
        Plant-only effects; ``None`` (default) disables them.

    """

    def __init__(self, params: MotorParams, T_s: float, *, saturation: Saturation | None = None,
                 thermal: ThermalDrift | None = None, iterations: int = 2) -> None:
        require_positive('InductionMotor', T_s=T_s)
        if iterations not in (1, 2, 3):
            raise ValueError(f'InductionMotor.iterations must be 1, 2 or 3, got {iterations!r}')
        self.iterations = iterations
        self.params = params
        self.T_s = float(T_s)
        self.saturation = saturation
        self.thermal = thermal
        self.state = MotorState()
        self._acc_prev = (0.0, 0.0, 0.0)
        self._has_prev = False
        self._coef = ElectricalCoefficients.from_params(
            params.R_s, params.L_s, params.L_r, params.L_m, params.R_r)
        self.T_e = 0.0

    def set_params(self, params: MotorParams) -> None:
        """Change the true parameters between steps (parameter drift), keeping the state."""
        self.params = params
        self._coef = ElectricalCoefficients.from_params(
            params.R_s, params.L_s, params.L_r, params.L_m, params.R_r)

    def reset(self, state: MotorState | None = None) -> None:
        """Set the state (default: at rest, demagnetised)."""
        self.state = state if state is not None else MotorState()
        self._acc_prev = (0.0, 0.0, 0.0)
        self._has_prev = False
        self.T_e = torque(self.params, self.state.i_s, self.state.psi_r)

    def _coefficients(self, t_s: float) -> tuple[ElectricalCoefficients, float]:
        """Electrical coefficients and ``k_t`` at time ``t_s`` and the present flux."""
        p = self.params
        if self.saturation is None and self.thermal is None:
            return self._coef, p.k_t
        th = self.thermal or ThermalDrift()
        sat = self.saturation or Saturation()
        *coef, k_t = drifted_coefficients(
            p.R_s, p.R_r, p.L_m, p.L_sigma_s, p.L_sigma_r, float(p.n_p), t_s,
            abs(self.state.psi_r), self.thermal is not None, th.R_s_scale_final,
            th.R_r_scale_final, th.ramp_time_s, self.saturation is not None, sat.psi_ref_wb,
            sat.exponent)
        return ElectricalCoefficients(*coef), k_t

    def step(self, u_s_ab: complex, T_L: float | LoadProfile = 0.0, *, t_s: float = 0.0,
             w_mech_fixed: float | None = None) -> MotorState:
        """
        Advance one period with ``u_s_ab`` (V, complex) held; return the new state.

        ``T_L`` is the load torque (N m, positive opposes positive speed) or a
        :class:`~.load.LoadProfile` (evaluated at ``t_s`` and at the mean speed of the step).
        ``w_mech_fixed`` imposes the speed (dynamometer mode). ``t_s`` is the time at the start
        of the step (load profile, thermal drift).
        """
        st = self.state
        p = self.params
        coef, k_t = self._coefficients(t_s)
        ab = (coef.a, coef.b0, coef.b1, coef.c, coef.d0, coef.g, float(p.n_p))
        i0, psi0 = complex(st.i_s), complex(st.psi_r)
        if w_mech_fixed is None:
            if isinstance(T_L, LoadProfile):
                load = (T_L.set_torque(t_s), float(T_L.mode == 'brake'),
                        T_L.brake_smooth_rad_s, T_L.viscous_n_m_s)
            else:
                load = (float(T_L), 0.0, 1.0, 0.0)
            out = advance(*ab, p.J, p.f_v, k_t, self.T_s, i0, psi0, float(st.w_mech),
                          complex(u_s_ab), *load, 1.0, 0.0, *self._acc_prev, self._has_prev,
                          self.iterations)
            i1, psi1, w1, dtheta, T_e1 = out[:5]
            self._acc_prev = out[5:]
            self._has_prev = True
        else:
            w = float(w_mech_fixed)
            i1, psi1 = electrical_step(*ab, i0, psi0, complex(u_s_ab), w, 0.0, self.T_s)
            w1, dtheta = w, w * self.T_s
            T_e1 = k_t * (psi1.real * i1.imag - psi1.imag * i1.real)
            self._has_prev = False
        st.i_s, st.psi_r, st.w_mech = i1, psi1, w1
        st.theta_mech = wrap_angle(st.theta_mech + dtheta)
        self.T_e = T_e1
        return st


TWO_PI = 2.0 * math.pi


@kernel
def wrap_angle(theta):
    """``theta`` (rad) brought into [-pi, pi] when it left it."""
    if theta > math.pi or theta < -math.pi:
        return theta - TWO_PI * round(theta / TWO_PI)
    return theta


@kernel
def predicted_accelerations(T_e0, w0, J, f_v, T_set, brake, smooth, visc, scale, offset, pa, pb,
                            pc, has_prev):
    """
    Return the acceleration's start value and its predicted middle and end (rad/s^2).

    The start from the torque ``T_e0`` at ``w0``; the middle and end from the previous step's
    parabola ``pa, pb, pc`` (``has_prev``), else constant (:func:`advance`).
    """
    f0 = (T_e0 - f_v * w0 - load_torque(T_set, brake, smooth, visc, scale, offset, w0)) / J
    if has_prev:                                      # predictor: last step's parabola
        fh = f0 + (pa - 3.0 * pb + 3.0 * pc) - pc
        f1 = f0 + (3.0 * pa - 8.0 * pb + 6.0 * pc) - pc
    else:                                             # first step: constant acceleration
        fh = f1 = f0
    return f0, fh, f1


@kernel
def corrected_accelerations(T_e0, i_h, psi_h, i1, psi1, k_t, w_bar, J, f_v, T_set, brake,
                            smooth, visc, scale, offset):
    """
    Return the torque at a step's end and the accelerations at its start, middle and end.

    From the start's torque ``T_e0`` and the machine's state at the middle and the end;
    friction and load at the step's mean speed ``w_bar``. ``(T_e1, f0, fh, f1)``.
    """
    T_eh = k_t * (psi_h.real * i_h.imag - psi_h.imag * i_h.real)
    T_e1 = k_t * (psi1.real * i1.imag - psi1.imag * i1.real)
    drag = f_v * w_bar + load_torque(T_set, brake, smooth, visc, scale, offset, w_bar)
    return T_e1, (T_e0 - drag) / J, (T_eh - drag) / J, (T_e1 - drag) / J


@kernel
def advance(a0, b0, b1, c0, d0, g, n_p, J, f_v, k_t, T_s, i0, psi0, w0, u, T_set, brake,
            smooth, visc, scale, offset, pa, pb, pc, has_prev, passes):
    """
    One step of eqs. (1)-(5) with the voltage held.

    Electrical part (coefficients ``a0 .. g`` of :class:`ElectricalCoefficients`): exact for the
    matrix at the mean speed of the step plus the Magnus term for its speed change
    (:func:`electrical_step`). Mechanics: the acceleration is the parabola through its values at
    the start, middle and end of the step (Simpson), predicted from the previous step's
    parabola ``pa, pb, pc`` and corrected ``passes`` times. Friction and the load torque
    (:func:`~.load.load_torque` of ``T_set .. offset``, N m) are held at the mean speed of the
    step.

    Returns ``(i1, psi1, w1, dtheta, T_e1, f0, fh, f1)``, the last three to pass as
    ``pa, pb, pc`` next step.
    """
    T_e0 = k_t * (psi0.real * i0.imag - psi0.imag * i0.real)
    f0, fh, f1 = predicted_accelerations(T_e0, w0, J, f_v, T_set, brake, smooth, visc, scale,
                                         offset, pa, pb, pc, has_prev)
    i1, psi1, T_e1 = i0, psi0, T_e0
    for _ in range(passes):
        w_h, w1, wa, wb = speed_profile(w0, f0, fh, f1, T_s)
        i1, psi1 = electrical_step(a0, b0, b1, c0, d0, g, n_p, i0, psi0, u, 0.5 * (wa + wb),
                                   w1 - w0, T_s)
        # midpoint state by cubic Hermite interpolation (O(T_s^4)) from the end states and
        # their derivatives A(w) x + b u: it feeds Simpson's rule on the torque
        we0 = n_p * w0
        we1 = n_p * w1
        di0 = a0 * i0 + (b0 + b1 * we0) * psi0 + g * u
        dpsi0 = c0 * i0 + (d0 + 1j * we0) * psi0
        di1 = a0 * i1 + (b0 + b1 * we1) * psi1 + g * u
        dpsi1 = c0 * i1 + (d0 + 1j * we1) * psi1
        i_h = 0.5 * (i0 + i1) + 0.125 * T_s * (di0 - di1)
        psi_h = 0.5 * (psi0 + psi1) + 0.125 * T_s * (dpsi0 - dpsi1)
        T_e1, f0, fh, f1 = corrected_accelerations(T_e0, i_h, psi_h, i1, psi1, k_t,
                                                   0.5 * (wa + wb), J, f_v, T_set, brake,
                                                   smooth, visc, scale, offset)
    w_h, w1, wa, wb = speed_profile(w0, f0, fh, f1, T_s)
    return i1, psi1, w1, 0.5 * T_s * (wa + wb), T_e1, f0, fh, f1


@kernel
def coast(d0, n_p, J, f_v, T_s, psi0, w0, T_set, brake, smooth, visc, scale, offset):
    """
    One step with the stator open (the inverter's gates off): no stator current, no torque.

    The leakage current's energy returns to the DC link through the free-wheeling diodes within
    a sample or two, so the current is taken as zero from the step's start. The rotor flux then
    follows eq. (2) with ``i_s = 0``: it decays with the rotor time constant (``d0 = -1/T_r``)
    and turns with the rotor, exact for the step's mean speed. The speed follows friction and
    the load (:func:`~.load.load_torque`) at the step's mean speed, two passes. Returns
    ``(psi1, w1, dtheta, f)``, ``f`` the acceleration (rad/s^2).
    """
    w1 = w0
    f = 0.0
    for _ in range(2):
        w_bar = 0.5 * (w0 + w1)
        f = -(f_v * w_bar + load_torque(T_set, brake, smooth, visc, scale, offset, w_bar)) / J
        w1 = w0 + T_s * f
    w_bar = 0.5 * (w0 + w1)
    psi1 = psi0 * cmath.exp(complex(d0, n_p * w_bar) * T_s)
    return psi1, w1, T_s * w_bar, f
