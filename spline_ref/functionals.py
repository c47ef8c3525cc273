"""Functionals of the generating curve and their exact derivatives w.r.t. the control points.

Every functional here is ``F = ∫_0^1 f(j(u)) du`` with a pointwise density ``f`` of the jet
``j = (r, r', r'', z, z', z'')``. So

* ``dF/dP``   = sum_q w_q  B_q^T  (df/dj)(j_q),
* ``d2F/dP2`` = sum_q w_q  B_q^T  (d2f/dj2)(j_q)  B_q,

with ``B_q`` the (6, 2n) map from control points to the jet at point q (basis values and
derivatives). ``df/dj`` is derived by hand below for each density; ``d2f/dj2`` is the complex
step of that exact first derivative (six vectorised evaluations, exact to round-off). Both are
tested against finite differences and complex steps of the value in
``tests/spline_ref/test_functionals.py``.

Densities (per unit u; kappa is the bending rigidity, C0 the spontaneous curvature):

* area            f = 2 pi r a
* volume          f = pi r^2 z'
* energy          f = pi kappa r a (H - C0)^2           (E = kappa/2 ∫ (H - C0)^2 dS)
* parametrisation f = 2 pi r a (a')^2                   (A of seed 2.4.1)
* z moment        f = 2 pi r a z                        (∫ z dS, for the centroid)
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .geometry import Geometry

TWO_PI = 2.0 * np.pi
_CSTEP = 1e-30


# ----------------------------------------------------------------------------- densities
def area_density(j, **_):
    r, r1, r2, z, z1, z2 = j
    a = np.sqrt(r1 * r1 + z1 * z1)
    zero = np.zeros_like(r)
    f = TWO_PI * r * a
    df = np.stack([TWO_PI * a, TWO_PI * r * r1 / a, zero, zero, TWO_PI * r * z1 / a, zero])
    return f, df


def volume_density(j, **_):
    r, r1, r2, z, z1, z2 = j
    zero = np.zeros_like(r)
    f = np.pi * r * r * z1
    df = np.stack([TWO_PI * r * z1, zero, zero, zero, np.pi * r * r, zero])
    return f, df


def zmoment_density(j, **_):
    r, r1, r2, z, z1, z2 = j
    a = np.sqrt(r1 * r1 + z1 * z1)
    zero = np.zeros_like(r)
    f = TWO_PI * r * a * z
    df = np.stack([TWO_PI * a * z, TWO_PI * z * r * r1 / a, zero, TWO_PI * r * a,
                   TWO_PI * z * r * z1 / a, zero])
    return f, df


def energy_density(j, C0=0.0, kappa=1.0, **_):
    r, r1, r2, z, z1, z2 = j
    a2 = r1 * r1 + z1 * z1
    a = np.sqrt(a2)
    a3 = a2 * a
    a5 = a3 * a2
    b = -r2 * z1 + r1 * z2
    H = b / a3 + z1 / (r * a)
    q = H - C0
    zero = np.zeros_like(r)
    # dH/dj
    H_r = -z1 / (r * r * a)
    H_r1 = z2 / a3 - 3.0 * b * r1 / a5 - z1 * r1 / (r * a3)
    H_r2 = -z1 / a3
    H_z1 = -r2 / a3 - 3.0 * b * z1 / a5 + 1.0 / (r * a) - z1 * z1 / (r * a3)
    H_z2 = r1 / a3
    ra = r * a
    c = np.pi * kappa
    f = c * ra * q * q
    two_q_ra = 2.0 * q * ra
    qq = q * q
    df = c * np.stack([
        two_q_ra * H_r + qq * a,
        two_q_ra * H_r1 + qq * r * r1 / a,
        two_q_ra * H_r2,
        zero,
        two_q_ra * H_z1 + qq * r * z1 / a,
        two_q_ra * H_z2,
    ])
    return f, df


def parametrisation_density(j, ell=0.0, delta=1.0, **_):
    """f = 2 pi r a ((m a)')^2 with the radial monitor m(r) = sqrt(1 + ell^2 / (r^2 + delta^2)).

    ell = 0 gives m = 1 and the seed's A = ∫ (a')^2 dS. Minimisers over reparametrisations
    have m a = const, so the speed a is graded as 1/m: with ell > 0 the nodes gather where the
    radius is small (necks and poles), where k2 = z'/(r a) varies fastest.
    """
    r, r1, r2, z, z1, z2 = j
    a2 = r1 * r1 + z1 * z1
    a = np.sqrt(a2)
    s = r1 * r2 + z1 * z2  # a a'
    zero = np.zeros_like(r)
    if ell == 0.0:
        g = s / a
        g_r = zero
        g_r1 = r2 / a - s * r1 / (a2 * a)
        g_z1 = z2 / a - s * z1 / (a2 * a)
        g_r2, g_z2 = r1 / a, z1 / a
    else:
        q = r * r + delta * delta
        m = np.sqrt(1.0 + ell * ell / q)
        m_r = -ell * ell * r / (m * q * q)
        m_rr = -ell * ell / (m * q * q) * (1.0 - r * m_r / m - 4.0 * r * r / q)
        g = m_r * r1 * a + m * s / a
        g_r = m_rr * r1 * a + m_r * s / a
        g_r1 = m_r * (a + r1 * r1 / a) + m * (r2 / a - s * r1 / (a2 * a))
        g_z1 = m_r * r1 * z1 / a + m * (z2 / a - s * z1 / (a2 * a))
        g_r2, g_z2 = m * r1 / a, m * z1 / a
    ra = r * a
    f = TWO_PI * ra * g * g
    two_ra_g = 2.0 * ra * g
    df = TWO_PI * np.stack([
        a * g * g + two_ra_g * g_r,
        r * r1 / a * g * g + two_ra_g * g_r1,
        two_ra_g * g_r2,
        zero,
        r * z1 / a * g * g + two_ra_g * g_z1,
        two_ra_g * g_z2,
    ])
    return f, df


# ----------------------------------------------------------------------------- assembly
@dataclass(frozen=True)
class Functional:
    """``F = ∫ f(j) du`` for a density ``f(j, **params) -> (f, df/dj)``."""

    density: Callable
    params: dict = field(default_factory=dict)
    name: str = ""

    def pointwise(self, geom: Geometry):
        return self.density(geom.jet, **self.params)

    def value(self, geom: Geometry):
        f, _ = self.pointwise(geom)
        return (f * geom.basis.w).sum()

    def gradient(self, geom: Geometry) -> np.ndarray:
        """(2n,) exact gradient with respect to ``[r_0..r_{n-1}, z_0..z_{n-1}]``."""
        _, df = self.pointwise(geom)
        return assemble_vector(geom, df)

    def second_jet_derivative(self, geom: Geometry) -> np.ndarray:
        """(6, 6, elements, nquad) d2f/dj2 by complex step of the exact df/dj (real jets)."""
        j = geom.jet.astype(complex)
        out = np.empty((6,) + j.shape, dtype=float)
        for k in range(6):
            jk = j.copy()
            jk[k] += 1j * _CSTEP
            out[:, k] = self.density(jk, **self.params)[1].imag / _CSTEP
        return out

    def hessian(self, geom: Geometry) -> np.ndarray:
        """(2n, 2n) exact Hessian (dense; the matrix is banded with bandwidth degree)."""
        return assemble_matrix(geom, self.second_jet_derivative(geom))

    def all(self, geom: Geometry, hessian: bool = True):
        """(value, gradient, hessian-or-None) in one pass."""
        f, df = self.pointwise(geom)
        val = (f * geom.basis.w).sum()
        grad = assemble_vector(geom, df)
        hess = assemble_matrix(geom, self.second_jet_derivative(geom)) if hessian else None
        return val, grad, hess


def combined_second_jet_derivative(geom: Geometry, terms) -> np.ndarray:
    """d2/dj2 of sum_k coef_k f_k for terms ((coef, Functional), ...): one complex step of the
    summed exact first derivatives (six evaluations in all instead of six per functional)."""
    j = geom.jet.astype(complex)
    out = np.empty((6,) + j.shape, dtype=float)
    for k in range(6):
        jk = j.copy()
        jk[k] += 1j * _CSTEP
        acc = 0.0
        for coef, fun in terms:
            acc = acc + coef * fun.density(jk, **fun.params)[1].imag
        out[:, k] = acc / _CSTEP
    return out


def assemble_vector(geom: Geometry, df: np.ndarray) -> np.ndarray:
    """Scatter sum_q w B^T df: df is (6, elements, nquad) in jet order."""
    basis = geom.basis
    N = basis.N[:3]  # derivatives 0, 1, 2
    wdf = df.reshape(2, 3, *df.shape[1:]) * basis.w  # (coord, deriv, e, q)
    loc = np.einsum("deqj,cdeq->cej", N, wdf)
    n = basis.n
    idx = (np.arange(2)[:, None, None] * n + basis.conn[None]).ravel()
    if np.iscomplexobj(loc):
        return (np.bincount(idx, loc.real.ravel(), minlength=2 * n)
                + 1j * np.bincount(idx, loc.imag.ravel(), minlength=2 * n))
    return np.bincount(idx, loc.ravel(), minlength=2 * n)


def _jet_operator(basis):
    """(elements, nquad, 6, 2(p+1)) local map from the element's control values to the jet,
    and the flat global indices of the (2(p+1))^2 local matrix entries; cached on the basis."""
    cache = basis.__dict__.get("_jet_operator")
    if cache is None:
        p1 = basis.degree + 1
        N = np.moveaxis(basis.N[:3], 0, 2)  # (e, q, 3, p+1)
        Bq = np.zeros(N.shape[:2] + (6, 2 * p1))
        Bq[:, :, :3, :p1] = N
        Bq[:, :, 3:, p1:] = N
        dofs = np.concatenate([basis.conn, basis.conn + basis.n], axis=1)  # (e, 2(p+1))
        flat = (dofs[:, :, None] * (2 * basis.n) + dofs[:, None, :]).ravel()
        cache = (Bq, flat)
        basis.__dict__["_jet_operator"] = cache
    return cache


def assemble_matrix(geom: Geometry, d2f: np.ndarray) -> np.ndarray:
    """Scatter sum_q w B^T d2f B: d2f is (6, 6, elements, nquad) in jet order."""
    basis = geom.basis
    Bq, flat = _jet_operator(basis)
    Fw = np.moveaxis(d2f * basis.w, (0, 1), (2, 3))  # (e, q, 6, 6)
    loc = np.matmul(np.swapaxes(Bq, 2, 3), np.matmul(Fw, Bq)).sum(axis=1)  # (e, m, m)
    n2 = 2 * basis.n
    return np.bincount(flat, loc.ravel(), minlength=n2 * n2).reshape(n2, n2)


# ----------------------------------------------------------------------------- the functionals
def area() -> Functional:
    return Functional(area_density, {}, "area")


def volume() -> Functional:
    return Functional(volume_density, {}, "volume")


def zmoment() -> Functional:
    return Functional(zmoment_density, {}, "zmoment")


def energy(C0: float = 0.0, kappa: float = 1.0) -> Functional:
    return Functional(energy_density, {"C0": float(C0), "kappa": float(kappa)}, "energy")


def parametrisation(ell: float = 0.0, delta: float = 1.0) -> Functional:
    """A = ∫ ((m a)')^2 dS with the radial monitor m(r) of :func:`parametrisation_density`."""
    return Functional(parametrisation_density, {"ell": float(ell), "delta": float(delta)},
                      "parametrisation")
