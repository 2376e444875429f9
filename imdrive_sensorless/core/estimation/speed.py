"""
Speed adaptation from the rotor-flux estimates: TLS EXIN (eqs. (39)-(40)) and RLS ((37)-(38)).

Regression (17)-(18), Euler on the flux equations, complex form (``j`` = 90-degree rotation)::

    y_k = psi(k+1) - w1 psi(k) - w2 i_s(k) = Phi_k w_el,   Phi_k = j T_s psi(k)
    w1 = 1 - T_s / T_r,   w2 = T_s L_m / T_r

``Phi`` and ``y`` are 2-vectors (real and imaginary parts); ``a' b = Re(conj(a) b)``.

TLS EXIN, with the last term of (40) corrected to ``alpha Gamma' Gamma w`` (docs/paper.md
section 7), on the scaled unknown ``theta = w_el / s`` (so ``1 + theta^2`` stays in [1, 2])
with the normalised step ``alpha_k = mu (1 + theta^2) / (eps + ||Phi_s||^2)``, ``Phi_s = s Phi``::

    Delta = Phi_s theta - y,   Gamma = Delta / (1 + theta^2)
    theta+ = theta - alpha Gamma' Phi_s + alpha (Gamma' Gamma) theta

RLS with forgetting ``tau``, (37)-(38) with the sign fixed::

    P+ = (tau / P + Phi' Phi)^-1,   w+ = w - P+ Phi' (Phi w - y)

Both are frozen (speed held) until the flux estimate exceeds ``psi_min``: with no flux the
regressor carries no information and the TLS term ``+alpha Gamma'Gamma theta`` drives
``|theta|`` away from zero (notes 5). Both laws are kernels (:mod:`..jit`).
"""

from __future__ import annotations

from ..jit import kernel

__all__ = ['tls_exin_update', 'rls_update']


@kernel
def tls_exin_update(theta, psi_k, psi_k1, i_k, w1: float, w2: float, T_s: float, scale: float,
                    mu: float, eps: float):
    """One TLS EXIN step on the scaled speed ``theta = w_el / scale``; returns the new theta."""
    phi = 1j * (scale * T_s) * psi_k
    y = psi_k1 - w1 * psi_k - w2 * i_k
    den = 1.0 + theta * theta
    delta = phi * theta - y
    gamma = delta / den
    alpha = mu * den / (eps + (phi * phi.conjugate()).real)
    return theta - alpha * (gamma.conjugate() * phi).real \
        + alpha * (gamma * gamma.conjugate()).real * theta


@kernel
def rls_update(w, P, psi_k, psi_k1, i_k, w1: float, w2: float, T_s: float, tau: float):
    """One RLS step with forgetting factor ``tau``; returns ``(w_el, P)``."""
    phi = 1j * T_s * psi_k
    y = psi_k1 - w1 * psi_k - w2 * i_k
    P_n = 1.0 / (tau / P + (phi * phi.conjugate()).real)
    return w - P_n * (phi.conjugate() * (phi * w - y)).real, P_n
