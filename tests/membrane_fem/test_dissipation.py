"""Dissipation matrices of the FEM solver: assembly paths agree, the quadratic forms equal the
pointwise potentials, exact values on the sphere, null spaces and invariances."""
import numpy as np
import pytest

from membrane_fem import dissipation as dis
from membrane_fem import functionals as fn
from membrane_fem.assembly import Tabulation
from membrane_fem.dynamics import unit_sphere
from membrane_fem.geometry import HermiteCurve, make_nodes
from membrane_fem.statics import spheroid


@pytest.fixture(scope="module")
def prolate():
    curve = HermiteCurve(make_nodes(12))
    return curve, spheroid(curve, 0.8, "prolate")


def _velocity(curve, seed=0):
    rng = np.random.default_rng(seed)
    return curve.full(rng.standard_normal(curve.free.size))


def test_dense_assembly_matches_scikit_fem_forms(prolate):
    curve, x = prolate
    tab = Tabulation(curve)
    rng = np.random.default_rng(1)
    C = rng.standard_normal((6, 6) + curve.basis.dx.shape)
    C = C + np.swapaxes(C, 0, 1)
    G = rng.standard_normal((6,) + curve.basis.dx.shape)
    A = fn.assemble_hessian(curve, C).toarray()
    assert np.max(np.abs(tab.matrix(C) - A)) < 1e-12 * np.max(np.abs(A))
    g = fn.assemble_gradient(curve, G)
    assert np.max(np.abs(tab.vector(G) - g)) < 1e-12 * np.max(np.abs(g))


def test_first_derivative_jet_matches_second_derivative_jet(prolate):
    curve, x = prolate
    for name, kw in (("energy", {"c0": 0.7}), ("area", {}), ("volume", {})):
        a, b = fn.jet2(curve, x, name, **kw), fn.jet1(curve, x, name, **kw)
        assert np.array_equal(a.v, b.v) and np.allclose(a.g, b.g, rtol=0, atol=1e-14)


@pytest.mark.parametrize("names", [("l2",), ("membrane",), ("l2", "membrane")])
def test_quadratic_form_equals_pointwise_potential(prolate, names):
    curve, x = prolate
    D = dis.damping(curve, x, names, mu_hat=1.3, mu=0.7).toarray()
    assert np.max(np.abs(D - D.T)) < 1e-13 * np.max(np.abs(D))
    for seed in range(3):
        v = _velocity(curve, seed)
        W = dis.power(curve, x, v, names, mu_hat=1.3, mu=0.7)
        assert abs(0.5 * v @ D @ v - W) < 1e-12 * W


def test_sphere_expansion_exact_values():
    """V = X on the unit sphere: v_n = -1, d_ss = d_phiphi = 1, so W_L2 = (1/2) 4 pi and
    W_mem = mu 2 4 pi; Hermite interpolation error falls like h^4 (measured 4.0)."""
    errs = []
    for n in (8, 16, 32):
        curve = HermiteCurve(make_nodes(n))
        x = unit_sphere(curve)
        errs.append([abs(dis.power(curve, x, x, ("l2", "membrane")) / (0.5 * 4 * np.pi
                                                                    + 8 * np.pi) - 1.0)])
    errs = np.array(errs)[:, 0]
    orders = np.log2(errs[:-1] / errs[1:])
    assert errs[-1] < 1e-6 and np.all(orders > 3.8)


def test_membrane_null_space_is_the_axial_translation(prolate):
    curve, x = prolate
    fr = curve.free
    D = dis.damping(curve, x, ("membrane",)).toarray()[np.ix_(fr, fr)]
    T = np.zeros(curve.ndof)
    T[curve.z_value] = 1.0
    assert np.max(np.abs(D @ T[fr])) < 1e-12 * np.max(np.abs(D))
    lam = np.linalg.eigvalsh(D)
    assert abs(lam[0]) < 1e-10 * lam[-1] and lam[1] > 1e-6 * lam[-1]
    # L2 with the tangential term (L2 alone) is positive definite on the free DOFs
    D2 = dis.damping(curve, x, ("l2",)).toarray()[np.ix_(fr, fr)]
    assert np.linalg.eigvalsh(D2)[0] > 0.0


def test_divergence_weights_integrate_to_the_area_rate(prolate):
    """int div_s V dS = dS/dt = dS/dx . xdot (div_s V dS is the jet derivative of 2 pi r a)."""
    curve, x = prolate
    v = _velocity(curve, 4)
    rate = float(np.sum(dis.divergence_weights(curve.jet(x)) * curve.jet(v) * curve.basis.dx))
    assert abs(rate - fn.gradient(curve, x, "area") @ v) < 1e-12 * abs(rate)


def test_potentials_invariant_under_translation(prolate):
    curve, x = prolate
    xs = x.copy()
    xs[curve.z_value] += 0.37
    for names in (("l2",), ("membrane",)):
        A = dis.damping(curve, x, names).toarray()
        B = dis.damping(curve, xs, names).toarray()
        assert np.max(np.abs(A - B)) < 1e-13 * np.max(np.abs(A))
