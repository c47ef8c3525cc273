"""The B-spline tables against an independent Cox-de Boor recursion and basic identities."""
import numpy as np
import pytest

from spline_ref.basis import SplineBasis


def cox_de_boor(t, p, i, u):
    """N_{i,p}(u) by the textbook recursion (right-continuous; u = 1 handled by the caller)."""
    if p == 0:
        return np.where((t[i] <= u) & (u < t[i + 1]), 1.0, 0.0)
    out = np.zeros_like(u)
    if t[i + p] > t[i]:
        out += (u - t[i]) / (t[i + p] - t[i]) * cox_de_boor(t, p - 1, i, u)
    if t[i + p + 1] > t[i + 1]:
        out += (t[i + p + 1] - u) / (t[i + p + 1] - t[i + 1]) * cox_de_boor(t, p - 1, i + 1, u)
    return out


@pytest.mark.parametrize("degree", [3, 4, 5, 6])
def test_values_and_derivatives_match_recursion(degree):
    basis = SplineBasis(5, degree)
    t, n = basis.knots, basis.n
    u = basis.u.ravel()
    ref = np.array([cox_de_boor(t, degree, i, u) for i in range(n)]).T
    tab = basis.evaluate(u, 3)
    np.testing.assert_allclose(tab[0], ref, atol=1e-14)
    # derivatives: central differences of the recursion
    h = 1e-5
    for d in (1, 2):
        fd = np.array([
            (cox_de_boor(t, degree, i, u + h) - cox_de_boor(t, degree, i, u - h)) / (2 * h)
            if d == 1 else
            (cox_de_boor(t, degree, i, u + h) - 2 * cox_de_boor(t, degree, i, u)
             + cox_de_boor(t, degree, i, u - h)) / h**2
            for i in range(n)]).T
        np.testing.assert_allclose(tab[d], fd, atol=(1e-7 if d == 1 else 1e-3) * np.abs(fd).max())


@pytest.mark.parametrize("degree", [3, 4, 5])
def test_local_tables(degree):
    basis = SplineBasis(9, degree)
    N = basis.N
    assert N.shape == (4, 9, basis.nquad, degree + 1)
    np.testing.assert_allclose(N[0].sum(-1), 1.0, atol=1e-14)  # partition of unity
    np.testing.assert_allclose(N[1:].sum(-1), 0.0, atol=1e-10)
    # polynomial reproduction: sum_i greville_i N_i(u) = u, and derivative 1
    g = basis.greville()[basis.conn]  # (e, p+1)
    np.testing.assert_allclose(np.einsum("eqj,ej->eq", N[0], g), basis.u, atol=1e-14)
    np.testing.assert_allclose(np.einsum("eqj,ej->eq", N[1], g), 1.0, atol=1e-12)
    assert abs(basis.w.sum() - 1.0) < 1e-14
    assert basis.u.min() > 0 and basis.u.max() < 1  # no quadrature point on a pole


def test_bad_arguments():
    with pytest.raises(ValueError):
        SplineBasis(0, 3)
    with pytest.raises(ValueError):
        SplineBasis(4, 0)
