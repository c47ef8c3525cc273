"""Spectral discretisation of the meridian by its tangent angle.

The meridian is parametrised by normalised arc length t = s/L in [0, 1] (L = meridian length,
reduced units R0 = 1). Its tangent angle psi(t) (measured from the +r axis, counter-clockwise in
the (r, z) half plane) is

    psi(t) = pi t + sum_k a_k sin(k pi t),   k in ``modes``,

so psi(0) = 0 at the south pole and psi(1) = pi at the north pole for any coefficients, and psi - pi t
is odd about both poles: every truncation is a smooth surface of revolution (pole regularity built
in). With (r', z') = L (cos psi, sin psi) the PHYSICS.md conventions hold: the normal
(-sin psi, cos psi) points inward, k1 = psi_t / L, k2 = sin(psi) / r, and a sphere is psi = pi t,
L = pi R with H = 2/R.

Integrals use Gauss-Legendre nodes on (0, 1) (no node on a pole). The radius
r(t) = L rho(t), rho(t) = int_0^t cos psi, is evaluated at the nodes by the spectral cumulative
integration matrix Q of the Legendre interpolant, so rho is spectrally accurate.
Closure (r(1) = 0) is not built in: it is a constraint.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial import legendre as npleg
from scipy.special import roots_legendre


@dataclass(frozen=True, eq=False)
class Discretisation:
    """Quadrature and basis tables for one mode set.

    modes: (m,) ints k of the sine modes; t, w: (nq,) Gauss-Legendre nodes on (0, 1) and weights
    (sum 1); B = sin(k pi t), D = d/dt B = k pi cos(k pi t): (nq, m); Q: (nq, nq) with
    (Q f)_i = int_0^{t_i} of the degree nq-1 interpolant of f.
    """

    modes: tuple
    t: np.ndarray
    w: np.ndarray
    B: np.ndarray
    D: np.ndarray
    Q: np.ndarray

    @property
    def nq(self) -> int:
        return self.t.size

    @property
    def m(self) -> int:
        return len(self.modes)


@lru_cache(maxsize=64)
def _legendre_tables(nq: int):
    """Nodes x, weights wx on [-1, 1] and the map from nodal values to Legendre coefficients."""
    x, wx = roots_legendre(nq)
    V = npleg.legvander(x, nq - 1)                      # (nq, nq): P_k(x_j)
    # Gauss quadrature is exact for P_k * P_l, k, l < nq: discrete orthogonality gives V^-1.
    Vinv = ((2.0 * np.arange(nq) + 1.0) / 2.0)[:, None] * (V.T * wx[None, :])
    return x, wx, Vinv


@lru_cache(maxsize=64)
def discretisation(modes: tuple, nq: int) -> Discretisation:
    """Tables for sine modes ``modes`` (tuple of positive ints) and nq Gauss-Legendre nodes."""
    modes = tuple(int(k) for k in modes)
    if not modes or min(modes) < 1:
        raise ValueError("modes must be positive integers")
    x, wx, Vinv = _legendre_tables(nq)
    t = 0.5 * (x + 1.0)
    w = 0.5 * wx
    k = np.asarray(modes, dtype=float)
    B = np.sin(np.pi * np.outer(t, k))
    D = np.pi * k[None, :] * np.cos(np.pi * np.outer(t, k))
    # cumulative integral of the interpolant, in t = (x + 1)/2: factor 1/2
    Cint = npleg.legint(Vinv, lbnd=-1.0, axis=0)        # (nq + 1, nq)
    Q = 0.5 * npleg.legvander(x, nq) @ Cint
    for arr in (t, w, B, D, Q):
        arr.setflags(write=False)
    return Discretisation(modes, t, w, B, D, Q)


def angle(disc: Discretisation, a: np.ndarray):
    """psi and psi_t = d psi/dt at the nodes, each (nq,)."""
    return np.pi * disc.t + disc.B @ a, np.pi + disc.D @ a


def angle_at(modes, a, t):
    """psi(t) and psi_t(t) at arbitrary t (any shape)."""
    t = np.asarray(t, dtype=float)
    k = np.asarray(modes, dtype=float)
    arg = np.pi * t[..., None] * k
    return np.pi * t + np.sin(arg) @ a, np.pi + (np.pi * k * np.cos(arg)) @ a


def meridian(disc: Discretisation, a: np.ndarray, L: float, t):
    """(r, z) of the meridian at normalised arc length t (any shape), z(0) = 0 at the south pole.

    Evaluated from the Legendre interpolants of cos psi and sin psi on the nodes (spectral).
    """
    t = np.asarray(t, dtype=float)
    psi, _ = angle(disc, a)
    x, wx, Vinv = _legendre_tables(disc.nq)
    coef = Vinv @ np.stack([np.cos(psi), np.sin(psi)], axis=1)      # (nq, 2)
    cint = npleg.legint(coef, lbnd=-1.0, axis=0)
    vals = npleg.legval(2.0 * t - 1.0, cint)                        # (2, *t.shape)
    return 0.5 * L * vals[0], 0.5 * L * vals[1]
