"""B-spline basis on an open uniform knot vector, tabulated at Gauss-Legendre points.

The parameter interval [0, 1] is cut into ``elements`` equal knot spans. On span ``e`` the
``degree + 1`` basis functions ``e, e+1, ..., e+degree`` are non-zero, so every array below is
shaped (elements, quadrature points per span, degree + 1) and the global index of local function
``j`` on span ``e`` is ``conn[e, j] = e + j``.

Values come from :class:`scipy.interpolate.BSpline` evaluated with identity coefficients (one
column per basis function); ``tests/spline_ref/test_basis.py`` verifies partition of unity,
polynomial reproduction and the derivatives against an independent Cox-de Boor recursion.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from scipy.interpolate import BSpline


def open_uniform_knots(elements: int, degree: int) -> np.ndarray:
    """Knot vector with ``degree + 1`` repeated end knots and ``elements`` equal spans."""
    inner = np.linspace(0.0, 1.0, elements + 1)
    return np.concatenate([np.zeros(degree), inner, np.ones(degree)])


@dataclass(frozen=True)
class SplineBasis:
    """Open uniform B-spline basis of ``degree`` with ``elements`` spans.

    ``nquad`` Gauss-Legendre points per span (default ``degree + 2``). ``nderiv`` derivatives are
    tabulated (default 3).
    """

    elements: int
    degree: int
    nquad: int | None = None
    nderiv: int = 3

    def __post_init__(self):
        if self.degree < 1:
            raise ValueError(f"degree must be >= 1, got {self.degree}")
        if self.elements < 1:
            raise ValueError(f"elements must be >= 1, got {self.elements}")
        if self.nquad is None:
            object.__setattr__(self, "nquad", self.degree + 2)

    # ------------------------------------------------------------------ layout
    @property
    def n(self) -> int:
        """Number of basis functions (control points)."""
        return self.elements + self.degree

    @cached_property
    def knots(self) -> np.ndarray:
        return open_uniform_knots(self.elements, self.degree)

    @cached_property
    def conn(self) -> np.ndarray:
        """(elements, degree+1) global indices of the functions alive on each span."""
        return np.arange(self.elements)[:, None] + np.arange(self.degree + 1)[None, :]

    # -------------------------------------------------------------- quadrature
    @cached_property
    def _gauss(self):
        x, w = np.polynomial.legendre.leggauss(self.nquad)
        h = 1.0 / self.elements
        left = np.arange(self.elements) * h
        u = left[:, None] + 0.5 * h * (x[None, :] + 1.0)
        wq = np.broadcast_to(0.5 * h * w, u.shape).copy()
        return u, wq

    @property
    def u(self) -> np.ndarray:
        """(elements, nquad) quadrature points; none lies on a pole."""
        return self._gauss[0]

    @property
    def w(self) -> np.ndarray:
        """(elements, nquad) quadrature weights in u (sum to 1)."""
        return self._gauss[1]

    @cached_property
    def N(self) -> np.ndarray:
        """(nderiv+1, elements, nquad, degree+1): derivative d of local function j at point q."""
        u = self.u.ravel()
        full = self.evaluate(u, self.nderiv)  # (nderiv+1, npts, n)
        e = np.repeat(np.arange(self.elements), self.nquad)
        cols = e[:, None] + np.arange(self.degree + 1)[None, :]
        loc = np.take_along_axis(full, cols[None, :, :], axis=2)
        return loc.reshape(self.nderiv + 1, self.elements, self.nquad, self.degree + 1)

    # ------------------------------------------------------------- evaluation
    def evaluate(self, u, nderiv: int = 0) -> np.ndarray:
        """Dense (nderiv+1, len(u), n) table of all basis functions and derivatives at ``u``."""
        u = np.clip(np.asarray(u, dtype=float).ravel(), 0.0, 1.0)
        spl = BSpline(self.knots, np.eye(self.n), self.degree, extrapolate=False)
        out = np.empty((nderiv + 1, u.size, self.n))
        out[0] = spl(u)
        for d in range(1, nderiv + 1):
            out[d] = spl.derivative(d)(u) if d <= self.degree else 0.0
        return np.nan_to_num(out)

    def greville(self) -> np.ndarray:
        """Greville abscissae (n,): the parameters associated with each control point."""
        t, p = self.knots, self.degree
        return np.array([t[i + 1 : i + p + 1].mean() for i in range(self.n)])

    def interpolate(self, fun) -> np.ndarray:
        """Control values (n,) of the spline interpolating ``fun`` at the Greville abscissae."""
        g = self.greville()
        A = self.evaluate(g, 0)[0]
        return np.linalg.solve(A, fun(g))
