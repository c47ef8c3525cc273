"""ElementLineHermiteRef against skfem.ElementLineHermite, and the library element's pitfalls."""
import numpy as np
import pytest
from skfem import Basis, BilinearForm, ElementLineHermite, MeshLine

from membrane_fem.element import ElementLineHermiteRef, hermite_reference


@BilinearForm
def _all_derivatives(u, v, w):
    return u * v + u.grad[0] * v.grad[0] + u.hess[0, 0] * v.hess[0, 0]


def _matrix(mesh, element):
    return _all_derivatives.assemble(Basis(mesh, element, intorder=8)).toarray()


@pytest.mark.parametrize("nodes", [np.linspace(0.0, 1.0, 5), np.array([0.0, 0.1, 0.35, 0.7, 1.0])])
def test_matches_library_on_coarse_meshes(nodes):
    mesh = MeshLine(nodes)
    ref = _matrix(mesh, ElementLineHermiteRef())
    lib = _matrix(mesh, ElementLineHermite())
    assert np.max(np.abs(ref - lib)) < 1e-13 * np.max(np.abs(ref))


def _cubic_dofs(basis, c, nodes):
    """Hermite DOFs (value, slope per node) of the cubic polynomial with coefficients c."""
    p = np.polynomial.Polynomial(c)
    x = np.zeros(basis.N)
    x[basis.nodal_dofs[0]] = p(nodes)
    x[basis.nodal_dofs[1]] = p.deriv()(nodes)
    return p, x


@pytest.mark.parametrize("offset, n", [(0.0, 512), (1000.0, 64)])
def test_reproduces_cubics_exactly_on_fine_and_offset_meshes(offset, n):
    nodes = offset + np.linspace(0.0, 1.0, n + 1)
    basis = Basis(MeshLine(nodes), ElementLineHermiteRef(), intorder=6)
    p, x = _cubic_dofs(basis, [0.3, -1.0, 2.0, 1.5], nodes - offset)
    f = basis.interpolate(x)
    X = basis.mapping.F(basis.X)[0] - offset  # quadrature points (nelems, nqp)
    # X itself carries the rounding of x + offset: ulp(offset) times |p'| <= 8
    tol = 1e-13 + 8.0 * np.spacing(offset) * 8.0
    assert np.max(np.abs(np.asarray(f) - p(X))) < tol
    assert np.max(np.abs(f.grad[0] - p.deriv()(X))) < 1e-11
    assert np.max(np.abs(f.hess[0, 0] - p.deriv(2)(X))) < 1e-8  # second derivative ~ 1/h^2 rounding


def test_library_element_loses_digits_where_ours_does_not():
    """The measured pitfall: global-coordinate Vandermonde inversion on an offset mesh."""
    mesh = MeshLine(1000.0 + np.linspace(0.0, 1.0, 65))
    ref = _matrix(mesh, ElementLineHermiteRef())
    lib = _matrix(mesh, ElementLineHermite())
    shifted = _matrix(MeshLine(np.linspace(0.0, 1.0, 65)), ElementLineHermiteRef())
    scale = np.max(np.abs(ref))
    assert np.max(np.abs(ref - shifted)) < 1e-12 * scale  # ours is translation invariant
    assert np.max(np.abs(lib - ref)) > 1e-11 * scale  # the library's is not (measured 5e-10)


def test_library_instance_reused_on_second_mesh_is_wrong_ours_is_right():
    """An ElementLineHermite instance caches its inverse Vandermonde on the first mesh."""
    m1, m2 = MeshLine(np.linspace(0.0, 1.0, 5)), MeshLine(np.linspace(0.0, 2.0, 5))
    lib = ElementLineHermite()
    _matrix(m1, lib)
    reused = _matrix(m2, lib)
    fresh = _matrix(m2, ElementLineHermite())
    ours = ElementLineHermiteRef()
    _matrix(m1, ours)
    ours_reused = _matrix(m2, ours)
    scale = np.max(np.abs(fresh))
    assert np.max(np.abs(reused - fresh)) > 1e-3 * scale  # silently wrong
    assert np.max(np.abs(ours_reused - fresh)) < 1e-13 * scale


def test_reference_functions_are_the_hermite_cardinal_basis():
    val, d1, _ = hermite_reference(np.array([0.0, 1.0]))
    assert np.allclose(val, [[1, 0], [0, 0], [0, 1], [0, 0]])
    assert np.allclose(d1, [[0, 0], [1, 0], [0, 0], [0, 1]])
