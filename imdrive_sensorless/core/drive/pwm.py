"""
Two-level inverter, switching model: a symmetric carrier compared with the duty ratios.

The average model (:mod:`.inverter`) applies the mean voltage of a period; this one applies
what the legs do within it. Each phase reference gets the min-max zero-sequence injection
(``u_x - (max + min) / 2``: the linear range is the inscribed circle ``V_dc / sqrt(3)``, the
average model's limit), its duty ratio ``d_x = 1/2 + u_x / V_dc`` is clipped to [0, 1] and
quantised to ``levels`` counter steps, as a DSP's PWM counter does (motulator's
``CarrierComparison`` quantises the same way, ``N = 2**12`` by default).

The carrier is symmetric: over a half period that starts at its peak it falls, and leg ``x``
turns on when the carrier crosses ``d_x``, at ``(1 - d_x) T_half``; over the half that starts at
the valley it rises, and the leg turns off at ``d_x T_half``. A leg is thus on for ``d_x`` of each
carrier period, centred on the valley, and the current sampled at the peak (the synchronous
sampling of real drives) sees the ripple at its mean-crossing instant.

Dead time: at a nominal edge the outgoing device turns off and the incoming one turns on
``t_d`` later; in between the current's diode sets the leg. A rising edge is delayed by ``t_d``
when the phase current is positive (the lower diode conducts), a falling edge when it is
negative: the leg's on-time loses ``t_d`` for ``i_x > 0`` and gains it for ``i_x < 0``, the
average model's error ``-V_dc t_d f_sw sign(i_x)``. The sign is the phase current's at the start
of the half period (a current crossing zero inside one is not followed). A conducting device
drops ``V_drop`` against the current: the leg voltage is ``s_x V_dc - V_drop sign(i_x)``.

Between two edges the voltage is constant, and at a frozen speed the motor's electrical part is
linear: the segments are chained exact zero-order-hold steps, no substeps
(:func:`integrate_segments` with :func:`.motor.electrical_step`, the reference the tests use;
:func:`switched_half` with :func:`zoh_step`, the same formula with the eigenvalues computed once
a half period, in the plant's kernel).
"""

from __future__ import annotations

import math

import numpy as np

from .inverter import clarke, inverse_clarke
from .motor import corrected_accelerations, electrical_step, predicted_accelerations, \
    speed_profile
from ..jit import called, kernel

__all__ = ['min_max_injection', 'duty_ratios', 'leg_edge', 'leg_voltage', 'half_segments',
           'half_period', 'carrier_period', 'segment_voltages', 'integrate_segments',
           'mean_voltage', 'frozen_zoh', 'zoh_step', 'switched_half', 'switched_period',
           'advance_switched']


@kernel
def min_max_injection(u_a, u_b, u_c):
    """Return the phase references with the min-max zero sequence subtracted (V)."""
    z = 0.5 * (max(u_a, max(u_b, u_c)) + min(u_a, min(u_b, u_c)))
    return u_a - z, u_b - z, u_c - z


@kernel
def _duty(u_x, V_dc, levels):
    d = min(max(0.5 + u_x / V_dc, 0.0), 1.0)
    if levels > 0:
        d = math.floor(d * levels + 0.5) / levels
    return d


@kernel
def duty_triple(u_ref, V_dc, levels):
    """
    Return the three duty ratios of the voltage vector ``u_ref`` (V) on a ``V_dc`` bus.

    Min-max injection, clipped to [0, 1] (beyond the linear range: the hexagon's overmodulation),
    quantised to ``levels`` counter steps (0: not quantised).
    """
    u_a, u_b, u_c = inverse_clarke(u_ref)
    u_a, u_b, u_c = min_max_injection(u_a, u_b, u_c)
    return _duty(u_a, V_dc, levels), _duty(u_b, V_dc, levels), _duty(u_c, V_dc, levels)


def duty_ratios(u_ref: complex, V_dc: float, levels: int = 0) -> np.ndarray:
    """Return :func:`duty_triple` as an array ``(d_a, d_b, d_c)``."""
    return np.array(duty_triple(complex(u_ref), float(V_dc), int(levels)))


@kernel
def leg_edge(d, T_half, falling, dead_time, i_x):
    """
    Return when a leg of duty ``d`` switches in a half period (s from its start).

    ``falling``: the half from the carrier's peak, the leg turns on at ``(1 - d) T_half``; else
    it turns off at ``d T_half``. The dead time delays a rising edge when the phase current
    ``i_x`` is positive, a falling one when it is negative (the module's rules).
    """
    t = (1.0 - d) * T_half if falling else d * T_half
    if dead_time > 0.0 and ((falling and i_x > 0.0) or (not falling and i_x < 0.0)):
        t += dead_time
    return min(max(t, 0.0), T_half)


@kernel
def leg_voltage(on, V_dc, drop, i_x):
    """Return a leg's voltage to the negative rail (V): ``on V_dc - drop sign(i_x)``."""
    v = V_dc * on
    if i_x > 0.0:
        v -= drop
    elif i_x < 0.0:
        v += drop
    return v


@kernel
def half_segments(d_a, d_b, d_c, T_half, falling, dead_time, i_a, i_b, i_c):
    """
    Return the four segments of a half carrier period: ``(durations (4,), states (4, 3))``.

    The edges of :func:`leg_edge` in time order; a state is 1 where the leg is at the positive
    rail. The durations sum to ``T_half``.
    """
    edges = np.array([leg_edge(d_a, T_half, falling, dead_time, i_a),
                      leg_edge(d_b, T_half, falling, dead_time, i_b),
                      leg_edge(d_c, T_half, falling, dead_time, i_c)])
    order = np.argsort(edges, kind='mergesort')
    durations = np.empty(4)
    states = np.empty((4, 3))
    state = np.zeros(3) if falling else np.ones(3)
    t = 0.0
    for j in range(3):
        leg = order[j]
        durations[j] = edges[leg] - t
        states[j] = state
        state[leg] = 1.0 if falling else 0.0
        t = edges[leg]
    durations[3] = T_half - t
    states[3] = state
    return durations, states


def half_period(d, T_half: float, falling: bool, dead_time: float = 0.0,
                i_abc=None) -> tuple[np.ndarray, np.ndarray]:
    """Return :func:`half_segments` of the duty array ``d`` and phase currents ``i_abc``."""
    i = (0.0, 0.0, 0.0) if i_abc is None else tuple(float(x) for x in i_abc)
    return half_segments(float(d[0]), float(d[1]), float(d[2]), float(T_half), bool(falling),
                         float(dead_time), *i)


def carrier_period(d, T_sw: float, dead_time: float = 0.0,
                   i_abc=None) -> tuple[np.ndarray, np.ndarray]:
    """Return the eight segments of one carrier period from its peak: durations, states."""
    t1, s1 = half_period(d, 0.5 * T_sw, True, dead_time, i_abc)
    t2, s2 = half_period(d, 0.5 * T_sw, False, dead_time, i_abc)
    return np.concatenate((t1, t2)), np.concatenate((s1, s2))


def segment_voltages(states, V_dc: float, device_drop: float = 0.0, i_abc=None) -> np.ndarray:
    """Return each segment's stator voltage vector (V, alpha-beta, amplitude-invariant)."""
    i = (0.0, 0.0, 0.0) if i_abc is None else tuple(float(x) for x in i_abc)
    return np.array([clarke(leg_voltage(st[0], V_dc, device_drop, i[0]),
                            leg_voltage(st[1], V_dc, device_drop, i[1]),
                            leg_voltage(st[2], V_dc, device_drop, i[2]))
                     for st in np.asarray(states, dtype=float)])


def integrate_segments(coef, n_p: int, i_s: complex, psi_r: complex, w_mech: float,
                       durations, voltages) -> tuple[complex, complex]:
    """
    Advance the electrical state over the segments at the frozen speed ``w_mech`` (rad/s).

    ``coef``: the motor's :class:`.motor.ElectricalCoefficients`. Each segment is an exact
    zero-order-hold step (a zero-length one is skipped). Returns ``(i_s, psi_r)``.
    """
    for h, u in zip(durations, voltages):
        if h > 0.0:
            i_s, psi_r = electrical_step(coef.a, coef.b0, coef.b1, coef.c, coef.d0, coef.g,
                                         n_p, complex(i_s), complex(psi_r), complex(u),
                                         w_mech, 0.0, float(h))
    return complex(i_s), complex(psi_r)


def mean_voltage(durations, voltages) -> complex:
    """Return the time average of the segments' voltage (V)."""
    return complex(np.dot(durations, voltages) / math.fsum(durations))


@kernel
def frozen_zoh(a, b, c, d, g):
    """
    Return the constants of the exact ZOH steps of ``[[a, b], [c, d]]`` for any duration.

    ``(lam_p, lam_m, h, inv_2delta, g_det, a, b, c, d)``: the eigenvalues ``m +- delta``, half
    the diagonal's difference, ``1 / (2 delta)`` and ``g / det A``; one square root for all the
    segments of a half period (:func:`zoh_step`).
    """
    m = 0.5 * (a + d)
    h = 0.5 * (a - d)
    delta = np.sqrt(h * h + b * c)
    return m + delta, m - delta, h, 0.5 / delta, g / (a * d - b * c), a, b, c, d


@kernel
def zoh_step(k, i, psi, u, T):
    """
    Advance ``(i, psi)`` over ``T`` (s) with ``u`` held: :func:`~.motor.zoh_coefficients`.

    ``k`` from :func:`frozen_zoh`; ``P = (e+ + e-)/2 I + (e+ - e-)/(2 delta) (A - m I)`` with
    ``e+- = exp(lam+- T)``: two exponentials a segment.
    """
    lam_p, lam_m, h, inv_2delta, g_det, a, b, c, d = k
    e_p = np.exp(lam_p * T)
    e_m = np.exp(lam_m * T)
    ch = 0.5 * (e_p + e_m)
    shd = (e_p - e_m) * inv_2delta
    p11 = ch + shd * h
    p21 = shd * c
    i1 = p11 * i + shd * b * psi
    psi1 = p21 * i + (ch - shd * h) * psi
    if u != 0:
        i1 += (d * (p11 - 1.0) - b * p21) * g_det * u
        psi1 += (a * p21 - c * (p11 - 1.0)) * g_det * u
    return i1, psi1


@kernel
def switched_half(a0, b0, b1, c0, d0, g, n_p, i0, psi0, w_mech, T_half, falling, d_a, d_b,
                  d_c, dead_time, V_dc, drop, i_a, i_b, i_c):
    """
    Advance the electrical state over a half carrier period; return ``(i, psi, volt-seconds)``.

    The segments of :func:`half_segments` (dead time and drop by the phase currents ``i_a,
    i_b, i_c`` at the period's start), each an exact zero-order-hold step at the frozen speed
    ``w_mech`` (:func:`zoh_step`).
    """
    durations, states = half_segments(d_a, d_b, d_c, T_half, falling, dead_time, i_a, i_b, i_c)
    w_el = n_p * w_mech
    k = frozen_zoh(a0, b0 + b1 * w_el, c0, d0 + 1j * w_el, g)
    i, psi, vs = i0, psi0, 0j
    for j in range(4):
        h = durations[j]
        if h > 0.0:
            u = clarke(leg_voltage(states[j, 0], V_dc, drop, i_a),
                       leg_voltage(states[j, 1], V_dc, drop, i_b),
                       leg_voltage(states[j, 2], V_dc, drop, i_c))
            i, psi = zoh_step(k, i, psi, u, h)
            vs += u * h
    return i, psi, vs


@kernel
def switched_period(a0, b0, b1, c0, d0, g, n_p, i0, psi0, wa, wb, T_s, carriers, d_a, d_b,
                    d_c, dead_time, V_dc, drop):
    """
    Advance over a control period of ``carriers`` carrier periods from a peak.

    The first half of the period at the frozen speed ``wa``, the second at ``wb`` (the means
    of :func:`~.motor.speed_profile`). Returns ``(i_mid, psi_mid, i1, psi1, u_mean)``: the
    state at the period's middle (a half-period boundary), at its end, and the mean voltage.
    """
    i_a, i_b, i_c = inverse_clarke(i0)
    T_half = 0.5 * T_s / carriers
    i, psi, vs = i0, psi0, 0j
    i_mid, psi_mid = i0, psi0
    for h in range(2 * carriers):
        w = wa if h < carriers else wb
        i, psi, dv = switched_half(a0, b0, b1, c0, d0, g, n_p, i, psi, w, T_half, h % 2 == 0,
                                   d_a, d_b, d_c, dead_time, V_dc, drop, i_a, i_b, i_c)
        vs += dv
        if h == carriers - 1:
            i_mid, psi_mid = i, psi
    return i_mid, psi_mid, i, psi, vs / T_s


def _advance_switched(a0, b0, b1, c0, d0, g, n_p, J, f_v, k_t, T_s, i0, psi0, w0, d_a, d_b,
                      d_c, carriers, dead_time, V_dc, drop, T_set, brake, smooth, visc, scale,
                      offset, pa, pb, pc, has_prev, passes):
    """
    One step of eqs. (1)-(5) under the switched voltage of the duties ``d_a, d_b, d_c``.

    The mechanics are :func:`~.motor.advance`'s (the acceleration's parabola through the start,
    middle and end, predicted from the previous step and corrected ``passes`` times); the
    electrical part is :func:`switched_period` at each half's mean speed, and its torque at the
    middle is the machine's there (a half-period boundary: no interpolation). Returns ``(i1,
    psi1, w1, dtheta, T_e1, f0, fh, f1, u_mean)``.
    """
    T_e0 = k_t * (psi0.real * i0.imag - psi0.imag * i0.real)
    f0, fh, f1 = predicted_accelerations(T_e0, w0, J, f_v, T_set, brake, smooth, visc, scale,
                                         offset, pa, pb, pc, has_prev)
    i1, psi1, T_e1, u_mean = i0, psi0, T_e0, 0j
    for _ in range(passes):
        w_h, w1, wa, wb = speed_profile(w0, f0, fh, f1, T_s)
        i_h, psi_h, i1, psi1, u_mean = switched_period(
            a0, b0, b1, c0, d0, g, n_p, i0, psi0, wa, wb, T_s, carriers, d_a, d_b, d_c,
            dead_time, V_dc, drop)
        T_e1, f0, fh, f1 = corrected_accelerations(T_e0, i_h, psi_h, i1, psi1, k_t,
                                                   0.5 * (wa + wb), J, f_v, T_set, brake,
                                                   smooth, visc, scale, offset)
    w_h, w1, wa, wb = speed_profile(w0, f0, fh, f1, T_s)
    return i1, psi1, w1, 0.5 * T_s * (wa + wb), T_e1, f0, fh, f1, u_mean


# compiled as a function of its own: the plant's kernel reaches it through a branch
advance_switched = called(_advance_switched)
