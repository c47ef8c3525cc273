"""Meridian (r(u), z(u)) as two cubic Hermite fields on a 1D mesh of u in [0, 1].

DOF vector ``x`` (shape (ndof,)): the r-field DOFs then the z-field DOFs, each in the scikit-fem
numbering of :class:`~membrane_fem.element.ElementLineHermiteRef` (per node: value, d/du).
Pole regularity r = 0 and z' = 0 at u = 0 and u = 1 are four DOFs held at zero
(``HermiteCurve.fixed``); every other DOF is free.

Quantities at quadrature points are collected once per configuration in :class:`Geometry`
(arrays of shape (nelems, nqp)); the "jet" ``q = (r, r', r'', z, z', z'')`` (shape
(6, nelems, nqp)) is what the functionals are written in.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from skfem import Basis, MeshLine

from membrane_fem.element import ElementLineHermiteRef, hermite_reference

#: default Gauss order (exact for polynomials of this degree); measured in tests/membrane_fem
DEFAULT_INTORDER = 11


def make_nodes(elements: int, grading: float = 0.0) -> np.ndarray:
    """Mesh nodes on [0, 1], shape (elements + 1,), symmetric about u = 1/2.

    ``grading = 0`` is uniform; otherwise uniform s maps to u = s - grading sin(2 pi s) / (2 pi):
    ``0 < grading < 1`` refines toward both poles (element size there (1 - grading) times the
    mean), ``-1 < grading < 0`` toward the equator u = 1/2.
    """
    if elements < 2:
        raise ValueError(f"need at least 2 elements, got {elements}")
    if not -1.0 < grading < 1.0:
        raise ValueError(f"grading must lie in (-1, 1), got {grading}")
    s = np.linspace(0.0, 1.0, elements + 1)
    u = s - grading * np.sin(2.0 * np.pi * s) / (2.0 * np.pi)
    u[0], u[-1] = 0.0, 1.0
    return u


class HermiteCurve:
    """Discretisation of the meridian: mesh, basis, DOF layout and pole conditions."""

    def __init__(self, nodes: np.ndarray, intorder: int = DEFAULT_INTORDER):
        nodes = np.asarray(nodes, dtype=float)
        if nodes.ndim != 1 or nodes.size < 3 or nodes[0] != 0.0 or nodes[-1] != 1.0 \
                or np.any(np.diff(nodes) <= 0.0):
            raise ValueError("nodes must increase strictly from 0 to 1 (at least 2 elements)")
        self.nodes = nodes
        self.mesh = MeshLine(nodes)
        self.basis = Basis(self.mesh, ElementLineHermiteRef(), intorder=intorder)
        self.intorder = intorder
        self.nfield = self.basis.N  # DOFs of one field, 2 (elements + 1)
        self.ndof = 2 * self.nfield
        nd = self.basis.nodal_dofs  # (2, nnodes): value dofs, slope dofs
        first, last = 0, nodes.size - 1
        self.r_value = nd[0]
        self.r_slope = nd[1]
        self.z_value = nd[0] + self.nfield
        self.z_slope = nd[1] + self.nfield
        self.fixed = np.array([self.r_value[first], self.r_value[last],
                               self.z_slope[first], self.z_slope[last]])
        self.free = np.setdiff1d(np.arange(self.ndof), self.fixed)
        self.south = (self.z_value[first], self.r_value[first])
        self.north = (self.z_value[last], self.r_value[last])

    @property
    def elements(self) -> int:
        return self.nodes.size - 1

    def full(self, y: np.ndarray) -> np.ndarray:
        """Free DOFs (shape (nfree,)) -> full DOF vector with the pole conditions (shape (ndof,))."""
        x = np.zeros(self.ndof, dtype=np.result_type(y, float))
        x[self.free] = y
        return x

    def jet(self, x: np.ndarray) -> np.ndarray:
        """(r, r', r'', z, z', z'') at the quadrature points, shape (6, nelems, nqp)."""
        x = np.asarray(x)
        b = self.basis
        ed = b.element_dofs  # (4, nelems)
        out = []
        for field in (x[:self.nfield], x[self.nfield:]):
            loc = field[ed]  # (4, nelems)
            val = sum(loc[i][:, None] * np.asarray(b.basis[i][0]) for i in range(4))
            d1 = sum(loc[i][:, None] * b.basis[i][0].grad[0] for i in range(4))
            d2 = sum(loc[i][:, None] * b.basis[i][0].hess[0, 0] for i in range(4))
            out += [val, d1, d2]
        return np.array(out)

    def sample(self, x: np.ndarray, u) -> tuple[np.ndarray, np.ndarray]:
        """r(u), z(u) at parameters ``u`` in [0, 1] (any shape), evaluated exactly."""
        u = np.asarray(u, dtype=float)
        if np.any(u < 0.0) or np.any(u > 1.0):
            raise ValueError("u must lie in [0, 1]")
        flat = u.ravel()
        k = np.clip(np.searchsorted(self.nodes, flat, side="right") - 1, 0, self.elements - 1)
        h = self.nodes[k + 1] - self.nodes[k]
        xi = (flat - self.nodes[k]) / h
        val, _, _ = hermite_reference(xi)  # (4, n)
        scale = np.array([np.ones_like(h), h, np.ones_like(h), h])
        ed = self.basis.element_dofs[:, k]  # (4, n)
        r = np.sum(x[:self.nfield][ed] * scale * val, axis=0)
        z = np.sum(x[self.nfield:][ed] * scale * val, axis=0)
        return r.reshape(u.shape), z.reshape(u.shape)

    def evaluate(self, x: np.ndarray, u) -> tuple[np.ndarray, ...]:
        """(r, z, dr/du, dz/du) at parameters ``u`` in [0, 1], 1D array (n,) each, exactly."""
        flat = np.asarray(u, dtype=float).ravel()
        if np.any(flat < 0.0) or np.any(flat > 1.0):
            raise ValueError("u must lie in [0, 1]")
        k = np.clip(np.searchsorted(self.nodes, flat, side="right") - 1, 0, self.elements - 1)
        h = self.nodes[k + 1] - self.nodes[k]
        val, d1, _ = hermite_reference((flat - self.nodes[k]) / h)  # (4, n)
        scale = np.array([np.ones_like(h), h, np.ones_like(h), h])
        ed = self.basis.element_dofs[:, k]  # (4, n)
        out = []
        for fld in (x[:self.nfield], x[self.nfield:]):
            c = fld[ed] * scale
            out.append((np.sum(c * val, axis=0), np.sum(c * d1, axis=0) / h))
        return out[0][0], out[1][0], out[0][1], out[1][1]

    def interpolate(self, curve) -> np.ndarray:
        """Hermite interpolant of an analytic meridian.

        ``curve(u)`` returns (r, z, dr/du, dz/du) at the nodes; the pole DOFs are set to exactly
        zero. Returns the full DOF vector, shape (ndof,).
        """
        r, z, dr, dz = (np.asarray(c, dtype=float) for c in curve(self.nodes))
        x = np.zeros(self.ndof)
        x[self.r_value], x[self.r_slope] = r, dr
        x[self.z_value], x[self.z_slope] = z, dz
        x[self.fixed] = 0.0
        return x


@dataclass(frozen=True)
class Geometry:
    """Geometry at the quadrature points (arrays of shape (nelems, nqp); lengths in R0 = 1 units).

    ``dS`` is the area element per unit u (2 pi r a); ``dx`` the quadrature weights in u.
    """

    r: np.ndarray
    dr: np.ndarray
    z: np.ndarray
    dz: np.ndarray
    a: np.ndarray
    b: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    H: np.ndarray
    dS: np.ndarray
    dx: np.ndarray

    @classmethod
    def of(cls, curve: HermiteCurve, x: np.ndarray) -> "Geometry":
        r, dr, ddr, z, dz, ddz = curve.jet(x)
        a = np.sqrt(dr * dr + dz * dz)
        b = -ddr * dz + dr * ddz
        k1 = b / a**3
        k2 = dz / (r * a)
        return cls(r=r, dr=dr, z=z, dz=dz, a=a, b=b, k1=k1, k2=k2, H=k1 + k2,
                   dS=2.0 * np.pi * r * a, dx=curve.basis.dx)

    @property
    def K(self) -> np.ndarray:
        return self.k1 * self.k2
