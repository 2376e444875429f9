"""Descriptor model (eqs. 9-10) and uncertainty bounds (eqs. 11-14) against the reading notes."""

from imdrive_sensorless.core.descriptor import (complex_to_real, DescriptorModel,
                                                uncertainty_bounds)
from imdrive_sensorless.core.params import SUBSTITUTE_750W, UncertaintyBox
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


def test_complex_form_is_the_real_matrix():
    m = DescriptorModel(SUBSTITUTE_750W, TS)
    c = m.complex_form()
    w = 123.0
    E = np.array([[c['e11'], c['e12']], [0, 1]])
    F = np.array([[c['f11'], c['e12']], [c['f21'], c['f22'] + 1j * TS * w]])
    assert np.allclose(complex_to_real(E), m.E, atol=1e-15)
    assert np.allclose(complex_to_real(F), m.F(w), atol=1e-15)


def test_uncertainty_bounds_match_the_notes_numbers():
    N_e, N_f = uncertainty_bounds(SUBSTITUTE_750W, UncertaintyBox(), TS, 'full')
    assert N_e[0, 0] == pytest.approx(3.3e-4, rel=0.05) and N_e[1, 1] == N_e[0, 0]
    assert N_e[0, 2] == pytest.approx(2.29e-2, rel=0.01) and N_e[2, 0] == 0.0
    dF = N_f - N_e
    assert dF[0, 0] == pytest.approx(1.50e-4, rel=0.01)
    assert dF[2, 0] == pytest.approx(9.44e-5, rel=0.01)
    assert dF[2, 2] == pytest.approx(8.59e-4, rel=0.01)
    assert dF[2, 3] == 0.0                                   # speed terms carry no uncertainty
    N_e0, N_fp = uncertainty_bounds(SUBSTITUTE_750W, UncertaintyBox(), TS, 'paper')
    assert not N_e0.any() and np.allclose(N_fp, dF)
    with pytest.raises(ValueError, match='form'):
        uncertainty_bounds(SUBSTITUTE_750W, UncertaintyBox(), TS, 'exact')
    zero = uncertainty_bounds(SUBSTITUTE_750W, UncertaintyBox(0.0, 0.0, 0.0), TS, 'full')
    assert not zero[0].any() and not zero[1].any()
