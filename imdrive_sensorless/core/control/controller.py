"""
Rotor-flux-oriented control: the paper's cascade of four PI loops (Section VII).

Two current loops (d, q) in the frame of the feedback rotor flux, a rotor-flux loop giving the
d-current reference and a speed loop giving the torque (hence q-current) reference. Only the
speed loop has anti-windup, as in the paper (``current_anti_windup`` adds it to the current
loops, off by default: see below): **back-calculation**, the integrator is fed
``(T_sat - T_unsat) / T_t`` when the current limit cuts the torque, with a tracking time
``T_t`` (default 1 ms) much shorter than the integral time: while saturated the integrator
settles at ``T_sat - Kp e``, so the output leaves the limit without a wound-up surplus.
Limits: ``|i_s*| <= I_max``
(d priority: ``|i_q*| <= sqrt(I_max^2 - i_d*^2)``) and ``|u_s| <= u_max`` (the inverter's linear
range). Decoupling feed-forward optional. The flux integrator is held in ``[0, I_max]`` (a bound,
not an anti-windup scheme: without it the pre-fluxing from zero winds it up).

Gains from the nominal parameters and the bandwidths (paper: 40 Hz current, 10 Hz flux and
speed), each overridable:

* current, plant ``1 / (sigma L_s s + R_sigma)``, ``R_sigma = R_s + R_r (L_m/L_r)^2``:
  ``Kp = 2 pi f_i sigma L_s``, ``Ki = 2 pi f_i R_sigma`` (pole cancelled);
* flux, plant ``L_m / (1 + s T_r)``: ``Kp = 2 pi f_psi T_r / L_m``, ``Ki = 2 pi f_psi / L_m``;
* speed, plant ``1 / (J s + f_v)`` from torque: ``Kp = 2 pi f_w J``, ``Ki = Kp 2 pi f_w / 4``.

**Field weakening** (``field_weakening``, off by default): above base speed the flux reference
falls so that the current loops keep a voltage margin. Two parts, as in the voltage-feedback
schemes of Kim and Sul (S.-H. Kim, S.-K. Sul, "Voltage control strategy for maximum torque
operation of an induction machine in the field-weakening region", IEEE Trans. Ind. Electron.,
vol. 44, no. 4, pp. 512-518, 1997): the model's ``1/w`` law as a feed-forward, ``psi_ff =
psi_ref min(1, w_base / |n_p w|)`` with the base speed where the no-load voltage ``w_s psi L_s /
L_m`` reaches the margin ``m u_max`` (``w_base = m u_max L_m / (psi_ref L_s)``), and an
integrator on the voltage error ``m u_max - |u_dq|`` (the current loops' unlimited output),
held in ``[-psi_ref, 0]``, that lowers the reference further when the load's voltage (``R_s`` and
``sigma L_s`` drops) takes the margin. Its gain puts the loop at ``field_weakening_bandwidth_hz``
at base speed (the plant from flux to voltage is ``w_s L_s / L_m``), below the flux loop's. The
reference never goes below ``flux_min_wb``. The current limit with d priority gives the rest
of ``I_max`` to the torque, as without field weakening. The margin matters at the edge of
the machine's capability: at 300 rad/s under 3.1 N m (the 2x scenario's brake and friction) the
substitute motor needs at least about 168 V whatever its flux (near 0.17 Wb; the ``R_s`` and
``sigma L_s`` drops of the torque current), so a margin of 0.9 (169 V) left the loop no flux that
met it: it lowered the flux to its floor and lost the torque; 0.95 (178 V, the default) holds it
at 0.22 Wb.

**Current-loop anti-windup** (``current_anti_windup``, off by default as in the paper): when
the voltage limit cuts the current loops' output, their integrators take the cut (clamped so
the unlimited output sits on the limit). The paper's drive never reaches the limit in its
scenarios; on a DC link that sags under load it does: at 150 rad/s under 5 N m the bus sags to
about 308 V, its limit to 178 V, and the integrators wound up against it held the machine at
150 rad/s for 1.25 s while the reference ramped down (``dc-link-load``, docs/findings.md).

**A measured bus** (a plant with a DC link): :func:`cascade_bus` scales ``u_max`` and
``fw_u`` with the bus voltage measured at the sample.

The step is a kernel (:mod:`..jit`) over the gains as a float64 array (``ControllerGains.pack``,
layout ``G``) and the integrators as another (layout ``C``): :class:`PICascade` calls it for
one drive, and the compiled closed loop (:mod:`..sim.closed_loop`) inlines it, for one run or
each run of a batch.
"""

from __future__ import annotations

import cmath
import dataclasses
from dataclasses import dataclass
import math
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from ..jit import kernel, layout
from ..params import CONTROL_PERIOD_S, motor_from, MotorParams, SUBSTITUTE_750W
from ..validation import dataclass_from

__all__ = ['ControllerConfig', 'ControllerGains', 'PICascade', 'cascade_bus', 'cascade_step',
           'CurrentModelFlux', 'current_model_step', 'FEEDBACKS', 'N_CTRL_STATE']

FEEDBACKS = ('sensorless', 'sensored')

# slots of the integrators: flux, speed, d and q current, the flux frame's unit vector and the
# field weakening's voltage integrator (Wb); then the flux reference of the last step (Wb, an
# output, not a state)
C, N_CTRL_STATE = layout('CascadeState', 'I_PSI I_W I_D I_Q E_RE E_IM I_FW PSI_CMD')


@dataclass(frozen=True)
class ControllerConfig:
    """
    PI cascade settings (SI units; speeds mechanical rad/s unless named ``_el``).

    ``*_bandwidth_hz`` set the designed gains; a gain given explicitly (not ``None``)
    overrides the design. ``i_max_a`` bounds the current vector, ``u_max_v`` the voltage vector
    (``None``: ``V_dc/sqrt(3)`` of ``V_dc_v``). ``feedback``: 'sensorless' (estimator) or
    'sensored' (encoder + current-model flux).
    """

    motor: MotorParams = SUBSTITUTE_750W
    T_s: float = CONTROL_PERIOD_S
    current_bandwidth_hz: float = 40.0
    flux_bandwidth_hz: float = 10.0
    speed_bandwidth_hz: float = 10.0
    kp_current: float | None = None
    ki_current: float | None = None
    kp_flux: float | None = None
    ki_flux: float | None = None
    kp_speed: float | None = None
    ki_speed: float | None = None
    flux_reference_wb: float = 0.5
    i_max_a: float = 10.0
    V_dc_v: float = 325.0
    u_max_v: float | None = None
    decoupling: bool = True
    anti_windup: bool = True
    anti_windup_tracking_s: float = 1e-3
    feedback: str = 'sensorless'
    field_weakening: bool = False
    current_anti_windup: bool = False
    field_weakening_margin: float = 0.95
    field_weakening_bandwidth_hz: float = 2.0
    flux_min_wb: float = 0.1

    def __post_init__(self) -> None:
        for name in ('T_s', 'current_bandwidth_hz', 'flux_bandwidth_hz', 'speed_bandwidth_hz',
                     'flux_reference_wb', 'i_max_a', 'V_dc_v', 'anti_windup_tracking_s',
                     'field_weakening_bandwidth_hz', 'flux_min_wb'):
            _positive(f'ControllerConfig.{name}', getattr(self, name))
        for name in ('kp_current', 'ki_current', 'kp_flux', 'ki_flux', 'kp_speed', 'ki_speed',
                     'u_max_v'):
            if getattr(self, name) is not None:
                _positive(f'ControllerConfig.{name}', getattr(self, name))
        if self.feedback not in FEEDBACKS:
            raise ValueError(f'ControllerConfig.feedback must be one of {FEEDBACKS}, got '
                             f'{self.feedback!r}')
        if not 0.5 <= self.field_weakening_margin <= 1.0:
            raise ValueError(f'ControllerConfig.field_weakening_margin must be in [0.5, 1] (of '
                             f'u_max), got {self.field_weakening_margin!r}')
        if self.field_weakening and not self.flux_min_wb < self.flux_reference_wb:
            raise ValueError(f'ControllerConfig.flux_min_wb={self.flux_min_wb!r} must be below '
                             f'flux_reference_wb={self.flux_reference_wb!r} (field weakening)')
        for name in ('decoupling', 'anti_windup', 'field_weakening', 'current_anti_windup'):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f'ControllerConfig.{name} must be true or false, got '
                                 f'{getattr(self, name)!r}')
        if not self.anti_windup_tracking_s >= 2.0 * self.T_s:
            raise ValueError(f'ControllerConfig.anti_windup_tracking_s must be >= 2 T_s, got '
                             f'{self.anti_windup_tracking_s!r}')
        if not self.current_bandwidth_hz < 0.2 / self.T_s:
            raise ValueError(f'ControllerConfig.current_bandwidth_hz={self.current_bandwidth_hz!r}'
                             f' is too close to the sampling rate 1/T_s')
        if self.flux_reference_wb * self.motor.L_r / self.motor.L_m / self.motor.L_m \
                > self.i_max_a:
            raise ValueError(f'ControllerConfig.flux_reference_wb={self.flux_reference_wb!r} '
                             f'needs more magnetising current than i_max_a={self.i_max_a!r}')

    def replace(self, **changes: Any) -> ControllerConfig:
        """Return a copy with fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any], *, where: str = 'controller'
                     ) -> ControllerConfig:
        """Build from plain data (``motor`` as a nested mapping)."""
        return dataclass_from(cls, data, where, nested={'motor': motor_from})


def _positive(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value <= 0.0:
        raise ValueError(f'{name} must be finite and > 0, got {value!r}')


@dataclass(frozen=True)
class ControllerGains:
    """Designed (or overridden) gains and the derived constants of one configuration."""

    kp_i: float
    ki_i: float
    kp_psi: float
    ki_psi: float
    kp_w: float
    ki_w: float
    k_aw: float
    k_t: float
    sigma_L_s: float
    k_r: float
    slip_gain: float
    n_p: float
    i_max: float
    u_max: float
    psi_ref: float
    T_s: float
    decoupling: float
    fw: float               # field weakening on (1) or off (0)
    fw_u: float             # the voltage it keeps the current loops under (V)
    fw_w_base: float        # base speed of the 1/w feed-forward (electrical rad/s)
    fw_ki: float            # the voltage integrator's gain (Wb / (V s))
    psi_min: float
    u_max_design: float     # u_max on the design bus V_dc (V); a measured bus scales it
    V_dc: float             # the design bus (V)
    fw_margin: float        # fw_u / u_max
    aw_i: float             # current loops' anti-windup on (1) or off (0)

    @classmethod
    def design(cls, cfg: ControllerConfig) -> ControllerGains:
        """Gains from the nominal motor and the bandwidths (module docstring)."""
        p = cfg.motor
        two_pi = 2.0 * math.pi
        R_sigma = p.R_s + p.R_r * (p.L_m / p.L_r) ** 2
        kp_i = cfg.kp_current or two_pi * cfg.current_bandwidth_hz * p.sigma_L_s
        ki_i = cfg.ki_current or two_pi * cfg.current_bandwidth_hz * R_sigma
        kp_psi = cfg.kp_flux or two_pi * cfg.flux_bandwidth_hz * p.T_r / p.L_m
        ki_psi = cfg.ki_flux or two_pi * cfg.flux_bandwidth_hz / p.L_m
        kp_w = cfg.kp_speed or two_pi * cfg.speed_bandwidth_hz * p.J
        ki_w = cfg.ki_speed or kp_w * two_pi * cfg.speed_bandwidth_hz / 4.0
        u_max = cfg.u_max_v or cfg.V_dc_v / math.sqrt(3.0)
        fw_u = cfg.field_weakening_margin * u_max
        w_base = fw_u * p.L_m / (cfg.flux_reference_wb * p.L_s)
        return cls(kp_i=kp_i, ki_i=ki_i, kp_psi=kp_psi, ki_psi=ki_psi, kp_w=kp_w, ki_w=ki_w,
                   k_aw=(1.0 / cfg.anti_windup_tracking_s) if cfg.anti_windup else 0.0,
                   k_t=p.k_t,
                   sigma_L_s=p.sigma_L_s, k_r=p.L_m / p.L_r, slip_gain=p.L_m / p.T_r,
                   n_p=float(p.n_p), i_max=cfg.i_max_a,
                   u_max=u_max, psi_ref=cfg.flux_reference_wb, T_s=cfg.T_s,
                   decoupling=1.0 if cfg.decoupling else 0.0,
                   fw=1.0 if cfg.field_weakening else 0.0, fw_u=fw_u, fw_w_base=w_base,
                   fw_ki=two_pi * cfg.field_weakening_bandwidth_hz * p.L_m / (w_base * p.L_s),
                   psi_min=cfg.flux_min_wb, u_max_design=u_max, V_dc=cfg.V_dc_v,
                   fw_margin=cfg.field_weakening_margin,
                   aw_i=1.0 if cfg.current_anti_windup else 0.0)

    def pack(self) -> NDArray[np.float64]:
        """Return the gains as the kernel's float64 array (layout ``G``)."""
        return np.array(dataclasses.astuple(self), dtype=float)


# slots of the gains array: the fields of ControllerGains, in their order
G, _ = layout('GainSlots', ' '.join(f.name for f in dataclasses.fields(ControllerGains)))


@kernel
def cascade_bus(g, u_dc):
    """
    Set the voltage limits of the gains ``g`` for a measured bus ``u_dc`` (V), between samples.

    ``u_max`` and field weakening's ``fw_u`` scale with the bus from their design values: a
    drive with a DC link limits its command to what the bus it measures can modulate. An
    absurd reading is held to [0, 2] times the design bus.
    """
    g[G.u_max] = g[G.u_max_design] * min(max(u_dc / g[G.V_dc], 0.0), 2.0)
    g[G.fw_u] = g[G.fw_margin] * g[G.u_max]


@kernel
def cascade_step(g, state, out, w_ref, w_fb, psi_fb, i_meas):
    """
    One control sample from the integrators ``state``; those it implies go to ``out``.

    ``g`` holds the gains (``ControllerGains.pack``), ``state`` and ``out`` the integrators
    (layout ``C``; ``out`` may be ``state``). The flux frame's unit vector is the feedback
    flux direction, held while the feedback flux is below ``0.1 psi_ref`` (at the start of
    pre-fluxing its angle is noise).

    ``w_ref``, ``w_fb`` mechanical speed (rad/s); ``psi_fb`` rotor flux, ``i_meas`` stator current
    (alpha-beta complex). Returns ``(u_ab, i_d_ref, i_q_ref, limited)``: the voltage command
    (V), the current references (A) and whether the speed loop hit the current limit.
    """
    I_psi, I_w, I_d, I_q = state[C.I_PSI], state[C.I_W], state[C.I_D], state[C.I_Q]
    T_s, psi_ref, i_max = g[G.T_s], g[G.psi_ref], g[G.i_max]
    I_fw = state[C.I_FW]
    psi_abs = abs(psi_fb)
    psi_cmd = psi_ref
    if g[G.fw] > 0.5:           # field weakening: the 1/w feed-forward, the voltage integrator
        w_el = abs(g[G.n_p] * w_fb)
        if w_el > g[G.fw_w_base]:
            psi_cmd = psi_ref * g[G.fw_w_base] / w_el
        psi_cmd = max(psi_cmd + I_fw, g[G.psi_min])
    if psi_abs < 0.1 * psi_ref:                                          # flux direction
        e = complex(state[C.E_RE], state[C.E_IM])
    else:
        e = psi_fb / max(psi_abs, 1e-9)
    i_dq = i_meas * e.conjugate()
    # flux loop -> i_d*, integrator bounded to [0, I_max]
    e_psi = psi_cmd - psi_abs
    I_psi = min(max(I_psi + g[G.ki_psi] * T_s * e_psi, 0.0), i_max)
    i_d_ref = min(max(g[G.kp_psi] * e_psi + I_psi, 0.0), i_max)
    # speed loop -> torque -> i_q*, current limit with d priority, back-calculation anti-windup
    e_w = w_ref - w_fb
    T_unsat = g[G.kp_w] * e_w + I_w
    k_psi = g[G.k_t] * max(psi_abs, 0.05)
    i_q_unsat = T_unsat / k_psi
    i_q_max = math.sqrt(max(i_max * i_max - i_d_ref * i_d_ref, 0.0))
    i_q_ref = min(max(i_q_unsat, -i_q_max), i_q_max)
    T_sat = i_q_ref * k_psi
    I_w = I_w + T_s * (g[G.ki_w] * e_w + g[G.k_aw] * (T_sat - T_unsat))
    limited = abs(i_q_unsat) > i_q_max
    # current loops with decoupling feed-forward in the flux frame
    sigma_L_s, dec = g[G.sigma_L_s], g[G.decoupling]
    w_s = g[G.n_p] * w_fb + g[G.slip_gain] * i_q_ref / max(psi_abs, 0.05)
    e_d = i_d_ref - i_dq.real
    e_q = i_q_ref - i_dq.imag
    I_d = I_d + g[G.ki_i] * T_s * e_d
    I_q = I_q + g[G.ki_i] * T_s * e_q
    u_d = g[G.kp_i] * e_d + I_d - dec * w_s * sigma_L_s * i_dq.imag
    u_q = g[G.kp_i] * e_q + I_q + dec * w_s * (sigma_L_s * i_dq.real + g[G.k_r] * psi_abs)
    u_dq = u_d + 1j * u_q
    if g[G.fw] > 0.5:
        I_fw = min(max(I_fw + g[G.fw_ki] * T_s * (g[G.fw_u] - abs(u_dq)), -psi_ref), 0.0)
    mag = abs(u_dq)
    if mag > g[G.u_max]:
        u_lim = u_dq * (g[G.u_max] / mag)
        if g[G.aw_i] > 0.5:     # the current integrators take the cut: no windup on the limit
            I_d -= (u_dq - u_lim).real
            I_q -= (u_dq - u_lim).imag
        u_dq = u_lim
    # to alpha-beta, advanced by half a period (the vector is held over the period)
    u_ab = u_dq * e * cmath.exp(0.5j * T_s * w_s)
    out[C.I_PSI], out[C.I_W], out[C.I_D], out[C.I_Q] = I_psi, I_w, I_d, I_q
    out[C.E_RE], out[C.E_IM], out[C.I_FW], out[C.PSI_CMD] = e.real, e.imag, I_fw, psi_cmd
    return u_ab, i_d_ref, i_q_ref, limited


class PICascade:
    """
    The cascade for one drive: ``step(w_ref, w_fb, psi_fb, i_meas) -> u_ab``.

    ``step`` is ``output`` then ``commit``. ``output`` computes the command from the committed
    integrators and keeps the integrators it implies as ``pending``; ``commit`` makes them the
    state, ``discard`` drops them (a command the plant did not apply: its PI step acted on
    nothing).
    """

    def __init__(self, config: ControllerConfig) -> None:
        self.u_dc: float | None = None          # the measured bus (None: the design bus)
        self._s = np.zeros(N_CTRL_STATE)
        self._pending = np.zeros(N_CTRL_STATE)
        self.reconfigure(config)
        self.reset()
        # load (or compile) the step now, not at the first sample of a running loop
        cascade_step(self._g, self._s, self._pending.copy(), 0.0, 0.0, 0j, 0j)

    def reconfigure(self, config: ControllerConfig) -> None:
        """Apply new settings between samples (integrators kept, the measured bus too)."""
        self.config = config
        self.gains = ControllerGains.design(config)
        self._g = self.gains.pack()
        if self.u_dc is not None:
            cascade_bus(self._g, self.u_dc)

    def set_bus(self, u_dc: float) -> None:
        """Limit the coming commands to what the measured bus ``u_dc`` (V) modulates."""
        self.u_dc = float(u_dc)
        cascade_bus(self._g, self.u_dc)

    def reset(self) -> None:
        """Zero the integrators (a pending step is dropped)."""
        self._s[:] = 0.0
        self._s[C.E_RE] = 1.0
        self._has_pending = False
        self.i_d_ref = self.i_q_ref = 0.0
        self.psi_cmd = self.config.flux_reference_wb
        self.limited = False

    @property
    def kernel_arrays(self) -> tuple:
        """``(gains, integrators)`` of :func:`cascade_step` (a compiled loop commits in place)."""
        return self._g, self._s

    @staticmethod
    def _as_list(a: NDArray) -> list:
        return [float(a[C.I_PSI]), float(a[C.I_W]), float(a[C.I_D]), float(a[C.I_Q]),
                complex(a[C.E_RE], a[C.E_IM]), float(a[C.I_FW])]       # not PSI_CMD: an output

    @property
    def state(self) -> list:
        """Return the committed integrators ``[I_psi, I_w, I_d, I_q, e, I_fw]`` (a copy)."""
        return self._as_list(self._s)

    @property
    def pending(self) -> list | None:
        """Return the integrators the last ``output`` implies (until commit or discard)."""
        return self._as_list(self._pending) if self._has_pending else None

    def output(self, w_ref: float, w_fb: float, psi_fb: complex, i_meas: complex) -> complex:
        """Return the voltage command (V, alpha-beta) for the coming period; state pending."""
        u, self.i_d_ref, self.i_q_ref, self.limited = cascade_step(
            self._g, self._s, self._pending, float(w_ref), float(w_fb), complex(psi_fb),
            complex(i_meas))
        self.psi_cmd = float(self._pending[C.PSI_CMD])
        self._has_pending = True
        return u

    def commit(self) -> None:
        """Make the pending integrators the state (nothing pending: nothing changes)."""
        if self._has_pending:
            self._s[:] = self._pending
            self._has_pending = False

    def discard(self) -> None:
        """Drop the pending integrators."""
        self._has_pending = False

    def step(self, w_ref: float, w_fb: float, psi_fb: complex, i_meas: complex) -> complex:
        """Return the voltage command for the coming period and commit its PI step."""
        u = self.output(w_ref, w_fb, psi_fb, i_meas)
        self.commit()
        return u


@kernel
def current_model_step(psi, i_s, w_el, T_s, inv_T_r, L_m_over_T_r):
    """
    Exact zero-order-hold step of the current model ``dpsi/dt = (L_m/T_r) i - (1/T_r - j w) psi``.

    ``psi+ = a psi + (L_m/T_r) (a - 1) / (j w - 1/T_r) i`` with ``a = exp((j w - 1/T_r) T_s)``.
    (Euler would be wrong here: its rotation error ``(w T_s)^2 / 2`` per step acts like an extra
    rotor time-constant term of 40 % at 150 rad/s and biases everything that uses the model.)
    Scalars or arrays.
    """
    lam = 1j * w_el - inv_T_r
    a = np.exp(lam * T_s)
    return a * psi + (L_m_over_T_r * (a - 1.0) / lam) * i_s


class CurrentModelFlux:
    """
    Sensored flux feedback: the current model driven by the measured current and the encoder.

    See :func:`current_model_step`; the current is held over the period.
    """

    def __init__(self, motor: MotorParams, T_s: float) -> None:
        self.inv_T_r = 1.0 / motor.T_r
        self.L_m_over_T_r = motor.L_m / motor.T_r
        self.T_s = T_s
        self.n_p = motor.n_p
        self.psi = 0j

    def step(self, i_meas, w_mech):
        """Advance over one period with the current at its start; return the flux."""
        self.psi = current_model_step(self.psi, complex(i_meas), float(self.n_p * w_mech),
                                      self.T_s, self.inv_T_r, self.L_m_over_T_r)
        return self.psi
