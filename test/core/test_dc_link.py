"""
The DC link against the analytic LC and solve_ivp; the bridge's mean, the chopper, the sensor.

And the drive's modulation, limit and compensation on the measured bus.
"""

import dataclasses
import math

from imdrive_sensorless.core.control.controller import ControllerConfig, PICascade
from imdrive_sensorless.core.drive.dc_link import bridge_voltage, dc_link_step, DCLinkConfig
from imdrive_sensorless.core.drive.inverter import InverterConfig
from imdrive_sensorless.core.drive.plant import DrivePlant, PlantConfig
from imdrive_sensorless.core.drive.sensors import bus_noise_generator, fill_noise
from imdrive_sensorless.core.protocol.estimator_side import VoltageInput
import numpy as np
import pytest
from scipy.integrate import solve_ivp

T_S = 1.0 / 12000.0
C, L = 235e-6, 2e-3
U_G = 230.0
U_PK = math.sqrt(2.0 / 3.0) * U_G            # the grid's phase peak
W_G = 2.0 * math.pi * 50.0


def _run(n, u0, i0, source, i_dc, R, chopper=1e9, R_ch=100.0, L=L):
    """Step the link ``n`` periods; ``source(t)`` is the bridge's output at ``t``."""
    u, i = u0, i0
    out = [(u, i)]
    for k in range(n):
        u, i = dc_link_step(u, i, source((k + 0.5) * T_S), i_dc, T_S, C, L, R, chopper, R_ch)
        out.append((u, i))
    return np.array(out)


def _ivp(n, u0, i0, source, i_dc, R):
    """Integrate the same link by solve_ivp with the diode's clamp (independently)."""
    def rhs(t, x):
        i, u = x
        di = (source(t) - u - R * i) / L
        if i <= 0.0 and di < 0.0:
            di = 0.0
        return [di, (max(i, 0.0) - i_dc) / C]
    t = np.arange(n + 1) * T_S
    sol = solve_ivp(rhs, (0.0, t[-1]), [i0, u0], t_eval=t, rtol=1e-10, atol=1e-10,
                    max_step=T_S / 20)
    return np.column_stack([sol.y[1], np.maximum(sol.y[0], 0.0)])


def test_an_undamped_link_answers_a_load_step_as_the_analytic_lc():
    # ideal source V, i_L = 0, then the inverter draws I: u = V - I Z sin(w0 t), i_L = I (1 -
    # cos(w0 t)) (never negative: the bridge stays on)
    V, i_load = 325.0, 3.0
    Z, w0 = math.sqrt(L / C), 1.0 / math.sqrt(L * C)
    x = _run(600, V, 0.0, lambda t: V, i_load, 0.0)
    t = np.arange(601) * T_S
    assert np.max(np.abs(x[:, 0] - (V - i_load * Z * np.sin(w0 * t)))) < 1e-9
    assert np.max(np.abs(x[:, 1] - i_load * (1.0 - np.cos(w0 * t)))) < 1e-9


@pytest.mark.parametrize('i_dc', [0.5, 3.0, 8.0, -1.0], ids=['light', 'load', 'heavy', 'regen'])
def test_the_bridge_and_choke_agree_with_solve_ivp(i_dc):
    # 60 ms from the bridge's peak: conduction pulses (the choke current falls to zero inside
    # a period and the bridge blocks; the load discharges the bus to the source inside one and
    # it conducts again), regeneration charging the capacitor. The step takes the bridge's
    # output at mid-period, which misses its curvature and its commutation kinks (T_s^2 u_s''
    # a period): measured 0.011-0.033 V and 0.008-0.017 A over the four loads
    def src(t):
        return bridge_voltage(W_G * t, U_PK)
    n = 720
    ours = _run(n, math.sqrt(2.0) * U_G, 0.0, src, i_dc, 0.5)
    ref = _ivp(n, math.sqrt(2.0) * U_G, 0.0, src, i_dc, 0.5)
    assert np.max(np.abs(ours[:, 0] - ref[:, 0])) < 0.05           # V, of 300
    assert np.max(np.abs(ours[:, 1] - ref[:, 1])) < 0.03           # A
    if i_dc > 0.0:
        assert np.any(ours[:, 1] == 0.0) and np.any(ours[:, 1] > 0.0)   # blocks and conducts


def test_the_bridge_in_continuous_conduction_gives_its_mean_voltage():
    # periodic steady state, the choke never empty (a 10 mH choke at 8 A: the 2 mH one runs
    # discontinuous below ~12 A): the choke's mean voltage and the capacitor's mean current are
    # zero, so mean(u_dc) = 3 sqrt(2) U_g / pi - R i_dc and mean(i_L) = i_dc, over whole ripple
    # periods (1/300 s = 40 samples)
    R, i_dc = 0.5, 8.0
    x = _run(12000, 3.0 * math.sqrt(2.0) * U_G / math.pi, i_dc,
             lambda t: bridge_voltage(W_G * t, U_PK), i_dc, R, L=10e-3)
    tail = x[-2400:]                                    # the last 0.2 s (60 ripple periods)
    assert tail[:, 1].min() > 0.0
    assert tail[:, 0].mean() == pytest.approx(3.0 * math.sqrt(2.0) * U_G / math.pi - R * i_dc,
                                              abs=0.02)
    assert tail[:, 1].mean() == pytest.approx(i_dc, abs=2e-3)


def test_the_chopper_discharges_into_its_resistor_down_to_its_threshold():
    R_ch, on = 100.0, 390.0
    x = _run(2400, 400.0, 0.0, lambda t: bridge_voltage(W_G * t, U_PK), 0.0, 0.5, on, R_ch)
    t = np.arange(2401) * T_S
    above = x[:, 0] > on
    k = int(np.argmin(above))                            # the first period that starts below
    assert np.allclose(x[:k + 1, 0], 400.0 * np.exp(-t[:k + 1] / (R_ch * C)), rtol=1e-12)
    assert np.all(x[k:, 0] == x[k, 0])                  # then held: the bridge blocked, no load
    assert on - 400.0 * (1.0 - T_S / (R_ch * C)) < x[k, 0] <= on


def test_a_link_that_would_ring_over_damped_or_chop_at_rest_is_refused():
    with pytest.raises(ValueError, match='resistance_ohm must be in'):
        DCLinkConfig(resistance_ohm=10.0)
    with pytest.raises(ValueError, match='supply must be one of'):
        DCLinkConfig(supply='battery')
    with pytest.raises(ValueError, match='chopper_on_v=300.0 V must be above'):
        PlantConfig(dc_link=DCLinkConfig(chopper_on_v=300.0))


def test_the_bus_sensor_has_its_own_stream_and_its_noise():
    # the current sensors' draws are the same with and without the bus sensor's column
    a, b = np.zeros((64, 3)), np.zeros((64, 3))
    fill_noise(a, np.random.default_rng(3), None)
    r = np.random.default_rng(3)
    fill_noise(b, r, bus_noise_generator(r, True))
    assert np.array_equal(a[:, :2], b[:, :2]) and np.all(a[:, 2] == 0.0) and np.std(b[:, 2]) > 0
    # the measured bus is the true one plus the configured noise
    p = DrivePlant(PlantConfig(dc_link=DCLinkConfig(noise_std_v=0.8)), np.random.default_rng(1))
    d = np.array([(s.u_dc_meas - s.u_dc) for s in (p.step(0j) for _ in range(20000))])
    assert np.std(d) == pytest.approx(0.8, rel=0.03) and abs(np.mean(d)) < 0.03


def test_the_modulator_scales_the_command_by_the_bus_it_measures():
    # an average inverter without dead time on a link: the applied voltage is the command
    # limited to measured / sqrt(3), times true / measured (duties set on the measured bus)
    p = DrivePlant(PlantConfig(dc_link=DCLinkConfig(noise_std_v=2.0)), np.random.default_rng(0))
    for k in range(200):
        u_cmd = 250.0 * complex(math.cos(0.01 * k), math.sin(0.01 * k)) * (k % 3) / 2.0
        v_m, v = p.sample.u_dc_meas, p.sample.u_dc
        s = p.step(u_cmd)
        limited = u_cmd * min(1.0, v_m / math.sqrt(3.0) / max(abs(u_cmd), 1e-12))
        assert s.u_applied == pytest.approx(limited * v / v_m, abs=1e-9)


def test_the_cascade_limits_its_command_to_the_measured_bus():
    cfg = ControllerConfig(field_weakening=True)
    ctrl = PICascade(cfg)
    for u_dc in (250.0, 325.0, 380.0):
        ctrl.set_bus(u_dc)
        u = ctrl.output(150.0, 0.0, 0.5 + 0j, -500.0 - 500j)     # far off: saturated
        assert abs(u) == pytest.approx(u_dc / math.sqrt(3.0), rel=1e-12)
        ctrl.reconfigure(cfg)                                  # the bus stays
        assert abs(ctrl.output(150.0, 0.0, 0.5 + 0j, -500.0 - 500j)) == pytest.approx(
            u_dc / math.sqrt(3.0), rel=1e-12)


def test_the_compensation_scales_its_dead_time_part_with_the_measured_bus():
    inv = InverterConfig(dead_time_s=2e-6, device_drop_v=1.5)
    v = VoltageInput.design('command', inv)
    assert v.error_at(None) == inv.error_voltage
    assert v.error_at(300.0) == pytest.approx(
        dataclasses.replace(inv, V_dc=300.0).error_voltage, rel=1e-12)
    assert v.error_at(float('nan')) == inv.error_voltage


def test_an_absurd_bus_reading_is_held_to_a_bound():
    ctrl = PICascade(ControllerConfig())
    for u_dc, u_max in ((-1e300, 0.0), (1e300, 2.0 * 325.0 / math.sqrt(3.0))):
        ctrl.set_bus(u_dc)
        assert abs(ctrl.output(150.0, 0.0, 0.5 + 0j, -500.0 - 500j)) == pytest.approx(u_max,
                                                                                      abs=1e-9)
    v = VoltageInput.design('command', InverterConfig(dead_time_s=2e-6, device_drop_v=1.5))
    assert v.error_at(-1e300) == pytest.approx(1.5, rel=1e-12)            # the drop alone
    assert v.error_at(1e300) == pytest.approx(2 * 325.0 * 2e-6 * 12000 + 1.5, rel=1e-12)


def test_an_ideal_rectifier_settles_at_its_source_less_the_choke_drop():
    # the plant on an ideal rectifier (no ripple) under a constant DC load: a fixed command
    # into a machine at standstill (an RL load: a steady current, a steady DC current), the bus
    # settles at V_dc - R i_dc, the choke carries i_dc, and the measured bus is that plus noise
    cfg = PlantConfig(dc_link=DCLinkConfig(supply='ideal_rectifier', noise_std_v=0.0))
    p = DrivePlant(cfg, np.random.default_rng(0))
    assert p.sample.u_dc == 325.0 and p.sample.u_dc_meas == 325.0
    for _ in range(24000):                                   # 2 s: the LC and the RL settle
        s = p.step(40.0 + 0j)
    assert s.w_mech == pytest.approx(0.0, abs=1e-9)          # a DC stator field: no torque
    assert s.i_dc > 0.5
    assert s.i_choke == pytest.approx(s.i_dc, rel=1e-6)
    assert s.u_dc == pytest.approx(325.0 - 0.5 * s.i_dc, rel=1e-9)
    assert s.u_dc_meas == s.u_dc
