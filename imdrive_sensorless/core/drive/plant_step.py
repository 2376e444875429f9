"""
The drive's period as one compiled kernel: inverter, load, motor, trip, sensors, encoder PLL.

One implementation (:mod:`..jit`) serves :class:`~.plant.DrivePlant` (one drive) and
:class:`~.batch_plant.BatchPlant` (a batch of drives in parallel), and so the closed loops and
the plant node. Timing is that of :mod:`.plant`: ``plant_step(u_k)`` applies ``u_k`` over the
period and measures the sample ``k+1``. The blocks are the kernels of :mod:`.inverter`,
:mod:`.load`, :mod:`.motor` and :mod:`.sensors`, which their Python classes call too.

A drive is five float64 arrays: the constants (:func:`pack`, slots ``K_*``), the state (slots
``S_*``), the load profile's step times and torques (:func:`load_table`) and a block of
standard-normal pairs for the current sensors, drawn from the drive's generator
(:class:`~.sensors.NoiseBlock`); the caller refills the block when ``S_NOISE_K`` reaches its end
(``DrivePlant.draw_noise``), so the draws are those of the Python classes.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .inverter import inverse_clarke, inverter_voltage
from .load import load_torque, LoadProfile
from .motor import advance, coast, drifted_coefficients, electrical_coefficients, wrap_angle
from .sensors import phase_currents_to_ab, pll_step, sensor_reading
from ..jit import kernel, parallel_kernel, prange

if TYPE_CHECKING:
    from .plant import PlantConfig
    from ..params import MotorParams

__all__ = ['GATES_OFF', 'pack', 'set_motor', 'load_table', 'N_CONSTANTS', 'N_STATE', 'plant_reset',
           'plant_measure', 'plant_step', 'batch_plant_step']

# constants: electrical coefficients (b1 = j K_B1), mechanics, drift and saturation, inverter,
# sensors, encoder PLL, load
(K_A, K_B0, K_B1, K_C, K_D0, K_G, K_NP, K_J, K_FV, K_KT, K_TS, K_PASSES,
 K_RS, K_RR, K_LM, K_LSS, K_LSR, K_THERMAL, K_RS_FINAL, K_RR_FINAL, K_RAMP, K_SAT, K_PSI_REF,
 K_SAT_EXP, K_UMAX, K_EDT, K_BAND, K_DELAY, K_TRIP, K_GA, K_GB, K_OA, K_OB, K_NSTD, K_ADC,
 K_LSB, K_FS, K_CSTEP, K_KP, K_KI, K_BRAKE, K_SMOOTH, K_VISC, K_SCALE, K_OFFSET) = range(45)
N_CONSTANTS = 45

# state: the machine, the mechanics' last parabola, the inverter, the PLL, the load, counters
# and the sample's measurements
(S_I_RE, S_I_IM, S_PSI_RE, S_PSI_IM, S_W, S_THETA, S_TE, S_ACC0, S_ACC1, S_ACC2, S_HAS_PREV,
 S_PEND_RE, S_PEND_IM, S_TRIPPED, S_TRIPS, S_U_RE, S_U_IM, S_TH_EST, S_W_EST, S_TL, S_K,
 S_EVENT, S_T_SET, S_NOISE_K, S_IA, S_IB, S_IAB_RE, S_IAB_IM, S_COUNT, S_THETA_Q) = range(30)
N_STATE = 30

GATES_OFF = complex(math.nan, math.nan)   # the command that turns the inverter's gates off


def set_motor(c: NDArray, params: MotorParams) -> None:
    """Write the machine's slots of the constants ``c`` from ``params`` (between steps)."""
    a, b0, b1, cc, d0, g = electrical_coefficients(params.R_s, params.L_s, params.L_r,
                                                   params.L_m, params.R_r)
    c[[K_A, K_B0, K_B1, K_C, K_D0, K_G]] = a, b0, b1.imag, cc, d0, g
    c[[K_NP, K_J, K_FV, K_KT]] = params.n_p, params.J, params.f_v, params.k_t
    c[[K_RS, K_RR, K_LM, K_LSS, K_LSR]] = params.R_s, params.R_r, params.L_m, \
        params.L_sigma_s, params.L_sigma_r


def pack(config: PlantConfig) -> NDArray[np.float64]:
    """Return the constants of the drive ``config`` (slots ``K_*``), live scale 1, offset 0."""
    c = np.zeros(N_CONSTANTS)
    set_motor(c, config.motor)
    c[K_TS], c[K_PASSES] = config.T_s, config.motor_iterations
    if config.thermal is not None:
        th = config.thermal
        c[[K_THERMAL, K_RS_FINAL, K_RR_FINAL, K_RAMP]] = 1.0, th.R_s_scale_final, \
            th.R_r_scale_final, th.ramp_time_s
    if config.saturation is not None:
        c[[K_SAT, K_PSI_REF, K_SAT_EXP]] = 1.0, config.saturation.psi_ref_wb, \
            config.saturation.exponent
    inv, sen, enc, load = config.inverter, config.sensors, config.encoder, config.load
    c[[K_UMAX, K_EDT, K_BAND, K_DELAY, K_TRIP]] = inv.u_max, inv.error_voltage, \
        inv.current_band_a, inv.delay_samples, inv.trip_current_a
    c[[K_GA, K_GB, K_OA, K_OB, K_NSTD]] = 1.0 + sen.gain_error[0], 1.0 + sen.gain_error[1], \
        sen.offset_a[0], sen.offset_a[1], sen.noise_std_a
    c[[K_ADC, K_LSB, K_FS]] = float(sen.adc_bits > 0), sen.lsb_a, sen.full_scale_a
    w_n = 2.0 * math.pi * enc.pll_bandwidth_hz
    c[[K_CSTEP, K_KP, K_KI]] = enc.count_step_rad, 2.0 * w_n, w_n * w_n
    c[[K_BRAKE, K_SMOOTH, K_VISC, K_SCALE, K_OFFSET]] = float(load.mode == 'brake'), \
        load.brake_smooth_rad_s, load.viscous_n_m_s, 1.0, 0.0
    return c


def load_table(profile: LoadProfile, width: int = 0) -> tuple[NDArray, NDArray]:
    """Return the profile's step times (padded with +inf to ``width``) and set torques."""
    n = max(len(profile.steps), width, 1)
    times, torques = np.full(n, np.inf), np.zeros(n)
    for j, (t, v) in enumerate(profile.steps):
        times[j], torques[j] = t, v
    return times, torques


@kernel
def plant_reset(s, c, i_s, psi_r, w_mech, theta_mech):
    """Restart at ``k = 0`` from a machine state, trip cleared (the noise block goes on)."""
    s[S_I_RE], s[S_I_IM], s[S_PSI_RE], s[S_PSI_IM] = i_s.real, i_s.imag, psi_r.real, psi_r.imag
    s[S_W], s[S_THETA] = w_mech, theta_mech
    s[S_TE] = c[K_KT] * (psi_r.real * i_s.imag - psi_r.imag * i_s.real)
    for j in (S_ACC0, S_ACC1, S_ACC2, S_HAS_PREV, S_PEND_RE, S_PEND_IM, S_TRIPPED, S_U_RE,
              S_U_IM, S_W_EST, S_K, S_EVENT, S_T_SET):
        s[j] = 0.0
    s[S_TH_EST] = math.floor(theta_mech / c[K_CSTEP]) * c[K_CSTEP]


@kernel
def plant_measure(s, c, noise):
    """Read the current sensors (next noise pair) and the encoder, advance the PLL."""
    i_a, i_b, _ = inverse_clarke(complex(s[S_I_RE], s[S_I_IM]))
    j = int(s[S_NOISE_K])
    adc = c[K_ADC] > 0.5
    m_a = sensor_reading(i_a, c[K_GA], c[K_OA], c[K_NSTD], noise[j, 0], adc, c[K_LSB], c[K_FS])
    m_b = sensor_reading(i_b, c[K_GB], c[K_OB], c[K_NSTD], noise[j, 1], adc, c[K_LSB], c[K_FS])
    s[S_NOISE_K] = j + 1
    i_ab = phase_currents_to_ab(m_a, m_b)
    s[S_IA], s[S_IB], s[S_IAB_RE], s[S_IAB_IM] = m_a, m_b, i_ab.real, i_ab.imag
    count = math.floor(s[S_THETA] / c[K_CSTEP])
    theta_q = count * c[K_CSTEP]
    s[S_TH_EST], s[S_W_EST] = pll_step(theta_q, s[S_TH_EST], s[S_W_EST], c[K_TS], c[K_KP],
                                       c[K_KI])
    s[S_COUNT], s[S_THETA_Q] = count, theta_q


@kernel
def _set_torque(s, times, torques, t):
    """Return the load profile's set torque at ``t`` (steps taken in time order)."""
    j = int(s[S_EVENT])
    while j < times.shape[0] and times[j] <= t:
        s[S_T_SET] = torques[j]
        j += 1
    s[S_EVENT] = j
    return s[S_T_SET]


@kernel
def _inverter(s, c, u_ref):
    """
    Return the voltage applied over the period for ``u_ref`` and whether the gates are off.

    The delay line, then the trip latch or a NaN command (:data:`GATES_OFF`) turn the gates
    off; else the limit and the error voltage.
    """
    if c[K_DELAY] > 0.5:
        u_ref, pending = complex(s[S_PEND_RE], s[S_PEND_IM]), u_ref
        s[S_PEND_RE], s[S_PEND_IM] = pending.real, pending.imag
    off = s[S_TRIPPED] > 0.5 or math.isnan(u_ref.real) or math.isnan(u_ref.imag)
    u = inverter_voltage(u_ref, complex(s[S_I_RE], s[S_I_IM]), off, c[K_UMAX], c[K_EDT],
                         c[K_BAND])
    s[S_U_RE], s[S_U_IM] = u.real, u.imag
    return u, off


@kernel
def plant_step(s, c, times, torques, noise, u_ref):
    """
    Apply ``u_ref`` (V, alpha-beta) over one period; measure the sample ``k+1``.

    With the gates off (the trip latched, or ``u_ref`` is :data:`GATES_OFF`) the stator is
    open and the machine coasts (:func:`~.motor.coast`); the applied voltage is zero.
    """
    t = s[S_K] * c[K_TS]
    i0, psi0 = complex(s[S_I_RE], s[S_I_IM]), complex(s[S_PSI_RE], s[S_PSI_IM])
    u, off = _inverter(s, c, u_ref)
    T_set = _set_torque(s, times, torques, t)
    brake, smooth, visc, scale, offset = c[K_BRAKE], c[K_SMOOTH], c[K_VISC], c[K_SCALE], \
        c[K_OFFSET]
    s[S_TL] = load_torque(T_set, brake, smooth, visc, scale, offset, s[S_W])
    if c[K_THERMAL] > 0.5 or c[K_SAT] > 0.5:
        a, b0, b1, c0, d0, g, k_t = drifted_coefficients(
            c[K_RS], c[K_RR], c[K_LM], c[K_LSS], c[K_LSR], c[K_NP], t, abs(psi0),
            c[K_THERMAL] > 0.5, c[K_RS_FINAL], c[K_RR_FINAL], c[K_RAMP], c[K_SAT] > 0.5,
            c[K_PSI_REF], c[K_SAT_EXP])
    else:
        a, b0, b1, c0, d0, g, k_t = c[K_A], c[K_B0], complex(0.0, c[K_B1]), c[K_C], c[K_D0], \
            c[K_G], c[K_KT]
    if off:                             # the stator is open: the machine coasts
        psi1, w1, dtheta, f0 = coast(d0, c[K_NP], c[K_J], c[K_FV], c[K_TS], psi0, s[S_W],
                                     T_set, brake, smooth, visc, scale, offset)
        i1, T_e1, fh, f1 = 0j, 0.0, f0, f0
    else:
        i1, psi1, w1, dtheta, T_e1, f0, fh, f1 = advance(
            a, b0, b1, c0, d0, g, c[K_NP], c[K_J], c[K_FV], k_t, c[K_TS], i0, psi0, s[S_W], u,
            T_set, brake, smooth, visc, scale, offset, s[S_ACC0], s[S_ACC1], s[S_ACC2],
            s[S_HAS_PREV] > 0.5, int(c[K_PASSES]))
    s[S_I_RE], s[S_I_IM], s[S_PSI_RE], s[S_PSI_IM] = i1.real, i1.imag, psi1.real, psi1.imag
    s[S_W], s[S_TE], s[S_ACC0], s[S_ACC1], s[S_ACC2] = w1, T_e1, f0, fh, f1
    s[S_HAS_PREV] = 0.0 if off else 1.0     # the torque jumps when the gates turn on again
    s[S_THETA] = wrap_angle(s[S_THETA] + dtheta)
    s[S_K] += 1.0
    if s[S_TRIPPED] < 0.5 and abs(i1) > c[K_TRIP]:          # the over-current trip latches
        s[S_TRIPPED] = 1.0
        s[S_TRIPS] += 1.0
    plant_measure(s, c, noise)


@parallel_kernel
def batch_plant_step(s, c, times, torques, noise, u_ref):
    """:func:`plant_step` of every drive of a batch (rows of the arrays), in parallel."""
    for b in prange(s.shape[0]):
        plant_step(s[b], c[b], times[b], torques[b], noise[b], u_ref[b])
