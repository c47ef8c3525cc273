"""Exact gradients and Hessians of the functionals against complex steps and finite differences,
and the invariances of the energy."""
import numpy as np
import pytest

from spline_ref import functionals as F
from spline_ref.basis import SplineBasis
from spline_ref.geometry import Geometry
from spline_ref.testing import wobbly_curve

FUNCTIONALS = {
    "area": F.area(),
    "volume": F.volume(),
    "zmoment": F.zmoment(),
    "energy": F.energy(C0=0.0),
    "energy_c0": F.energy(C0=1.3, kappa=0.7),
    "parametrisation": F.parametrisation(),
    "graded_parametrisation": F.parametrisation(ell=0.3, delta=0.2),
}






@pytest.mark.parametrize("degree", [3, 4, 5])
@pytest.mark.parametrize("name", list(FUNCTIONALS))
def test_gradient_against_complex_step(name, degree):
    basis = SplineBasis(7, degree)
    fun = FUNCTIONALS[name]
    P = wobbly_curve(basis)
    g = fun.gradient(Geometry(basis, P))
    h = 1e-30
    cs = np.empty_like(g)
    for i in range(P.size):
        Pc = P.astype(complex)
        Pc[i] += 1j * h
        cs[i] = fun.value(Geometry(basis, Pc)).imag / h
    np.testing.assert_allclose(g, cs, rtol=1e-12, atol=1e-12 * np.abs(cs).max())


@pytest.mark.parametrize("degree", [3, 4, 5])
@pytest.mark.parametrize("name", list(FUNCTIONALS))
def test_hessian_against_complex_step_of_gradient(name, degree):
    """The Hessian (complex step inside the density) against a complex step of the whole
    assembled gradient, and against central differences of it."""
    basis = SplineBasis(6, degree)
    fun = FUNCTIONALS[name]
    P = wobbly_curve(basis, seed=1)
    H = fun.hessian(Geometry(basis, P))
    np.testing.assert_allclose(H, H.T, atol=1e-12 * np.abs(H).max())
    hc = 1e-30
    Hc = np.empty_like(H)
    Hfd = np.empty_like(H)
    eps = 1e-6
    for i in range(P.size):
        Pc = P.astype(complex)
        Pc[i] += 1j * hc
        Hc[:, i] = fun.gradient(Geometry(basis, Pc)).imag / hc
        Pp, Pm = P.copy(), P.copy()
        Pp[i] += eps
        Pm[i] -= eps
        Hfd[:, i] = (fun.gradient(Geometry(basis, Pp)) - fun.gradient(Geometry(basis, Pm))) / (2 * eps)
    scale = np.abs(H).max()
    np.testing.assert_allclose(H, Hc, atol=1e-11 * scale)
    np.testing.assert_allclose(H, Hfd, atol=1e-6 * scale)


def test_energy_invariances():
    """E is invariant under translation along z and under scaling (c0 = 0), S scales as L^2,
    V as L^3; with C0 != 0, E(L P; C0/L) = E(P; C0)."""
    basis = SplineBasis(12, 4)
    P = wobbly_curve(basis, seed=2)
    g = Geometry(basis, P)
    E = F.energy().value(g)
    shifted = P.copy()
    shifted[basis.n:] += 3.7
    assert abs(F.energy().value(Geometry(basis, shifted)) - E) < 1e-13 * E
    L = 2.3
    gL = Geometry(basis, L * P)
    assert abs(F.energy().value(gL) - E) < 1e-13 * E
    assert abs(gL.area - L**2 * g.area) < 1e-13 * gL.area
    assert abs(gL.volume - L**3 * g.volume) < 1e-13 * abs(gL.volume)
    E1 = F.energy(C0=0.8).value(g)
    assert abs(F.energy(C0=0.8 / L).value(gL) - E1) < 1e-13 * E1


def test_energy_reparametrisation_invariance():
    """The same circle parametrised two ways gives the same E, S, V up to the discretisation error,
    which falls at the interpolation order as the mesh is refined."""
    errs = []
    for nel in (16, 32, 64):
        basis = SplineBasis(nel, 4)
        vals = []
        for warp in (0.0, 0.15):
            th = lambda u: np.pi * (u + warp * np.sin(2 * np.pi * u) / (2 * np.pi) * 2)
            R = basis.interpolate(lambda u: np.sin(th(u)))
            Z = basis.interpolate(lambda u: -0.7 * np.cos(th(u)))
            g = Geometry(basis, np.concatenate([R, Z]))
            vals.append(np.array([F.energy().value(g), g.area, g.volume]))
        errs.append(np.abs(vals[0] - vals[1]).max())
    rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert errs[-1] < 1e-7
    assert np.all(rates > 3.5)


def test_sphere_values():
    """Interpolated unit circle: S -> 4 pi, V -> 4 pi / 3, E -> 8 pi (and 8 pi (1 - C0/2)^2)."""
    basis = SplineBasis(48, 5)
    R = basis.interpolate(lambda u: np.sin(np.pi * u))
    Z = basis.interpolate(lambda u: -np.cos(np.pi * u))
    g = Geometry(basis, np.concatenate([R, Z]))
    assert abs(g.area / (4 * np.pi) - 1) < 1e-11
    assert abs(g.volume / (4 * np.pi / 3) - 1) < 1e-11
    assert abs(F.energy().value(g) / (8 * np.pi) - 1) < 1e-12
    c0 = 0.6
    assert abs(F.energy(C0=c0).value(g) / (8 * np.pi) - (1 - c0 / 2) ** 2) < 1e-10
    np.testing.assert_allclose(g.H, 2.0, atol=1e-7)
