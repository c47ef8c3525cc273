"""Geometric checks and pointwise curvature of a sampled meridian (r, z), south to north pole.

:func:`problem` says what is wrong with a meridian as the generating curve of a vesicle (None if
nothing): non-finite samples, an open curve (a pole off the axis), a curve that touches or crosses
the axis between the poles (r <= 0 there), or one that crosses itself (two non-adjacent segments
of the polyline intersect). The driver calls it on the initial shape (a problem is bad input,
ValueError) and at every output time (a problem is a numerical failure of the run).

:func:`mean_curvature` is H = k1 + k2 (PHYSICS.md: k1 = b / a^3, k2 = z' / (r a), sphere of
radius R: H = 2/R) from the samples alone, by second-order finite differences in the sample
index (np.gradient), with the pole limit k2 -> k1. It is the fallback for models that give no
fields of their own; its error is O(du^2), at the poles too (measured in the tests on a
non-uniformly parametrised ellipse: 4.4e-3, 1.1e-3, 2.8e-4 inside and 1.7e-2, 4.3e-3, 1.1e-3 at
the poles for 101, 201, 401 samples).
"""
from __future__ import annotations

import numpy as np

#: a pole counts as on the axis when |r| <= AXIS_TOL * (max r)
AXIS_TOL = 1e-8


def _segments_cross(p):
    """(m-1, m-1) bool: segment i = (p[i], p[i+1]) and segment j properly intersect or touch,
    for |i - j| >= 2 (neighbours share a vertex and are left out)."""
    a, b = p[:-1], p[1:]
    d = b - a

    def orient(o, dv, x):  # sign of cross(dv, x - o), broadcast (i, j)
        return np.sign(dv[:, None, 0] * (x[None, :, 1] - o[:, None, 1])
                       - dv[:, None, 1] * (x[None, :, 0] - o[:, None, 0]))

    o1 = orient(a, d, a)    # side of a_j relative to segment i
    o2 = orient(a, d, b)    # side of b_j relative to segment i
    # o3/o4: side of a_i, b_i relative to segment j (transpose of the same table)
    o3, o4 = o1.T, o2.T
    # straddling both ways, and (necessary for any contact, and what decides collinear or
    # nearly collinear pairs whose orientation signs are round-off) overlapping bounding boxes
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    boxes = np.all((lo[:, None, :] <= hi[None, :, :]) & (lo[None, :, :] <= hi[:, None, :]),
                   axis=-1)
    cross = (o1 * o2 <= 0) & (o3 * o4 <= 0) & boxes
    n = len(a)
    i, j = np.indices((n, n))
    return cross & (np.abs(i - j) >= 2)


def problem(r, z) -> str | None:
    """What makes the meridian (r, z) ((m,) arrays, south to north) unusable, or None."""
    r, z = np.asarray(r, dtype=float), np.asarray(z, dtype=float)
    if r.ndim != 1 or r.shape != z.shape or r.size < 3:
        return "the meridian needs at least 3 samples of (r, z)"
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(z))):
        return "the meridian has non-finite points (NaN or infinity)"
    scale = max(np.abs(r).max(), np.ptp(z), 1e-300)
    for end, name in ((0, "south"), (-1, "north")):
        if abs(r[end]) > AXIS_TOL * scale:
            return (f"the curve is open: its {name} pole is off the axis "
                    f"(r = {r[end]:.3g} R0)")
    inner = r[1:-1]
    if np.any(inner <= 0):
        k = int(np.argmax(inner <= 0)) + 1
        return (f"the curve touches or crosses the axis between the poles (r = {r[k]:.3g} R0 "
                f"at sample {k} of {r.size}, z = {z[k]:.4g} R0)")
    hit = _segments_cross(np.stack([r, z], 1))
    if hit.any():
        i, j = map(int, np.argwhere(hit)[0])
        return (f"the curve crosses itself (segments {i} and {j} of {r.size - 1}, near "
                f"(r, z) = ({r[i]:.4g}, {z[i]:.4g}) R0)")
    return None


def mean_curvature(r, z):
    """(m,) H = k1 + k2 at the samples by finite differences in the sample index (module doc)."""
    r, z = np.asarray(r, dtype=float), np.asarray(z, dtype=float)
    r1, z1 = np.gradient(r, edge_order=2), np.gradient(z, edge_order=2)
    r2, z2 = np.gradient(r1, edge_order=2), np.gradient(z1, edge_order=2)
    a = np.hypot(r1, z1)
    k1 = (-r2 * z1 + r1 * z2) / a**3
    with np.errstate(divide="ignore", invalid="ignore"):
        k2 = z1 / (r * a)
    k2[[0, -1]] = k1[[0, -1]]
    return k1 + k2
