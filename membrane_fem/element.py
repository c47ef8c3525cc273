"""Cubic Hermite (C1) line element built in reference coordinates.

``skfem.ElementLineHermite`` is an ``ElementGlobal``: it builds its basis from a power basis in
global coordinates, inverting one Vandermonde matrix per element, and caches that inverse on the
element instance. That loses digits on fine or offset meshes (the Vandermonde matrix of
``1, x, x^2, x^3`` on a short interval far from 0 is ill-conditioned), and an instance reused on a
second mesh keeps the first mesh's inverse, silently giving a wrong basis.

:class:`ElementLineHermiteRef` uses the four reference Hermite cubics on ``xi in [0, 1]``, mapped
affinely: with ``h = x1 - x0`` (the signed element length, ``mapping.DF``),

    phi_0 = H_0(xi),  phi_1 = h H_1(xi),  phi_2 = H_2(xi),  phi_3 = h H_3(xi),
    d/dx = (1/h) d/dxi,

so the DOFs are (u(x0), u'(x0), u(x1), u'(x1)) with u' the GLOBAL derivative, like the library's
element, and nothing mesh-dependent is cached on the instance.
"""
from __future__ import annotations

import numpy as np
from skfem.element import Element
from skfem.element.discrete_field import DiscreteField
from skfem.refdom import RefLine


def hermite_reference(xi: np.ndarray):
    """Reference cubic Hermite functions on [0, 1] and their first two xi-derivatives.

    Returns three arrays of shape (4,) + xi.shape: values, d/dxi, d2/dxi2, in the DOF order
    (value at 0, slope at 0, value at 1, slope at 1).
    """
    xi = np.asarray(xi, dtype=float)
    x2 = xi * xi
    x3 = x2 * xi
    val = np.array([1.0 - 3.0 * x2 + 2.0 * x3,
                    xi - 2.0 * x2 + x3,
                    3.0 * x2 - 2.0 * x3,
                    -x2 + x3])
    d1 = np.array([-6.0 * xi + 6.0 * x2,
                   1.0 - 4.0 * xi + 3.0 * x2,
                   6.0 * xi - 6.0 * x2,
                   -2.0 * xi + 3.0 * x2])
    d2 = np.array([-6.0 + 12.0 * xi,
                   -4.0 + 6.0 * xi,
                   6.0 - 12.0 * xi,
                   -2.0 + 6.0 * xi])
    return val, d1, d2


class ElementLineHermiteRef(Element):
    """H2-conforming cubic Hermite line element, 4 DOFs, basis evaluated in reference coordinates."""

    nodal_dofs = 2
    maxdeg = 3
    dofnames = ["u", "u_x"]
    doflocs = np.array([[0.0], [0.0], [1.0], [1.0]])
    refdom = RefLine

    def gbasis(self, mapping, X, i, tind=None):
        if X.ndim != 2:
            raise NotImplementedError("ElementLineHermiteRef needs reference points of shape (1, nqp)")
        if not 0 <= i < 4:
            self._index_error()
        val, d1, d2 = hermite_reference(X[0])  # each (4, nqp)
        h = mapping.DF(X, tind)[0, 0]  # (nelems, nqp), constant along each element
        scale = h if i % 2 == 1 else np.ones_like(h)
        return (DiscreteField(
            value=scale * val[i],
            grad=(scale * d1[i] / h)[None],
            hess=(scale * d2[i] / (h * h))[None, None],
        ),)
