"""The FEM flow: KKT velocity identities, inf-sup stability of the pressure space, and the
linearised rates of the sphere against the quasi-spherical theory."""
import numpy as np
import pytest

from membrane_fem import functionals as fn
from membrane_fem.dynamics import Flow, FlowOperator, inf_sup, modes
from membrane_fem.geometry import HermiteCurve, make_nodes
from membrane_fem.statics import spheroid


@pytest.fixture(scope="module")
def prolate():
    curve = HermiteCurve(make_nodes(16))
    return curve, spheroid(curve, 0.8, "prolate")


FLOWS = [Flow(("l2",), c0=0.5, volume=True), Flow(("l2",), volume=False),
         Flow(("membrane",), volume=True), Flow(("membrane",), c0=1.0, volume=False),
         Flow(("l2", "membrane"), volume=True, mu_hat=3.0, mu=0.5)]


@pytest.mark.parametrize("flow", FLOWS, ids=lambda f: "+".join(f.dissipation) + f"-v{f.volume}")
def test_flow_energy_identity_and_constraints(prolate, flow):
    """dE/dt = grad E . xdot = -2 W and L^T xdot = 0 to round-off (semi-discrete flow)."""
    curve, x = prolate
    op = FlowOperator(curve, flow)
    xdot, _, W = op.velocity(x)
    dE = fn.gradient(curve, x, "energy", c0=flow.c0) @ xdot
    assert W > 0 and abs(dE + 2.0 * W) < 1e-11 * W
    L, _ = op.constraints(x)
    assert np.max(np.abs(L.T @ xdot)) < 1e-11 * np.max(np.abs(L)) * np.max(np.abs(xdot))
    assert np.all(xdot[curve.fixed] == 0.0)
    # translating the shape along z changes nothing
    xs = x.copy()
    xs[curve.z_value] += 0.3
    assert np.allclose(op.velocity(xs)[0], xdot, rtol=0, atol=1e-10 * np.abs(xdot).max())


def test_membrane_flow_keeps_the_area_element_and_centroid(prolate):
    """With membrane viscosity alone the area-weighted centroid does not move."""
    curve, x = prolate
    op = FlowOperator(curve, Flow(("membrane",), volume=False))
    xdot, _, _ = op.velocity(x)
    assert "translation" in op.constraints(x)[1]
    zS = fn.gradient(curve, x, "zmoment") @ xdot
    assert abs(zS) < 1e-12 * np.abs(xdot).max()


@pytest.mark.parametrize("kind", ["P0", "P1", "P2"])
def test_inf_sup_constant_does_not_collapse(prolate, kind):
    """Measured beta_h on the prolate spheroid v = 0.8, 8/16/32/64 elements: P0 0.871 0.874 0.873
    0.872, P1 0.875 (all), P2 0.677 0.699 0.705 0.707 (on the sphere: 0.829, 0.894, 0.706)."""
    betas = []
    for n in (8, 16, 32, 64):
        curve = HermiteCurve(make_nodes(n))
        betas.append(inf_sup(curve, spheroid(curve, 0.8, "prolate"), kind))
    betas = np.array(betas)
    assert betas.min() > 0.5 and betas[-1] > 0.98 * betas[0]


# measured relative errors of the default resolution (64 elements for l2, 192 with local
# inextensibility), max over l = 2..8: l2 7.3e-7, membrane 6.2e-7, l2+membrane 5.8e-7
@pytest.mark.parametrize("dissipation, tension", [
    (("l2",), 0.0), (("l2",), 2.0), (("membrane",), 0.0), (("membrane",), 2.0),
    pytest.param(("l2", "membrane"), 0.0, marks=pytest.mark.slow), (("l2", "membrane"), 2.0)])
def test_sphere_rates_match_quasi_spherical_theory(dissipation, tension):
    res = modes(dissipation, tension, lmax=8)
    assert res["solver"] == "fem" and set(res["rates"]) == {str(l) for l in range(2, 9)}
    assert max(res["relative_error"].values()) < 1e-6
    assert min(res["purity"].values()) > 0.999


def test_rates_converge_h4_with_inextensibility():
    """Measured (P2 tension): membrane rate errors fall like h^4 (l = 2: 1.5e-5 at 16, 9.9e-7
    at 32, 6.3e-8 at 64); the L2 rates like h^6."""
    e = [modes(("membrane",), 0.0, lmax=4, elements=n)["relative_error"]["2"] for n in (16, 32)]
    assert 3.5 < np.log2(e[0] / e[1]) < 4.5
    e = [modes(("l2",), 0.0, lmax=4, elements=n)["relative_error"]["4"] for n in (16, 32)]
    assert np.log2(e[0] / e[1]) > 5.0


def test_modes_input_errors():
    with pytest.raises(ValueError):
        modes(("l2",), degree=5)
    with pytest.raises(ValueError):
        modes(("viscous",))
    with pytest.raises(ValueError):
        modes(("stokes", "stokes"))
    with pytest.raises(ValueError):
        modes(("l2",), lmax=8, elements=4)


def test_stretch_of_a_dilation_and_a_translation(prolate):
    """stretch = ||div_s V|| / ||V||: the dilation V = X has div_s V = 2 everywhere (its norm
    from the shape's own jet), a translation along z none."""
    from membrane_fem.dynamics import stretch

    curve, x = prolate
    q = curve.jet(x)
    dS = 2.0 * np.pi * q[0] * np.hypot(q[1], q[4]) * curve.basis.dx
    expected = 2.0 * np.sqrt(dS.sum() / np.sum((q[0] ** 2 + q[3] ** 2) * dS))
    shift = np.zeros(curve.ndof)
    shift[curve.z_value] = 1.0
    got = stretch(curve, x, np.column_stack([x, shift]))
    assert got[0] == pytest.approx(expected, rel=1e-12)
    assert got[1] < 1e-13


def test_end_state_modes_tell_shape_modes_from_stretching_modes():
    """At the stomatocyte (stomatocyte-membrane's end state, 64 elements) the P2 tension on
    element pairs admits weakly divergence-free stretching modes below the slowest shape mode,
    one with a normal share above 0.3; their local area change is three orders of magnitude
    above the shape mode's (measured 74 and 182 against 3.5e-2), and the shape mode's rate is
    the spline's (1.024995 at 64 spans) to 2.9e-4, where the P2 tension on every element gives
    1.0575 (locking)."""
    from membrane_fem.dynamics import equilibrium_modes

    visc = {"mu_hat": 1.0, "mu": 1.0, "mu_b": 1.0}
    _, gam, share, st = equilibrium_modes((0.55, 0.0, "stomatocyte"), ("membrane",), 64, visc)
    shape = [i for i in np.argsort(gam) if share[i] >= 0.3 and gam[i] > 1e-3 and st[i] < 1.0]
    stretching = [i for i in np.argsort(gam) if gam[i] > 1e-3 and st[i] > 10.0]
    g1 = gam[shape[0]]
    assert st[shape[0]] < 0.1
    assert any(gam[i] < g1 and share[i] >= 0.3 for i in stretching)
    assert abs(g1 / 1.024995 - 1.0) < 5e-4
    _, gam2, share2, st2 = equilibrium_modes((0.55, 0.0, "stomatocyte"), ("membrane",), 64,
                                             visc, pressure="P2")
    locked = [i for i in np.argsort(gam2) if share2[i] >= 0.3 and gam2[i] > 1e-3]
    assert gam2[locked[0]] / g1 - 1.0 > 0.02 and st2[locked[0]] < 1e-2
    with pytest.raises(ValueError, match="tension space"):
        equilibrium_modes((0.55, 0.0, "stomatocyte"), ("membrane",), 64, visc, pressure="P2/x")
