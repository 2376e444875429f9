"""
The drive's period as one compiled kernel: inverter, load, motor, trip, sensors, encoder PLL.

One implementation (:mod:`..jit`) serves :class:`~.plant.DrivePlant` (one drive) and
:class:`~.batch_plant.BatchPlant` (a batch of drives in parallel), and so the closed loops and
the plant node. Timing is that of :mod:`.plant`: ``plant_step(u_k)`` applies ``u_k`` over the
period and measures the sample ``k+1``. The blocks are the kernels of :mod:`.inverter`,
:mod:`.load`, :mod:`.motor` and :mod:`.sensors`, which their Python classes call too.

A drive is five float64 arrays: the constants (:func:`pack`, layout ``K``), the state (layout
``S``), the load profile's step times and torques (:func:`load_table`) and a block of
standard-normal pairs for the current sensors, drawn from the drive's generator
(:class:`~.sensors.NoiseBlock`); the caller refills the block when ``S.NOISE_K`` reaches its end
(``DrivePlant.draw_noise``), so the draws are those of the Python classes.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .dc_link import bridge_voltage, dc_link_step, inverter_dc_current
from .inverter import bus_error_voltage, inverse_clarke, inverter_voltage
from .load import load_torque, LoadProfile
from .motor import advance, coast, drifted_coefficients, electrical_coefficients, wrap_angle
from .pwm import advance_switched, duty_triple
from .sensors import phase_currents_to_ab, pll_step, sensor_reading
from ..jit import kernel, layout, parallel_kernel, prange

if TYPE_CHECKING:
    from .plant import PlantConfig
    from ..params import MotorParams

__all__ = ['GATES_OFF', 'K', 'S', 'pack', 'set_motor', 'load_table', 'N_CONSTANTS', 'N_STATE',
           'plant_reset', 'plant_measure', 'plant_step', 'batch_plant_step']

# constants: electrical coefficients (b1 = j K.B1), mechanics, drift and saturation, inverter,
# sensors, encoder PLL, load
K, N_CONSTANTS = layout('PlantConstants', """
    A B0 B1 C D0 G NP J FV KT TS PASSES
    RS RR LM LSS LSR THERMAL RS_FINAL RR_FINAL RAMP SAT PSI_REF SAT_EXP
    UMAX EDT BAND DELAY TRIP SW VDC TD DROP NCAR LEVELS GA GB OA OB NSTD ADC LSB FS
    CSTEP KP KI BRAKE SMOOTH VISC SCALE OFFSET
    DCL BRIDGE CDC LDC RDC UPK WG BUS_NSTD CHOP RCH UDC0 TDF""")

# state: the machine, the mechanics' last parabola, the inverter, the PLL, the load, counters
# and the sample's measurements
S, N_STATE = layout('PlantState', """
    I_RE I_IM PSI_RE PSI_IM W THETA TE ACC0 ACC1 ACC2 HAS_PREV
    PEND_RE PEND_IM TRIPPED TRIPS U_RE U_IM TH_EST W_EST TL K
    EVENT T_SET NOISE_K IA IB IAB_RE IAB_IM COUNT THETA_Q
    UDC IL THG UDCM IDC""")

GATES_OFF = complex(math.nan, math.nan)   # the command that turns the inverter's gates off


def set_motor(c: NDArray, params: MotorParams) -> None:
    """Write the machine's slots of the constants ``c`` from ``params`` (between steps)."""
    a, b0, b1, cc, d0, g = electrical_coefficients(params.R_s, params.L_s, params.L_r,
                                                   params.L_m, params.R_r)
    c[[K.A, K.B0, K.B1, K.C, K.D0, K.G]] = a, b0, b1.imag, cc, d0, g
    c[[K.NP, K.J, K.FV, K.KT]] = params.n_p, params.J, params.f_v, params.k_t
    c[[K.RS, K.RR, K.LM, K.LSS, K.LSR]] = params.R_s, params.R_r, params.L_m, \
        params.L_sigma_s, params.L_sigma_r


def pack(config: PlantConfig) -> NDArray[np.float64]:
    """Return the constants of the drive ``config`` (layout ``K``), live scale 1, offset 0."""
    c = np.zeros(N_CONSTANTS)
    set_motor(c, config.motor)
    c[K.TS], c[K.PASSES] = config.T_s, config.motor_iterations
    if config.thermal is not None:
        th = config.thermal
        c[[K.THERMAL, K.RS_FINAL, K.RR_FINAL, K.RAMP]] = 1.0, th.R_s_scale_final, \
            th.R_r_scale_final, th.ramp_time_s
    if config.saturation is not None:
        c[[K.SAT, K.PSI_REF, K.SAT_EXP]] = 1.0, config.saturation.psi_ref_wb, \
            config.saturation.exponent
    inv, sen, enc, load = config.inverter, config.sensors, config.encoder, config.load
    c[[K.UMAX, K.EDT, K.BAND, K.DELAY, K.TRIP]] = inv.u_max, inv.error_voltage, \
        inv.current_band_a, inv.delay_samples, inv.trip_current_a
    if inv.model == 'switching':
        c[[K.SW, K.NCAR, K.LEVELS]] = 1.0, inv.carriers_per_period(config.T_s), inv.pwm_levels
    c[[K.VDC, K.TD, K.DROP]] = inv.V_dc, inv.dead_time_s, inv.device_drop_v
    c[[K.GA, K.GB, K.OA, K.OB, K.NSTD]] = 1.0 + sen.gain_error[0], 1.0 + sen.gain_error[1], \
        sen.offset_a[0], sen.offset_a[1], sen.noise_std_a
    c[[K.ADC, K.LSB, K.FS]] = float(sen.adc_bits > 0), sen.lsb_a, sen.full_scale_a
    w_n = 2.0 * math.pi * enc.pll_bandwidth_hz
    c[[K.CSTEP, K.KP, K.KI]] = enc.count_step_rad, 2.0 * w_n, w_n * w_n
    c[[K.BRAKE, K.SMOOTH, K.VISC, K.SCALE, K.OFFSET]] = float(load.mode == 'brake'), \
        load.brake_smooth_rad_s, load.viscous_n_m_s, 1.0, 0.0
    c[K.UDC0], c[K.TDF] = inv.V_dc, inv.dead_time_s * inv.switching_frequency_hz
    dc = config.dc_link
    if dc is not None:
        c[[K.DCL, K.BRIDGE, K.CDC, K.LDC, K.RDC]] = 1.0, float(dc.supply == 'diode_bridge'), \
            dc.capacitance_f, dc.inductance_h, dc.resistance_ohm
        c[[K.UPK, K.WG, K.BUS_NSTD]] = math.sqrt(2.0 / 3.0) * dc.grid_voltage_v, \
            2.0 * math.pi * dc.grid_frequency_hz, dc.noise_std_v
        c[[K.CHOP, K.RCH, K.UDC0]] = dc.chopper_on_v, dc.chopper_resistance_ohm, \
            dc.initial_voltage(inv.V_dc)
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
    s[S.I_RE], s[S.I_IM], s[S.PSI_RE], s[S.PSI_IM] = i_s.real, i_s.imag, psi_r.real, psi_r.imag
    s[S.W], s[S.THETA] = w_mech, theta_mech
    s[S.TE] = c[K.KT] * (psi_r.real * i_s.imag - psi_r.imag * i_s.real)
    for j in (S.ACC0, S.ACC1, S.ACC2, S.HAS_PREV, S.PEND_RE, S.PEND_IM, S.TRIPPED, S.U_RE,
              S.U_IM, S.W_EST, S.K, S.EVENT, S.T_SET):
        s[j] = 0.0
    s[S.TH_EST] = math.floor(theta_mech / c[K.CSTEP]) * c[K.CSTEP]
    s[S.UDC], s[S.UDCM], s[S.IL], s[S.THG], s[S.IDC] = c[K.UDC0], c[K.UDC0], 0.0, 0.0, 0.0


@kernel
def plant_measure(s, c, noise):
    """Read the current sensors (next noise pair) and the encoder, advance the PLL."""
    i_a, i_b, _ = inverse_clarke(complex(s[S.I_RE], s[S.I_IM]))
    j = int(s[S.NOISE_K])
    adc = c[K.ADC] > 0.5
    m_a = sensor_reading(i_a, c[K.GA], c[K.OA], c[K.NSTD], noise[j, 0], adc, c[K.LSB], c[K.FS])
    m_b = sensor_reading(i_b, c[K.GB], c[K.OB], c[K.NSTD], noise[j, 1], adc, c[K.LSB], c[K.FS])
    s[S.NOISE_K] = j + 1
    i_ab = phase_currents_to_ab(m_a, m_b)
    s[S.IA], s[S.IB], s[S.IAB_RE], s[S.IAB_IM] = m_a, m_b, i_ab.real, i_ab.imag
    count = math.floor(s[S.THETA] / c[K.CSTEP])
    theta_q = count * c[K.CSTEP]
    s[S.TH_EST], s[S.W_EST] = pll_step(theta_q, s[S.TH_EST], s[S.W_EST], c[K.TS], c[K.KP],
                                       c[K.KI])
    s[S.COUNT], s[S.THETA_Q] = count, theta_q
    if c[K.DCL] > 0.5:                  # the bus-voltage sensor (its own noise column)
        s[S.UDCM] = s[S.UDC] + c[K.BUS_NSTD] * noise[j, 2]


@kernel
def _set_torque(s, times, torques, t):
    """Return the load profile's set torque at ``t`` (steps taken in time order)."""
    j = int(s[S.EVENT])
    while j < times.shape[0] and times[j] <= t:
        s[S.T_SET] = torques[j]
        j += 1
    s[S.EVENT] = j
    return s[S.T_SET]


@kernel
def _inverter(s, c, u_ref):
    """
    Return the voltage over the period for ``u_ref``, whether the gates are off, and the bus.

    The delay line, then the trip latch or a NaN command (:data:`GATES_OFF`) turn the gates
    off; else the limit and the average model's error voltage. The switching model takes the
    same limit (no overmodulation) and no error voltage: its error comes from the legs' edges
    (:func:`plant_step` switches the returned command and stores the period's mean). With a DC
    link (:mod:`.dc_link`) the modulator knows the measured bus: the limit is
    ``measured / sqrt(3)``, the duty ratios are set on the measured bus and switch the bus there
    is (the command scaled by their ratio), the dead time's volt-seconds scale with that bus.
    The bus returned is the one the legs switch.
    """
    if c[K.DELAY] > 0.5:
        u_ref, pending = complex(s[S.PEND_RE], s[S.PEND_IM]), u_ref
        s[S.PEND_RE], s[S.PEND_IM] = pending.real, pending.imag
    off = s[S.TRIPPED] > 0.5 or math.isnan(u_ref.real) or math.isnan(u_ref.imag)
    i_s = complex(s[S.I_RE], s[S.I_IM])
    if c[K.DCL] > 0.5:
        v_m, v_dc = max(s[S.UDCM], 1.0), s[S.UDC]       # (a sensor reading at least 1 V)
        u = inverter_voltage(u_ref, i_s, off, v_m / math.sqrt(3.0), 0.0, c[K.BAND])
        if c[K.SW] < 0.5 and not off:
            u = inverter_voltage(u * (v_dc / v_m), i_s, off, math.inf,
                                 bus_error_voltage(c[K.EDT], c[K.TDF], v_dc, c[K.VDC]),
                                 c[K.BAND])
    else:
        v_m = v_dc = c[K.VDC]
        e_dt = 0.0 if c[K.SW] > 0.5 else c[K.EDT]
        u = inverter_voltage(u_ref, i_s, off, c[K.UMAX], e_dt, c[K.BAND])
    s[S.U_RE], s[S.U_IM] = u.real, u.imag
    return u, off, v_m, v_dc


@kernel
def _bus_step(s, c, i0, i1, u):
    """Advance the DC link over the period: the bridge (or source) against the inverter."""
    i_dc = inverter_dc_current(u, i0, i1, s[S.UDC])
    th_mid = s[S.THG] + 0.5 * c[K.WG] * c[K.TS]
    u_s = bridge_voltage(th_mid, c[K.UPK]) if c[K.BRIDGE] > 0.5 else c[K.VDC]
    s[S.UDC], s[S.IL] = dc_link_step(s[S.UDC], s[S.IL], u_s, i_dc, c[K.TS], c[K.CDC],
                                     c[K.LDC], c[K.RDC], c[K.CHOP], c[K.RCH])
    s[S.THG] = wrap_angle(s[S.THG] + c[K.WG] * c[K.TS])
    s[S.IDC] = i_dc


@kernel
def plant_step(s, c, times, torques, noise, u_ref):
    """
    Apply ``u_ref`` (V, alpha-beta) over one period; measure the sample ``k+1``.

    With the gates off (the trip latched, or ``u_ref`` is :data:`GATES_OFF`) the stator is
    open and the machine coasts (:func:`~.motor.coast`); the applied voltage is zero.
    """
    t = s[S.K] * c[K.TS]
    i0, psi0 = complex(s[S.I_RE], s[S.I_IM]), complex(s[S.PSI_RE], s[S.PSI_IM])
    u, off, v_m, v_dc = _inverter(s, c, u_ref)
    T_set = _set_torque(s, times, torques, t)
    brake, smooth, visc, scale, offset = c[K.BRAKE], c[K.SMOOTH], c[K.VISC], c[K.SCALE], \
        c[K.OFFSET]
    s[S.TL] = load_torque(T_set, brake, smooth, visc, scale, offset, s[S.W])
    if c[K.THERMAL] > 0.5 or c[K.SAT] > 0.5:
        a, b0, b1, c0, d0, g, k_t = drifted_coefficients(
            c[K.RS], c[K.RR], c[K.LM], c[K.LSS], c[K.LSR], c[K.NP], t, abs(psi0),
            c[K.THERMAL] > 0.5, c[K.RS_FINAL], c[K.RR_FINAL], c[K.RAMP], c[K.SAT] > 0.5,
            c[K.PSI_REF], c[K.SAT_EXP])
    else:
        a, b0, b1, c0, d0, g, k_t = c[K.A], c[K.B0], complex(0.0, c[K.B1]), c[K.C], c[K.D0], \
            c[K.G], c[K.KT]
    if off:                             # the stator is open: the machine coasts
        psi1, w1, dtheta, f0 = coast(d0, c[K.NP], c[K.J], c[K.FV], c[K.TS], psi0, s[S.W],
                                     T_set, brake, smooth, visc, scale, offset)
        i1, T_e1, fh, f1 = 0j, 0.0, f0, f0
    elif c[K.SW] > 0.5:                 # the switching model: the legs' edges (module pwm)
        d_a, d_b, d_c = duty_triple(u, v_m, int(c[K.LEVELS]))
        i1, psi1, w1, dtheta, T_e1, f0, fh, f1, u_mean = advance_switched(
            a, b0, b1, c0, d0, g, c[K.NP], c[K.J], c[K.FV], k_t, c[K.TS], i0, psi0, s[S.W], d_a,
            d_b, d_c, int(c[K.NCAR]), c[K.TD], v_dc, c[K.DROP], T_set, brake, smooth, visc,
            scale, offset, s[S.ACC0], s[S.ACC1], s[S.ACC2], s[S.HAS_PREV] > 0.5,
            int(c[K.PASSES]))
        s[S.U_RE], s[S.U_IM] = u_mean.real, u_mean.imag
    else:
        i1, psi1, w1, dtheta, T_e1, f0, fh, f1 = advance(
            a, b0, b1, c0, d0, g, c[K.NP], c[K.J], c[K.FV], k_t, c[K.TS], i0, psi0, s[S.W], u,
            T_set, brake, smooth, visc, scale, offset, s[S.ACC0], s[S.ACC1], s[S.ACC2],
            s[S.HAS_PREV] > 0.5, int(c[K.PASSES]))
    if c[K.DCL] > 0.5:
        _bus_step(s, c, i0, i1, complex(s[S.U_RE], s[S.U_IM]))
    s[S.I_RE], s[S.I_IM], s[S.PSI_RE], s[S.PSI_IM] = i1.real, i1.imag, psi1.real, psi1.imag
    s[S.W], s[S.TE], s[S.ACC0], s[S.ACC1], s[S.ACC2] = w1, T_e1, f0, fh, f1
    s[S.HAS_PREV] = 0.0 if off else 1.0     # the torque jumps when the gates turn on again
    s[S.THETA] = wrap_angle(s[S.THETA] + dtheta)
    s[S.K] += 1.0
    if s[S.TRIPPED] < 0.5 and abs(i1) > c[K.TRIP]:          # the over-current trip latches
        s[S.TRIPPED] = 1.0
        s[S.TRIPS] += 1.0
    plant_measure(s, c, noise)


@parallel_kernel
def batch_plant_step(s, c, times, torques, noise, u_ref):
    """:func:`plant_step` of every drive of a batch (rows of the arrays), in parallel."""
    for b in prange(s.shape[0]):
        plant_step(s[b], c[b], times[b], torques[b], noise[b], u_ref[b])
