"""TLS EXIN and RLS speed laws on synthetic regressions (paper eqs. 37-40, notes section 5)."""

from imdrive_sensorless.core.estimation.speed import rls_update, tls_exin_update
import numpy as np
import pytest


def _tls_solution(phi, y):
    """Classical TLS of the stacked real regression phi w = y (smallest singular vector)."""
    C = np.column_stack([np.concatenate([phi.real, phi.imag]),
                         np.concatenate([y.real, y.imag])])
    v = np.linalg.svd(C)[2][-1]
    return -v[0] / v[1]


def _data(w_true, n, noise, rng):
    psi = 0.5 * np.exp(1j * rng.uniform(0, 2 * np.pi, n))
    T, scale = 1.0, 1.0
    phi_clean = 1j * T * psi
    y = phi_clean * w_true + noise * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    psi_noisy = psi + noise / T * (rng.standard_normal(n) + 1j * rng.standard_normal(n))
    return psi_noisy, y, T, scale


def _run_tls(theta0, psi, y, T, scale, mu, sweeps=30, decreasing=True, eps=1e-12):
    theta = theta0
    k = 0
    for _ in range(sweeps):
        for p_k, y_k in zip(psi, y):
            k += 1
            step = mu / (1 + k / 2000) if decreasing else mu
            # w1 = 0, w2 = 0, psi(k+1) = y: the regression is y = j T psi w
            theta = tls_exin_update(theta, p_k, y_k, 0j, 0.0, 0.0, T, scale, step, eps)
            if abs(theta) > 1e6:
                return theta
    return theta


def test_tls_exin_converges_to_the_tls_solution_not_to_ols():
    rng = np.random.default_rng(0)
    psi, y, T, scale = _data(-3.0, 400, 0.15, rng)
    phi = 1j * T * psi
    w_tls = _tls_solution(phi, y)
    w_ols = float(np.real(np.vdot(phi, y)) / np.real(np.vdot(phi, phi)))
    # eps >> ||Phi||^2: the plain TLS EXIN gradient law (40), step mu (1 + theta^2) / eps
    theta = _run_tls(0.0, psi, y, T, scale, mu=0.5, eps=25.0)
    assert abs(w_tls - w_ols) > 0.2                  # noisy regressors bias OLS
    assert theta == pytest.approx(w_tls, abs=0.05)
    assert abs(theta - w_ols) > 0.15
    # per-sample normalisation (eps ~ 0, the estimator's default) weights each sample by
    # 1/||Phi_k||^2: with 30 % regressor noise that is a weighted TLS, still on the TLS side
    theta_n = _run_tls(0.0, psi, y, T, scale, mu=0.02)
    assert abs(theta_n - w_ols) > abs(w_tls - w_ols)


def test_basin_is_theta_w_greater_than_minus_one():
    # stationary points of the 1-unknown TLS cost: w* and -1/w* (orthogonal eigenvectors)
    rng = np.random.default_rng(1)
    psi, y, T, scale = _data(-3.0, 400, 0.02, rng)
    w_star = _tls_solution(1j * T * psi, y)
    inside = _run_tls(0.2, psi, y, T, scale, mu=0.005, sweeps=20, decreasing=False)
    outside = _run_tls(0.4, psi, y, T, scale, mu=0.005, sweeps=20, decreasing=False)
    assert 0.2 * w_star > -1 > 0.4 * w_star
    assert inside == pytest.approx(w_star, abs=0.05)
    assert outside > 2.0                             # runs away from the solution


def test_rls_with_forgetting_tracks_a_speed_step():
    rng = np.random.default_rng(2)
    w, P = 0.0, 1e9
    T = 1e-4
    for k in range(4000):
        w_true = 100.0 if k < 2000 else -50.0
        psi_k = 0.5 * np.exp(1j * 0.01 * k)
        y = 1j * T * psi_k * w_true + 1e-7 * complex(*rng.standard_normal(2))
        w, P = rls_update(w, P, psi_k, y, 0j, 0.0, 0.0, T, 0.95)
        if k == 1999:
            assert w == pytest.approx(100.0, abs=1.0)
    assert w == pytest.approx(-50.0, abs=1.0)
