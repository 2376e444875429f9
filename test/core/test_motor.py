"""Induction-motor model against analytic results: circuit, power balance, solve_ivp."""

import cmath
import dataclasses
import math

from imdrive_sensorless.core.drive.load import LoadProfile
from imdrive_sensorless.core.drive.motor import (continuous_rhs, electrical_matrix,
                                                 ElectricalCoefficients, InductionMotor,
                                                 MotorState, Saturation, ThermalDrift)
from imdrive_sensorless.core.drive.steady_state import slip_speed_error, steady_state
from imdrive_sensorless.core.params import SUBSTITUTE_750W
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq


P = SUBSTITUTE_750W
TS = 1.0 / 12000.0
V_N = 230.0 * math.sqrt(2.0 / 3.0)          # rated phase peak (V)
W_S = 2.0 * math.pi * 50.0


def _supply(k: int, V: float = V_N, w: float = W_S) -> complex:
    return V * cmath.exp(1j * w * k * TS)


def _settle_steps(w_mech: float) -> int:
    coef = ElectricalCoefficients.from_params(P.R_s, P.L_s, P.L_r, P.L_m, P.R_r)
    slowest = min(-np.linalg.eigvals(electrical_matrix(coef, P.n_p * w_mech)).real)
    return int(30.0 / slowest / TS)          # e^-30: transient gone to round-off


@pytest.mark.parametrize('slip', [0.005, 0.02, 0.042, 0.1, 0.3, 1.0])
def test_steady_torque_matches_equivalent_circuit(slip):
    w_mech = (1.0 - slip) * W_S / P.n_p
    m = InductionMotor(P, TS)
    n = _settle_steps(w_mech)
    for k in range(n):
        m.step(_supply(k), w_mech_fixed=w_mech)
    torques = []
    for k in range(n, n + 240):               # one supply period
        m.step(_supply(k), w_mech_fixed=w_mech)
        torques.append(m.T_e)
    ss = steady_state(P, V_N, W_S, slip)
    assert np.mean(torques) == pytest.approx(ss.torque, rel=5e-3)
    assert np.ptp(torques) < 1e-6 * max(abs(ss.torque), 1.0)   # balanced supply: no ripple
    # and the phasors themselves
    assert abs(m.state.i_s) == pytest.approx(abs(ss.I_s), rel=5e-3)
    assert abs(m.state.psi_r) == pytest.approx(abs(ss.psi_r), rel=5e-3)


def test_locked_rotor_current():
    m = InductionMotor(P, TS)
    n = _settle_steps(0.0)
    for k in range(n):
        m.step(_supply(k), w_mech_fixed=0.0)
    ss = steady_state(P, V_N, W_S, 1.0)
    assert abs(m.state.i_s) == pytest.approx(abs(ss.I_s), rel=1e-3)
    assert abs(ss.I_s) / math.sqrt(2) > 5 * 2.84          # several times rated current


def test_free_acceleration_reaches_no_load_speed():
    m = InductionMotor(P, TS)
    speeds = []
    for k in range(int(2.0 / TS)):
        m.step(_supply(k))
        speeds.append(m.state.w_mech)
    speeds = np.array(speeds)
    # no-load operating point: circuit torque equals viscous friction
    slip = brentq(lambda s: steady_state(P, V_N, W_S, s).torque
                  - P.f_v * (1 - s) * W_S / P.n_p, 1e-9, 0.2)
    w_nl = (1 - slip) * W_S / P.n_p
    assert speeds[-1] == pytest.approx(w_nl, abs=1e-3)
    assert np.ptp(speeds[-1200:]) < 1e-3
    t90 = np.argmax(speeds > 0.9 * w_nl) * TS
    assert 0.05 < t90 < 1.0                              # a DOL start takes a fraction of a second


def _vf_voltage(k: int) -> complex:
    t = k * TS
    f = 50.0 * min(t / 0.5, 1.0)                 # V/f ramp to 50 Hz in 0.5 s, phase continuous
    V = 20.0 + 240.0 * f / 50.0
    phase = 2 * math.pi * (50.0 * t * t if t < 0.5 else 12.5 + 50.0 * (t - 0.5))
    return V * cmath.exp(1j * phase)


@pytest.mark.slow
def test_discretisation_matches_solve_ivp_over_one_second():
    def reference_load(w):                     # the brake below, written out
        return 2.0 * math.tanh(w / 5.0)
    load = LoadProfile(steps=((0.0, 2.0),), mode='brake', brake_smooth_rad_s=5.0)
    m = InductionMotor(P, TS)
    x = np.zeros(5)
    err = np.zeros(5)
    peak = np.zeros(5)
    for k in range(int(1.0 / TS)):
        u = _vf_voltage(k)
        ua = np.array([u.real, u.imag])
        sol = solve_ivp(lambda _t, y: continuous_rhs(P, y, ua, reference_load(y[4])), (0.0, TS),
                        x, method='DOP853', rtol=1e-12, atol=1e-13)
        x = sol.y[:, -1]
        s = m.step(u, load)
        got = np.array([s.i_s.real, s.i_s.imag, s.psi_r.real, s.psi_r.imag, s.w_mech])
        err = np.maximum(err, np.abs(got - x))
        peak = np.maximum(peak, np.abs(x))
    assert peak[4] > 100.0                     # the run really varies the speed
    rel = err / peak
    assert np.all(rel < 1e-6), rel


def test_power_balance_over_a_transient():
    m = InductionMotor(P, TS)
    p = P

    def stored(st):
        i_r = (st.psi_r - p.L_m * st.i_s) / p.L_r
        mag = 0.75 * (p.L_s * abs(st.i_s) ** 2 + 2 * p.L_m * (st.i_s * i_r.conjugate()).real
                      + p.L_r * abs(i_r) ** 2)
        return mag, i_r

    e_in = e_cu = e_mech = 0.0
    w0, _ = stored(m.state)
    st = m.state
    prev_i, prev_ir, prev_pm = st.i_s, 0j, 0.0
    for k in range(int(0.6 / TS)):
        u = _vf_voltage(k)
        st = m.step(u, 3.0 if k * TS > 0.4 else 0.0)
        _, i_r = stored(st)
        pm = m.T_e * st.w_mech
        e_in += 1.5 * (u * (0.5 * (prev_i + st.i_s)).conjugate()).real * TS
        e_cu += 1.5 * TS * 0.5 * (p.R_s * (abs(prev_i) ** 2 + abs(st.i_s) ** 2)
                                  + p.R_r * (abs(prev_ir) ** 2 + abs(i_r) ** 2))
        e_mech += 0.5 * (prev_pm + pm) * TS
        prev_i, prev_ir, prev_pm = st.i_s, i_r, pm
    w1, _ = stored(st)
    balance = e_cu + e_mech + (w1 - w0)
    assert e_in > 10.0                              # joules: a real transient
    assert abs(balance - e_in) < 1e-3 * e_in, (e_in, balance)


def test_continuous_rhs_is_consistent_with_the_step_at_fixed_speed():
    # dynamometer mode is the exact zero-order-hold solution: compare with solve_ivp tightly
    m = InductionMotor(P, TS)
    u = 100 * cmath.exp(0.3j)
    for _ in range(600):
        m.step(u, w_mech_fixed=50.0)
    sol = solve_ivp(lambda _t, y: continuous_rhs(P, y, np.array([u.real, u.imag]), 0.0, 50.0),
                    (0, 600 * TS), np.zeros(5), method='DOP853', rtol=1e-12, atol=1e-14)
    got = m.state.as_array()[:4]
    assert np.allclose(got, sol.y[:4, -1], rtol=0, atol=1e-9)


def _no_load_state(motor: InductionMotor, V: float) -> MotorState:
    w_mech = W_S / P.n_p
    for k in range(int(1.5 / TS)):
        motor.step(_supply(k, V), w_mech_fixed=w_mech)
    return motor.state


def test_saturation_lowers_mutual_inductance_as_specified():
    # voltage-fed at no load the flux is set by the voltage; saturation shows as a larger
    # magnetising current, which the circuit with L_m(psi) (fixed point) predicts
    sat = Saturation(psi_ref_wb=0.9, exponent=6.0)
    st_sat = _no_load_state(InductionMotor(P, TS, saturation=sat), V_N)
    st_lin = _no_load_state(InductionMotor(P, TS), V_N)
    L_m = P.L_m
    for _ in range(200):
        q = P.replace(L_m=L_m, L_s=P.L_sigma_s + L_m, L_r=P.L_sigma_r + L_m)
        ss = steady_state(q, V_N, W_S, 0.0)
        L_m = sat.L_m(P.L_m, abs(ss.psi_r))
    assert abs(st_sat.i_s) == pytest.approx(abs(ss.I_s), rel=2e-3)
    assert abs(st_sat.psi_r) == pytest.approx(abs(ss.psi_r), rel=2e-3)
    # (sampled currents of a staircase voltage carry a ripple of ~1e-3 of the fundamental)
    assert abs(st_lin.i_s) == pytest.approx(abs(steady_state(P, V_N, W_S, 0.0).I_s), rel=1e-3)
    assert abs(st_sat.i_s) > 1.05 * abs(st_lin.i_s)          # the effect is really there


def test_thermal_drift_scales_resistances():
    drift = ThermalDrift(R_s_scale_final=1.4, R_r_scale_final=1.3, ramp_time_s=0.2)
    assert drift.scales(0.1) == pytest.approx((1.2, 1.15))
    m = InductionMotor(P, TS, thermal=drift)
    n = int(0.2 / TS) + _settle_steps(0.0)
    for k in range(n):
        m.step(_supply(k), t_s=k * TS, w_mech_fixed=0.0)
    hot = P.replace(R_s=1.4 * P.R_s, R_r=1.3 * P.R_r)
    assert abs(m.state.i_s) == pytest.approx(abs(steady_state(hot, V_N, W_S, 1.0).I_s), rel=1e-3)
    assert abs(steady_state(hot, V_N, W_S, 1.0).I_s) < \
        0.97 * abs(steady_state(P, V_N, W_S, 1.0).I_s)


def test_reset_and_bad_settings():
    m = InductionMotor(P, TS)
    m.step(100 + 0j)
    m.reset(MotorState(w_mech=10.0))
    assert m.state.w_mech == 10.0 and m.state.i_s == 0
    with pytest.raises(ValueError, match='T_s'):
        InductionMotor(P, 0.0)
    with pytest.raises(ValueError, match='iterations'):
        InductionMotor(P, TS, iterations=5)
    with pytest.raises(ValueError, match='psi_ref_wb'):
        Saturation(psi_ref_wb=-1.0)
    with pytest.raises(ValueError, match='ramp_time_s'):
        ThermalDrift(ramp_time_s=0.0)


@pytest.mark.parametrize('dev', [-0.3, 0.3])
def test_a_design_r_r_cannot_tell_the_machine_from_one_at_another_speed(dev):
    # the slip bound (steady_state's docstring): the design model at the slip scaled by
    # R_r^ / R_r draws the same stator current from the same voltage, at another speed
    true = dataclasses.replace(P, R_r=P.R_r * (1.0 + dev))
    slip = 0.04
    ss = steady_state(true, V_N, W_S, slip)
    seen = steady_state(P, V_N, W_S, slip * P.R_r / true.R_r)
    assert abs(seen.I_s - ss.I_s) < 1e-12 * abs(ss.I_s)
    bound = slip_speed_error(P.R_r, true.R_r, P.n_p, ss.torque, abs(ss.psi_r))
    assert bound == pytest.approx(seen.w_mech - ss.w_mech, rel=1e-9)
    assert (bound > 0) == (dev > 0) and abs(bound) > 1.0        # rad/s at this load
    assert slip_speed_error(P.R_r, P.R_r, P.n_p, ss.torque, abs(ss.psi_r)) == 0.0
