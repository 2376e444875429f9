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
linear: :func:`integrate_segments` chains the exact zero-order-hold steps of
:func:`.motor.electrical_step` over the segments, no substeps.
"""

from __future__ import annotations

import math

import numpy as np

from .inverter import clarke, inverse_clarke
from .motor import electrical_step

__all__ = ['min_max_injection', 'duty_ratios', 'half_period', 'carrier_period',
           'segment_voltages', 'integrate_segments', 'mean_voltage']


def min_max_injection(u_a: float, u_b: float, u_c: float) -> tuple[float, float, float]:
    """Return the phase references with the min-max zero sequence subtracted (V)."""
    z = 0.5 * (max(u_a, u_b, u_c) + min(u_a, u_b, u_c))
    return u_a - z, u_b - z, u_c - z


def duty_ratios(u_ref: complex, V_dc: float, levels: int = 0) -> np.ndarray:
    """
    Return the three duty ratios of the voltage vector ``u_ref`` (V) on a ``V_dc`` bus.

    Min-max injection, clipped to [0, 1] (beyond the linear range: the hexagon's overmodulation),
    quantised to ``levels`` counter steps (0: not quantised).
    """
    phases = min_max_injection(*inverse_clarke(complex(u_ref)))
    d = np.clip(0.5 + np.array(phases) / V_dc, 0.0, 1.0)
    if levels:
        d = np.round(d * levels) / levels
    return d


def half_period(d: np.ndarray, T_half: float, falling: bool, dead_time: float = 0.0,
                i_abc: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the segments of one half carrier period: ``(durations (4,), states (4, 3))``.

    ``falling``: the half from the peak (legs turn on), else the half from the valley (legs
    turn off). ``dead_time`` (s) delays an edge by the phase current's sign ``i_abc`` (the
    module's rules). The durations sum to ``T_half``; a state is 1 where the leg is at the
    positive rail.
    """
    d = np.asarray(d, dtype=float)
    edge = (1.0 - d) * T_half if falling else d * T_half
    if dead_time > 0.0 and i_abc is not None:
        delayed = (np.asarray(i_abc) > 0.0) if falling else (np.asarray(i_abc) < 0.0)
        edge = edge + dead_time * delayed
    edge = np.clip(edge, 0.0, T_half)
    order = np.argsort(edge, kind='stable')
    times = np.concatenate(([0.0], edge[order], [T_half]))
    durations = np.diff(times)
    state = np.zeros(3) if falling else np.ones(3)
    states = np.empty((4, 3))
    states[0] = state
    for j, leg in enumerate(order):
        state = state.copy()
        state[leg] = 1.0 if falling else 0.0
        states[j + 1] = state
    return durations, states


def carrier_period(d: np.ndarray, T_sw: float, dead_time: float = 0.0,
                   i_abc: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Return the eight segments of one carrier period from its peak: durations, states."""
    t1, s1 = half_period(d, 0.5 * T_sw, True, dead_time, i_abc)
    t2, s2 = half_period(d, 0.5 * T_sw, False, dead_time, i_abc)
    return np.concatenate((t1, t2)), np.concatenate((s1, s2))


def segment_voltages(states: np.ndarray, V_dc: float, device_drop: float = 0.0,
                     i_abc: np.ndarray | None = None) -> np.ndarray:
    """Return each segment's stator voltage vector (V, alpha-beta, amplitude-invariant)."""
    states = np.asarray(states, dtype=float)
    u = V_dc * clarke(states[:, 0], states[:, 1], states[:, 2])
    if device_drop > 0.0 and i_abc is not None:
        s = np.sign(np.asarray(i_abc, dtype=float))
        u = u - device_drop * complex(clarke(s[0], s[1], s[2]))
    return u


def integrate_segments(coef, n_p: int, i_s: complex, psi_r: complex, w_mech: float,
                       durations: np.ndarray, voltages: np.ndarray) -> tuple[complex, complex]:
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


def mean_voltage(durations: np.ndarray, voltages: np.ndarray) -> complex:
    """Return the time average of the segments' voltage (V)."""
    return complex(np.dot(durations, voltages) / math.fsum(durations))
