"""Switching inverter: carrier comparison, dead time, exact segments, ripple, average limit."""

import cmath
import math
import sys

from hypothesis import given, settings, strategies as st
from imdrive_sensorless.core.drive.inverter import (inverse_clarke, inverter_voltage,
                                                    InverterConfig)
from imdrive_sensorless.core.drive.motor import (electrical_matrix, ElectricalCoefficients,
                                                 zoh_coefficients)
from imdrive_sensorless.core.drive.plant import DrivePlant, PlantConfig, rated_voltage_vector
from imdrive_sensorless.core.drive.pwm import (carrier_period, duty_ratios, half_period,
                                               integrate_segments, mean_voltage,
                                               segment_voltages, switched_half)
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


def _vf(k, T_s=1 / 12000):
    frac = min(1.0, k / 1200)
    u = rated_voltage_vector(50 * frac, k * T_s, 250 * frac + 10)
    limit = V_DC / math.sqrt(3.0)               # both models limit the command to the circle
    return u * min(1.0, limit / abs(u))


def _period_error_terms(u: complex, w_mech: float, levels: int) -> tuple[float, float]:
    """
    Return the derived bound of one period's current difference, switching against average.

    ``x_sw(T) - x_av(T) = int_0^T exp(A (T - t)) b (u(t) - u_cmd) dt``. Expanded about the
    period's centre: the zeroth moment is the quantisation's volt-seconds ``T (u_mean -
    u_cmd)``, the first vanishes (the pattern is symmetric about the valley), the second is
    ``m2 = int (t - T/2)^2 (u(t) - u_mean) dt``: ``|g| T |u_mean - u_cmd| + |A^2 b| |m2| / 2``.
    Returns that bound and the second-moment term alone.
    """
    T = 1 / 12000
    t, s = carrier_period(duty_ratios(u, V_DC, levels), T)
    v = segment_voltages(s, V_DC)
    u_mean = mean_voltage(t, v)
    e = np.concatenate(([0.0], np.cumsum(t))) - T / 2
    m2 = np.sum((v - u_mean) * (e[1:] ** 3 - e[:-1] ** 3) / 3)
    A = electrical_matrix(COEF, M.n_p * w_mech)
    A2b = abs((A @ A @ np.array([COEF.g, 0.0]))[0])
    second = 0.5 * A2b * abs(m2)
    return abs(COEF.g) * T * abs(u_mean - u) + second, second


@pytest.mark.parametrize('levels', [0, 4096])
def test_the_switching_plant_samples_the_average_plant_within_the_derived_error(levels):
    switching = DrivePlant(PlantConfig(inverter=InverterConfig(model='switching',
                                                               pwm_levels=levels)),
                           np.random.default_rng(0))
    average = DrivePlant(PlantConfig(), np.random.default_rng(0))
    bound = 0.0
    for k in range(3600):                                   # 0.3 s: a V/f start to 50 Hz
        u = _vf(k)
        term, second = _period_error_terms(u, average.sample.w_mech, levels)
        bound += term
        a, b = switching.step(u), average.step(u)
        diff = abs(a.i_s - b.i_s)
        if k == 0 and levels == 0:        # one period from the same state: the derived term
            assert diff == pytest.approx(second, rel=0.05)
        assert diff <= bound
        assert abs(a.u_applied - b.u_applied) <= V_DC / max(levels, 1) + 1e-9
    assert abs(switching.sample.w_mech - average.sample.w_mech) < 1e-3
    assert not switching.sample.tripped


def test_the_switching_model_is_configured_and_refused_with_reasons():
    with pytest.raises(ValueError, match=r"model must be one of \['average', 'switching'\]"):
        InverterConfig(model='pwm')
    with pytest.raises(ValueError, match='whole number of carrier periods'):
        PlantConfig(inverter=InverterConfig(model='switching', switching_frequency_hz=10000.0))
    with pytest.raises(ValueError, match='pwm_levels'):
        InverterConfig(pwm_levels=-1)
    cfg = PlantConfig.from_mapping({'inverter': {'model': 'switching',
                                                 'switching_frequency_hz': 24000.0}})
    assert cfg.inverter.carriers_per_period(cfg.T_s) == 2
    plant = DrivePlant(cfg, np.random.default_rng(0))
    for k in range(600):
        plant.step(_vf(k))
    assert abs(plant.sample.i_s) > 0.5 and not plant.sample.tripped


def test_the_ripples_spectrum_is_the_analytic_one_for_a_fixed_duty():
    # a fixed duty repeats every carrier period: the ripple's harmonic n is the switched
    # voltage's, U_n, over j n w_c sigma_L_s; U_n in closed form from the segments, the
    # ripple's from the current integrated exactly at 64 points a period (the average model's
    # trajectory subtracted), over 40 periods at standstill
    T, points, periods = 1 / 12000, 64, 40
    u_ref = 140 * cmath.exp(0.35j)
    t, s = carrier_period(duty_ratios(u_ref, V_DC), T)
    v = segment_voltages(s, V_DC)
    u_mean = mean_voltage(t, v)
    edges = np.concatenate(([0.0], np.cumsum(t)))
    grid = np.arange(points) * T / points
    i_sw = i_av = 1.5 + 0.5j
    psi_sw = psi_av = 0.4 + 0.1j
    ripple = []
    for _ in range(periods):
        for k in range(points):
            lo, hi = grid[k], grid[k] + T / points
            cuts = np.clip(edges, lo, hi)
            i_sw, psi_sw = integrate_segments(COEF, M.n_p, i_sw, psi_sw, 0.0, np.diff(cuts), v)
            i_av, psi_av = integrate_segments(COEF, M.n_p, i_av, psi_av, 0.0, [hi - lo],
                                              [u_mean])
            ripple.append(i_sw - i_av)
    r = np.array(ripple[-points * 20:])                      # the last 20 periods
    spectrum = np.fft.fft(r - r.mean()) / len(r)
    w_c = 2 * math.pi / T
    for n in (1, 2, 3, 5):
        U_n = sum(x * (np.exp(-1j * n * w_c * b) - np.exp(-1j * n * w_c * a))
                  for a, b, x in zip(edges[:-1], edges[1:], v)) / (-1j * n * w_c * T)
        R_n = U_n / (1j * n * w_c * M.sigma_L_s)
        got = spectrum[20 * n]                   # bin 20 n: harmonic n of 20 periods
        assert abs(R_n) > 1e-4
        assert abs(abs(got) / abs(R_n) - 1) < 0.01, n


@pytest.mark.parametrize('falling', [True, False])
def test_the_kernels_half_period_is_the_reference_integration(falling):
    # switched_half (the plant's path: eigenvalues once a half period) against the segments
    # integrated one by one with motor.electrical_step, dead time and drop included
    d, T_half, t_d, drop = duty_ratios(90 * cmath.exp(2.2j), V_DC), 0.5 / 12000, 2e-6, 1.5
    i0, psi0, w = 2.0 - 1.5j, 0.5 + 0.2j, 120.0
    i_abc = np.array(inverse_clarke(i0))
    t, s = half_period(d, T_half, falling, t_d, i_abc)
    v = segment_voltages(s, V_DC, drop, i_abc)
    want = integrate_segments(COEF, M.n_p, i0, psi0, w, t, v)
    i1, psi1, vs = switched_half(COEF.a, COEF.b0, COEF.b1, COEF.c, COEF.d0, COEF.g, M.n_p, i0,
                                 psi0, w, T_half, falling, *d, t_d, V_DC, drop, *i_abc)
    assert abs(i1 - want[0]) < 1e-12 and abs(psi1 - want[1]) < 1e-12
    assert abs(vs - np.dot(t, v)) < 1e-12


@pytest.mark.skipif(sys.version_info < (3, 12), reason='motulator needs Python >= 3.12')
def test_the_ripple_agrees_with_motulator():
    """imdrive-pwm-check's comparison: one carrier period at a steady operating point."""
    pytest.importorskip('motulator')
    from imdrive_sensorless.cli._crosscheck import motulator_parts
    from imdrive_sensorless.cli.pwm_check import compare, DEFAULT_BOUND
    r = compare(motulator_parts())
    assert max(r['relative_difference'].values()) < 1e-6 < DEFAULT_BOUND
    assert r['imdrive']['phase_a_peak_to_peak_a'] > 0.05
