"""Linear conditions on the control points: pole regularity and the axial translation.

With an open knot vector the curve interpolates its end control points and its end tangent is
along the first (last) control-polygon leg, so regularity at the poles,

    r(0) = r(1) = 0,   z'(0) = z'(1) = 0,

is exactly ``r_0 = r_{n-1} = 0``, ``z_1 = z_0`` and ``z_{n-2} = z_{n-1}`` (seed 3.1.3, "Boundary
conditions"). The functionals are invariant under translation along z; statics removes that null
direction by pinning ``z_0 = 0``. Dynamics can use the same conditions either as rows of a
constraint matrix (:func:`pole_rows`) or eliminated through a null-space map (:func:`pole_map`).
"""
from __future__ import annotations

import numpy as np


def pole_rows(n: int) -> np.ndarray:
    """(4, 2n) matrix C with C P = 0 expressing pole regularity; P = [r_0..r_{n-1}, z_0..z_{n-1}]."""
    C = np.zeros((4, 2 * n))
    C[0, 0] = 1.0
    C[1, n - 1] = 1.0
    C[2, n + 1], C[2, n] = 1.0, -1.0
    C[3, 2 * n - 2], C[3, 2 * n - 1] = 1.0, -1.0
    return C


def pole_map(n: int, fix_translation: bool = True) -> np.ndarray:
    """(2n, m) matrix T: every P = T x satisfies pole regularity (and z_0 = 0 if asked).

    Columns: r_1 .. r_{n-2}; then the z groups {z_0, z_1} (unless translation is fixed),
    z_2 .. z_{n-3}, {z_{n-2}, z_{n-1}}.
    """
    if n < 5:
        raise ValueError(f"need at least 5 control points for two regular poles, got {n}")
    cols = []
    for i in range(1, n - 1):
        cols.append([i])
    if not fix_translation:
        cols.append([n, n + 1])
    for i in range(2, n - 2):
        cols.append([n + i])
    cols.append([2 * n - 2, 2 * n - 1])
    T = np.zeros((2 * n, len(cols)))
    for k, rows in enumerate(cols):
        T[rows, k] = 1.0
    return T
