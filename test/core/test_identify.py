"""Offline identification (Section VI) against the equations and the simulated plant."""

from imdrive_sensorless.config import load_scenario
from imdrive_sensorless.core.identify import (derive_t_model, identify, noise_floor,
                                              simulate_currents, speed_from_angle, zoh)
from imdrive_sensorless.core.params import SUBSTITUTE_750W
from imdrive_sensorless.core.sim.closed_loop import simulate
import numpy as np
import pytest
import scipy.linalg

T_S = 1.0 / 12000.0


def _arrays(res):
    """Sample-aligned arrays 0..N of a run, as a bag gives them (u[k] over (k-1, k])."""
    i0, a0, w0 = res.sample0[:3]
    return (np.concatenate([[0j], res.u_cmd]), np.concatenate([[i0], res.i_meas]),
            np.concatenate([[a0], res.encoder_angle]), np.concatenate([[0.0], res.w_mech]))


def _run(name='identification'):
    sc = load_scenario(name)
    return sc.plant_config().motor, simulate(sc, 'rdkf', 'sensorless')


@pytest.fixture(scope='module')
def nominal_run():
    return _run()


def _rel(a, b):
    return abs(a / b - 1.0)


def test_zoh_is_the_matrix_exponential_of_model_41_42():
    R_s, L_s, sL, T_r = beta = (3.6, 0.2375, 0.0205, 0.1059)
    w = np.array([0.0, 150.0, -420.0])
    p11, p12, p21, p22, q1, q2 = zoh(beta, w, T_S)
    phi = np.stack([np.stack([p11, p12], -1), np.stack([p21, p22], -1)], -2)
    gam = np.stack([q1, q2], -1)
    a = (L_s - sL) / T_r
    for k, wk in enumerate(w):
        g = 1.0 / T_r - 1j * wk
        A = np.array([[-(R_s + a) / sL, g / sL], [a, -g]])
        P = scipy.linalg.expm(A * T_S)
        G = np.linalg.solve(A, (P - np.eye(2)) @ np.array([1.0 / sL, 0.0]))
        assert np.abs(P - phi[k]).max() < 1e-12 * np.abs(P).max()
        assert np.abs(G - gam[k]).max() < 1e-12 * np.abs(G).max()


def test_model_reproduces_the_plant_currents(nominal_run):
    motor, res = nominal_run
    u, _, _, w = _arrays(res)
    i_true = np.concatenate([[0j], res.i_true])
    i_hat = simulate_currents(list(motor.identified().values()), u[1:],
                              motor.n_p * 0.5 * (w[1:] + w[:-1]), T_S, i_true[0])
    # the plant integrates the speed change inside the period; the model holds its mean
    assert np.max(np.abs(i_hat - i_true[1:])) < 1e-3
    assert np.max(np.abs(i_true)) > 5.0


def test_derivation_with_sigma_r_twice_sigma_s():
    # docs/paper.md section 8: sigma = 0.0863 -> sigma_s = 0.0309
    d = derive_t_model(1.0, 1.0, 0.0863, 1.0)
    assert d['sigma_s'] == pytest.approx(0.0309, abs=1e-4)            # the notes' 3 digits
    assert d['sigma_r'] == pytest.approx(2 * d['sigma_s'], rel=1e-12)
    assert 1 - 1 / ((1 + d['sigma_s']) * (1 + d['sigma_r'])) == pytest.approx(0.0863, rel=1e-12)
    m = SUBSTITUTE_750W
    d = derive_t_model(**m.identified())
    for k in ('L_m', 'L_r', 'R_r'):
        assert d[k] == pytest.approx(getattr(m, k), rel=1e-12)


def test_noise_floor_measures_white_noise():
    rng = np.random.default_rng(1)
    t = np.arange(20000) * T_S
    clean = 3.0 * np.exp(1j * 2 * np.pi * 20 * t)
    noisy = clean + 0.02 * (rng.standard_normal(t.size) + 1j * rng.standard_normal(t.size))
    assert noise_floor(noisy) == pytest.approx(0.02 * np.sqrt(2), rel=0.05)
    assert noise_floor(clean) < 1e-3             # a 20 Hz, 3 A signal leaks ~2e-4 A


def test_identifies_the_plant_within_2_percent_from_a_wrong_start(nominal_run):
    motor, res = nominal_run
    u, i, theta, _ = _arrays(res)
    start = {'R_s': 1.3 * motor.R_s, 'L_s': 0.75 * motor.L_s, 'sigma_L_s': 1.3 * motor.sigma_L_s,
             'T_r': 0.7 * motor.T_r}
    r = identify(u, i, speed_from_angle(theta, T_S), T_S, motor.n_p, start)
    for k, v in motor.identified().items():
        assert _rel(r.beta[k], v) < 0.02, (k, r.beta[k], v)
    for k in ('L_m', 'L_r', 'R_r'):
        assert _rel(r.derived[k], getattr(motor, k)) < 0.02, k
    assert r.warnings == []
    assert r.residual_rms_a < 1.2 * r.noise_floor_a          # white residual: the model fits
    assert r.condition < 10.0


def test_identified_values_follow_a_detuned_plant():
    motor, res = _run('identification-hot-rotor')          # the plant's R_r is +40 %
    assert _rel(motor.R_r, SUBSTITUTE_750W.R_r * 1.4) < 1e-12
    u, i, theta, _ = _arrays(res)
    r = identify(u, i, speed_from_angle(theta, T_S), T_S, motor.n_p, SUBSTITUTE_750W)
    assert _rel(r.derived['R_r'], motor.R_r) < 0.02           # the plant's, +40 %
    assert _rel(r.beta['T_r'], motor.T_r) < 0.02
    assert _rel(r.derived['R_r'], SUBSTITUTE_750W.R_r) > 0.35  # not the nominal one


def test_pll_speed_biases_and_is_flagged(nominal_run):
    motor, res = nominal_run
    u, i, _, _ = _arrays(res)
    w_pll = np.concatenate([[res.sample0[2]], res.w_encoder])
    r = identify(u, i, w_pll, T_S, motor.n_p, SUBSTITUTE_750W)
    assert _rel(r.beta['T_r'], motor.T_r) > 0.1               # the lag biases T_r ...
    assert any('does not explain the data' in w for w in r.warnings)   # ... and it is said


def test_poorly_exciting_window_warns(nominal_run):
    motor, res = nominal_run
    u, i, theta, _ = _arrays(res)
    sl = slice(int(0.75 / T_S), int(0.9 / T_S))               # steady 60 rad/s, no load
    r = identify(u[sl], i[sl], speed_from_angle(theta, T_S)[sl], T_S, motor.n_p,
                 SUBSTITUTE_750W)
    assert any('poorly exciting' in w or 'large standard errors' in w for w in r.warnings)
    z = np.zeros(3000)
    r = identify(z + 0j, z + 0j, z, T_S, 2, SUBSTITUTE_750W)  # no voltage, no current
    assert any('do not depend on' in w for w in r.warnings)


def test_bad_input_is_named(nominal_run):
    motor, res = nominal_run
    u, i, theta, _ = _arrays(res)
    w = speed_from_angle(theta, T_S)
    with pytest.raises(ValueError, match='too short|at least 0.1 s'):
        identify(u[:600], i[:600], w[:600], T_S, 2, SUBSTITUTE_750W)
    bad = u[:3000].copy()
    bad[1234] = np.nan
    with pytest.raises(ValueError, match='voltage has 1 non-finite sample.*index 1234'):
        identify(bad, i[:3000], w[:3000], T_S, 2, SUBSTITUTE_750W)
    with pytest.raises(ValueError, match='speed has shape'):
        identify(u[:3000], i[:3000], w[:2000], T_S, 2, SUBSTITUTE_750W)
    with pytest.raises(ValueError, match='sigma_L_s < L_s'):
        identify(u[:3000], i[:3000], w[:3000], T_S, 2,
                 {'R_s': 1.0, 'L_s': 0.1, 'sigma_L_s': 0.2, 'T_r': 0.1})
    holes = i.copy()
    holes[5000] = np.nan
    r = identify(u, holes, w, T_S, motor.n_p, SUBSTITUTE_750W)
    assert any('1 non-finite current' in m for m in r.warnings)
    assert _rel(r.beta['R_s'], motor.R_s) < 0.02


def test_identification_scenario_is_shipped():
    sc = load_scenario('identification')
    assert sc.name == 'identification' and sc.duration_s >= 2.0
