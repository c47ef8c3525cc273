"""Dense, vectorised assembly on the jet slots for the flow's hot path.

The same integrals as :func:`membrane_fem.functionals.assemble_gradient` and
:func:`~membrane_fem.functionals.assemble_hessian` (scikit-fem ``LinearForm`` / ``BilinearForm``
on the Hermite basis; tests/membrane_fem/test_dissipation.py checks the two agree to round-off),
written as einsums over (element, quadrature point) with the basis tabulated once per mesh:

    vector(G)_I     = int sum_s G_s dq_s/dx_I du                 G (6, nelems, nqp)
    matrix(C)_IJ    = int sum_st C_st dq_s/dx_I dq_t/dx_J du      C (6, 6, nelems, nqp)
    mixed(Psi, G)_kI = int psi_k sum_s G_s dq_s/dx_I du           (pressure rows k)

with q = (r, r', r'', z, z', z'') and x the full DOF vector (ndof,). Results are dense numpy
arrays (ndof <= a few hundred here, so dense LU beats sparse bookkeeping).
"""
from __future__ import annotations

import numpy as np

from membrane_fem.functionals import _slots


class Tabulation:
    """Hermite basis of a :class:`~membrane_fem.geometry.HermiteCurve` on its quadrature points.

    ``phi`` (6, 8, nelems, nqp): jet slot s of local basis function j (j < 4: r-field DOFs,
    j >= 4: z-field DOFs); ``dofs`` (8, nelems) their global indices; ``dx`` (nelems, nqp).
    """

    def __init__(self, curve):
        b = curve.basis
        self.curve = curve
        self.ndof = curve.ndof
        self.dx = b.dx
        nel, nqp = b.dx.shape
        self.shape = (nel, nqp)
        phi = np.zeros((6, 8, nel, nqp))
        for k in range(4):
            s = _slots(b.basis[k][0])
            for i in range(3):
                phi[i, k] = s[i]
                phi[3 + i, 4 + k] = s[i]
        self.phi = phi
        ed = b.element_dofs  # (4, nelems)
        self.dofs = np.concatenate([ed, ed + curve.nfield])  # (8, nelems)
        self._pair = (self.dofs[:, None, :] * self.ndof + self.dofs[None, :, :])  # (8, 8, nel)

    def vector(self, G: np.ndarray) -> np.ndarray:
        return self.scatter_vector(self.local_vectors(G))

    def vector_extended(self, G: np.ndarray) -> np.ndarray:
        """:meth:`vector` with the element integrals and their sum into the DOFs carried in
        ``G``'s precision (np.longdouble for :func:`membrane_fem.dynamics.energy_gradient`;
        ``np.bincount`` would round its weights to float64)."""
        loc = self.local_vectors(G)
        out = np.zeros(self.ndof, dtype=loc.dtype)
        np.add.at(out, self.dofs.ravel(), loc.ravel())
        return out

    def scatter_vector(self, loc: np.ndarray) -> np.ndarray:
        """(ndof,) sum of the element vectors loc (8, nelems)."""
        return np.bincount(self.dofs.ravel(), weights=loc.ravel(), minlength=self.ndof)

    def matrix(self, C: np.ndarray) -> np.ndarray:
        """Dense (ndof, ndof) matrix of the quadratic form with slot coefficients C."""
        tmp = np.einsum("steq,tjeq->sjeq", C * self.dx, self.phi)
        return self.scatter(np.einsum("sieq,sjeq->ije", self.phi, tmp))

    def local_vectors(self, G: np.ndarray) -> np.ndarray:
        """(8, nelems): each element's int sum_s G_s phi_s,j du (the element vectors that
        :meth:`vector` sums into the DOFs)."""
        return np.einsum("seq,sjeq->je", G * self.dx, self.phi)

    def scatter(self, loc: np.ndarray) -> np.ndarray:
        """Dense (ndof, ndof) sum of the element matrices loc (8, 8, nelems)."""
        out = np.bincount(self._pair.ravel(), weights=loc.ravel(), minlength=self.ndof**2)
        return out.reshape(self.ndof, self.ndof)

    def mixed(self, psi: np.ndarray, pdofs: np.ndarray, npress: int, G: np.ndarray) -> np.ndarray:
        """Dense (npress, ndof): rows the pressure functions psi (nloc, nelems, nqp) with global
        indices pdofs (nloc, nelems), columns the DOFs, weight G (6, nelems, nqp)."""
        gphi = np.einsum("seq,sjeq->jeq", G * self.dx, self.phi)  # (8, nel, nqp)
        loc = np.einsum("keq,jeq->kje", psi, gphi)  # (nloc, 8, nel)
        idx = pdofs[:, None, :] * self.ndof + self.dofs[None, :, :]
        out = np.bincount(idx.ravel(), weights=loc.ravel(), minlength=npress * self.ndof)
        return out.reshape(npress, self.ndof)
