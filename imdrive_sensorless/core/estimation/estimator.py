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

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from . import sensorless_step as kernels
from .descriptor import complex_to_real, DescriptorModel, uncertainty_bound, UncertaintyBound
from .estimator_config import EstimatorConfig
from .flux_filter import flux_filter_step, FluxFilterConstants, lambda_fixed
from .health import EstimatorHealth, health_gate
from .kalman import DescriptorKF
from .uncertainty import UncertaintyBox
from ..jit import array_slot, complex_slot

__all__ = ['Estimate', 'E_DIVERGED', 'E_I_S_AB', 'E_PSI_R_AB', 'E_W_MECH', 'EstimateSeries',
           'EstimatorBase', 'EstimatorHealth', 'KernelEstimator', 'SensorlessEstimator',
           'design_bound', 'filter_constants', 'packed_constants']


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


# positions of fields in an estimate as the kernels return it, a plain tuple, which compiled
# code indexes by constants only
E_PSI_R_AB, E_I_S_AB, E_W_MECH, E_DIVERGED = (Estimate._fields.index(f) for f in (
    'psi_r_ab', 'i_s_ab', 'w_mech', 'diverged'))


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
    return FluxFilterConstants.build(DescriptorModel(config.motor, config.T_s,
                                                     config.discretisation),
                                     config.q_current, config.q_flux, config.r, config.p0,
                                     bound, lam, None if config.data_uncertainty
                                     else np.zeros(len(bound.channels)))


def packed_constants(config: EstimatorConfig) -> NDArray[np.float64]:
    """Return the constants array of the compiled step (:mod:`.sensorless_step`) for ``config``."""
    return kernels.pack(filter_constants(config), config)


class EstimatorBase:
    """
    What every estimator kind shares: the health state, ``reconfigure`` and ``run``.

    A subclass names its ``KINDS``, derives its constants from a configuration in
    ``_configure`` (called at construction and by ``reconfigure``, with ``config`` set), and
    implements ``step`` and ``reset``; its kernel does the input gate (``health_gate``, which
    keeps ``last_u``) and the automatic reset.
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

    def run(self, u: NDArray, i: NDArray, i0: complex | None = None) -> EstimateSeries:
        """
        ``step`` over whole arrays (``u[k]`` over period k, ``i[k]`` at its end).

        With ``i0`` the estimator is first reset on that current; else it continues.
        """
        u, i = self._record(u, i, i0)
        arrays = getattr(self, 'kernel_arrays', None)
        if arrays is not None:          # one compiled loop (imported here: it imports the kinds)
            from .kernel_kinds import estimator_run, kind_of
            return EstimateSeries(*estimator_run(kind_of(self), *arrays, u, i))
        step = self.step
        return EstimateSeries.stack([step(a, b) for a, b in zip(u.tolist(), i.tolist())])

    def _record(self, u: NDArray, i: NDArray, i0: complex | None) -> tuple[NDArray, NDArray]:
        """Return ``run``'s inputs as contiguous complex arrays, reset on ``i0`` when given."""
        if i0 is not None:
            self.reset(complex(i0))
        u = np.ascontiguousarray(u, complex)
        i = np.ascontiguousarray(i, complex)
        if u.shape != i.shape or u.ndim != 1:
            raise ValueError(f'run: u and i must be 1-D arrays of equal length, got shapes '
                             f'{u.shape} and {i.shape}')
        return u, i


class KernelEstimator(EstimatorBase):
    """
    A kind whose sample is one kernel over ``(constants, state, health, u, i)``.

    A subclass names ``kernel_step`` and ``kernel_reset`` (``(C, s, h, i0)``), ``pack``
    (the constants of a configuration) and ``n_state`` (the state's length); this class keeps
    the arrays, compiles the step at construction and steps and resets through them.
    """

    n_state: int = 0

    @staticmethod
    def pack(config: EstimatorConfig) -> NDArray[np.float64]:
        """Return the constants of ``config`` (the subclass's ``pack``)."""
        raise NotImplementedError

    def __init__(self, config: EstimatorConfig) -> None:
        self.s = np.zeros(self.n_state)
        super().__init__(config)
        # load (or compile) the step now, not at the first sample of a running loop
        self.kernel_step(self._packed, self.s.copy(), self.health.h.copy(), 0j, 0j)

    def _configure(self, config: EstimatorConfig) -> None:
        self._packed = self.pack(config)

    @property
    def kernel_arrays(self) -> tuple:
        """``(constants, state, health)`` of the kind's ``kernel_step``."""
        return self._packed, self.s, self.health.h

    def reset(self, i_s_ab: complex = 0j) -> None:
        """Restart the kind (``kernel_reset``) on the present current ``i_s_ab``."""
        self.kernel_reset(self._packed, self.s, self.health.h, complex(i_s_ab))

    def step(self, u_s_ab: complex, i_s_ab: complex) -> Estimate:
        """Take ``u_k`` (over period k) and ``i_{k+1}``; return the estimate at ``k+1``."""
        return Estimate._make(self.kernel_step(self._packed, self.s, self.health.h,
                                               complex(u_s_ab), complex(i_s_ab)))


class SensorlessEstimator(EstimatorBase):
    """
    Flux filter + speed adaptation (kinds 'rdkf' and 'dkf'); see the module docstring.

    A sample is one compiled kernel (:mod:`.sensorless_step`) over the state array ``s``.
    ``lambda_rule='optimal'`` runs the general-matrix filter of :mod:`.kalman` and minimises
    ``G(lambda)`` at every step (slow; for studies), then the same kernel's speed law and
    checks (``sensorless_finish``).
    """

    KINDS = ('rdkf', 'dkf')

    xi = complex_slot('s', kernels.S.XI_RE, 'Stator-current estimate (A), alpha-beta.')
    xp = complex_slot('s', kernels.S.XP_RE, 'Rotor-flux estimate (Wb), alpha-beta.')
    p11 = array_slot('s', kernels.S.P11, 'Covariance: current block.')
    p12 = complex_slot('s', kernels.S.P12_RE, 'Covariance: current-flux block.')
    p22 = array_slot('s', kernels.S.P22, 'Covariance: flux block.')
    w_el = array_slot('s', kernels.S.W_EL, 'Speed estimate (el. rad/s).')
    theta = array_slot('s', kernels.S.THETA, 'TLS EXIN unknown, the scaled speed.')
    P_w = array_slot('s', kernels.S.P_W, 'RLS variance of the speed.')
    last_u = complex_slot('s', kernels.S.U_RE, 'The last finite voltage (V).')
    k = array_slot('s', kernels.S.K, 'Samples since the last reset.', int)
    R_s_hat = array_slot('s', kernels.S.R_S, 'Stator resistance the filter uses (ohm).')
    speed_held = array_slot('s', kernels.S.HELD, 'The speed is held (a flying start).', bool)

    def __init__(self, config: EstimatorConfig) -> None:
        self.s = np.zeros(kernels.N_STATE)
        super().__init__(config)
        # load (or compile) the step now, not at the first sample of a running loop
        kernels.sensorless_step(self._packed, self.s.copy(), self.health.h.copy(), 0j, 0j)

    def state(self, i_s_ab: complex) -> tuple[complex, complex]:
        """Return the filter's present ``(rotor flux, stator current)`` estimate."""
        return self.xp, self.xi

    kernel_step = staticmethod(kernels.sensorless_step)

    @property
    def kernel_arrays(self) -> tuple | None:
        """``(constants, state, health)`` of the compiled step; None when it is not compiled."""
        return None if self._general is not None else (self._packed, self.s, self.health.h)

    # -- configuration --------------------------------------------------------------------------
    def _configure(self, config: EstimatorConfig) -> None:
        self.c = filter_constants(config)
        self._packed = kernels.pack(self.c, config)
        p = config.motor
        self.s[kernels.S.ADAPT_K] = kernels.StepConstants.of(config).adapt_k0
        if not config.rs_adaptation:
            self.R_s_hat = p.R_s
        self._general: DescriptorKF | None = None
        if config.rs_adaptation and config.kind == 'rdkf' and config.lambda_rule == 'optimal':
            raise ValueError("rs_adaptation runs with lambda_rule 'fixed' only")
        if config.kind == 'rdkf' and config.lambda_rule == 'optimal':
            model = DescriptorModel(p, config.T_s, config.discretisation)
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
        self.s[kernels.S.ADAPT_K] = self.s[kernels.S.K]
        self.speed_held = hold

    def release_speed(self) -> None:
        """Let the speed adaptation run from the held speed (the flying start's hand-over)."""
        self.speed_held = False
        self.s[kernels.S.ADAPT_K] = self.s[kernels.S.K]

    def reset(self, i_s_ab: complex = 0j) -> None:
        """Restart: eq. (19) initialisation from the current ``i_s_ab``, speed 0, counters 0."""
        kernels.sensorless_reset(self._packed, self.s, self.health.h, complex(i_s_ab))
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

    # -- samples --------------------------------------------------------------------------------
    def step(self, u_s_ab: complex, i_s_ab: complex) -> Estimate:
        """Take ``u_k`` (V) and ``i_{k+1}`` (A), alpha-beta complex; return the estimate."""
        if self._general is not None:
            return self._general_sample(complex(u_s_ab), complex(i_s_ab))
        return Estimate._make(kernels.sensorless_step(self._packed, self.s, self.health.h,
                                                      complex(u_s_ab), complex(i_s_ab)))

    def _general_sample(self, u_in: complex, i_in: complex) -> Estimate:
        accepted, u = health_gate(self.health.h, self.health.limits, self.s, kernels.S.U_RE,
                                  u_in, i_in)
        xi0, xp0 = self.xi, self.xp
        resets = self.health.reset_count
        xi, xp, p11, p12, p22, nu, s = self._general_step(u, i_in, accepted)
        est = Estimate._make(kernels.sensorless_finish(
            self._packed, self.s, self.health.h, accepted, xi0, xp0, complex(xi), complex(xp),
            float(p11), complex(p12), float(p22), complex(nu), float(s), i_in))
        if self.health.reset_count != resets:            # the kernel reset the complex state
            i0 = i_in if accepted else 0j
            self._general.initialise(np.array([i0.real, i0.imag]))
            self._sync_general(to_general=False)
        return est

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
