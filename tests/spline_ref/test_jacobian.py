"""The spline flow's Jacobian for the implicit integrators (dynamics.flow_linearisation,
dynamics.constraint_curvature, relaxation.SlavedSlip.linearisation, SplineModel.jacobian)
against central differences of the velocity it linearises: exact where the flow is at rest,
first order in the velocity elsewhere, and the slip's exact where it is slaved."""
import dataclasses

import numpy as np
import pytest

from spline_ref import dynamics as Dy
from spline_ref import relaxation as R
from spline_ref.basis import SplineBasis
from vesicle_common import driver
from vesicle_common import scenes as Sc
from vesicle_common.testing import central_differences as _central
from vesicle_common.testing import mode_scene
from vesicle_common.testing import relative_difference as _rel

def _mode(diss, until, every):
    """Sphere + 0.1 P_2, 12 spans, volume free."""
    return mode_scene(diss, until, every, 0.1, 12, name="mode-jacobian")


def _spheroid(basis, amplitude):
    P = Dy.unit_sphere(basis)
    P[:basis.n] *= 1.0 + amplitude
    P[basis.n:] *= 1.0 - amplitude
    return P


@pytest.mark.parametrize("dissipation", [("l2",), ("membrane",), ("l2", "membrane")])
def test_the_flow_linearisation_is_exact_where_the_flow_is_at_rest(dissipation):
    """The unit sphere with c0 = 0.5 (area held, volume free): at rest, the multipliers
    0.375 (tension); d(L lambda)/dP is what the frozen KKT matrix alone would miss. Measured:
    relative differences 5.6e-8, 1.4e-7, 1.1e-7 (the differences' own error; the discrete
    sphere's residual velocity is below 1.3e-3)."""
    b = SplineBasis(12, 5)
    P = Dy.unit_sphere(b)
    kw = dict(dissipation=dissipation, volume=False, mu_hat=1.0, mu=0.7, C0=0.5, coarsen=1)
    V, lam, W, J = Dy.flow_linearisation(b, P, **kw)
    assert np.abs(lam).max() > 0.3
    Vf, lamf, Wf = Dy.flow_velocity(b, P, **kw)
    assert np.array_equal(V, Vf) and W == Wf
    assert _rel(J, _central(lambda x: Dy.flow_velocity(b, x, **kw)[0], P)) < 1e-6


@pytest.mark.parametrize("dissipation, volume", [
    (("l2",), True), (("membrane",), False), (("l2", "membrane"), True), (("stokes",), True)])
def test_the_flow_linearisation_leaves_out_terms_of_first_order_in_the_velocity(dissipation,
                                                                                volume):
    """Spheroids of aspect (1 + a)/(1 - a), a = 2 % and 1 %, off rest: the left-out terms
    (dD/dP Pdot, d(L^T)/dP Pdot; with bulk fluid the damping's derivative) halve with the
    velocity. Measured: 4.9e-5 / 2.3e-5 (l2 with volume), 2.4e-4 / 1.2e-4 (membrane), 1.1e-4
    / 5.3e-5 (l2 + membrane), 2.1e-4 / 1.0e-4 (stokes); ratios 2.04 to 2.15."""
    b = SplineBasis(12, 5)
    kw = dict(dissipation=dissipation, volume=volume, mu_hat=1.0, mu=0.7, mu_b=0.3, coarsen=1)
    errs = []
    for a in (0.02, 0.01):
        P = _spheroid(b, a)
        J = Dy.flow_linearisation(b, P, **kw)[3]
        errs.append(_rel(J, _central(lambda x: Dy.flow_velocity(b, x, **kw)[0], P)))
    assert errs[0] < 5e-4
    assert 1.8 < errs[0] / errs[1] < 2.3


@pytest.mark.parametrize("dissipation, volume, coarsen", [
    (("l2",), True, 1), (("membrane",), False, 1), (("membrane",), True, 2),
    (("stokes",), True, 1)])
def test_constraint_curvature_is_the_derivative_of_the_constraint_columns(dissipation, volume,
                                                                          coarsen):
    """d(L lambda)/dP at fixed lambda against central differences of L(P) lambda, on an
    up-down asymmetric curve (so that the translation column's multiplier matters) with
    random multipliers. Measured: 1.6e-10 to 2.1e-10."""
    from spline_ref.geometry import Geometry

    b = SplineBasis(10, 5)
    P = _spheroid(b, 0.1)
    P[b.n:] += 0.05 * np.sin(np.linspace(0.0, np.pi, b.n)) ** 2  # up-down asymmetric
    kw = dict(volume=volume, coarsen=coarsen)
    m = Dy.flow_constraints(Geometry(b, P), dissipation, **kw).shape[1]
    lam = np.random.default_rng(1).normal(size=m)
    M = Dy.constraint_curvature(Geometry(b, P), lam, dissipation, **kw)
    ref = _central(lambda x: Dy.flow_constraints(Geometry(b, x), dissipation, **kw) @ lam, P)
    assert _rel(M, ref) < 1e-7


def test_constraint_curvature_counts_every_column():
    b = SplineBasis(8, 5)
    P = _spheroid(b, 0.1)
    from spline_ref.geometry import Geometry

    g = Geometry(b, P)
    L = Dy.flow_constraints(g, ("membrane",), volume=True, coarsen=1)
    Dy.constraint_curvature(g, np.ones(L.shape[1]), ("membrane",), volume=True, coarsen=1)
    with pytest.raises(ValueError, match="multipliers"):
        Dy.constraint_curvature(g, np.ones(L.shape[1] + 1), ("membrane",), volume=True,
                                coarsen=1)


@pytest.mark.parametrize("diss", ["membrane", "l2"])
def test_the_slip_linearisation_is_exact_where_the_slip_is_slaved(diss):
    """Sphere + 0.1 P_2, 12 spans, slaved (5 Newton steps, |Sc^T dF/dP| 1.9e-7): the slip's
    own first-order terms vanish with its amplitude. Measured: the slip's Jacobian 9.4e-9 /
    9.5e-9 from central differences; the model's whole one 1.8e-3 / 1.0e-2 (the flow's
    first-order terms at this amplitude)."""
    m = R.SplineModel(Sc.loads(_mode(diss, 0.01, 1e-3)), slip=True)
    y = m.y0
    assert m.has_jacobian
    s, W_slip, Js = m.slip.linearisation(y)
    s0, W0 = m.slip(y)
    assert np.allclose(s, s0, rtol=1e-12, atol=1e-14 * np.abs(y).max()) and np.isclose(W_slip,
                                                                                        W0)
    assert _rel(Js, _central(lambda x: m.slip(x)[0], y)) < 1e-6
    assert _rel(m.jacobian(y), _central(lambda x: m.velocity(x)[0], y)) < 2e-2


def test_the_quenched_stomatocyte_start():
    """stomatocyte-membrane at 24 spans, slaved at its quenched start (far from rest, the
    slip share there 0.29): the model's Jacobian against central differences. Measured:
    1.3e-2 relative (3.8e-7 at 48 spans)."""
    sc = Sc.load("stomatocyte-membrane")
    sc = dataclasses.replace(sc, discretization=dataclasses.replace(sc.discretization,
                                                                    elements=24))
    m = R.SplineModel(sc, slip=True)
    y = m.y0
    assert _rel(m.jacobian(y), _central(lambda x: m.velocity(x)[0], y, 1e-7)) < 4e-2


def test_without_the_slip_the_integrators_take_differences(tmp_path):
    """The material mesh without the slip (first-order terms large at the starts: 1.08 on
    oblate-membrane's) and the ALE mesh have no model Jacobian; a slaved run records
    "model", and the differences give the same run."""
    txt = _mode("membrane", 0.02, 5e-3)
    for mesh in ("material", "adaptive"):
        m = R.SplineModel(Sc.loads(mode_scene("membrane", 0.02, 5e-3, 0.1, 12, mesh=mesh)))
        assert not m.has_jacobian and m.jacobian(m.y0) is None
    a = R.run(Sc.loads(txt), out=False, quiet=True, slip=True)
    with driver.options(jacobian="differences"):
        b = R.run(Sc.loads(txt), out=False, quiet=True, slip=True)
    assert a["jacobian"] == "model" and b["jacobian"] == "differences"
    assert a["njev_differences"] == 0 and a["status"] == b["status"]
    assert abs(a["final_energy"] - b["final_energy"]) < 1e-10
