"""The composed plant: determinism, trip, config errors; batched plants equal single plants."""

import math

from imdrive_sensorless.core.drive.batch_plant import BatchPlant
from imdrive_sensorless.core.drive.inverter import InverterConfig
from imdrive_sensorless.core.drive.load import LoadProfile
from imdrive_sensorless.core.drive.motor import MotorState, Saturation, ThermalDrift
from imdrive_sensorless.core.drive.plant import DrivePlant, PlantConfig, rated_voltage_vector
from imdrive_sensorless.core.drive.plant_step import GATES_OFF
from imdrive_sensorless.core.drive.sensors import CurrentSensorConfig
from imdrive_sensorless.core.params import detune, SUBSTITUTE_750W
import numpy as np
import pytest


FIELDS = ('i_a_meas', 'i_b_meas', 'encoder_speed', 'encoder_angle', 'w_mech', 'theta_mech',
          'T_e', 'T_L')


def _vf(k, T_s=1 / 12000):
    frac = min(1.0, k / 1200)
    return rated_voltage_vector(50 * frac, k * T_s, 250 * frac + 10)


def _run(plant, n):
    out = []
    for k in range(n):
        s = plant.step(_vf(k))
        out.append([getattr(s, f) for f in FIELDS] + [s.i_s.real, s.psi_r.imag])
    return np.array(out, dtype=float)


def test_same_seed_same_run_other_seed_other_noise():
    cfg = PlantConfig(sensors=CurrentSensorConfig(noise_std_a=0.05))
    a = _run(DrivePlant(cfg, np.random.default_rng(5)), 600)
    b = _run(DrivePlant(cfg, np.random.default_rng(5)), 600)
    c = _run(DrivePlant(cfg, np.random.default_rng(6)), 600)
    assert np.array_equal(a, b)
    assert not np.array_equal(a[:, 0], c[:, 0])
    assert np.array_equal(a[:, 4], c[:, 4])              # the truth does not depend on noise


def _batch_configs():
    return [
        PlantConfig(),
        PlantConfig(motor=detune(SUBSTITUTE_750W, R_s=0.3, L_m=-0.2),
                    load=LoadProfile(steps=((0.03, 3.0),), mode='brake'),
                    sensors=CurrentSensorConfig(noise_std_a=0.02, offset_a=(0.05, 0.0),
                                                gain_error=(0.01, -0.01))),
        PlantConfig(inverter=InverterConfig(dead_time_s=2e-6, device_drop_v=1.0,
                                            delay_samples=1),
                    load=LoadProfile(steps=((0.02, -2.0), (0.06, 1.0)), viscous_n_m_s=0.01),
                    sensors=CurrentSensorConfig(noise_std_a=0.05, adc_bits=0)),
        PlantConfig(inverter=InverterConfig(trip_current_a=3.0)),
        PlantConfig(saturation=Saturation(psi_ref_wb=0.9),
                    thermal=ThermalDrift(R_s_scale_final=1.3, R_r_scale_final=1.2,
                                         ramp_time_s=0.05)),
    ]


def test_batched_plants_equal_single_plants():
    cfgs = _batch_configs()
    n = 1500
    singles = [_run(DrivePlant(c, np.random.default_rng(i)), n) for i, c in enumerate(cfgs)]
    bp = BatchPlant(cfgs, [np.random.default_rng(i) for i in range(len(cfgs))])
    rows = []
    for k in range(n):
        s = bp.step(np.full(len(cfgs), _vf(k)))
        rows.append(np.stack([getattr(s, f) for f in FIELDS] + [s.i_s.real, s.psi_r.imag], 1))
    batch = np.array(rows)
    for i, single in enumerate(singles):
        scale = np.maximum(np.max(np.abs(single), axis=0), 1.0)
        assert np.all(np.abs(batch[:, i, :] - single) <= 1e-11 * scale), i
    assert bp.sample.tripped[3] and not bp.sample.tripped[0]


def test_batch_rejects_mixed_settings():
    with pytest.raises(ValueError, match='T_s'):
        BatchPlant([PlantConfig(), PlantConfig(T_s=1e-4)], [np.random.default_rng()] * 2)
    bp = BatchPlant([PlantConfig()], [np.random.default_rng()])
    with pytest.raises(ValueError, match='voltage vectors'):
        bp.step(np.zeros(3, complex))


def test_over_current_trip_turns_the_drive_off():
    cfg = PlantConfig(inverter=InverterConfig(trip_current_a=5.0))
    plant = DrivePlant(cfg, np.random.default_rng(0))
    for k in range(400):
        s = plant.step(150 + 0j)                          # DC into a stator: current rises
    assert s.tripped and s.u_applied == 0
    assert abs(s.i_s) < 5.0                               # decays once the inverter is off
    plant.reset()
    assert not plant.step(10 + 0j).tripped


@pytest.mark.parametrize('T_load', [0.0, 2.0])
def test_with_the_gates_off_the_stator_is_open_and_the_machine_coasts(T_load):
    """
    GATES_OFF (and a latched trip) open the stator: the analytic coast.

    No current, no torque; the rotor flux decays with T_r while it turns with the rotor, the
    speed follows friction and load alone.

    Analytic: ``w(t) = (w0 + T/f_v) exp(-f_v t / J) - T/f_v``, ``|psi(t)| = |psi0|
    exp(-t/T_r)``, the flux angle advances by ``n_p`` times the integral of ``w``.
    """
    m = SUBSTITUTE_750W
    cfg = PlantConfig(load=LoadProfile(steps=((0.0, T_load),)))
    plant = DrivePlant(cfg, np.random.default_rng(0))
    w0, psi0 = 100.0, 0.5 * np.exp(0.3j)
    plant.reset(MotorState(i_s=2.0 + 1.0j, psi_r=psi0, w_mech=w0))
    n = 1200                                                   # 0.1 s
    for _ in range(n):
        s = plant.step(GATES_OFF)
        assert s.i_s == 0 and s.T_e == 0 and s.u_applied == 0 and not s.tripped
    t = n * cfg.T_s
    a, tl = m.f_v / m.J, T_load / m.f_v
    w = (w0 + tl) * math.exp(-a * t) - tl
    turned = m.n_p * ((w0 + tl) * (1 - math.exp(-a * t)) / a - tl * t)
    assert s.w_mech == pytest.approx(w, abs=1e-6)
    assert abs(s.psi_r) == pytest.approx(abs(psi0) * math.exp(-t / m.T_r), rel=1e-9)
    assert np.angle(s.psi_r / psi0) == pytest.approx(np.angle(np.exp(1j * turned)), abs=1e-6)
    s = plant.step(10 + 0j)                                   # gates on: the model goes on
    assert s.i_s != 0 and s.u_applied == 10


def test_load_and_delay_reach_the_motor():
    cfg = PlantConfig(load=LoadProfile(steps=((0.0, 2.0),)),
                      inverter=InverterConfig(delay_samples=1))
    plant = DrivePlant(cfg, np.random.default_rng(0))
    s = plant.step(50 + 0j)
    assert s.u_applied == 0 and s.T_L == 2.0
    s = plant.step(60 + 0j)
    assert s.u_applied == 50
    assert plant.sample.w_mech < 0                        # a held rotor pushed back by the load


def test_config_from_mapping_names_bad_keys():
    cfg = PlantConfig.from_mapping({'inverter': {'V_dc': 300.0},
                                    'sensors': {'offset_a': [0.1, 0.0]},
                                    'load': {'steps': [[2.0, 5.0]]}})
    assert cfg.inverter.V_dc == 300.0 and cfg.sensors.offset_a == (0.1, 0.0)
    with pytest.raises(ValueError, match='plant.inverter: unknown key'):
        PlantConfig.from_mapping({'inverter': {'Vdc': 300.0}})
    with pytest.raises(ValueError, match='plant.sensors:.*noise_std_a'):
        PlantConfig.from_mapping({'sensors': {'noise_std_a': -1}})
    with pytest.raises(ValueError, match='unknown key'):
        PlantConfig.from_mapping({'motr': {}})
    with pytest.raises(ValueError, match='T_s'):
        PlantConfig(T_s=0.5)
    assert math.isclose(PlantConfig().T_s, 1 / 12000)


def test_a_scenario_warms_the_plant_and_names_a_bad_drift():
    from imdrive_sensorless.config import load_scenario
    from imdrive_sensorless.core.sim.scenario import Scenario
    sc = load_scenario('thermal-low-speed')
    cfg = sc.plant_config()
    assert cfg.thermal.scales(30.0) == pytest.approx((1.3125, 1.3125))
    # the shipped drift: the design's R_s and R_r -20 % at the start, +30 % at 60 s
    for t, want in ((0.0, 0.8), (60.0, 1.3), (62.0, 1.3)):
        r_s, r_r = (cfg.motor.R_s * cfg.thermal.scales(t)[0],
                    cfg.motor.R_r * cfg.thermal.scales(t)[1])
        assert r_s == pytest.approx(want * SUBSTITUTE_750W.R_s)
        assert r_r == pytest.approx(want * SUBSTITUTE_750W.R_r)
    data = {'name': 'x', 'duration_s': 1.0, 'speed_reference': [[0.0, 0.0]],
            'plant': {'thermal': {'R_s_scale_final': -1.0}}}
    with pytest.raises(ValueError, match=r"scenario 'x'.plant.thermal: .*R_s_scale_final"):
        Scenario.from_mapping(data)
