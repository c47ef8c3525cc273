"""Geometry of the generating curve at the quadrature points, computed once per configuration.

Control points are stored as ``P`` of shape (2, n): ``P[0]`` the r and ``P[1]`` the z
coordinates. Flattened, the degree-of-freedom vector is ``[r_0 .. r_{n-1}, z_0 .. z_{n-1}]``.
Arrays here are (elements, nquad). Complex control points are allowed (complex-step
differentiation); nothing takes an absolute value or a conjugate.

Conventions (PHYSICS.md): a = |C'|, b = -r'' z' + r' z'', k1 = b / a^3, k2 = z' / (r a),
H = k1 + k2, K = k1 k2, dS = 2 pi r a du, normal n = (-z', r') / a pointing inward.
"""
from __future__ import annotations

import numpy as np

from .basis import SplineBasis

#: names of the jet components that the functionals depend on, in order
JET = ("r", "r1", "r2", "z", "z1", "z2")
#: for each jet component: (coordinate 0 = r / 1 = z, derivative order)
JET_MAP = ((0, 0), (0, 1), (0, 2), (1, 0), (1, 1), (1, 2))


def as_points(P, n: int) -> np.ndarray:
    """Accept (2, n) or flat (2n,) control points; return a (2, n) view."""
    P = np.asarray(P)
    if P.shape == (2 * n,):
        return P.reshape(2, n)
    if P.shape == (2, n):
        return P
    raise ValueError(f"control points must have shape (2, {n}) or ({2 * n},), got {P.shape}")


class Geometry:
    """Curve quantities at every quadrature point of ``basis`` for control points ``P``.

    Attributes (all (elements, nquad)): r, r1, r2, r3, z, z1, z2, z3 (u-derivatives), a, b,
    k1, k2, H, K, da (= a'), and dS = 2 pi r a w (the quadrature weight of the surface measure).
    ``jet`` stacks (r, r', r'', z, z', z'') as (6, elements, nquad).
    """

    def __init__(self, basis: SplineBasis, P):
        self.basis = basis
        self.P = as_points(P, basis.n)
        loc = self.P[:, basis.conn]  # (2, elements, degree+1)
        # derivative d of coordinate c at (e, q): sum_j N[d, e, q, j] * loc[c, e, j]
        der = np.einsum("deqj,cej->cdeq", basis.N, loc)
        self.r, self.r1, self.r2, self.r3 = der[0]
        self.z, self.z1, self.z2, self.z3 = der[1]
        self.jet = np.stack([self.r, self.r1, self.r2, self.z, self.z1, self.z2])
        r, r1, r2, z1, z2 = self.r, self.r1, self.r2, self.z1, self.z2
        self.a = np.sqrt(r1 * r1 + z1 * z1)
        self.b = -r2 * z1 + r1 * z2
        self.k1 = self.b / self.a**3
        self.k2 = z1 / (r * self.a)
        self.H = self.k1 + self.k2
        self.K = self.k1 * self.k2
        self.da = (r1 * r2 + z1 * z2) / self.a
        self.dS = 2.0 * np.pi * r * self.a * basis.w

    # convenience integrals -------------------------------------------------
    @property
    def area(self):
        return self.dS.sum()

    @property
    def volume(self):
        return np.pi * (self.r**2 * self.z1 * self.basis.w).sum()

    @property
    def length(self):
        """Length of the meridian."""
        return (self.a * self.basis.w).sum()


def sample(basis: SplineBasis, P, u) -> tuple[np.ndarray, np.ndarray]:
    """(r, z) of the curve at parameters ``u`` (any shape, clipped to [0, 1])."""
    u = np.asarray(u, dtype=float)
    P = as_points(P, basis.n)
    B = basis.evaluate(u.ravel(), 0)[0]
    return (B @ P[0]).reshape(u.shape), (B @ P[1]).reshape(u.shape)
