"""Descriptor model (eqs. 9-10) and uncertainty bounds (eqs. 11-14) against docs/paper.md."""

from imdrive_sensorless.core.estimation.descriptor import (complex_to_real, DescriptorModel,
                                                           uncertainty_bound)
from imdrive_sensorless.core.estimation.uncertainty import UncertaintyBox
from imdrive_sensorless.core.params import detune, SUBSTITUTE_750W
import numpy as np
import pytest

TS = 1 / 12000


def test_matrices_are_the_corrected_reading():
    m = DescriptorModel(SUBSTITUTE_750W, TS)
    p = SUBSTITUTE_750W
    assert m.E[0, 2] == pytest.approx(p.L_m / p.L_r) and m.E[0, 0] == pytest.approx(p.sigma_L_s)
    F = m.F(100.0)
    assert F[2, 3] == pytest.approx(-TS * 100.0) and F[3, 2] == pytest.approx(TS * 100.0)
    assert F[2, 2] == pytest.approx(1 - TS / p.T_r)
    assert F[2, 0] == pytest.approx(TS * p.L_m / p.T_r)
    assert np.allclose(m.B, TS * np.vstack([np.eye(2), np.zeros((2, 2))]))
    # derived constants of the notes: w1, w2
    assert F[2, 2] == pytest.approx(0.99921272, abs=1e-6)        # notes round T_r
    assert F[2, 0] == pytest.approx(1.8138e-4, rel=2e-3)


@pytest.mark.parametrize('discretisation', ['euler', 'second-order'])
def test_complex_form_is_the_real_matrix(discretisation):
    m = DescriptorModel(SUBSTITUTE_750W, TS, discretisation)
    w = 123.0
    E, F, B = m.complex_matrices(w)
    assert np.allclose(complex_to_real(E), m.E, atol=1e-15)
    assert np.allclose(complex_to_real(F), m.F(w), atol=1e-15)
    assert np.allclose(complex_to_real(B[:, None]), m.B, atol=1e-15)
    if discretisation == 'euler':        # eq. (9): F = E~ + T_s F~, B = T_s B~
        c = m.complex_form()
        assert np.allclose(F, [[c['e11'] - TS * SUBSTITUTE_750W.R_s, c['e12']],
                               [c['f21'], c['f22'] + 1j * TS * w]], atol=1e-15)
        assert np.allclose(B, [TS, 0.0])


@pytest.mark.parametrize('w', [0.0, 300.0, -900.0])
def test_the_second_order_model_is_the_exact_hold_to_second_order(w):
    """``E^-1 F`` and ``E^-1 B`` against the matrix exponential: Euler O(T^2), this O(T^3)."""
    from scipy.linalg import expm
    errors = {}
    for d in ('euler', 'second-order'):
        for T in (TS, TS / 2):
            m = DescriptorModel(SUBSTITUTE_750W, T, d)
            E = m.E
            A = np.linalg.solve(E, DescriptorModel(SUBSTITUTE_750W, 1.0).F(w) - E)
            Bc = np.linalg.solve(E, np.vstack([np.eye(2), np.zeros((2, 2))]))
            big = expm(np.block([[A, Bc], [np.zeros((2, 6))]]) * T)   # the exact hold
            errors[d, T] = max(np.abs(np.linalg.solve(E, m.F(w)) - big[:4, :4]).max(),
                               np.abs(np.linalg.solve(E, m.B) - big[:4, 4:]).max())
    # halving T_s divides the one-step error by 4 (Euler) and by 8 (second order)
    assert errors['euler', TS] / errors['euler', TS / 2] == pytest.approx(4.0, rel=0.05)
    assert errors['second-order', TS] / errors['second-order', TS / 2] == pytest.approx(
        8.0, rel=0.05)
    assert errors['second-order', TS] < errors['euler', TS] / 20


def test_an_unknown_discretisation_is_refused():
    with pytest.raises(ValueError, match="discretisation must be one of .*'trapezoid'"):
        DescriptorModel(SUBSTITUTE_750W, TS, 'trapezoid')


def _dF(dev):
    """``T_s (F~(p + dp) - F~(p))`` in complex form, from the real model (independent path)."""
    m0 = DescriptorModel(SUBSTITUTE_750W, TS)
    m1 = DescriptorModel(detune(SUBSTITUTE_750W, **dev), TS)
    d = (m1.F(0.0) - m1.E) - (m0.F(0.0) - m0.E)
    return d[0::2, 0::2]


def test_elementwise_bound_matches_the_notes_numbers_and_is_no_valid_bound():
    b = uncertainty_bound(SUBSTITUTE_750W, UncertaintyBox(), TS, 'elementwise')
    assert not b.N_e.any() and np.array_equal(b.M_f, np.eye(2))
    assert b.N_f[0, 0] == pytest.approx(1.50e-4, rel=0.01)        # docs/paper.md section 4
    assert b.N_f[1, 0] == pytest.approx(9.44e-5, rel=0.01)
    assert b.N_f[1, 1] == pytest.approx(8.59e-4, rel=0.01)
    assert b.N_f[0, 1] == 0.0
    M4, N_e4, N_f4 = b.real()
    assert np.array_equal(M4, np.eye(4)) and N_f4[2, 3] == 0.0    # no uncertainty on speed terms
    # the corners need ||Delta|| ~ 1.76 > 1 (the correction of the notes)
    need = max(np.linalg.norm(np.linalg.solve(b.M_f, _dF(c)) @ np.linalg.inv(b.N_f), 2)
               for c in UncertaintyBox().corners())
    assert need == pytest.approx(1.76, abs=0.01)
    with pytest.raises(ValueError, match='form'):
        uncertainty_bound(SUBSTITUTE_750W, UncertaintyBox(), TS, 'paper')


def test_structured_bound_is_the_signed_per_parameter_form():
    p = SUBSTITUTE_750W
    box = UncertaintyBox()
    b = uncertainty_bound(p, box, TS)
    assert b.form == 'structured' and b.channels == ('R_s', 'R_r', 'L_m')
    assert np.allclose(b.M_f, [[1, 0, 0], [0, 1, 1]], atol=1e-12)
    assert not b.N_e.any()
    n = b.N_f / b.kappa
    assert np.allclose(n[0], TS * np.array([-box.R_s * p.R_s, 0.0]), rtol=1e-9, atol=1e-18)
    # n_Rr = T_s dR_r [L_m/L_r, -1/L_r]: the physical perturbation acts on L_m i_s - psi_r
    assert np.allclose(n[1], TS * box.R_r * p.R_r * np.array([p.L_m / p.L_r, -1.0 / p.L_r]),
                       rtol=1e-9)
    q = detune(p, L_m=box.L_m)
    assert np.allclose(n[2], TS * np.array([q.L_m / q.T_r - p.L_m / p.T_r,
                                            -(1.0 / q.T_r - 1.0 / p.T_r)]), rtol=1e-9)
    assert b.kappa == pytest.approx(1.49, abs=0.005)
    assert b.lambda_lower(2e-2, 2e-3) == pytest.approx(2 / 2e-3)   # ||M_f' Q^-1 M_f||
    M4, N_e4, N_f4 = b.real()
    assert M4.shape == (4, 6) and N_f4.shape == (6, 4)
    assert np.allclose(complex_to_real(b.N_f), N_f4) and np.allclose(complex_to_real(b.M_f), M4)


@pytest.mark.parametrize('box', [UncertaintyBox(), UncertaintyBox(0.2, 0.3, 0.1),
                                 UncertaintyBox(0.5, 0.0, 0.3), UncertaintyBox(0.0, 0.0, 0.6)])
def test_structured_bound_covers_the_box_with_the_smallest_kappa(box):
    """Every corner and 1000 random points: min-norm ``||Delta|| <= 1``; kappa minimal (1 %)."""
    b = uncertainty_bound(SUBSTITUTE_750W, box, TS)
    Mp, Np = np.linalg.pinv(b.M_f), np.linalg.pinv(b.N_f)
    rng = np.random.default_rng(1)
    points = list(box.corners()) + box.random_draws(rng, 1000)
    worst = 0.0
    for dev in points:
        D = Mp @ _dF(dev) @ Np
        assert np.allclose(b.M_f @ D @ b.N_f, _dF(dev), rtol=0, atol=1e-15)   # representable
        worst = max(worst, np.linalg.norm(D, 2))
        # the library's own minimum agrees with this one
        assert np.linalg.norm(b.min_norm_delta(SUBSTITUTE_750W, TS, dev), 2) == \
            pytest.approx(np.linalg.norm(D, 2), rel=1e-9)
    assert worst <= 1.0 + 1e-9
    assert worst >= 0.99                                             # a 1 % smaller kappa fails


def test_no_uncertainty_is_no_bound():
    for form in ('structured', 'elementwise'):
        b = uncertainty_bound(SUBSTITUTE_750W, UncertaintyBox(0.0, 0.0, 0.0), TS, form)
        assert not b.robust and b.lambda_lower(2e-2, 2e-3) == 0.0
