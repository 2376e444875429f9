"""
The sensorless estimator: flux filter (DKF or RDKF) + speed adaptation (TLS EXIN or RLS).

Timing (package convention, :mod:`.plant`): ``step(u_k, i_{k+1})`` takes the voltage applied
over period ``k`` and the current measured at its end, and returns the estimate at ``k+1``.
Inside a step, eqs. (33)-(34) (or (21)-(22)) move the flux and current estimates to ``k+1`` with
``F_k`` at the present speed estimate; then the speed law uses ``psi^(k)``, ``psi^(k+1)`` and
``i^(k)`` (regression (17)-(18)) to give the speed used at ``k+1``.

Health, common to every estimator kind: a sample with a NaN/inf or absurd current (``|i| >
i_max_a``) or voltage is rejected (prediction only, counted, flagged in the estimate); the
covariance is checked positive definite; divergence (flux collapse after it was established,
speed at its clip, NIS persistently above its band) is flagged, optionally with an automatic
reset.
"""

from __future__ import annotations

import cmath
import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .descriptor import complex_to_real, DescriptorModel, uncertainty_bound, UncertaintyBound
from .estimator_config import EstimatorConfig
from .flux_filter import flux_filter_init, flux_filter_step, FluxFilterConstants, lambda_fixed
from .kalman import DescriptorKF
from .speed import rls_update, tls_exin_update
from .uncertainty import UncertaintyBox

__all__ = ['Estimate', 'EstimateSeries', 'EstimatorBase', 'EstimatorHealth',
           'SensorlessEstimator', 'design_bound', 'filter_constants']


class Estimate(NamedTuple):
    """One estimate (SI units; speeds in rad/s, electrical and mechanical spelled out)."""

    psi_r_ab: complex          # rotor flux (Wb), alpha-beta
    i_s_ab: complex            # stator current (A), alpha-beta
    w_el: float                # electrical speed (rad/s)
    w_mech: float              # mechanical speed (rad/s)
    theta_psi: float           # rotor-flux angle (rad)
    innovation: complex        # measured minus predicted current (A)
    nis: float                 # normalised innovation squared (2 dof)
    rejected: bool             # this sample's measurement was rejected
    rejected_count: int        # rejected samples so far
    diverged: bool             # divergence flagged (latched until reset)
    adapting: bool             # speed adaptation active (flux established)


class EstimateSeries(NamedTuple):
    """Arrays of :class:`Estimate` fields over a run (same order and meaning)."""

    psi_r_ab: NDArray[np.complex128]
    i_s_ab: NDArray[np.complex128]
    w_el: NDArray[np.float64]
    w_mech: NDArray[np.float64]
    theta_psi: NDArray[np.float64]
    innovation: NDArray[np.complex128]
    nis: NDArray[np.float64]
    rejected: NDArray[np.bool_]
    rejected_count: NDArray[np.int64]
    diverged: NDArray[np.bool_]
    adapting: NDArray[np.bool_]

    @classmethod
    def stack(cls, estimates: list[Estimate]) -> EstimateSeries:
        """Collect a list of estimates into arrays."""
        cols = list(zip(*estimates)) if estimates else [[] for _ in Estimate._fields]
        dtypes = (complex, complex, float, float, float, complex, float, bool, np.int64, bool,
                  bool)
        return cls(*(np.array(c, dtype=d) for c, d in zip(cols, dtypes)))


def design_bound(config: EstimatorConfig) -> UncertaintyBound:
    """Return the RDKF's uncertainty bound for this configuration (none for other kinds)."""
    box = config.uncertainty if config.kind == 'rdkf' else UncertaintyBox(0.0, 0.0, 0.0)
    return uncertainty_bound(config.motor, box, config.T_s, config.uncertainty_form)


def filter_constants(config: EstimatorConfig) -> FluxFilterConstants:
    """Constants of the complex DKF/RDKF recursion for this configuration (fixed lambda)."""
    bound = design_bound(config)
    lam = lambda_fixed(bound, config.q_current, config.q_flux, config.lambda_factor)
    return FluxFilterConstants.build(DescriptorModel(config.motor, config.T_s),
                                     config.q_current, config.q_flux, config.r, config.p0,
                                     bound, lam, None if config.data_uncertainty
                                     else np.zeros(len(bound.channels)))


class EstimatorHealth:
    """Rejection gate, NIS windows and divergence flags shared by every estimator kind."""

    def __init__(self, config: EstimatorConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Clear counters and flags."""
        self.rejected_count = 0
        self.diverged = False
        self.established = False
        self.reset_count = getattr(self, 'reset_count', 0)
        self._nis_sum = 0.0
        self._nis_n = 0
        self._nis_high = 0
        self.nis_mean = 0.0

    def accept(self, u: complex, i: complex) -> bool:
        """Return False (and count) when the sample must be rejected."""
        ok = (math.isfinite(u.real) and math.isfinite(u.imag) and math.isfinite(i.real)
              and math.isfinite(i.imag) and abs(i) <= self.config.i_max_a)
        if not ok:
            self.rejected_count += 1
        return ok

    def observe(self, psi_abs: float, w_el: float, nis: float, accepted: bool) -> bool:
        """Update the divergence checks; return the (latched) divergence flag."""
        cfg = self.config
        if psi_abs > cfg.psi_min_wb:
            self.established = True
        elif self.established and psi_abs < 0.2 * cfg.psi_min_wb:
            self.diverged = True                                  # flux collapse
        if abs(w_el) >= cfg.w_max_el_rad_s or not math.isfinite(w_el):
            self.diverged = True                                  # speed at its bound
        if accepted and math.isfinite(nis):
            self._nis_sum += nis
            self._nis_n += 1
            if self._nis_n >= cfg.nis_window:
                self.nis_mean = self._nis_sum / self._nis_n
                self._nis_high = self._nis_high + 1 if self.nis_mean > cfg.nis_upper else 0
                if self._nis_high >= cfg.nis_persist:
                    self.diverged = True                          # NIS persistently high
                self._nis_sum = 0.0
                self._nis_n = 0
        return self.diverged


class EstimatorBase:
    """
    What every estimator kind shares: the input gate, the auto-reset and ``run``.

    A subclass names its ``KINDS``, derives its constants from a configuration in
    ``_configure`` (called at construction and by ``reconfigure``, with ``config`` set), and
    implements ``step`` and ``reset`` (which sets ``last_u``).
    """

    KINDS: tuple[str, ...] = ()
    config: EstimatorConfig
    health: EstimatorHealth
    last_u: complex

    def __init__(self, config: EstimatorConfig) -> None:
        if config.kind not in self.KINDS:
            raise ValueError(f'{type(self).__name__} handles kind {" or ".join(self.KINDS)}, '
                             f'got {config.kind!r}; use make_estimator()')
        self.health = EstimatorHealth(config)
        self._apply(config)
        self.reset()

    def _apply(self, config: EstimatorConfig) -> None:
        self.config = config
        self.health.config = config
        self._configure(config)

    def _configure(self, config: EstimatorConfig) -> None:
        raise NotImplementedError

    def reconfigure(self, config: EstimatorConfig) -> None:
        """Apply a new configuration between samples, keeping the state."""
        if config.kind != self.config.kind:
            raise ValueError(f'reconfigure cannot change the estimator kind '
                             f'({self.config.kind!r} -> {config.kind!r}); build a new one')
        self._apply(config)

    def state(self, i_s_ab: complex) -> tuple[complex, complex]:
        """
        Return the filter's present ``(rotor flux, stator current)`` (Wb, A; alpha-beta).

        An estimator without a current/flux state of its own reports zero flux and
        ``i_s_ab``.
        """
        return 0j, i_s_ab

    def _gate(self, u_s_ab: complex, i_s_ab: complex) -> tuple[bool, complex]:
        """Return ``(accepted, u)``: the measurement check and the voltage to use."""
        accepted = self.health.accept(u_s_ab, i_s_ab)
        u = u_s_ab if (math.isfinite(u_s_ab.real) and math.isfinite(u_s_ab.imag)) \
            else self.last_u
        self.last_u = u
        return accepted, u

    def _auto_reset(self, diverged: bool, i_s_ab: complex) -> None:
        """Reset on divergence when configured (the rejected count survives)."""
        if diverged and self.config.auto_reset:
            h = self.health
            count = h.rejected_count
            h.reset_count += 1
            self.reset(i_s_ab)
            h.rejected_count = count

    def run(self, u: NDArray, i: NDArray, i0: complex | None = None) -> EstimateSeries:
        """
        ``step`` over whole arrays (``u[k]`` over period k, ``i[k]`` at its end).

        With ``i0`` the estimator is first reset on that current; else it continues.
        """
        if i0 is not None:
            self.reset(complex(i0))
        u = np.asarray(u, complex)
        i = np.asarray(i, complex)
        if u.shape != i.shape or u.ndim != 1:
            raise ValueError(f'run: u and i must be 1-D arrays of equal length, got shapes '
                             f'{u.shape} and {i.shape}')
        step = self.step
        return EstimateSeries.stack([step(a, b) for a, b in zip(u.tolist(), i.tolist())])


class SensorlessEstimator(EstimatorBase):
    """
    Flux filter + speed adaptation (kinds 'rdkf' and 'dkf'); see the module docstring.

    ``lambda_rule='optimal'`` runs the general-matrix filter of :mod:`.kalman` and minimises
    ``G(lambda)`` at every step (slow; for studies). Otherwise the complex form runs.
    """

    KINDS = ('rdkf', 'dkf')

    def state(self, i_s_ab: complex) -> tuple[complex, complex]:
        """Return the filter's present ``(rotor flux, stator current)`` estimate."""
        return self.xp, self.xi

    # -- configuration --------------------------------------------------------------------------
    def _configure(self, config: EstimatorConfig) -> None:
        self._adapt_k = int(math.ceil(config.adapt_after_s / config.T_s))
        self._gap_max = int(round(0.1 / config.T_s))
        self.c = filter_constants(config)
        p = config.motor
        self._w1 = 1.0 - config.T_s / p.T_r
        self._w2 = config.T_s * p.L_m / p.T_r
        self._n_p = p.n_p
        self._rs_gain = p.sigma_L_s / config.rs_adaptation_time_s
        self._rs_k = int(math.ceil(config.rs_adaptation_after_s / config.T_s))
        self._rs_bounds = (0.25 * p.R_s, 4.0 * p.R_s)
        self._rs_w_fade = p.n_p * config.rs_adaptation_speed_max_rad_s
        if not config.rs_adaptation or not hasattr(self, 'R_s_hat'):
            self.R_s_hat = p.R_s
        self._general: DescriptorKF | None = None
        if config.rs_adaptation and config.kind == 'rdkf' and config.lambda_rule == 'optimal':
            raise ValueError("rs_adaptation runs with lambda_rule 'fixed' only")
        if config.kind == 'rdkf' and config.lambda_rule == 'optimal':
            model = DescriptorModel(p, config.T_s)
            M_f, N_e, N_f = design_bound(config).real()
            q = [config.q_current] * 2 + [config.q_flux] * 2
            self._general = DescriptorKF(model.E, model.B, model.H, np.diag(q),
                                         config.r * np.eye(2), config.p0 * np.eye(4), N_e, N_f,
                                         M_f=M_f, data_uncertainty=config.data_uncertainty,
                                         lambda_rule='optimal',
                                         lambda_factor=config.lambda_factor)
            self._model = model

    def reconfigure(self, config: EstimatorConfig) -> None:
        """Apply a new configuration between samples, keeping the state (x^, P, speed)."""
        super().reconfigure(config)
        if self._general is not None:
            self._sync_general()

    def preset_speed(self, w_el: float, hold: bool = False) -> None:
        """
        Start the speed adaptation at ``w_el`` (rad/s, electrical); used by a flying start.

        The start-up freeze (``adapt_after_s``, meant for pre-fluxing from rest) is lifted: a
        machine caught turning must be tracked as soon as the flux is there (``psi_min_wb``).
        With ``hold`` the speed stays at ``w_el`` (no adaptation) until ``release_speed``.
        """
        self.w_el = w_el
        self._adapt_k = self.k
        self.speed_held = hold

    def release_speed(self) -> None:
        """Let the speed adaptation run from the held speed (the flying start's hand-over)."""
        self.speed_held = False
        self._adapt_k = self.k

    def reset(self, i_s_ab: complex = 0j) -> None:
        """Restart: eq. (19) initialisation from the current ``i_s_ab``, speed 0, counters 0."""
        self.xi, self.xp, self.p11, self.p12, self.p22 = flux_filter_init(self.c, complex(i_s_ab))
        self.w_el = 0.0
        self.theta = 0.0
        self.P_w = self.config.rls_p0
        self.last_u = 0j
        self.k = 0
        self._adapt_k = int(math.ceil(self.config.adapt_after_s / self.config.T_s))
        self.R_s_hat = self.config.motor.R_s
        self.speed_held = False
        self._gap = 0
        self.health.reset()
        if self._general is not None:
            self._general.initialise(np.array([i_s_ab.real, i_s_ab.imag]))
            self._sync_general(to_general=False)

    def _sync_general(self, to_general: bool = True) -> None:
        g = self._general
        if to_general:
            g.x = np.array([self.xi.real, self.xi.imag, self.xp.real, self.xp.imag])
            P = np.array([[self.p11, self.p12], [np.conj(self.p12), self.p22]])
            g.P = complex_to_real(P)
        else:
            self.xi = complex(g.x[0], g.x[1])
            self.xp = complex(g.x[2], g.x[3])
            self.p11, self.p12, self.p22 = g.P[0, 0], complex(g.P[0, 2], g.P[1, 2]), g.P[2, 2]

    # -- one sample -----------------------------------------------------------------------------
    def step(self, u_s_ab: complex, i_s_ab: complex) -> Estimate:
        """Take ``u_k`` (V) and ``i_{k+1}`` (A), alpha-beta complex; return the estimate."""
        cfg = self.config
        h = self.health
        accepted, u = self._gate(u_s_ab, i_s_ab)
        xi0, xp0 = self.xi, self.xp
        if self._general is not None:
            xi, xp, p11, p12, p22, nu, s = self._general_step(u, i_s_ab, accepted)
        else:
            z = i_s_ab if accepted else 0j
            zw = None if accepted else 0.0
            f11 = self.c.e11 - cfg.T_s * self.R_s_hat if cfg.rs_adaptation else None
            xi, xp, p11, p12, p22, nu, s = flux_filter_step(
                self.c, xi0, xp0, self.p11, self.p12, self.p22, u, z, self.w_el, zw, f11)
            if cfg.rs_adaptation and accepted and self.k >= self._rs_k:
                self._adapt_rs(nu, xi0)
        if not (p11 > 0.0 and p22 > 0.0 and p11 * p22 - abs(p12) ** 2 > 0.0
                and math.isfinite(abs(xi) + abs(xp))):
            # covariance lost positive definiteness or the state is not finite: restart the
            # covariance, keep the last good state (counted as a divergence)
            xi, xp = xi0, xp0
            p11, p12, p22 = self.c.p0, 0j, self.c.p0
            h.diverged = True
        self.xi, self.xp, self.p11, self.p12, self.p22 = xi, xp, p11, p12, p22
        self.k += 1
        if not accepted:
            self._gap += 1
        elif self._gap:
            # after a run of rejected samples (prediction only) the filter re-converges on the
            # measurements first: the speed law waits as many samples (at most 0.1 s), or the
            # speed law adapts on the filter's transient (imdrive-sim --faults: NaN samples)
            self._adapt_k = max(self._adapt_k, self.k + min(self._gap, self._gap_max))
            self._gap = 0
        adapting = (accepted and abs(xp0) > cfg.psi_min_wb and self.k > self._adapt_k
                    and not self.speed_held)
        if adapting:
            if cfg.speed_law == 'tls':
                scale = cfg.tls_scale_rad_s
                self.theta = tls_exin_update(self.w_el / scale, xp0, xp, xi0, self._w1,
                                             self._w2, cfg.T_s, scale, cfg.tls_mu,
                                             cfg.tls_eps)
                w = self.theta * scale
            else:
                w, self.P_w = rls_update(self.w_el, self.P_w, xp0, xp, xi0, self._w1,
                                         self._w2, cfg.T_s, cfg.rls_forgetting)
            lim = cfg.w_max_el_rad_s
            self.w_el = lim if w > lim else -lim if w < -lim else w
        nis = (nu.real * nu.real + nu.imag * nu.imag) / s if accepted else float('nan')
        psi_abs = abs(xp)
        diverged = h.observe(psi_abs, self.w_el, nis, accepted)
        est = Estimate(xp, xi, self.w_el, self.w_el / self._n_p, cmath.phase(xp),
                       nu if accepted else complex('nan'), nis, not accepted,
                       h.rejected_count, diverged, adapting)
        self._auto_reset(diverged, i_s_ab if accepted else 0j)
        return est

    def _adapt_rs(self, nu: complex, i_hat: complex) -> None:
        """
        Kubota et al. (1993) R_s law on the innovation: ``R^ -= g Re(nu conj(i^)) / |i^|^2``.

        The innovation of an R_s error ``dR`` is ``nu ~ T_s dR i^ / (sigma L_s)``, so with
        ``g = sigma L_s / tau`` the error decays as ``exp(-t / tau)``; ``g`` fades to zero at
        ``rs_adaptation_speed_max_rad_s``.
        """
        a2 = i_hat.real * i_hat.real + i_hat.imag * i_hat.imag
        fade = 1.0 - abs(self.w_el) / self._rs_w_fade
        if a2 < self.config.rs_adaptation_min_current_a ** 2 or fade <= 0.0:
            return
        r = self.R_s_hat - fade * self._rs_gain * (nu.real * i_hat.real
                                                   + nu.imag * i_hat.imag) / a2
        lo, hi = self._rs_bounds
        self.R_s_hat = lo if r < lo else hi if r > hi else r

    def _general_step(self, u: complex, i: complex, accepted: bool):
        # innovation of the nominal one-step prediction from x^_k|k (before the update), as in
        # the complex form
        *_, nu, s = flux_filter_step(self.c, self.xi, self.xp, self.p11, self.p12, self.p22, u,
                                     i if accepted else 0j, self.w_el)
        g = self._general
        F = self._model.F(self.w_el)
        ua = np.array([u.real, u.imag])
        if accepted:
            g.step(F, ua, np.array([i.real, i.imag]))
        else:                                        # prediction only
            Einv = np.linalg.inv(self._model.E)
            g.x = Einv @ (F @ g.x + self._model.B @ ua)
            Q = np.diag([self.config.q_current] * 2 + [self.config.q_flux] * 2)
            g.P = Einv @ (F @ g.P @ F.T + Q) @ Einv.T
        self._sync_general(to_general=False)
        return self.xi, self.xp, self.p11, self.p12, self.p22, nu, s
