"""The FEM's ALE mesh motion (``[discretization] mesh = "normal"``): the keep constraint makes the
mesh motion change E, S and V at the physical rates (so the energy identity holds for the mesh
state), the node-spacing slip is energy neutral and relaxes the node distribution, and the coarse
tension space is a partition of unity with P1's dimension."""
import numpy as np
import pytest

from membrane_fem.constraints import CoarsePressureSpace
from membrane_fem.geometry import HermiteCurve, make_nodes
from membrane_fem.relaxation import (
    FemModel,
    keep_gradients,
    mesh_velocity,
    run,
    spacing_slip,
)
from vesicle_common.scenes import loads
from vesicle_common.testing import mode_scene



def _model(n=12, diss="membrane", amp=0.05, pressure=None):
    text = mode_scene(diss=diss, until=3e-2, every=1e-3, amp=amp, n=n, mesh="normal")
    return FemModel(loads(text), pressure=pressure)


@pytest.mark.parametrize("diss", ["l2", "membrane"])
def test_keep_constraint_gives_the_physical_rates(diss):
    m = _model(diss=diss)
    x = m.x(m.y0)
    V, _, W = m.op.velocity(x)
    G = keep_gradients(m.op, x)
    for slip in (None, spacing_slip(m.op, x)):
        U = mesh_velocity(m.op, x, V, keep=G, slip=slip)
        assert np.allclose(G.T @ U, G.T @ V, rtol=1e-10, atol=1e-12 * np.abs(G.T @ V).max())
        # dE/dt along the mesh motion = -2 W
        assert G[:, 0] @ U == pytest.approx(-2.0 * W, rel=1e-9)
        assert not np.allclose(U, V)  # the mesh does not follow the material


def test_spacing_slip_vanishes_on_arc_length_nodes_and_relaxes_a_skewed_mesh():
    """T = 0 when the element arc lengths are proportional to the u spacing (the sphere
    interpolant r = sin(pi u), z = -cos(pi u) on uniform nodes); on skewed nodes T moves the
    mesh toward that distribution (it reduces sum_k (S_k - L u_k)^2 to first order)."""
    from membrane_fem.dynamics import Flow, FlowOperator, unit_sphere

    curve = HermiteCurve(make_nodes(16))
    op = FlowOperator(curve, Flow(dissipation=("l2",)))
    x = unit_sphere(curve)
    assert np.abs(spacing_slip(op, x, time=1.0)).max() < 1e-4  # interpolation error only
    skew = curve  # the unit sphere with arc length pi g(u), g(u) = u - 0.3 sin(2 pi u) / (2 pi)

    def sphere(u):
        th = np.pi * (u - 0.3 * np.sin(2 * np.pi * u) / (2 * np.pi))
        dth = np.pi * (1.0 - 0.3 * np.cos(2 * np.pi * u))
        return np.sin(th), -np.cos(th), np.cos(th) * dth, np.sin(th) * dth

    x = skew.interpolate(sphere)
    T = spacing_slip(op, x, time=1.0)
    assert np.abs(T).max() > 1e-2
    V = np.zeros(skew.ndof)
    U = mesh_velocity(op, x, V, keep=keep_gradients(op, x), slip=T)

    def mismatch(y):
        q = skew.jet(y)
        le = np.sum(np.sqrt(q[1] ** 2 + q[4] ** 2) * op.tab.dx, axis=1)
        S = np.concatenate([[0.0], np.cumsum(le)])
        return np.sum((S - S[-1] * skew.nodes) ** 2)

    eps = 1e-4
    assert mismatch(x + eps * U) < mismatch(x)


def test_coarse_pressure_space_is_a_partition_of_unity_with_p1_dimension():
    curve = HermiteCurve(make_nodes(10, grading=0.3))
    for c, n in ((1, 21), (2, 11), (3, 7)):
        ps = CoarsePressureSpace(curve, c)
        assert ps.n == n and ps.dofs.max() == n - 1
        assert np.allclose(ps.psi.sum(axis=0), 1.0)
    with pytest.raises(ValueError):
        CoarsePressureSpace(curve, 11)


def test_ale_membrane_mode_energy_identity():
    """Sphere + 0.05 P_2 under membrane viscosity, 8 elements, ALE mesh with the keep
    constraint and the node-spacing slip, to t = 1e-2 s (0.2 tau). Measured: identity 6.9e-10
    per interval (body, 20 intervals), cumulative 5.2e-11 (12 elements to 3e-2 s: 7.2e-9,
    1.3e-10); without the keep constraint (the former ALE) 0.16-0.25 on oblate-membrane."""
    text = mode_scene(diss="membrane", until=1e-2, every=5e-4, amp=0.05, n=8, mesh="normal")
    s = run(loads(text), out=False, quiet=True)
    assert s["status"] == "finished" and s["mesh"] == "normal"
    assert s["energy_identity_error_body"] < 5e-9
    assert s["energy_identity_error_cumulative"] < 5e-10
    assert s["area_error"] < 1e-14


@pytest.mark.slow
def test_p2_tension_locks_pear_membrane_and_p2_2_does_not():
    """pear-membrane (pear v = 0.8 c0 = 3 quenched to c0 = 0, membrane viscosity), 24 elements,
    ALE mesh. Measured (loaded machine, ~250 s each): P2 "stalled" at e = 1.3874654
    (stationarity residual 2.1e-2 of the initial one), P2/2 "finished" at e = 1.3874406
    (residual 1.5e-3), both with the energy identity 1.8e-9 and 4.8e-10 per interval."""
    import dataclasses

    from vesicle_common.scenes import load

    sc = load("pear-membrane")
    sc = dataclasses.replace(sc, discretization=dataclasses.replace(sc.discretization,
                                                                    mesh="normal"))
    locked = run(sc, out=False, quiet=True, pressure="P2")
    free = run(sc, out=False, quiet=True, pressure="P2/2")
    assert locked["status"] == "stalled" and free["status"] == "finished"
    assert free["final_energy"] < locked["final_energy"] - 1e-5
    assert max(locked["energy_identity_error_body"], free["energy_identity_error_body"]) < 1e-8


def test_normal_force_option_keeps_the_identity_and_needs_the_ale_mesh():
    """force = "normal" (NormalForceOperator): the flow is driven by f_n = Dn M^-1 f; the ALE
    mesh motion then imposes dE/dx . U = -2 W exactly; f_n differs from f by the tangential part
    of f's L2 representative (measured 1.4e-2 of |f| on this 12-element mode: the Hermite field
    of a normal force is not normal between the nodes), and the option refuses a material
    mesh."""
    m = _model(n=12, pressure="P2")
    text = mode_scene(diss="membrane", until=3e-2, every=1e-3, amp=0.05, n=12, mesh="normal")
    mn = FemModel(loads(text), pressure="P2", force="normal")
    x = mn.x(mn.y0)
    f, fn_ = m.op.force(x), mn.op.force(x)
    assert 1e-3 * np.linalg.norm(f) < np.linalg.norm(fn_ - f) < 3e-2 * np.linalg.norm(f)
    ydot, W = mn.velocity(mn.y0)
    G = keep_gradients(mn.op, x)
    assert G[mn.curve.free, 0] @ ydot == pytest.approx(-2.0 * W, rel=1e-9)
    with pytest.raises(ValueError, match="ALE"):
        FemModel(loads(text.replace('mesh = "normal"', 'mesh = "material"')), force="normal")


def _adaptive_model(n=12, amp=0.05, pressure=None):
    text = mode_scene(diss="membrane", until=3e-2, every=1e-3, amp=amp, n=n, mesh="adaptive")
    return FemModel(loads(text), pressure=pressure)


def test_adaptive_mesh_keeps_the_physical_rates_against_finite_differences():
    """mesh = "adaptive": U = mesh_velocity(material=True) with the slip toward the initial
    arc-length fractions. The rates of E, S and V along U, by central finite differences of the
    functionals themselves, are those along the physical velocity V (so dE/dt = -2 W for the
    integrated state); without the slip U is V itself (the nodes follow the material).
    Measured (12 elements, slip up to 0.11, |U - V| 10 % of |V|): the rates along U and V agree
    to round-off at eps = 1e-5 (dE/dt = -1.21387125, = -2 W to 6e-10)."""
    from membrane_fem import functionals as fn

    m = _adaptive_model()
    curve = m.curve
    x = m.x(m.y0)
    V, _, W = m.op.velocity(x)
    G = keep_gradients(m.op, x)
    target = np.linspace(0.0, 1.0, curve.nodes.size) ** 1.1  # not the current fractions
    slip = spacing_slip(m.op, x, time=1.0, target=target)
    assert np.abs(slip).max() > 1e-2
    U = mesh_velocity(m.op, x, V, keep=G, slip=slip, material=True)
    assert np.abs(U - V).max() > 1e-3 * np.abs(V).max()  # the slip moves the nodes

    def rate(F, D, eps=1e-5):
        return (F(x + eps * D) - F(x - eps * D)) / (2 * eps)

    E = lambda y: fn.energy(curve, y, 0.0)
    S = lambda y: fn.area(curve, y)
    Vol = lambda y: fn.volume(curve, y)
    for F in (E, S, Vol):
        scale = max(abs(rate(F, V)), 1e-3 * np.abs(G).max())
        assert abs(rate(F, U) - rate(F, V)) < 1e-7 * scale
    assert rate(E, U) == pytest.approx(-2.0 * W, rel=1e-7)
    U0 = mesh_velocity(m.op, x, V, keep=G, slip=None, material=True)
    assert np.allclose(U0, V, rtol=0.0, atol=1e-10 * np.abs(V).max())


def test_adaptive_membrane_mode_energy_identity():
    """Sphere + 0.05 P_2 under membrane viscosity, 8 elements, mesh = "adaptive", P2 tension, to
    t = 1e-2 s: the energy identity per interval (body) and cumulatively, the area. Measured:
    6.9e-10 per interval, 7.4e-11 cumulative, area 3e-16."""
    text = mode_scene(diss="membrane", until=1e-2, every=5e-4, amp=0.05, n=8, mesh="adaptive")
    s = run(loads(text), out=False, quiet=True)
    assert s["status"] == "finished" and s["mesh"] == "adaptive"
    assert s["energy_identity_error_body"] < 1e-6
    assert s["energy_identity_error_cumulative"] < 1e-7
    assert s["area_error"] < 1e-14
