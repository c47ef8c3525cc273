"""The FEM flow's exact Jacobian (FlowOperator.linearisation, SlavedSlip.linearisation,
FemModel.jacobian) against central differences of the velocity it linearises, and the
integrators' use of a model Jacobian (vesicle_common.integrators, ``jac``)."""
import numpy as np
import pytest

from membrane_fem import dissipation as dis
from membrane_fem.dynamics import Flow, FlowOperator, coefficient_derivative
from membrane_fem.geometry import HermiteCurve, make_nodes
from membrane_fem.relaxation import (SLAVED_FLOW_POLE_STIFFNESS, FemModel, SlavedSlip,
                                     reparametrisation_derivatives,
                                     reparametrisation_directions)
from vesicle_common import driver
from vesicle_common.integrators import Radau, solve
from vesicle_common.scenes import loads
from vesicle_common.testing import central_differences as _central
from vesicle_common.testing import mode_scene
from vesicle_common.testing import relative_difference as _rel


def _curve_and_shape(elements=10):
    """A prolate, non-uniformly parametrised meridian: r = 1.1 sin th, z = -0.9 cos th with
    th = pi (u + 0.04 sin 2 pi u), so that the flow, its multipliers and the slip are all far
    from zero."""
    curve = HermiteCurve(make_nodes(elements))

    def shape(u):
        th = np.pi * (u + 0.04 * np.sin(2 * np.pi * u))
        dth = np.pi * (1.0 + 0.08 * np.pi * np.cos(2 * np.pi * u))
        return 1.1 * np.sin(th), -0.9 * np.cos(th), 1.1 * np.cos(th) * dth, \
            0.9 * np.sin(th) * dth

    return curve, curve.interpolate(shape)


@pytest.mark.parametrize("dissipation, volume, pressure", [
    (("l2",), True, "P2"), (("l2",), False, "P2"), (("membrane",), True, "P2"),
    (("membrane",), False, "P1"), (("l2", "membrane"), True, "P2/2")])
def test_flow_linearisation_is_the_derivative_of_the_velocity(dissipation, volume, pressure):
    """Global area and volume (L2), the tension spaces with the volume and with the
    translation column (membrane alone, volume free). Measured: relative differences 1e-9 to
    1e-8 (central differences' own truncation and round-off)."""
    curve, x = _curve_and_shape()
    op = FlowOperator(curve, Flow(dissipation=dissipation, volume=volume, mu_hat=1.0, mu=0.7,
                                  pressure=pressure))
    fr = curve.free

    def xdot(y):
        z = x.copy()
        z[fr] = y
        return op.velocity(z)[0][fr]

    v, lam, W, J = op.linearisation(x)
    v0, lam0, W0 = op.velocity(x)
    assert np.array_equal(v, v0) and np.array_equal(lam, lam0) and W == W0
    assert np.abs(v).max() > 0.1  # the state is far from rest
    assert _rel(J, _central(xdot, x[fr])) < 1e-6


def test_flow_linearisation_with_the_bulk_fluid_freezes_its_damping():
    """With "stokes" the linearisation is that of the flow whose bulk damping D_st is held at
    x (the method's docstring): equal to differences of that flow. The left-out d(D_st v)/dx
    is small beside the rest (measured 2.1e-4 relative on this state, 8 elements), so the
    Newton matrix is nearly the exact one; but it is there."""
    from membrane_fem.stokes import bulk_damping

    curve, x = _curve_and_shape(8)
    flow = Flow(dissipation=("membrane", "stokes"), volume=True, mu=1.0, mu_b=1.0)
    op = FlowOperator(curve, flow)
    fr = curve.free
    Dst = bulk_damping(op.stokes, x, mu_b=1.0)
    frozen = FlowOperator(curve, flow)
    local = FlowOperator(curve, Flow(dissipation=("membrane",), volume=True, mu=1.0))
    frozen.damping = lambda z, q=None: local.damping(z, q) + Dst
    frozen.flow = flow  # the constraints: the tension space and the volume, no translation

    def xdot(op_, y):
        z = x.copy()
        z[fr] = y
        return op_.velocity(z)[0][fr]

    J = op.linearisation(x)[3]
    assert _rel(J, _central(lambda y: xdot(frozen, y), x[fr])) < 1e-6
    full = _central(lambda y: xdot(op, y), x[fr])
    assert 1e-6 < _rel(J, full) < 1e-2


def test_coefficient_derivative_is_that_of_the_damping_times_a_velocity():
    curve, x = _curve_and_shape()
    from membrane_fem.assembly import Tabulation

    tab = Tabulation(curve)
    rng = np.random.default_rng(1)
    v = rng.standard_normal(curve.ndof)
    v[curve.fixed] = 0.0

    def coef(q):
        return dis.coefficients(q, ("l2", "membrane"), 1.0, 0.5, 0.3)

    def Dv(z):
        return tab.matrix(coef(curve.jet(z))) @ v

    got = tab.matrix(coefficient_derivative(coef, curve.jet(x), curve.jet(v)))
    assert _rel(got, _central(Dv, x)) < 1e-7


def test_reparametrisation_derivatives_are_exact():
    """S(x) is linear in x: the contractions equal S(x)^T w and S(x) c differentiated by
    differences on any x (to round-off: the differences are exact here)."""
    curve, x = _curve_and_shape(6)
    rng = np.random.default_rng(2)
    w = rng.standard_normal(curve.ndof)
    S0 = reparametrisation_directions(curve, x)
    c = rng.standard_normal(S0.shape[1])
    Aw, Bc = reparametrisation_derivatives(curve, w, c)
    assert _rel(Aw, _central(lambda z: reparametrisation_directions(curve, z).T @ w, x)) < 1e-9
    assert _rel(Bc, _central(lambda z: reparametrisation_directions(curve, z) @ c, x)) < 1e-9


@pytest.mark.parametrize("dissipation, volume, pole, curvature, tol", [
    (("l2",), True, 0.0, True, 1e-5), (("l2",), True, SLAVED_FLOW_POLE_STIFFNESS, True, 1e-5),
    (("l2",), True, None, True, 1e-3), (("membrane",), False, 0.0, True, 1e-5),
    (("membrane",), False, None, True, 1e-3), (("l2",), True, 0.0, False, 1e-5),
    (("membrane",), False, 0.0, False, 1e-5)])
def test_slip_linearisation_is_the_derivative_of_the_slip(dissipation, volume, pole, curvature,
                                                          tol):
    """The slaved slip far from its rest (the shape above: |s| ~ 1e3), without a pole
    stiffness, with the flow's small one (+fastpoles) and with the slaving's (None), and with
    the translation compensation (membrane alone, volume free); K along the constrained
    reparametrisations (the default) and along straight lines (``curvature = False``).
    Measured (central differences with steps 1e-6, which converge like step^2 to it, 2.9e-6 /
    2.9e-7 at steps 1e-6 / 3e-7 for the membrane without a pole stiffness): 2.2e-7 and 2.9e-6
    without, 2.8e-6 with 1e-8, 2.6e-4 and 1.9e-4 with 1e-6 (straight lines: 8.7e-7 and 8.6e-7
    without): the stiffness's coefficient is held fixed (its x dependence, through K's largest
    diagonal entry, is left out; SlavedSlip.linearisation)."""
    curve, x = _curve_and_shape()
    op = FlowOperator(curve, Flow(dissipation=dissipation, volume=volume))
    sl = SlavedSlip(op, volume, flow_pole_stiffness=pole, curvature=curvature)
    fr = curve.free

    def slip(y):
        z = x.copy()
        z[fr] = y
        return sl(z)[0][fr]

    s, W_slip, J = sl.linearisation(x)
    s0, W0 = sl(x)
    assert J is not None
    assert np.abs(s0).max() > 100.0
    assert np.allclose(s, s0, rtol=0, atol=1e-10 * np.abs(s0).max())
    assert W_slip == pytest.approx(W0, rel=1e-9)
    assert _rel(J, _central(slip, x[fr])) < tol


def _model(diss="l2", pressure="+slaved"):
    sc = loads(mode_scene(diss=diss, until=2e-3, every=5e-4, amp=0.2, n=10,
                          mesh="material"))
    return sc, FemModel(sc, pressure=pressure)


@pytest.mark.parametrize("diss, pressure", [("l2", "+slaved"), ("membrane", "P2+slaved"),
                                            ("l2", None)])
def test_model_jacobian_is_the_derivative_of_its_velocity(diss, pressure):
    """At the (slaved) start of the mode scene, 10 elements. Measured 2.0e-6 (L2 slaved),
    3.3e-6 (membrane slaved; both with the flow's pole stiffness, held fixed; 1.4e-7 and
    2.7e-7 with the straight-line K): the differences' own error, which falls like step^2
    (membrane: 3.3e-4 / 3.3e-6 / 3.1e-7 at steps 1e-5 / 1e-6 / 3e-7)."""
    sc, m = _model(diss, pressure)
    J = m.jacobian(m.y0)
    assert J is not None and J.shape == (m.y0.size, m.y0.size)
    assert _rel(J, _central(lambda z: m.velocity(z)[0], m.y0)) < 1e-5


def test_model_jacobian_where_the_slip_hessian_is_floored():
    """A random 1e-3 displacement of the slaved start makes the slip's Hessian indefinite
    (smallest eigenvalue -8.8e-3 along the constrained reparametrisations, -8.6e-3 along
    straight lines; the slip uses |eigenvalue| there). The linearisation holds the floor's
    change of K fixed: measured 0.114 relative to central differences (3.9e-2 with the
    straight-line K, ``curvature = False``), its three fastest rates within 0.1 % (-29426,
    -28336, -19522 against -29410, -28335, -19520): a Newton matrix, not the exact derivative.
    With ``floored_jacobian = False`` it gives none (the integrator then takes differences)."""
    sc, m = _model()
    y = m.y0 + 1e-3 * np.random.default_rng(3).standard_normal(m.y0.size)
    J = m.jacobian(y)
    Jc = _central(lambda z: m.velocity(z)[0], y)
    assert 1e-3 < _rel(J, Jc) < 0.2
    fast, fast_c = np.sort(np.linalg.eigvals(J).real)[:3], np.sort(np.linalg.eigvals(Jc).real)[:3]
    assert np.allclose(fast, fast_c, rtol=0.02)
    m.slip.floored_jacobian = False
    assert m.slip.linearisation(m.x(y))[2] is None and m.jacobian(y) is None


def test_ale_model_has_no_jacobian():
    sc = loads(mode_scene(diss="l2", until=1e-3, every=5e-4, amp=0.1, n=8, mesh="normal"))
    m = FemModel(sc)
    assert not m.has_jacobian and m.jacobian(m.y0) is None


def test_a_run_with_the_model_jacobian_matches_differences(tmp_path):
    """The slaved L2 mode relaxation, 10 elements: the model's Jacobian changes the Newton
    matrix only, so e(t) agrees with the run that takes differences to the integrator's
    tolerance (rtol 1e-8; measured 2e-11 relative), with fewer f evaluations."""
    sc, _ = _model()
    runs = {}
    for jac in ("model", "differences"):
        with driver.options(jacobian=jac, plots=False, surfaces=False):
            runs[jac] = driver.run(FemModel(sc, pressure="+slaved"), sc, tmp_path / jac,
                                   quiet=True)
    a, b = runs["model"], runs["differences"]
    assert a["status"] == b["status"] == "finished"
    assert a["jacobian"] == "model" and b["jacobian"] == "differences"
    assert a["njev_differences"] == 0
    # the full-Newton fallback is on with the model's Jacobian only (FemModel.full_newton)
    assert isinstance(a["full_newton_steps"], int) and b["full_newton_steps"] is None
    ea = np.load(tmp_path / "model" / "trajectory.npz")["e"]
    eb = np.load(tmp_path / "differences" / "trajectory.npz")["e"]
    assert np.abs(ea - eb).max() < 1e-8 * np.abs(eb).max()
    assert a["nfev"] < b["nfev"]


def test_explicit_methods_record_no_jacobian(tmp_path):
    sc = loads(mode_scene(diss="l2", until=2e-7, every=1e-7, amp=0.05, n=6, mesh="material")
               .replace('method = "radau"', 'method = "rk4"\nstep = 2e-8'))
    with driver.options(plots=False, surfaces=False):
        s = driver.run(FemModel(sc), sc, tmp_path / "a", quiet=True)
    assert s["status"] == "finished" and s["jacobian"] is None and s["njev"] == 0


def test_driver_rejects_an_unknown_jacobian_option():
    with pytest.raises(ValueError, match="jacobian must be one of"):
        with driver.options(jacobian="analytic"):
            pass


# --- the integrators' hook --------------------------------------------------------------------

A_STIFF = np.array([[-1000.0, 1.0], [0.0, -1.0]])


def _linear(t, y):
    return np.concatenate([A_STIFF @ y[:2], [y[0] ** 2]])  # a trailing quadrature


@pytest.mark.parametrize("method", ["radau", "bdf2"])
def test_integrator_uses_the_model_jacobian(method):
    y0 = np.array([1.0, 1.0, 0.0])
    calls = []

    def jac(t, y):
        calls.append(t)
        return A_STIFF

    kw = dict(rtol=1e-8, atol=1e-12, quadrature=1)
    a = solve(_linear, (0.0, 2.0), y0, method=method, jac=jac, **kw)
    b = solve(_linear, (0.0, 2.0), y0, method=method, **kw)
    assert a.success and b.success and calls and len(calls) == a.njev
    assert a.nfev < b.nfev
    assert np.abs(a.y[:2, -1] - b.y[:2, -1]).max() < 1e-9
    assert a.y[2, -1] == pytest.approx(b.y[2, -1], rel=1e-7)


def test_a_jacobian_that_returns_none_falls_back_to_differences():
    y0 = np.array([1.0, 1.0, 0.0])
    ref = solve(_linear, (0.0, 1.0), y0, method="radau", rtol=1e-8, atol=1e-12, quadrature=1)
    it = Radau(_linear, 0.0, y0, 1.0, rtol=1e-8, atol=1e-12, quadrature=1,
               jac=lambda t, y: None)
    while it.status == "running":
        it.step()
    assert it.status == "finished" and it.njev_differences == it.njev > 0
    assert np.array_equal(it.y, ref.y[:, -1]) and it.nfev == ref.nfev
    # the callable is not state: a continued integrator takes it again
    st = it.get_state()
    assert "jac" not in st
    assert Radau.from_state(_linear, st, jac=len).jac is len
