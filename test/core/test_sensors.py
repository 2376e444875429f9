"""Current sensors (noise, offset, gain, ADC) and encoder (counts, PLL speed vs resolution)."""

import math

from imdrive_sensorless.core.drive.sensors import (CurrentSensorConfig, CurrentSensors, Encoder,
                                                   EncoderConfig, phase_currents_to_ab)
import numpy as np
import pytest


def _readings(cfg, i_ab, n=20000, seed=3):
    s = CurrentSensors(cfg, np.random.default_rng(seed))
    return np.array([s.measure(i_ab) for _ in range(n)])


def test_noise_statistics_and_offset():
    cfg = CurrentSensorConfig(noise_std_a=0.05, offset_a=(0.1, -0.2), adc_bits=0)
    r = _readings(cfg, 2 + 0j)
    i_b_true = -1.0
    assert r[:, 0].mean() == pytest.approx(2.1, abs=3 * 0.05 / math.sqrt(len(r)) + 1e-12)
    assert r[:, 1].mean() == pytest.approx(i_b_true - 0.2, abs=2e-3)
    assert r[:, 0].std() == pytest.approx(0.05, rel=0.03)
    assert abs(np.corrcoef(r[:, 0], r[:, 1])[0, 1]) < 0.03


def test_gain_error():
    r = _readings(CurrentSensorConfig(gain_error=(0.02, -0.01), adc_bits=0), 3 + 0j, n=2)
    assert r[0] == pytest.approx((3 * 1.02, -1.5 * 0.99))


def test_adc_quantisation_step_and_clipping():
    cfg = CurrentSensorConfig(noise_std_a=0.3, adc_bits=10, full_scale_a=10.0)
    lsb = 20.0 / 1024
    assert cfg.lsb_a == pytest.approx(lsb)
    r = _readings(cfg, 1 + 0j, n=2000)
    assert np.allclose(np.round(r / lsb) * lsb, r, atol=1e-12)
    assert len(np.unique(r[:, 0])) > 20
    big = _readings(cfg, 50 + 0j, n=5)
    assert np.all(big[:, 0] == 10.0)


def test_reconstruction_of_the_vector_from_two_phases():
    z = 1.3 - 0.4j
    i_a = z.real
    i_b = -0.5 * z.real + math.sqrt(3) / 2 * z.imag
    assert phase_currents_to_ab(i_a, i_b) == pytest.approx(z)


def test_seeded_noise_is_reproducible():
    cfg = CurrentSensorConfig(noise_std_a=0.1)
    assert np.array_equal(_readings(cfg, 1j, n=50, seed=7), _readings(cfg, 1j, n=50, seed=7))
    assert not np.array_equal(_readings(cfg, 1j, n=50, seed=7), _readings(cfg, 1j, n=50, seed=8))


def _pll_error(ppr, w=100.0, T_s=1 / 12000, n=24000):
    enc = Encoder(EncoderConfig(ppr=ppr, pll_bandwidth_hz=40.0), T_s)
    theta = 0.0
    err = []
    for k in range(n):
        theta = math.remainder(theta + w * T_s, 2 * math.pi)
        count, angle, speed = enc.measure(theta)
        assert angle <= theta + 1e-12 and theta - angle < enc.config.count_step_rad
        if k > n // 2:
            err.append(speed - w)
    return np.array(err)


def test_encoder_speed_error_scales_with_resolution():
    e1024 = _pll_error(1024)
    e256 = _pll_error(256)
    rms1024, rms256 = np.sqrt(np.mean(e1024 ** 2)), np.sqrt(np.mean(e256 ** 2))
    assert abs(e1024.mean()) < 0.05 * rms1024 + 1e-3       # no bias once locked
    assert rms1024 < 0.5                                     # rad/s at 1024 ppr, 40 Hz PLL
    assert 2.5 < rms256 / rms1024 < 6.0                      # ~ proportional to the count step


def test_encoder_counts_per_revolution():
    cfg = EncoderConfig(ppr=1024)
    assert cfg.counts_per_rev == 4096
    enc = Encoder(cfg, 1e-4)
    assert enc.count_of(math.pi - 1e-9) == 2047
    assert enc.count_of(-math.pi) == -2048


@pytest.mark.parametrize('kwargs,field', [
    ({'noise_std_a': -1.0}, 'noise_std_a'), ({'adc_bits': 30}, 'adc_bits'),
    ({'gain_error': (0.1,)}, 'gain_error'), ({'offset_a': (0.0, float('nan'))}, 'offset_a')])
def test_bad_sensor_config_names_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        CurrentSensorConfig(**kwargs)


def test_bad_encoder_config():
    with pytest.raises(ValueError, match='ppr'):
        EncoderConfig(ppr=0)
    with pytest.raises(ValueError, match='pll_bandwidth_hz'):
        EncoderConfig(pll_bandwidth_hz=0.0)
