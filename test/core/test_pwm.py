"""Switching inverter: carrier comparison, dead time, exact segments, ripple, average limit."""

import cmath
import math

from hypothesis import given, settings, strategies as st
from imdrive_sensorless.core.drive.inverter import inverse_clarke, inverter_voltage
from imdrive_sensorless.core.drive.motor import (electrical_matrix, ElectricalCoefficients,
                                                 zoh_coefficients)
from imdrive_sensorless.core.drive.pwm import (carrier_period, duty_ratios, half_period,
                                               integrate_segments, mean_voltage,
                                               segment_voltages)
from imdrive_sensorless.core.params import SUBSTITUTE_750W as M
import numpy as np
import pytest
from scipy.integrate import solve_ivp

V_DC = 325.0
COEF = ElectricalCoefficients.from_params(M.R_s, M.L_s, M.L_r, M.L_m, M.R_r)


def test_the_half_periods_of_motulators_documented_example():
    # CarrierComparison's docstring: T_s = 1 ms, duty ratios (0.4, 0.2, 0.8): the first call
    # (rising edges) 0.2/0.4/0.2/0.2 ms through 000, 001, 101, 111; the second (falling)
    # 0.2/0.2/0.4/0.2 ms through 111, 101, 001, 000
    t, s = half_period(np.array([0.4, 0.2, 0.8]), 1e-3, falling=True)
    assert t == pytest.approx([2e-4, 4e-4, 2e-4, 2e-4])
    assert s.tolist() == [[0, 0, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1]]
    t, s = half_period(np.array([0.4, 0.2, 0.8]), 1e-3, falling=False)
    assert t == pytest.approx([2e-4, 2e-4, 4e-4, 2e-4])
    assert s.tolist() == [[1, 1, 1], [1, 0, 1], [0, 0, 1], [0, 0, 0]]


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 0.999), st.floats(-math.pi, math.pi))
def test_a_carrier_period_applies_the_reference_in_the_linear_range(frac, angle):
    # volt-second balance: the min-max injected duties' mean voltage is the reference itself
    # anywhere in the inscribed circle V_dc / sqrt(3), the average model's limit
    u_ref = frac * V_DC / math.sqrt(3.0) * cmath.exp(1j * angle)
    d = duty_ratios(u_ref, V_DC)
    assert np.all(d >= 0.0) and np.all(d <= 1.0)
    t, s = carrier_period(d, 1 / 12000)
    assert abs(mean_voltage(t, segment_voltages(s, V_DC)) - u_ref) < 1e-9 * V_DC


def test_quantised_duties_are_on_the_counter_grid():
    d = duty_ratios(100 * cmath.exp(0.3j), V_DC, levels=4096)
    assert np.allclose(d * 4096, np.round(d * 4096), atol=1e-9)
    t, s = carrier_period(d, 1 / 12000)
    # the error of the mean voltage is at most half a step a phase
    assert abs(mean_voltage(t, segment_voltages(s, V_DC)) - 100 * cmath.exp(0.3j)) \
        <= V_DC / 4096


@pytest.mark.parametrize('i_s', [4 * cmath.exp(0.4j), 3 * cmath.exp(-2.0j), 5 + 0j])
def test_dead_time_and_drop_average_to_the_average_models_error_voltage(i_s):
    t_d, drop, f_sw = 2e-6, 1.5, 12000.0
    u_ref = 120 * cmath.exp(1.1j)
    i_abc = np.array(inverse_clarke(i_s))
    d = duty_ratios(u_ref, V_DC)
    t, s = carrier_period(d, 1 / f_sw, t_d, i_abc)
    got = mean_voltage(t, segment_voltages(s, V_DC, drop, i_abc))
    # the average model: -(V_dc t_d f_sw + V_drop) sign(i_x) a phase (a band far below |i|)
    want = inverter_voltage(u_ref, i_s, False, math.inf, V_DC * t_d * f_sw + drop, 1e-9)
    assert abs(got - want) < 1e-9 * V_DC
    assert abs(got - u_ref) > 5.0                      # the error is there (9.3 V a phase)


def test_the_segments_are_integrated_exactly():
    # against an independent integrator of dx/dt = A(w) x + b u over the same segments
    w_mech = 80.0
    u_ref = 150 * cmath.exp(0.7j)
    x0 = np.array([2.0 - 1.0j, 0.6 + 0.3j])
    t, s = carrier_period(duty_ratios(u_ref, V_DC), 1 / 12000)
    u = segment_voltages(s, V_DC)
    i1, psi1 = integrate_segments(COEF, M.n_p, x0[0], x0[1], w_mech, t, u)
    A = electrical_matrix(COEF, M.n_p * w_mech)
    x = x0.copy()
    for h, v in zip(t, u):
        if h > 0:
            sol = solve_ivp(lambda _t, y, v=v: A @ y + np.array([COEF.g * v, 0.0]), (0, h),
                            x, rtol=1e-12, atol=1e-12, method='DOP853')
            x = sol.y[:, -1]
    assert abs(i1 - x[0]) < 1e-9 and abs(psi1 - x[1]) < 1e-10


def test_the_current_ripple_of_a_fixed_duty_is_the_analytic_one():
    # a fixed duty at standstill: the stator current's ripple about its mean trajectory is
    # (1 / sigma_L_s) times the integral of (u - u_mean) (the back EMF and R_s i move by
    # O(T_sw / tau) over a period); the phase-a ripple peak to peak against that
    T_sw = 1 / 12000
    u_ref = 140 * cmath.exp(0.35j)
    t, s = carrier_period(duty_ratios(u_ref, V_DC), T_sw)
    u = segment_voltages(s, V_DC)
    u_mean = mean_voltage(t, u)
    i0, psi0 = 1.5 + 0.5j, 0.4 + 0.1j
    switched, average, analytic = [i0], [i0], [0j]
    i_sw, psi_sw, i_av, psi_av = i0, psi0, i0, psi0
    for h, v in zip(t, u):
        i_sw, psi_sw = integrate_segments(COEF, M.n_p, i_sw, psi_sw, 0.0, [h], [v])
        i_av, psi_av = integrate_segments(COEF, M.n_p, i_av, psi_av, 0.0, [h], [u_mean])
        switched.append(i_sw)
        average.append(i_av)
        analytic.append(analytic[-1] + (v - u_mean) * h / M.sigma_L_s)
    ripple = np.array(switched) - np.array(average)
    ripple_a = np.array([inverse_clarke(r)[0] for r in ripple])
    analytic_a = np.array([inverse_clarke(r)[0] for r in analytic])
    pp, pp_analytic = np.ptp(ripple_a), np.ptp(analytic_a)
    assert pp_analytic > 0.05                                 # amperes: a ripple to see
    assert abs(pp / pp_analytic - 1) < 0.01
    assert np.max(np.abs(ripple - np.array(analytic))) < 0.01 * pp_analytic


def _sampled_error(f_sw: float, periods_s: float = 0.02) -> float:
    # the currents sampled at each carrier peak, the switching model against the average
    # model (the same duties' mean voltage held over each period, exact ZOH), under a
    # rotating reference at a frozen speed
    T = 1 / f_sw
    w_mech, i_sw, psi_sw = 60.0, 0j, 0j
    i_av, psi_av = 0j, 0j
    worst = 0.0
    for k in range(int(round(periods_s / T))):
        u_ref = 120 * cmath.exp(1j * M.n_p * w_mech * 1.03 * k * T)
        t, s = carrier_period(duty_ratios(u_ref, V_DC), T)
        u = segment_voltages(s, V_DC)
        i_sw, psi_sw = integrate_segments(COEF, M.n_p, i_sw, psi_sw, w_mech, t, u)
        p11, p12, p21, p22, q1, q2 = zoh_coefficients(
            COEF.a, COEF.b0 + COEF.b1 * M.n_p * w_mech, COEF.c,
            COEF.d0 + 1j * M.n_p * w_mech, COEF.g, T)
        u_m = mean_voltage(t, u)
        i_av, psi_av = p11 * i_av + p12 * psi_av + q1 * u_m, p21 * i_av + p22 * psi_av + q2 * u_m
        worst = max(worst, abs(i_sw - i_av))
    return worst


def test_peak_sampled_currents_converge_to_the_average_model_as_the_ripple_vanishes():
    # the switched voltage's first moment about the period's centre vanishes (the pattern is
    # symmetric about the valley), so a period adds an O(T^3) difference at the peak: over a
    # fixed time O(T^2), a quarter at twice the switching frequency
    e6, e12, e24 = (_sampled_error(f) for f in (6000.0, 12000.0, 24000.0))
    assert e12 < 0.01                                        # amperes, over 20 ms
    assert 3.0 < e6 / e12 < 5.0 and 3.0 < e12 / e24 < 5.0
