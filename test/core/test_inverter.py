"""Inverter average model: linear limit, dead time, delay, trip; the Clarke transform."""

import cmath
import math

from imdrive_sensorless.core.drive.inverter import (clarke, compensated_voltage, inverse_clarke,
                                                    Inverter, InverterConfig)
import pytest


def test_clarke_is_amplitude_invariant():
    for theta in (0.0, 0.7, 2.5, -1.9):
        a, b, c = (math.cos(theta - k * 2 * math.pi / 3) for k in range(3))
        assert clarke(3 * a, 3 * b, 3 * c) == pytest.approx(3 * cmath.exp(1j * theta))
        assert inverse_clarke(3 * cmath.exp(1j * theta)) == pytest.approx((3 * a, 3 * b, 3 * c))


def test_voltage_limited_to_the_inscribed_circle():
    inv = Inverter(InverterConfig(V_dc=300.0))
    u = inv.apply(400 * cmath.exp(0.4j), 0j)
    assert abs(u) == pytest.approx(300 / math.sqrt(3))
    assert cmath.phase(u) == pytest.approx(0.4)
    assert inv.apply(100 + 0j, 0j) == 100


def test_dead_time_error_opposes_the_phase_currents():
    cfg = InverterConfig(V_dc=300.0, dead_time_s=2e-6, switching_frequency_hz=10000.0,
                         device_drop_v=1.0)
    e = 300 * 2e-6 * 1e4 + 1.0
    assert cfg.error_voltage == pytest.approx(e)
    inv = Inverter(cfg)
    # i_a > 0, i_b, i_c < 0 (beyond the band): error = -e * clarke(1, -1, -1) = -(4/3) e
    assert inv.apply(50 + 0j, 5 + 0j) == pytest.approx(50 - 4 / 3 * e)
    # inside the band the error shrinks linearly (no chattering)
    small = inv.apply(50 + 0j, 0.01 + 0j)
    assert 50 - 4 / 3 * e < small.real < 50
    assert Inverter(InverterConfig()).apply(50 + 0j, 5 + 0j) == 50


def test_the_compensation_recovers_what_the_inverter_applied():
    cfg = InverterConfig(dead_time_s=2e-6, device_drop_v=1.5)
    e, band = cfg.error_voltage, cfg.current_band_a
    for u, i in ((3.0 + 1.0j, 2.0 - 0.5j), (-20.0j, -1.0 + 3.0j), (5.0, 0.01 + 0.02j)):
        applied = Inverter(cfg).apply(u, i)
        assert applied != u                                   # the error is there to undo
        assert compensated_voltage(u, i, e, band) == pytest.approx(applied, abs=1e-12)
        # designed 20 % low it leaves a fifth of the error
        off = compensated_voltage(u, i, 0.8 * e, band) - applied
        assert abs(off) == pytest.approx(0.2 * abs(u - applied), rel=1e-9)
    assert compensated_voltage(0j, 2.0 + 1.0j, e, band) == 0j      # the gates off
    assert compensated_voltage(3.0 + 1.0j, 2.0, 0.0, band) == 3.0 + 1.0j   # ideal: the command
    nan = complex(math.nan, 1.0)
    assert math.isnan(compensated_voltage(nan, 2.0, e, band).real)  # rejected downstream


def test_one_sample_delay():
    inv = Inverter(InverterConfig(delay_samples=1))
    assert inv.apply(10 + 0j, 0j) == 0
    assert inv.apply(20 + 0j, 0j) == 10
    assert inv.apply(30 + 0j, 0j) == 20


def test_trip_latches_and_turns_the_inverter_off():
    inv = Inverter(InverterConfig(trip_current_a=10.0))
    assert not inv.check_trip(9.9 + 0j)
    assert inv.check_trip(8 + 7j)
    assert inv.apply(100 + 0j, 0j) == 0
    assert inv.check_trip(0j) and inv.trip_count == 1
    inv.reset()
    assert inv.apply(100 + 0j, 0j) == 100


def test_nan_command_gives_zero_voltage():
    inv = Inverter(InverterConfig())
    assert inv.apply(complex(float('nan'), 0.0), 0j) == 0


@pytest.mark.parametrize('kwargs,field', [
    ({'V_dc': 0.0}, 'V_dc'), ({'dead_time_s': -1e-6}, 'dead_time_s'),
    ({'delay_samples': 2}, 'delay_samples'), ({'trip_current_a': float('nan')}, 'trip_current_a'),
    ({'dead_time_s': 1e-4}, 'dead_time_s')])
def test_bad_config_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        InverterConfig(**kwargs)
