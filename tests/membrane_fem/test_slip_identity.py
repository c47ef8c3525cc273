"""The slaved slip's share in the energy identity (pressure = "P2+slaved"): the driver integrates
W_slip (FemModel.velocity_slip) as a second quadrature, so E + Q + Q_slip = E(0) holds to the
integrator's accuracy where E + Q alone misses the slip's share; and a resumed run continues
the slip's series bit for bit."""
import dataclasses
import json

import numpy as np
import pytest

from membrane_fem.relaxation import FemModel
from vesicle_common import driver
from vesicle_common.scenes import loads
from vesicle_common.testing import mode_scene


@pytest.fixture(autouse=True)
def no_pictures():
    with driver.options(plots=False, surfaces=False):
        yield


def _scene(until, every, n):
    return loads(mode_scene(diss="membrane", until=until, every=every, amp=0.2, n=n))


def test_identity_with_the_slip_share_is_much_smaller_than_without(tmp_path):
    """Sphere + 0.2 P_2, membrane viscosity, 12 elements, to 0.005 s (outputs every 1e-3 s).
    Measured: identity per body interval 4.7e-11 with the slip's share, 4.967e-6 without (the
    slip's largest share of an interval's dissipation, 4.967e-6; 2.7e-6 of the total); to
    0.01 s the same per interval. The bound with the slip's share is the scene's rtol (1e-8);
    without it the identity misses the slip's share of each interval."""
    sc = _scene(0.005, 1e-3, 12)
    s = driver.run(FemModel(sc, pressure="P2+slaved"), sc, tmp_path / "a", quiet=True)
    assert s["status"] == "finished"
    with_slip, without = s["energy_identity_error_body"], \
        s["energy_identity_error_body_without_slip"]
    assert with_slip < 1e-8
    assert without > 1e-6
    assert with_slip < 1e-3 * without
    # the W-only identity misses the slip's share of each interval's dissipation; the two
    # differ by the identity error with the share over the share (4.7e-11 / 5e-6 ~ 1e-5,
    # measured 1.2e-5)
    assert without == pytest.approx(s["slip_dissipation_max_interval_fraction"], rel=1e-4)
    tr = np.load(tmp_path / "a" / "trajectory.npz")
    assert tr["dissipated_slip"][-1] == s["slip_dissipation"] > 0.0
    assert np.all(np.diff(tr["dissipated_slip"]) > 0.0)


class _Interrupted(FemModel):
    """FemModel raising KeyboardInterrupt at its ``at``-th flow evaluation."""

    def __init__(self, sc, at, **kw):
        super().__init__(sc, **kw)
        self.at, self.calls = at, 0

    def velocity_slip(self, y):
        self.calls += 1
        if self.calls == self.at:
            raise KeyboardInterrupt
        return super().velocity_slip(y)


def test_resume_gives_the_same_slip_series(tmp_path):
    sc = _scene(0.004, 1e-3, 8)
    ref = driver.run(FemModel(sc, pressure="P2+slaved"), sc, tmp_path / "ref", quiet=True)
    assert ref["status"] == "finished"
    with driver.options(checkpoint_steps=5):
        with pytest.raises(KeyboardInterrupt):
            driver.run(_Interrupted(sc, ref["nfev"] // 2, pressure="P2+slaved"), sc,
                       tmp_path / "cut", quiet=True)
    part = json.loads((tmp_path / "cut" / "summary.json").read_text())
    assert part["status"] == "interrupted" and 0 < part["steps"] < ref["steps"]
    res = driver.run(FemModel(sc, pressure="P2+slaved"), sc, tmp_path / "cut", quiet=True,
                     resume=True)
    assert res["resumed"] == 1 and res["status"] == "finished"
    for k in ("steps", "nfev", "final_energy", "slip_dissipation", "energy_identity_error",
              "energy_identity_error_without_slip"):
        assert res[k] == ref[k], k
    a, b = np.load(tmp_path / "ref" / "trajectory.npz"), np.load(tmp_path / "cut" /
                                                                  "trajectory.npz")
    for k in ("W_slip", "dissipated_slip", "dissipated", "e", "state"):
        assert np.array_equal(a[k], b[k]), k


def _stomatocyte(mesh="material"):
    import dataclasses

    from vesicle_common.scenes import load

    sc = load("stomatocyte-membrane")
    return dataclasses.replace(sc, discretization=dataclasses.replace(sc.discretization,
                                                                      mesh=mesh))


def test_convex_spacing_stops_the_runaway_initial_slaving():
    """stomatocyte-membrane (c0 = 0.2 quenched to 0), 24 elements. With the slip's Hessian
    along straight lines ("+straight") and spacing weight 1 it has a negative direction
    (smallest eigenvalue -4.6, measured) and the initial slaving runs away along it (30 clamped
    steps, W from 0.249 to 1.04e3); "+convex" takes the weight 10 there (smallest eigenvalue
    8.5e-4) and the slaved start keeps W at 0.252 (30 steps, not converged: the slip's
    velocity at the start 5.4e-3). Along the constrained reparametrisations (the default) the
    weight 1 is definite (smallest eigenvalue 1.4e-3) and the slaving converges in 4 steps
    (velocity 7e-8 left), W 1.0 % above the unslaved start's."""
    from membrane_fem.relaxation import initial_curve

    sc = _stomatocyte()
    _, x0, _ = initial_curve(sc, 24)
    m = FemModel(sc, 24, "P2+slaved+convex+straight")
    tried = m.info["slaved_spacing_tried"]
    assert [w for w, _ in tried] == [1.0, 10.0] and tried[0][1] < 0.0 < tried[1][1]
    assert m.slip.spacing == 10.0 and m.resolution["slaved_spacing"] == 10.0
    assert m.resolution["slaved_hessian"] == "straight"
    W0, W = m.op.velocity(x0)[2], m.observe(m.y0)["W"]
    assert abs(W / W0 - 1.0) < 0.05  # measured 1.1e-2
    m = FemModel(sc, 24, "P2+slaved+convex")
    tried = m.info["slaved_spacing_tried"]
    assert [w for w, _ in tried] == [1.0] and tried[0][1] > 0.0
    assert m.resolution["slaved_hessian"] == "curved"
    assert m.info["slaved_initial"]["iterations"] < 10  # measured 4
    assert np.abs(m.slip(m.x(m.y0))[0]).max() < 1e-5  # measured 7e-8
    assert abs(m.observe(m.y0)["W"] / W0 - 1.0) < 0.05  # measured 1.0e-2
    with pytest.raises(ValueError, match="slaved-slip option"):
        FemModel(sc, 8, "P2+slaved+nonsense")
    with pytest.raises(ValueError, match="slaved-slip option"):
        FemModel(sc, 8, "P2+slaved+convexstraight")


def test_the_pole_stiffness_keeps_the_quenched_initial_slaving_in_place(monkeypatch):
    """stomatocyte-membrane (c0 0.2 -> 0), 24 elements, floor SLAVED_FLOOR = 1e-12, the
    slip's Hessian along straight lines ("+straight"): the two pole slope directions are
    near-null and indefinite, and without SLAVED_POLE_STIFFNESS the initial slaving runs along
    them (measured: W 0.249 -> 1.227, e down 6.4e-6); with it W stays at 0.252 (e down
    2.3e-7). Along the constrained reparametrisations (the default) they are definite and the
    slip needs no pole stiffness (SlavedSlip: none by default)."""
    from membrane_fem import relaxation as FR

    assert FR.SLAVED_FLOOR == 1e-12 and FR.SLAVED_POLE_STIFFNESS > 0.0
    sc = _stomatocyte()
    _, x0, _ = FR.initial_curve(sc, 24)
    W0 = None
    for stiff, lo, hi in ((FR.SLAVED_POLE_STIFFNESS, 0.98, 1.03), (0.0, 3.0, np.inf)):
        monkeypatch.setattr(FR, "SLAVED_POLE_STIFFNESS", stiff)
        m = FemModel(sc, 24, "P2+slaved+convex+straight")
        W0 = m.op.velocity(x0)[2] if W0 is None else W0
        assert lo < m.observe(m.y0)["W"] / W0 < hi, stiff
    m = FemModel(sc, 24, "P2+slaved+convex")
    assert m.slip.pole_stiffness == 0.0
    assert m.slip.flow_pole_stiffness == FR.SLAVED_POLE_STIFFNESS
    assert 0.98 < m.observe(m.y0)["W"] / W0 < 1.03  # measured 1.010


def _tangential_rates(m, y):
    """Real parts of the eigenvalues of the flow's forward-difference Jacobian at y whose
    eigenvectors are tangential (normal share int (n . v)^2 dS / int |v|^2 dS below 0.05)."""
    from membrane_fem.dissipation import l2_coefficients
    from vesicle_common.integrators import fd_jacobian

    def f(t, z):
        return m.velocity(z)[0]

    J = fd_jacobian(f, 0.0, y, f(0.0, y))
    x, fr = m.x(y), m.curve.free
    q = m.curve.jet(x)
    full = m.op.tab.matrix(l2_coefficients(q, 1.0, 1.0))[np.ix_(fr, fr)]
    normal = m.op.tab.matrix(l2_coefficients(q, 1.0, 0.0))[np.ix_(fr, fr)]
    lam, vec = np.linalg.eig(J)
    v = vec.real
    share = np.einsum("ik,ij,jk->k", v, normal, v) / np.einsum("ik,ij,jk->k", v, full, v)
    return -lam.real[share < 0.05]


def test_the_flows_slip_relaxes_the_pole_directions_at_its_own_rate():
    """stomatocyte-l2 (the slaved L2 flow), 24 elements, at the slaved initial state, the
    slip's Hessian along straight lines ("+straight"): every tangential mode of the flow
    relaxes at 0.3 / SLAVED_TIME or faster with "+fastpoles" (measured: slowest 615 / tau
    with SLAVED_FLOW_POLE_STIFFNESS 1e-8, 625 without any; the slip's rate 1 / SLAVED_TIME =
    1000). Without the option the flow keeps the initial slaving's pole stiffness and the two
    pole slope directions relax at 199 and 252 / tau (at the end state at 48 elements 9.9 and
    16 / tau, beside the shape mode's 10.5: they made the fitted tau_E 1.5e-2 long;
    membrane_fem.relaxation.SLAVED_FLOW_POLE_STIFFNESS). Along the constrained
    reparametrisations (the default: the slaving takes no pole stiffness, the flow
    SLAVED_POLE_STIFFNESS) the same: slowest 797 / tau with the option, 132 and 296 / tau
    without."""
    from membrane_fem import relaxation as FR
    from vesicle_common.scenes import load

    assert 0.0 < FR.SLAVED_FLOW_POLE_STIFFNESS < FR.SLAVED_POLE_STIFFNESS
    sc = load("stomatocyte-l2")
    sc = dataclasses.replace(sc, discretization=dataclasses.replace(sc.discretization,
                                                                      mesh="material"))
    fast = 0.3 / FR.SLAVED_TIME
    m = FemModel(sc, 24, "+slaved+convex+straight+fastpoles")
    assert m.slip.flow_pole_stiffness == FR.SLAVED_FLOW_POLE_STIFFNESS
    assert m.resolution["slaved_flow_pole_stiffness"] == FR.SLAVED_FLOW_POLE_STIFFNESS
    assert _tangential_rates(m, m.y0).min() > fast
    m = FemModel(sc, 24, "+slaved+convex+straight")
    assert m.slip.flow_pole_stiffness == m.slip.pole_stiffness == FR.SLAVED_POLE_STIFFNESS
    assert _tangential_rates(m, m.y0).min() < fast
    m = FemModel(sc, 24, "+slaved+convex+fastpoles")
    assert m.slip.pole_stiffness == 0.0
    assert _tangential_rates(m, m.y0).min() > 2.0 * fast  # measured 797
    m = FemModel(sc, 24, "+slaved+convex")
    assert m.slip.flow_pole_stiffness == FR.SLAVED_POLE_STIFFNESS
    assert _tangential_rates(m, m.y0).min() < fast  # measured 132


def test_a_non_finite_velocity_is_raised_for_the_newton_iteration():
    """A non-finite flow (an implicit step's wild iterate) raises FloatingPointError, one of
    the integrators' STAGE_ERRORS, so the Newton iteration fails and the step is retried; a
    returned NaN reached Radau's stage solve and ended the run (stomatocyte-membrane, 48
    elements, t = 0.0747 s)."""
    from vesicle_common.integrators import STAGE_ERRORS

    sc = _scene(0.004, 1e-3, 8)
    m = FemModel(sc, pressure="P2+slaved")
    flow = m.op.velocity

    def overflowing(x):  # the KKT solve's overflow on a degenerate iterate, as measured
        xdot, lam, W = flow(x)
        xdot[m.curve.free[0]] = np.nan
        return xdot, lam, W

    m.op.velocity = overflowing
    with pytest.raises(FloatingPointError):
        m.velocity_slip(m.y0)
    assert FloatingPointError in STAGE_ERRORS


def test_the_slaved_l2_rest_condition_counts_the_normal_velocity_only():
    """A slaved L2 flow is at rest when n . U = 0; its tangential part is the parametrisation's
    relaxation (stomatocyte-l2-free at the sphere: FemModel.stationarity_residual). With U the
    rigid axial translation e_z on the sphere (exact on Hermite elements), the residual is
    (int n_z^2 dS)^(1/2) = (4 pi / 3)^(1/2), not |e_z| = (4 pi)^(1/2)."""
    m = FemModel(loads(mode_scene(diss="l2", until=0.005, every=1e-4, amp=0.0, n=12)),
                 pressure="+slaved")
    ez = np.zeros(m.curve.ndof)
    ez[m.curve.z_value] = 1.0
    U = ez[m.curve.free]
    m.velocity_slip = lambda y: (U, 0.0, 0.0)
    res = m.stationarity_residual(m.y0)
    assert abs(res / np.sqrt(4.0 * np.pi / 3.0) - 1.0) < 1e-6
    assert abs(res / np.sqrt(4.0 * np.pi) - 1.0) > 0.4


def test_slaved_l2_mode_decays_at_the_linearised_rate(tmp_path):
    """Sphere + 1e-2 P_2, the L2 flow alone with the slaved slip ("+slaved"), 12 elements, to
    0.5 tau: the artificial tangential friction is SLAVED_L2_TANGENTIAL mu_hat, the rest
    condition n . U = 0. gamma_2 = 24 / tau. Measured: the energy fit 24.0022 (9.3e-5 high; 24
    elements 23.9959, the spline's slaved 24 spans 23.9953: the window's nonlinearity), e_inf
    1 + 6.9e-12 (without the slip 1 + 5.9e-11), identity cumulative 2.6e-9, per interval
    1.2e-7, the slip's share 3.1e-6, stationarity ratio 7.4e-6; 4.5 s."""
    from membrane_fem.relaxation import run
    from vesicle_common.slip import SLAVED_L2_TANGENTIAL

    sc = loads(mode_scene(diss="l2", until=0.005, every=1e-4, amp=1e-2, n=12))
    m = FemModel(sc, pressure="+slaved")
    assert m.flow.mu_tilde == SLAVED_L2_TANGENTIAL * m.flow.mu_hat
    s = run(sc, out=tmp_path, quiet=True, pressure="+slaved")
    assert s["status"] == "finished" and s["stationarity_residual_ratio"] < 1e-4
    assert abs(1.0 / (2.0 * s["relaxation_time_reduced"]) / 24.0 - 1.0) < 1e-3
    assert s["final_energy"] - 1.0 < 1e-10
    assert s["energy_identity_error_cumulative"] < 1e-7
    assert s["energy_identity_error"] < 1e-6
    assert abs(s["slip_dissipation_fraction"]) < 1e-5


def test_the_singular_oblate_start_is_slaved_in_place():
    """oblate-membrane (its start is singular in the continuum, module doc), 24 elements: along
    the constrained reparametrisations the initial slaving converges in 5 Newton steps, moves
    the rims' axial extent by 1.7e-7 R0 and lowers e by 5.8e-6; along straight lines it did
    not converge in 30 (the rims moved by 9.1e-4 and 9.5e-4 R0, e down 9.0e-4).
    The centroid is restored after each step either way (measured -1.2e-4 R0 without, at 48
    elements, straight)."""
    from membrane_fem import functionals as fn
    from membrane_fem.relaxation import initial_curve
    from vesicle_common.scenes import load

    sc = load("oblate-membrane")
    sc = dataclasses.replace(sc, discretization=dataclasses.replace(sc.discretization,
                                                                      mesh="material"))
    _, x0, _ = initial_curve(sc, 24)
    m = FemModel(sc, 24, "P2+slaved")
    zv = m.curve.z_value
    x1 = m.x(m.y0)
    info = m.info["slaved_initial"]
    assert info["iterations"] < 10
    assert abs(info["energy_change"]) < 2e-5 * fn.energy(m.curve, x0, m.c0) / (8 * np.pi)
    extent = lambda x: np.array([x[zv].min(), x[zv].max()])  # noqa: E731 (the rims)
    assert np.abs(extent(x1) - extent(x0)).max() < 1e-5
    assert abs(m.slip.centroid(x1) - m.slip.centroid(x0)) < 1e-12
    m = FemModel(sc, 24, "P2+slaved+straight")
    x1 = m.x(m.y0)
    assert m.info["slaved_initial"]["iterations"] == 30
    assert np.abs(extent(x1) - extent(x0)).max() > 1e-4
    assert abs(m.slip.centroid(x1) - m.slip.centroid(x0)) < 1e-12
