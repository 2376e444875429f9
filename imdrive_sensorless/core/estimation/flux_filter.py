"""
Fast DKF / RDKF for the motor: the same recursion as :mod:`.kalman` in 2x2 complex form.

The machine is isotropic in the stationary frame: ``E``, ``F(w)``, ``B``, ``H``, the paper's
``Q = diag{q_i, q_i, q_psi, q_psi}``, ``R = r I2``, ``P0 = p0 I4`` and the bounds ``N_e``,
``N_f`` (Kronecker products with ``I2``) all commute with the rotation of each 2-vector block.
Such a real 4x4 matrix is a complex
2x2 one (``a I + b J -> a + jb``; transpose -> conjugate transpose), the covariance stays a
Hermitian 2x2 matrix, and the state is ``[i_s, psi_r]`` in complex numbers.

The augmented RDKF recursion (33)-(35) is evaluated through the Woodbury identity on
``Q^ + F^ P F^'`` with ``D = blkdiag(D1, I)``, ``D1 = Q - M_f M_f'/lam``, which leaves 2x2
matrices only (``R^ = R``: ``M_h = 0``, docs/paper.md section 4)::

    K  = P^-1 + F' D1^-1 F + lam N_f'N_f            G  = E' D1^-1 F + lam N_e'N_f
    P+ = [E' D1^-1 E + lam N_e'N_e - G K^-1 G' + H' R^-1 H]^-1
    x+ = P+ [a1 - G K^-1 a2 + H' R^-1 z],  v = F x + B u,
    a1 = E' D1^-1 v + lam N_e'N_f x,        a2 = F' D1^-1 v + lam N_f'N_f x

``lam = 0`` (no uncertainty) is the DKF, eqs. (21)-(22); ``N_e = 0`` is the compact form of
docs/paper.md section 6.3. The step and the initialisation are kernels (:mod:`..jit`): compiled,
they take the constants as a named tuple made inside the compiled caller from their packed array
(:func:`unpack_constants`); in Python they take the named tuple itself.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .descriptor import DescriptorModel, UncertaintyBound
from ..jit import kernel

__all__ = ['FluxFilterConstants', 'flux_filter_step', 'flux_filter_init', 'lambda_fixed',
           'unpack_constants', 'N_CONSTANTS']


def lambda_fixed(bound: UncertaintyBound, q_i: float, q_psi: float, factor: float = 1.5
                 ) -> float:
    """Eq. (36): ``lam = factor ||M' W M|| = factor ||M_f' Q^-1 M_f||`` (``M_h = 0``), else 0."""
    return factor * bound.lambda_lower(q_i, q_psi) if bound.robust else 0.0


class FluxFilterConstants(NamedTuple):
    """Per-configuration constants of the complex recursion (see module docstring)."""

    e11: float
    e12: float
    f11: float
    f21: float
    f22: float
    T_s: float
    d1: float
    d2: float
    y11: float
    y12: float
    y22: float
    aef11: float
    aef12: float
    aef21: float
    aef22: float
    aff11: float
    aff12: float
    aff22: float
    q_i: float
    q_psi: float
    r: float
    p0: float
    bef11: float
    bef12: float
    bef21: float
    bef22: float
    bff11: float
    bff12: float
    bff22: float
    lam: float
    # the discretisation's further terms (:meth:`DescriptorModel.complex_form`; Euler: f12 = e12,
    # g1 = b1 = T_s, the others 0)
    f11_2: float
    f12: float
    f12w: float
    f21w: float
    g1: float
    g2: float
    b1: float
    b2: float

    @classmethod
    def build(cls, model: DescriptorModel, q_i: float, q_psi: float, r: float, p0: float,
              bound: UncertaintyBound, lam: float, data_weights=None
              ) -> FluxFilterConstants:
        """
        Constants for ``Q = diag{q_i, q_i, q_psi, q_psi}``, ``R = r I``, a bound and ``lam``.

        ``D1 = Q - M_f M_f' / lam`` (``M_f M_f'`` must be diagonal, as both forms are),
        ``R^ = R`` (``M_h = 0``); ``lam = 0`` is the DKF. ``data_weights`` (one per channel,
        default all 1): ``N_b = diag(data_weights) N_f x^``; 1 is eq. (32), 0 exact data for
        that channel (see :mod:`.kalman`).
        """
        c = model.complex_form()
        if lam > 0.0:
            mm = bound.MMt
            if mm[0, 1] != 0.0 or mm[1, 0] != 0.0:
                raise ValueError(f"the complex filter needs a diagonal M_f M_f', got {mm}")
            q1i, q1p = q_i - float(mm[0, 0]) / lam, q_psi - float(mm[1, 1]) / lam
            ne, nf = bound.N_e, bound.N_f
        else:
            q1i, q1p = q_i, q_psi
            ne = nf = np.zeros((0, 2))
        if min(q1i, q1p) <= 0.0:
            raise ValueError(f"lambda={lam!r} leaves Q - M_f M_f'/lambda not positive "
                             f'(q_i={q_i!r}, q_psi={q_psi!r}); use lambda > '
                             f"||M_f' Q^-1 M_f||")
        d1, d2 = 1.0 / q1i, 1.0 / q1p
        e11, e12 = c['e11'], c['e12']
        aee = lam * ne.T @ ne
        aef = lam * ne.T @ nf
        aff = lam * nf.T @ nf
        w = np.ones(nf.shape[0]) if data_weights is None or lam == 0.0 \
            else np.asarray(data_weights, float)
        if w.shape != (nf.shape[0],):
            raise ValueError(f'data_weights: one per channel {bound.channels}, got {w.shape}')
        bef = lam * ne.T @ (w[:, None] * nf)
        bff = lam * nf.T @ (w[:, None] * nf)
        # Python floats, not numpy scalars: the scalar filter's arithmetic then stays in
        # Python's float/complex (about twice as fast per operation); arrays work the same
        aee, aef, aff, bef, bff = (a.tolist() for a in (aee, aef, aff, bef, bff))
        return cls(e11=e11, e12=e12, f11=c['f11'], f21=c['f21'], f22=c['f22'],
                   T_s=model.T_s, d1=d1, d2=d2,
                   y11=d1 * e11 * e11 + aee[0][0], y12=d1 * e11 * e12 + aee[0][1],
                   y22=d1 * e12 * e12 + d2 + aee[1][1],
                   aef11=aef[0][0], aef12=aef[0][1], aef21=aef[1][0], aef22=aef[1][1],
                   aff11=aff[0][0], aff12=aff[0][1], aff22=aff[1][1],
                   bef11=bef[0][0], bef12=bef[0][1], bef21=bef[1][0], bef22=bef[1][1],
                   bff11=bff[0][0], bff12=bff[0][1], bff22=bff[1][1],
                   q_i=q_i, q_psi=q_psi, r=r, p0=p0, lam=lam, f11_2=c['f11_2'], f12=c['f12'],
                   f12w=c['f12w'], f21w=c['f21w'], g1=c['g1'], g2=c['g2'], b1=c['b1'],
                   b2=c['b2'])

    def pack(self) -> NDArray[np.float64]:
        """Return the constants as the float64 array the kernels take."""
        return np.array(self, dtype=np.float64)


N_CONSTANTS = len(FluxFilterConstants._fields)


@kernel
def unpack_constants(a):
    """Return the :class:`FluxFilterConstants` of a packed array (``pack``)."""
    return FluxFilterConstants(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9],
                               a[10], a[11], a[12], a[13], a[14], a[15], a[16], a[17], a[18],
                               a[19], a[20], a[21], a[22], a[23], a[24], a[25], a[26], a[27],
                               a[28], a[29], a[30], a[31], a[32], a[33], a[34], a[35],
                               a[36], a[37])


@kernel
def flux_filter_init(c: FluxFilterConstants, z0):
    """
    Eq. (19): ``P0|0 = (P0^-1 + H' R^-1 H)^-1``, ``x0|0 = P0|0 H' R^-1 z0``.

    With ``N_a = N_b = 0`` at ``k = 0`` (docs/paper.md section 6.2) the robust step is the
    nominal one: ``R``, not ``R - I/lam_-1``.

    Returns ``(x_i, x_psi, p11, p12, p22)``; ``z0`` is the first measured current (complex).
    """
    p11 = 1.0 / (1.0 / c.p0 + 1.0 / c.r)
    return p11 * z0 / c.r, 0.0 * z0, p11, 0.0 * z0, c.p0


@kernel
def flux_filter_step(c: FluxFilterConstants, xi, xp, p11, p12, p22, u, z, w_el, zw=None,
                     f11=None):
    """
    Advance ``{x^_k|k, P_k|k}`` to ``k+1`` with ``u_k``, ``z_{k+1}`` at ``w_el``, eqs. (33)-(34).

    Returns ``(xi, xp, p11, p12, p22, nu, s)``: new current and flux estimates, the Hermitian
    covariance entries, the innovation ``nu = z - H E^-1 (F x + B u)`` of the nominal model and
    its variance ``s`` (per component), so that ``|nu|^2 / s`` is the NIS (2 degrees of freedom).
    ``zw`` is the measurement weight ``1 / r`` (default); ``zw = 0`` drops the measurement
    (prediction only, for a rejected sample; ``z`` must then be finite, e.g. 0). ``f11``
    replaces ``c.f11 = sigma L_s - T_s R_s + f11_2`` (an adapted stator resistance; the bound
    stays the design's). ``F`` and ``B`` are :meth:`DescriptorModel.complex_form`'s, Euler's or
    the second-order ones.
    """
    if zw is None:
        zw = 1.0 / c.r
    if f11 is None:
        f11 = c.f11
    f12 = c.f12 + 1j * (w_el * c.f12w)
    f21 = c.f21 + 1j * (w_el * c.f21w)
    g = (c.f22 + c.g2 * (w_el * w_el)) + 1j * (c.g1 * w_el)
    f12c, f21c, gc = f12.conjugate(), f21.conjugate(), g.conjugate()
    d1, d2 = c.d1, c.d2
    # P^-1
    det = p11 * p22 - (p12 * p12.conjugate()).real
    pi11, pi12, pi22 = p22 / det, -p12 / det, p11 / det
    # K = P^-1 + F' D1^-1 F + lam N_f'N_f
    K11 = pi11 + d1 * f11 * f11 + d2 * (f21 * f21c).real + c.aff11
    K12 = pi12 + d1 * f11 * f12 + d2 * f21c * g + c.aff12
    K22 = pi22 + d1 * (f12 * f12c).real + d2 * (g * gc).real + c.aff22
    detK = K11 * K22 - (K12 * K12.conjugate()).real
    Ki11, Ki12, Ki22 = K22 / detK, -K12 / detK, K11 / detK
    Ki21 = Ki12.conjugate()
    # G = E' D1^-1 F + lam N_e'N_f
    G11 = c.e11 * d1 * f11 + c.aef11
    G12 = c.e11 * d1 * f12 + c.aef12
    G21 = c.e12 * d1 * f11 + d2 * f21 + c.aef21
    G22 = c.e12 * d1 * f12 + d2 * g + c.aef22
    M11 = G11 * Ki11 + G12 * Ki21
    M12 = G11 * Ki12 + G12 * Ki22
    M21 = G21 * Ki11 + G22 * Ki21
    M22 = G21 * Ki12 + G22 * Ki22
    T11 = (M11 * G11 + M12 * G12.conjugate()).real
    T12 = M11 * G21.conjugate() + M12 * G22.conjugate()
    T22 = (M21 * G21.conjugate() + M22 * G22.conjugate()).real
    I11 = c.y11 - T11 + zw
    I12 = c.y12 - T12
    I22 = c.y22 - T22
    detI = I11 * I22 - (I12 * I12.conjugate()).real
    n11, n12, n22 = I22 / detI, -I12 / detI, I11 / detI
    # right-hand side
    v1 = f11 * xi + f12 * xp + c.b1 * u
    v2 = f21 * xi + g * xp + c.b2 * u
    a11 = c.e11 * d1 * v1 + c.bef11 * xi + c.bef12 * xp            # + lam N_e' N_b
    a12 = c.e12 * d1 * v1 + d2 * v2 + c.bef21 * xi + c.bef22 * xp
    a21 = f11 * d1 * v1 + f21c * d2 * v2 + c.bff11 * xi + c.bff12 * xp   # + lam N_f' N_b
    a22 = f12c * d1 * v1 + gc * d2 * v2 + c.bff12 * xi + c.bff22 * xp
    r1 = a11 - (M11 * a21 + M12 * a22) + z * zw
    r2 = a12 - (M21 * a21 + M22 * a22)
    xi_n = n11 * r1 + n12 * r2
    xp_n = n12.conjugate() * r1 + n22 * r2
    nu, s = _innovation(c, f11, f12, f21, g, v1, v2, z, p11, p12, p22)
    return xi_n, xp_n, n11, n12, n22, nu, s


@kernel
def _innovation(c: FluxFilterConstants, f11, f12, f21, g, v1, v2, z, p11, p12, p22):
    """Return the innovation of the nominal one-step prediction and its variance (NIS)."""
    h1 = 1.0 / c.e11                  # h = H E^-1
    h2 = -c.e12 / c.e11
    nu = z - (h1 * v1 + h2 * v2)
    c1 = h1 * f11 + h2 * f21
    c2 = h1 * f12 + h2 * g
    s = ((c1 * c1.conjugate()).real * p11 + (c2 * c2.conjugate()).real * p22
         + 2.0 * (c1 * p12 * c2.conjugate()).real
         + h1 * h1 * c.q_i + h2 * h2 * c.q_psi + c.r)
    return nu, s
