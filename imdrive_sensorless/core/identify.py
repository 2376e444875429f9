r"""
Offline identification of the identifiable set (paper Section VI, docs/paper.md section 8).

Model (41)-(42) in complex variables with the scaled rotor flux ``psi~ = (L_m/L_r) psi_r`` and
``L_m^2 / L_r = L_s - sigma_L_s``::

    sigma_L_s di/dt   = -(R_s + (L_s - sigma_L_s)/T_r) i + (1/T_r - j w) psi~ + u
              dpsi~/dt =  ((L_s - sigma_L_s)/T_r) i - (1/T_r - j w) psi~

``w`` electrical speed (``n_p`` times the measured mechanical speed). The currents are
simulated from the measured voltages and speed, and ``beta = [R_s, L_s, sigma_L_s, T_r]``
minimises the mean squared current error (43) by Levenberg-Marquardt
(``scipy.optimize.least_squares(method='lm')``). The initial scaled flux is fitted with them
(two nuisance unknowns), so a window need not start at rest.

Discretisation: exact zero-order hold of each period, the voltage held and the speed taken as
the mean of the period's two ends; the ``(2x2)`` matrix exponentials of all periods in closed
form (vectorised), then the recursion ``x_k = Phi_k x_{k-1} + Gamma_k u_k``.

Uncertainty: the covariance ``s^2 (J^T J)^-1`` of the linearised problem (``s^2`` the residual
variance), standard errors and 95 % intervals from it, propagated to ``L_m, L_r, R_r`` (eqs.
(45)-(48), ``sigma_r = 2 sigma_s``) by the delta method. When the data does not excite the
parameters (a column-scaled Jacobian with a large condition number, or a large relative
standard error) the result carries warnings instead of a confident-looking number.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Callable, Mapping

import numpy as np
from scipy.optimize import least_squares

from .drive.motor import zoh_coefficients
from .params import MotorParams

__all__ = ['BETA', 'DERIVED', 'IdentificationResult', 'identify', 'simulate_currents',
           'derive_t_model', 'speed_from_angle', 'noise_floor', 'MAX_NFEV', 'MIN_WINDOW_S',
           'MIN_SAMPLES']

BETA = ('R_s', 'L_s', 'sigma_L_s', 'T_r')
DERIVED = ('L_m', 'L_r', 'R_r')
MIN_WINDOW_S = 0.1          # below this a window cannot show the rotor time constant (~0.1 s)
MIN_SAMPLES = 100
COND_WARN = 20.0            # condition number of the column-scaled Jacobian (good data: ~3)
REL_STD_WARN = 0.02         # relative standard error
RESIDUAL_WARN = 2.0         # residual rms over the measurement-noise floor
MAX_NFEV = 400              # model evaluations the fit may take


def zoh(beta, w_el: np.ndarray, T_s: float):
    """
    Return ``(p11, p12, p21, p22, q1, q2)`` of every period (arrays, complex).

    ``x_k = P x_{k-1} + q u_k`` for ``x = [i, psi~]``; ``w_el`` holds each period's electrical
    speed (rad/s). The exact discretisation is the motor's (:func:`motor.zoh_coefficients`).
    """
    R_s, L_s, sL, T_r = (float(b) for b in beta)
    a = (L_s - sL) / T_r
    g = 1.0 / T_r - 1j * np.asarray(w_el, float)
    return zoh_coefficients(-(R_s + a) / sL, g / sL, a, -g, 1.0 / sL, float(T_s))


def affine_recursion(p11, p12, p21, p22, v1, v2, x0: tuple[complex, complex]):
    """Return ``x_k = P_k x_{k-1} + v_k`` for k = 1..N as two arrays (one pass)."""
    p11, p12, p21, p22, v1, v2 = (np.broadcast_to(x, np.shape(v1)).tolist()
                                  for x in (p11, p12, p21, p22, v1, v2))
    x1, x2 = complex(x0[0]), complex(x0[1])
    out1, out2 = [], []
    for k in range(len(v1)):
        x1, x2 = p11[k] * x1 + p12[k] * x2 + v1[k], p21[k] * x1 + p22[k] * x2 + v2[k]
        out1.append(x1)
        out2.append(x2)
    return np.array(out1), np.array(out2)


def simulate_currents(beta, u: np.ndarray, w_el: np.ndarray, T_s: float, i0: complex,
                      psi0: complex = 0j) -> np.ndarray:
    """
    Currents of model (41)-(42) at samples 1..N.

    ``u[k]`` is the voltage over period k (between samples k-1 and k), ``w_el[k]`` that
    period's electrical speed; ``i0``, ``psi0`` the state at sample 0.
    """
    p11, p12, p21, p22, q1, q2 = zoh(beta, w_el, T_s)
    u = np.asarray(u, complex)
    return affine_recursion(p11, p12, p21, p22, q1 * u, q2 * u, (i0, psi0))[0]


def derive_t_model(R_s: float, L_s: float, sigma_L_s: float, T_r: float) -> dict[str, float]:
    """``L_m, L_r, R_r`` (and the leakage factors) with ``sigma_r = 2 sigma_s``, eqs. (44)-(48)."""
    m = MotorParams.from_identified(R_s, L_s, sigma_L_s, T_r, n_p=1, J=1.0, f_v=1.0)
    sigma = sigma_L_s / L_s
    return {'L_m': m.L_m, 'L_r': m.L_r, 'R_r': m.R_r, 'sigma': sigma,
            'sigma_s': m.L_s / m.L_m - 1.0, 'sigma_r': m.L_r / m.L_m - 1.0}


def speed_from_angle(theta: np.ndarray, T_s: float, window_s: float = 4e-3) -> np.ndarray:
    """
    Mechanical speed from encoder angles without lag: a Savitzky-Golay derivative.

    A zero-phase derivative (2nd-order polynomial over ``window_s``) of the unwrapped angle;
    offline, so unlike the drive's PLL it does not lag in the accelerations that excite the
    parameters.
    """
    from scipy.signal import savgol_filter
    theta = np.unwrap(np.asarray(theta, float))
    n = max(5, int(round(window_s / T_s)) | 1)
    if len(theta) < n:
        raise ValueError(f'speed from angle: {len(theta)} samples, the derivative window '
                         f'needs {n}')
    return savgol_filter(theta, n, 2, deriv=1, delta=T_s)


@dataclass
class IdentificationResult:
    """What ``identify`` found, with its uncertainty and its warnings."""

    beta: dict[str, float]
    std: dict[str, float]
    derived: dict[str, float]
    derived_std: dict[str, float]
    initial: dict[str, float]
    psi0: complex
    residual_rms_a: float
    cost: float                      # S(beta) of eq. (43), A^2
    noise_floor_a: float             # white noise of the measured currents (A rms)
    rho: float                       # lag-1 autocorrelation of the residual
    n_samples: int
    window_s: tuple[float, float]
    condition: float
    correlation: list[list[float]]
    nfev: int
    success: bool
    message: str
    warnings: list[str] = field(default_factory=list)
    i_fit: np.ndarray | None = None

    def interval95(self, name: str) -> tuple[float, float]:
        """Return the 95 % confidence interval of a parameter (beta or derived)."""
        v = self.beta.get(name, self.derived.get(name))
        s = self.std.get(name, self.derived_std.get(name))
        return v - 1.96 * s, v + 1.96 * s

    def motor(self, base: MotorParams) -> MotorParams:
        """Return the T-model of the identified set (mechanics and label from ``base``)."""
        return MotorParams.from_identified(
            **self.beta, n_p=base.n_p, J=base.J, f_v=base.f_v,
            label=f'identified (imdrive-identify), mechanics of {base.label or "the base"}')

    def report(self) -> dict:
        """Return the plain-data report, the JSON that ``imdrive-identify --report`` writes."""
        return {
            'identified': {k: {'value': v, 'std': self.std[k],
                               'ci95': list(self.interval95(k))} for k, v in self.beta.items()},
            'derived': {k: {'value': v, 'std': self.derived_std.get(k, float('nan')),
                            'ci95': list(self.interval95(k))} if k in DERIVED else
                        {'value': v} for k, v in self.derived.items()},
            'initial': self.initial,
            'initial_scaled_flux_wb': [self.psi0.real, self.psi0.imag],
            'residual_rms_a': self.residual_rms_a, 'noise_floor_a': self.noise_floor_a,
            'cost_S_a2': self.cost, 'residual_autocorrelation': self.rho,
            'n_samples': self.n_samples, 'window_s': list(self.window_s),
            'jacobian_condition': self.condition, 'correlation': self.correlation,
            'nfev': self.nfev, 'success': self.success, 'message': self.message,
            'warnings': self.warnings,
        }


def noise_floor(i: np.ndarray) -> float:
    """
    White measurement-noise level of a sampled current (A rms of the complex vector).

    From second differences, which remove the (smooth) signal: ``var(d2) = 6 sigma^2`` per
    component, estimated robustly (median absolute deviation).
    """
    d2 = i[2:] - 2.0 * i[1:-1] + i[:-2]
    if d2.size < 3:
        return 0.0
    sig = [1.4826 * np.median(np.abs(x - np.median(x))) / math.sqrt(6.0)
           for x in (d2.real, d2.imag)]
    return float(math.hypot(*sig))


def _check(name: str, x: np.ndarray, n: int) -> None:
    if x.shape != (n,):
        raise ValueError(f'identify: {name} has shape {x.shape}, expected ({n},) like the '
                         f'currents')
    bad = ~np.isfinite(x)
    if bad.any():
        raise ValueError(f'identify: {name} has {int(bad.sum())} non-finite sample(s), the '
                         f'first at index {int(np.argmax(bad))}; choose a window without them')


def _checked_inputs(u, i, w_mech, T_s: float, initial) -> tuple:
    """Return the arrays as complex/float and the start; ``ValueError`` names a bad input."""
    u, i, w_mech = (np.asarray(x) for x in (u, i, w_mech))
    u, i, w_mech = u.astype(complex), i.astype(complex), w_mech.astype(float)
    n = len(i)
    if not (T_s > 0 and math.isfinite(T_s)):
        raise ValueError(f'identify: sample period must be positive, got {T_s!r}')
    duration = (n - 1) * T_s
    if n < MIN_SAMPLES or duration < MIN_WINDOW_S:
        raise ValueError(f'identify: the window has {n} samples ({duration:.4f} s); the '
                         f'identification needs at least {MIN_WINDOW_S} s and {MIN_SAMPLES} '
                         f'samples')
    _check('voltage', u, n)
    _check('speed', w_mech, n)
    if i.shape != (n,):
        raise ValueError(f'identify: currents must be a 1-D array, got shape {i.shape}')
    if isinstance(initial, MotorParams):
        initial = initial.identified()
    beta0 = np.array([float(initial[k]) for k in BETA])
    if not (np.all(np.isfinite(beta0)) and np.all(beta0 > 0) and beta0[2] < beta0[1]):
        raise ValueError(f'identify: the starting point must be positive with sigma_L_s < L_s, '
                         f'got {dict(zip(BETA, beta0))}')
    if not np.isfinite(i[0]):
        raise ValueError('identify: the first current of the window is not finite')
    return u, i, w_mech, duration, beta0


def _covariance(sol, beta: np.ndarray) -> tuple:
    """Return the fit's covariance, its scaled Jacobian's condition, the dead parameters."""
    r = sol.fun
    m_res, n_par = len(r), 6
    s2 = float(r @ r) / max(m_res - n_par, 1)
    J = sol.jac / np.concatenate([beta, [_PSI_SCALE, _PSI_SCALE]])     # d r / d(beta, psi0)
    norms = np.linalg.norm(J, axis=0)
    dead = [BETA[j] for j in range(4) if not norms[j] > 1e-12 * max(norms.max(), 1e-300)]
    Js = J / np.where(norms > 0, norms, 1.0)
    sv = np.linalg.svd(Js, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf
    # residuals of a model fit are not white (speed noise, the fit itself): inflate the
    # covariance by the AR(1) effective-sample-size factor (1 + rho) / (1 - rho)
    e_fit = r[:m_res // 2] + 1j * r[m_res // 2:]
    power = max(float(np.vdot(e_fit, e_fit).real), 1e-300)
    rho = float(np.real(np.vdot(e_fit[:-1], e_fit[1:]))) / power
    rho = min(max(rho, 0.0), 0.999)
    cov = s2 * (1.0 + rho) / (1.0 - rho) * np.linalg.pinv(J.T @ J)
    return cov, cond, dead, rho


def _derived_std(beta: np.ndarray, cov4: np.ndarray) -> dict[str, float]:
    """Return the derived T-model values' standard errors (delta method, central differences)."""
    grad = np.empty((len(DERIVED), 4))
    for j in range(4):
        h = 1e-6 * beta[j]
        bp, bm = beta.copy(), beta.copy()
        bp[j] += h
        bm[j] -= h
        dp, dm = derive_t_model(*bp), derive_t_model(*bm)
        grad[:, j] = [(dp[k] - dm[k]) / (2 * h) for k in DERIVED]
    dcov = grad @ cov4 @ grad.T
    return {k: float(math.sqrt(max(dcov[a, a], 0.0))) for a, k in enumerate(DERIVED)}


def _fit_warnings(dead: list[str], cond: float, beta_d: dict, std_d: dict, sol,
                  rms: float, floor: float) -> list[str]:
    """Return what makes the identified values doubtful, one sentence each."""
    warnings = []
    if dead:
        warnings.append(f'the currents do not depend on {", ".join(dead)} in this window: '
                        f'the data does not excite {"it" if len(dead) == 1 else "them"}')
    if not math.isfinite(cond) or cond > COND_WARN:
        warnings.append(f'poorly exciting data: the scaled Jacobian has condition number '
                        f'{cond:.3g} (> {COND_WARN:g}); the parameters are not separately '
                        f'identifiable from this window (excite with flux build-up, speed '
                        f'steps and load)')
    rel = {k: std_d[k] / abs(beta_d[k]) for k in BETA}
    loose = [f'{k} +-{100 * v:.2g} %' for k, v in rel.items() if not v <= REL_STD_WARN]
    if loose:
        warnings.append(f'large standard errors: {", ".join(loose)} (above '
                        f'{100 * REL_STD_WARN:g} %)')
    if not sol.success:
        warnings.append(f'the optimiser did not converge: {sol.message}')
    if rms > RESIDUAL_WARN * floor:
        warnings.append(f'the model does not explain the data: residual {rms:.3g} A rms against '
                        f'a measurement noise floor of {floor:.3g} A (a lagging speed signal, '
                        f'dead time, saturation or sensor errors bias the values)')
    return warnings


_PSI_SCALE = 0.5            # the initial flux is fitted as this times (theta_4 + j theta_5) Wb


def identify(u: np.ndarray, i: np.ndarray, w_mech: np.ndarray, T_s: float, n_p: int,
             initial: Mapping[str, float] | MotorParams, t0: float = 0.0,
             max_nfev: int = MAX_NFEV,
             progress: Callable[[int], None] | None = None) -> IdentificationResult:
    """
    Identify ``beta = [R_s, L_s, sigma_L_s, T_r]`` from sample-aligned arrays.

    ``u[k]`` voltage over ``(k-1, k]``, ``i[k]`` measured current at ``k`` (complex alpha-beta,
    V and A), ``w_mech[k]`` measured mechanical speed (rad/s); ``initial`` the starting point
    (a ``MotorParams`` or the four values). Non-finite currents are left out of the fit (a
    warning counts them); non-finite voltages or speeds, a window shorter than
    ``MIN_WINDOW_S`` or a non-physical starting point raise ``ValueError``. ``progress(n)``
    is called with the number of model evaluations so far.
    """
    u, i, w_mech, duration, beta0 = _checked_inputs(u, i, w_mech, T_s, initial)
    ok = np.isfinite(i)
    w_el = n_p * 0.5 * (w_mech[1:] + w_mech[:-1])       # each period's mean speed
    u_p, i_meas, mask = u[1:], i[1:], ok[1:]

    def model(theta: np.ndarray) -> np.ndarray:
        beta = beta0 * np.exp(theta[:4])
        psi0 = _PSI_SCALE * complex(theta[4], theta[5])
        return simulate_currents(beta, u_p, w_el, T_s, i[0], psi0)

    calls = [0]

    def residual(theta: np.ndarray) -> np.ndarray:
        calls[0] += 1
        if progress is not None:
            progress(calls[0])
        e = (i_meas - model(theta))[mask]
        r = np.concatenate([e.real, e.imag])
        return np.where(np.isfinite(r), r, 1e6)

    # log-parameters: positive by construction and scaled alike (relative changes)
    sol = least_squares(residual, np.zeros(6), method='lm', x_scale=1.0, max_nfev=max_nfev,
                        xtol=1e-12, ftol=1e-12, gtol=1e-12)
    beta = beta0 * np.exp(sol.x[:4])
    cov, cond, dead, rho = _covariance(sol, beta)
    std = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid='ignore', divide='ignore'):
        corr = cov / np.outer(std, std)
    beta_d = dict(zip(BETA, map(float, beta)))
    std_d = dict(zip(BETA, map(float, std[:4])))
    if beta_d['sigma_L_s'] >= beta_d['L_s']:
        raise ValueError(f'identify: the fit ended at sigma_L_s >= L_s ({beta_d}); the data '
                         f'does not identify the model')
    i_hat = model(sol.x)
    rms = float(np.sqrt(np.mean(np.abs((i_meas - i_hat)[mask]) ** 2)))
    floor = noise_floor(i[ok])
    warnings = ([f'{int((~ok).sum())} non-finite current sample(s) left out of the fit']
                if (~ok).any() else [])
    warnings += _fit_warnings(dead, cond, beta_d, std_d, sol, rms, floor)
    return IdentificationResult(
        beta=beta_d, std=std_d, derived=derive_t_model(**beta_d),
        derived_std=_derived_std(beta, cov[:4, :4]),
        initial=dict(zip(BETA, map(float, beta0))), psi0=_PSI_SCALE * complex(*sol.x[4:6]),
        residual_rms_a=rms, cost=rms * rms, noise_floor_a=floor, rho=rho, n_samples=len(i),
        window_s=(t0, t0 + duration),
        condition=cond, correlation=np.round(corr[:4, :4], 4).tolist(), nfev=calls[0],
        success=bool(sol.success), message=str(sol.message), warnings=warnings,
        i_fit=np.concatenate([[i[0]], i_hat]))
