"""DKF and RDKF recursions against the equations they implement (general real matrices)."""

from imdrive_sensorless.core.estimation.kalman import DescriptorKF
from imdrive_sensorless.core.estimation.robust_ls import descriptor_step_problem, regularized_ls
import numpy as np
import pytest


def _random_problem(rng, n=4, m=2):
    E = np.eye(n) + 0.3 * rng.standard_normal((n, n))
    F = rng.standard_normal((n, n))
    B = rng.standard_normal((n, 2))
    H = rng.standard_normal((m, n))
    Q = np.diag(rng.uniform(0.3, 2.0, n))
    R = np.diag(rng.uniform(0.3, 2.0, m))
    N_e = 0.1 * np.abs(rng.standard_normal((n, n)))
    N_f = 0.1 * np.abs(rng.standard_normal((n, n)))
    return E, F, B, H, Q, R, N_e, N_f


def test_dkf_equals_the_standard_kalman_filter():
    rng = np.random.default_rng(1)
    E, F, B, H, Q, R, _, _ = _random_problem(rng)
    P0 = 2.0 * np.eye(4)
    dkf = DescriptorKF(E, B, H, Q, R, P0)
    z0 = rng.standard_normal(2)
    x = dkf.initialise(z0)
    # standard KF on x+ = E^-1 F x + E^-1 B u + E^-1 w, measurement update first at k=0
    Ei = np.linalg.inv(E)
    A, Bs, Qs = Ei @ F, Ei @ B, Ei @ Q @ Ei.T
    S = H @ P0 @ H.T + R
    K = P0 @ H.T @ np.linalg.inv(S)
    xs = K @ z0
    Ps = (np.eye(4) - K @ H) @ P0
    assert np.allclose(x, xs, atol=1e-12) and np.allclose(dkf.P, Ps, atol=1e-12)
    worst = 0.0
    for _ in range(50):
        u = rng.standard_normal(2)
        z = rng.standard_normal(2)
        dkf.step(F, u, z)
        xp, Pp = A @ xs + Bs @ u, A @ Ps @ A.T + Qs
        K = Pp @ H.T @ np.linalg.inv(H @ Pp @ H.T + R)
        xs = xp + K @ (z - H @ xp)
        Ps = (np.eye(4) - K @ H) @ Pp
        worst = max(worst, np.max(np.abs(dkf.x - xs)) / np.max(np.abs(xs)),
                    np.max(np.abs(dkf.P - Ps)) / np.max(np.abs(Ps)))
    assert worst < 1e-10


def test_dkf_step_is_the_regularised_ls_problem_25():
    rng = np.random.default_rng(2)
    E, F, B, H, Q, R, _, _ = _random_problem(rng)
    dkf = DescriptorKF(E, B, H, Q, R, np.eye(4))
    dkf.x = rng.standard_normal(4)
    u, z = rng.standard_normal(2), rng.standard_normal(2)
    prob = dkf.problem(F, u, z)
    sol = regularized_ls(prob.Q, prob.A, prob.W, prob.b)
    x1 = dkf.step(F, u, z)
    assert np.allclose(sol[4:], x1, atol=1e-12)


@pytest.mark.parametrize('seed', range(6))
def test_rdkf_recursion_equals_the_direct_robust_ls_solution(seed):
    rng = np.random.default_rng(10 + seed)
    E, F, B, H, Q, R, N_e, N_f = _random_problem(rng, n=3 + seed % 2)
    n = E.shape[0]
    f = DescriptorKF(E, B, H, Q, R, 1.5 * np.eye(n), N_e, N_f)
    f.x = rng.standard_normal(n)
    A0 = rng.standard_normal((n, n))
    f.P = A0 @ A0.T + 0.5 * np.eye(n)
    u, z = rng.standard_normal(2), rng.standard_normal(H.shape[0])
    prob = f.problem(F, u, z)
    lam = f.lambda_for(F, u, z)
    assert lam == pytest.approx(1.5 * prob.lambda_lower)
    x_direct, P_direct = prob.solve(lam)
    f.step(F, u, z)
    assert np.max(np.abs(f.x - x_direct[n:])) < 1e-9
    assert np.max(np.abs(f.P - P_direct[n:, n:])) < 1e-9


@pytest.mark.parametrize('data', [True, False])
@pytest.mark.parametrize('seed', range(4))
def test_structured_rdkf_recursion_equals_the_direct_robust_ls_solution(seed, data):
    """
    Any ``M_f`` (here 4 x 3, channels entering several equations), ``M_h = 0``: 1e-9.

    ``data=False``: ``N_b = 0`` (exact data) in both the recursion and the direct problem.
    """
    rng = np.random.default_rng(40 + seed)
    E, F, B, H, Q, R, _, _ = _random_problem(rng)
    k = 3
    M_f = rng.standard_normal((4, k))
    N_e = 0.1 * rng.standard_normal((k, 4)) * (seed % 2)          # N_e = 0 and N_e != 0
    N_f = 0.1 * rng.standard_normal((k, 4))
    f = DescriptorKF(E, B, H, Q, R, np.eye(4), N_e, N_f, M_f=M_f, data_uncertainty=data)
    assert f.lambda_l == pytest.approx(np.linalg.norm(M_f.T @ np.linalg.inv(Q) @ M_f, 2))
    f.initialise(rng.standard_normal(2))
    for _ in range(5):
        u, z = rng.standard_normal(2), rng.standard_normal(2)
        f.x = f.x + 0.1 * rng.standard_normal(4)
        prob = f.problem(F, u, z)
        assert prob.M.shape == (6, k) and not prob.M[4:].any()      # M = [M_f; 0]
        assert prob.N_b.any() == data
        lam = f.lambda_for(F, u, z)
        assert lam == pytest.approx(1.5 * prob.lambda_lower)
        x_direct, P_direct = prob.solve(lam)
        f.step(F, u, z)
        assert np.max(np.abs(f.x - x_direct[4:])) < 1e-9
        assert np.max(np.abs(f.P - P_direct[4:, 4:])) < 1e-9


def _misread_step(f, F, u, z, scale):
    """Run the augmented recursion with another scaling of the N rows (a misreading)."""
    lam = f.lambda_for(F, u, z)
    n = f.E.shape[1]
    E_h = np.vstack([f.E, scale(lam) * f.N_e])
    F_h = np.vstack([F, scale(lam) * f.N_f])
    Q_h = np.block([[f.Q - np.eye(n) / lam, np.zeros((n, n))], [np.zeros((n, n)), np.eye(n)]])
    S_inv = np.linalg.inv(Q_h + F_h @ f.P @ F_h.T)
    R_inv = np.linalg.inv(f.R)
    P = np.linalg.inv(E_h.T @ S_inv @ E_h + f.H.T @ R_inv @ f.H)
    return P @ (E_h.T @ S_inv @ (F_h @ f.x + np.vstack([f.B, np.zeros((n, 2))]) @ u)
                + f.H.T @ R_inv @ z)


def test_seed_text_misreadings_give_other_numbers():
    rng = np.random.default_rng(3)
    E, F, B, H, Q, R, N_e, N_f = _random_problem(rng)
    f = DescriptorKF(E, B, H, Q, R, np.eye(4), 3 * N_e, 3 * N_f)
    f.x = rng.standard_normal(4)
    u, z = rng.standard_normal(2), rng.standard_normal(2)
    prob = f.problem(F, u, z)
    lam = f.lambda_for(F, u, z)
    x_true = prob.solve(lam)[0][4:]
    x_sqrt = _misread_step(f, F, u, z, np.sqrt)
    x_inv = _misread_step(f, F, u, z, lambda v: 1.0 / v)          # "lambda^-1 N" reading
    assert np.max(np.abs(x_sqrt - x_true)) < 1e-9
    assert np.max(np.abs(x_inv - x_true)) > 1e-4
    # the "Q - lambda^-1 N_a'N_a" reading of (29) has a worse worst-case cost
    Qh_wrong = prob.Q - prob.N_a.T @ prob.N_a / lam
    _, Wh = prob.weights(lam)
    x_wrong = np.linalg.solve(Qh_wrong + prob.A.T @ Wh @ prob.A,
                              prob.A.T @ Wh @ prob.b + lam * prob.N_a.T @ prob.N_b)
    x_right = prob.x_of(lam)
    assert prob.worst_case_cost(x_wrong) > prob.worst_case_cost(x_right) * (1 + 1e-4)


def test_rdkf_collapses_to_the_dkf_without_uncertainty():
    rng = np.random.default_rng(4)
    E, F, B, H, Q, R, _, _ = _random_problem(rng)
    zero = np.zeros((4, 4))
    a = DescriptorKF(E, B, H, Q, R, np.eye(4), zero, zero)
    b = DescriptorKF(E, B, H, Q, R, np.eye(4))
    assert not a.robust and a.lambda_l == 0.0
    a.initialise(np.ones(2))
    b.initialise(np.ones(2))
    for _ in range(20):
        u, z = rng.standard_normal(2), rng.standard_normal(2)
        a.step(F, u, z)
        b.step(F, u, z)
    assert np.array_equal(a.x, b.x) and np.array_equal(a.P, b.P)


def test_optimal_lambda_minimises_G():
    rng = np.random.default_rng(5)
    E, F, B, H, Q, R, N_e, N_f = _random_problem(rng)
    f = DescriptorKF(E, B, H, Q, R, np.eye(4), N_e, N_f, lambda_rule='optimal')
    f.x = rng.standard_normal(4)
    u, z = rng.standard_normal(2), rng.standard_normal(2)
    prob = f.problem(F, u, z)
    lam_opt = f.lambda_for(F, u, z)
    lo = prob.lambda_lower
    assert lam_opt > lo
    for lam in (1.01 * lo, 1.5 * lo, 3 * lo, 30 * lo):
        assert prob.G(lam_opt) <= prob.G(lam) + 1e-9


def test_bad_options():
    E, F, B, H, Q, R, N_e, N_f = _random_problem(np.random.default_rng(0))
    with pytest.raises(ValueError, match='lambda_rule'):
        DescriptorKF(E, B, H, Q, R, np.eye(4), lambda_rule='best')
    with pytest.raises(ValueError, match='lambda_factor'):
        DescriptorKF(E, B, H, Q, R, np.eye(4), lambda_factor=1.0)
    assert descriptor_step_problem(E, F, B, H, Q, R, np.eye(4), np.zeros(4), np.zeros(2),
                                   np.zeros(2), N_e, N_f).M.shape == (6, 4)
    with pytest.raises(ValueError, match='shapes'):
        DescriptorKF(E, B, H, Q, R, np.eye(4), N_e, N_f, M_f=np.ones((4, 3)))
