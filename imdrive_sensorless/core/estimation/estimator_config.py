"""
Configuration of the sensorless estimators: one validated, frozen dataclass for every kind.

Defaults are the paper's design (Section VII): ``P0 = 50 I4``, ``x0 = 0``, ``R = I2``,
``Q = diag{2e-2, 2e-2, 2e-3, 2e-3}``, uncertainty R_s, R_r +-50 %, L_m +-30 %, TLS EXIN speed
adaptation with the scaling of docs/paper.md section 7; the RDKF's bound is the structured
one, its data exact (``N_b = 0``) and ``lambda = 3 lambda_l`` (the paper: ``db = dF x^``, 1.5;
docs/findings.md for why).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
import math
from typing import Any, Mapping

from .descriptor import DISCRETISATIONS, UNCERTAINTY_FORMS
from .uncertainty import UncertaintyBox
from ..params import CONTROL_PERIOD_S, motor_from, MotorParams, SUBSTITUTE_750W
from ..validation import dataclass_from, require_nonnegative

__all__ = ['EstimatorConfig', 'ESTIMATOR_KINDS', 'SPEED_LAWS']

ESTIMATOR_KINDS = ('rdkf', 'dkf', 'ekf', 'mras', 'rfo')
SPEED_LAWS = ('tls', 'rls')
_CHOICES = {'kind': ESTIMATOR_KINDS, 'speed_law': SPEED_LAWS,
            'uncertainty_form': UNCERTAINTY_FORMS, 'lambda_rule': ('fixed', 'optimal'),
            'discretisation': DISCRETISATIONS}
# fields that must be > 0 (and finite)
_POSITIVE = ('T_s', 'q_current', 'q_flux', 'r', 'p0', 'tls_mu', 'tls_scale_rad_s', 'tls_eps',
             'rls_p0', 'psi_min_wb', 'w_max_el_rad_s', 'i_max_a', 'ekf_q_current',
             'ekf_q_flux', 'ekf_q_speed', 'ekf_r', 'ekf_p0_current', 'ekf_p0_flux',
             'ekf_p0_speed', 'mras_kp', 'mras_ki', 'mras_cutoff_rad_s', 'rfo_zeta',
             'rfo_speed_bandwidth_hz', 'nis_upper',
             'rs_adaptation_time_s', 'rs_adaptation_min_current_a',
             'rs_adaptation_speed_max_rad_s')


@dataclass(frozen=True)
class EstimatorConfig:
    """
    Every setting of an estimator (units in the names or below).

    kind : 'rdkf' (robust descriptor KF + speed law), 'dkf' (nominal DKF + speed law),
        'ekf' (5th-order EKF, speed as random walk), 'mras' (rotor-flux MRAS), 'rfo'
        (reduced-order flux observer with speed adaptation, Hinkkanen et al. 2010).
    motor : nominal motor parameters the estimator is designed on.
    q_current, q_flux, r, p0 : ``Q = diag{q_current x2, q_flux x2}``, ``R = r I2``,
        ``P0 = p0 I4`` (the machine is isotropic: one value per 2-vector).
    discretisation : the rdkf/dkf model, 'euler' (the paper's eqs. (9)-(10)) or
        'second-order' (:mod:`.descriptor`: no steady-state error of first order in ``T_s``).
    uncertainty, uncertainty_form : the design box and the bound's form: 'structured' (one
        signed channel per parameter, scaled to cover the box) or 'elementwise' (the first
        reading of eq. (12); no valid bound, kept for comparison).
    data_uncertainty : whether the model uncertainty also acts on the data of the robust LS
        step, ``db = dF x^`` as in eq. (32) (True: the paper's min-max, which pulls the
        estimate toward the states the uncertainty cannot act on, zero rotor current and zero
        flux, and so biases the slip under load), or only on the correction ``x_k - x^``
        (False, the default: ``N_b = 0``, no such pull).
    lambda_rule, lambda_factor : eq. (36) ``lam = factor lam_l`` or 'optimal' (min G(lam)).
        The paper's factor is 1.5; the default 3 keeps ``Q^ = Q - M_f M_f'/lam`` nearer ``Q``
        (with exact data the larger ``lam`` costs no bias; docs/findings.md).
    speed_law : 'tls' (TLS EXIN, eqs. (39)-(40)) or 'rls' (eqs. (37)-(38)).
    tls_mu, tls_scale_rad_s, tls_eps : normalised step, speed scaling s (el. rad/s), regulariser.
    rls_forgetting, rls_p0 : forgetting factor tau (< 1) and initial P.
    psi_min_wb, adapt_after_s : speed adaptation frozen until ``|psi_r^|`` exceeds this (Wb)
        and this long (s) after a reset (the paper fluxes the machine for 0.5 s first; during
        the DC build-up the regressor carries no speed information). The observer (kind
        'rfo') runs as the current model meanwhile (:mod:`.reduced_observer`).
    w_max_el_rad_s : speed estimate clipped to +- this (el. rad/s); reaching it flags divergence.
    i_max_a : a measured current vector beyond this (A) is rejected as absurd.
    nis_window, nis_upper, nis_persist : NIS averaged over windows of ``nis_window`` samples;
        ``nis_persist`` consecutive windows above ``nis_upper`` flag divergence.
    auto_reset : reset the estimator automatically when divergence is flagged.
    rs_adaptation, rs_adaptation_time_s, rs_adaptation_after_s, rs_adaptation_min_current_a,
    rs_adaptation_speed_max_rad_s :
        online stator-resistance adaptation for 'rdkf'/'dkf' (off by default): the gradient
        law of Kubota, Matsuse, Nakano (IEEE TIA 29(2), 1993), ``dR_s/dt ~ -Re(e_i conj(i^))``
        with the filter's innovation as the current error ``e_i``, normalised by ``|i^|^2`` so
        that an R_s error decays with this time constant (s); frozen this long after a reset
        (s) and while the estimated current is below this (A); the gain fades linearly to zero
        at this estimated mechanical speed (rad/s): R_s acts on the stator voltage against a
        back-EMF that grows with speed, so above a few Hz it is weakly observable and the
        model's other errors (Euler discretisation) would drive it.
    ekf_* : EKF covariances (A^2, Wb^2, (el. rad/s)^2 per sample) and initial variances.
    mras_kp, mras_ki, mras_cutoff_rad_s : MRAS PI gains (el. rad/s per rad, per rad s) and the
        cut-off of the drift-free integrators (rad/s). 1 rad/s: at 5 rad/s the filters' phase
        at the few rad/s of stator frequency of low-speed regeneration lost the loop
        (``stress-low-speed-regen``, ``stress-zero-crossing``); at 1 rad/s both hold, and so do
        the paper's scenarios on the nominal design (docs/findings.md).
    rfo_zeta, rfo_speed_bandwidth_hz : the observer's gain ``k_1 = (alpha/2 + zeta |w_m|) /
        (alpha - j w_m)`` and its speed adaptation's pole (Hz); motulator's defaults.
    """

    kind: str = 'rdkf'
    motor: MotorParams = SUBSTITUTE_750W
    T_s: float = CONTROL_PERIOD_S
    q_current: float = 2e-2
    q_flux: float = 2e-3
    r: float = 1.0
    discretisation: str = 'euler'
    p0: float = 50.0
    uncertainty: UncertaintyBox = field(default_factory=UncertaintyBox)
    uncertainty_form: str = 'structured'
    data_uncertainty: bool = False
    lambda_rule: str = 'fixed'
    lambda_factor: float = 3.0
    speed_law: str = 'tls'
    tls_mu: float = 0.05
    tls_scale_rad_s: float = 300.0
    tls_eps: float = 1e-6
    rls_forgetting: float = 0.95
    rls_p0: float = 1e9
    psi_min_wb: float = 0.15
    adapt_after_s: float = 0.5
    w_max_el_rad_s: float = 2500.0
    i_max_a: float = 60.0
    nis_window: int = 1200
    nis_upper: float = 50.0
    nis_persist: int = 5
    auto_reset: bool = False
    rs_adaptation: bool = False
    rs_adaptation_time_s: float = 0.5
    rs_adaptation_after_s: float = 0.2
    rs_adaptation_min_current_a: float = 0.5
    rs_adaptation_speed_max_rad_s: float = 20.0
    ekf_q_current: float = 1e-2
    ekf_q_flux: float = 1e-4
    ekf_q_speed: float = 2.0
    ekf_r: float = 1e-2
    ekf_p0_current: float = 1.0
    ekf_p0_flux: float = 1e-2
    ekf_p0_speed: float = 1e2
    mras_kp: float = 400.0
    mras_ki: float = 4e4
    mras_cutoff_rad_s: float = 1.0
    rfo_zeta: float = 0.2
    rfo_speed_bandwidth_hz: float = 60.0

    def __post_init__(self) -> None:
        for name, allowed in _CHOICES.items():
            if getattr(self, name) not in allowed:
                raise ValueError(f'EstimatorConfig.{name} must be one of {allowed}, got '
                                 f'{getattr(self, name)!r}')
        if not isinstance(self.motor, MotorParams):
            raise ValueError(f'EstimatorConfig.motor must be MotorParams, got '
                             f'{type(self.motor).__name__}')
        if not isinstance(self.uncertainty, UncertaintyBox):
            raise ValueError('EstimatorConfig.uncertainty must be an UncertaintyBox')
        for name in _POSITIVE:
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'EstimatorConfig.{name} must be finite and > 0, got {value!r}')
        if not self.lambda_factor > 1.0 or not math.isfinite(self.lambda_factor):
            raise ValueError(f'EstimatorConfig.lambda_factor must be > 1 (lambda strictly '
                             f'above lambda_l), got {self.lambda_factor!r}')
        require_nonnegative('EstimatorConfig', adapt_after_s=self.adapt_after_s,
                            rs_adaptation_after_s=self.rs_adaptation_after_s)
        if not 0.0 < self.rls_forgetting <= 1.0:
            raise ValueError(f'EstimatorConfig.rls_forgetting must be in (0, 1], got '
                             f'{self.rls_forgetting!r}')
        if not self.tls_mu < 1.0:
            raise ValueError(f'EstimatorConfig.tls_mu must be < 1 (normalised step per sample), '
                             f'got {self.tls_mu!r}')
        for name in ('nis_window', 'nis_persist'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f'EstimatorConfig.{name} must be an integer >= 1, got '
                                 f'{value!r}')
        for name in ('data_uncertainty', 'rs_adaptation', 'auto_reset'):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f'EstimatorConfig.{name} must be true or false, got '
                                 f'{getattr(self, name)!r}')

    def replace(self, **changes: Any) -> EstimatorConfig:
        """Return a copy with fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, where: str = 'estimator'
                     ) -> EstimatorConfig:
        """Build from plain data; ``motor`` and ``uncertainty`` as nested mappings."""
        return dataclass_from(cls, data, where, nested={'motor': motor_from,
                                                        'uncertainty': _box_from})


def _box_from(box: Any, where: str) -> UncertaintyBox:
    if not isinstance(box, Mapping) or set(box) - {'R_s', 'R_r', 'L_m'}:
        raise ValueError(f'{where}: expected a mapping of R_s, R_r, L_m fractions, got {box!r}')
    return UncertaintyBox(**box)
