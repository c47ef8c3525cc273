"""Initial curves (spheroids, fits) and the classification of a shape into a branch.

Classification looks only at the geometry of the sampled meridian:

* ``sphere``: reduced volume 1 to 1e-6;
* up-down mirror symmetric: ``prolate`` if the z extent exceeds twice the largest radius,
  else ``oblate`` (discocytes included);
* asymmetric with a pole that is not an extreme of z (an invagination): ``stomatocyte``;
* asymmetric with both poles at the extremes of z: ``pear``;
* ``self-intersecting`` if two non-adjacent pieces of the meridian cross.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import brentq
from scipy.spatial import cKDTree

from .basis import SplineBasis
from .geometry import Geometry, sample

S0 = 4.0 * np.pi


def fit_curve(basis: SplineBasis, T: np.ndarray, rfun, zfun, m: int | None = None) -> np.ndarray:
    """Least-squares fit of (rfun(u), zfun(u)) by control points P = T x (pole conditions hold).

    Returns P (2n,), scaled so that the area is 4 pi and shifted so that z_0 = 0.
    """
    m = m or 6 * basis.n
    u = 0.5 - 0.5 * np.cos(np.pi * (np.arange(m) + 0.5) / m)  # clustered at the poles
    B = basis.evaluate(u, 0)[0]
    n = basis.n
    M = np.zeros((2 * m, 2 * n))
    M[:m, :n] = B
    M[m:, n:] = B
    rhs = np.concatenate([rfun(u), zfun(u)])
    rhs[m:] -= zfun(np.zeros(1))[0]
    x = np.linalg.lstsq(M @ T, rhs, rcond=None)[0]
    P = T @ x
    S = Geometry(basis, P).area
    return P * np.sqrt(S0 / S)


def spheroid(basis, T, aspect):
    """Spheroid with z semi-axis / r semi-axis = aspect, area 4 pi, parametrised by arc length
    (the constant speed that the parametrisation penalty asks for)."""
    th = np.linspace(0.0, np.pi, 2001)
    speed = np.sqrt(np.cos(th) ** 2 + (aspect * np.sin(th)) ** 2)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(th))])
    s /= s[-1]

    def theta(u):
        return np.interp(u, s, th)

    return fit_curve(basis, T, lambda u: np.sin(theta(u)), lambda u: -aspect * np.cos(theta(u)))


def reduced_volume(basis, P) -> float:
    g = Geometry(basis, P)
    R0 = np.sqrt(g.area / S0)
    return float(g.volume / (4.0 / 3.0 * np.pi * R0**3))


def spheroid_for_volume(basis, T, v, shape) -> np.ndarray:
    """Prolate (aspect > 1) or oblate (aspect < 1) spheroid of reduced volume v (sphere at v=1)."""
    if v >= 1.0:
        return spheroid(basis, T, 1.0)

    def f(q):
        return reduced_volume(basis, spheroid(basis, T, q)) - v

    if shape == "oblate":
        lo, hi = 0.02, 1.0
    else:
        lo, hi = 1.0, 60.0
    try:
        q = brentq(f, lo, hi, xtol=1e-10)
    except ValueError:
        q = lo if shape == "oblate" else hi
    return spheroid(basis, T, q)


def _segments_cross(r, z) -> bool:
    """True if two non-adjacent segments of the polyline (r, z) intersect."""
    p = np.stack([r, z], axis=1)
    a, b = p[:-1], p[1:]
    m = len(a)
    i, j = np.triu_indices(m, k=2)
    A, B, C, D = a[i], b[i], a[j], b[j]

    def orient(P, Q, R):
        return np.sign((Q[:, 0] - P[:, 0]) * (R[:, 1] - P[:, 1]) - (Q[:, 1] - P[:, 1]) * (R[:, 0] - P[:, 0]))

    hit = (orient(A, B, C) * orient(A, B, D) < 0) & (orient(C, D, A) * orient(C, D, B) < 0)
    return bool(hit.any())


def describe(basis, P, m: int = 801) -> dict:
    """Geometric descriptors of the meridian: extents, symmetry, pole positions, neck radius."""
    u = np.linspace(0.0, 1.0, m)
    r, z = sample(basis, P, u)
    zmin, zmax = z.min(), z.max()
    scale = max(zmax - zmin, r.max())
    sym_u = max(np.abs(r - r[::-1]).max(), np.abs(z + z[::-1] - z[0] - z[-1]).max()) / scale
    if sym_u < 1e-6:
        sym = sym_u
    else:  # the parametrisation may not be mirror symmetric: compare point sets
        uf = np.linspace(0.0, 1.0, 8001)
        rf, zf = sample(basis, P, uf)
        zc = 0.5 * (zf.min() + zf.max())
        tree = cKDTree(np.stack([rf, zf], 1))
        d, _ = tree.query(np.stack([rf, 2 * zc - zf], 1))
        sym = d.max() / scale
    # a neck: a local minimum of r in the interior
    interior = (r[1:-1] < r[:-2]) & (r[1:-1] < r[2:])
    neck = float(r[1:-1][interior].min()) if interior.any() else None
    return {
        "z_extent": float(zmax - zmin), "r_max": float(r.max()), "asymmetry": float(sym),
        "south_is_lowest": bool(z[0] <= zmin + 1e-9 * scale),
        "north_is_highest": bool(z[-1] >= zmax - 1e-9 * scale),
        "self_intersecting": _segments_cross(r, z) or bool((r[1:-1] <= 0).any()),
        "neck_radius": neck,
        "reduced_volume": reduced_volume(basis, P),
    }


def classify(basis, P, c0: float = 0.0) -> str:
    d = describe(basis, P)
    if d["self_intersecting"]:
        return "self-intersecting"
    if abs(d["reduced_volume"] - 1.0) < 1e-6:
        return "sphere"
    if d["asymmetry"] < 1e-3:
        return "prolate" if d["z_extent"] > 2.0 * d["r_max"] else "oblate"
    if d["south_is_lowest"] and d["north_is_highest"]:
        return "pear"
    return "stomatocyte"
