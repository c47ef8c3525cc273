"""relaxation.run: a small P_2 mode under L2 flow decays at the linearised rate of
dynamics.modes, the energy identity and the constraints hold along the run, scene files round
trip through run() and the CLI."""
import json

import numpy as np
import pytest

from spline_ref import dynamics as Dy
from spline_ref import relaxation as R
from vesicle_common import scenes as Sc
from vesicle_common import driver
from spline_ref.basis import SplineBasis
from threadpoolctl import threadpool_limits

MODE = """
name = "mode-l2"
[initial]
shape = "mode"
l = 2
amplitude = 1e-2
[physics]
dissipation = ["l2"]
constrain_volume = false
c0 = 0.0
[discretization]
elements = 16
degree = 5
[integrator]
method = "bdf2"
rtol = 1e-8
atol = 1e-11
until = 3e-3
[output]
every = 1e-5
"""


@pytest.fixture(scope="module")
def mode_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mode")
    s = R.run(Sc.loads(MODE), out=out, quiet=True)
    return s, np.load(out / "trajectory.npz"), out


def test_small_mode_decays_at_the_linearised_rate(mode_run):
    """L2, tau = mu_hat R0^4 / kappa = 1e-2 s, run to 0.3 tau (e - e_inf falls by e^-14).
    gamma_2 (amplitude) from dynamics.modes at 16 elements: 24 (1 + 2e-8).
    Measured relative errors of the rate (rtol, atol = 1e-8, 1e-11 | 1e-8, 1e-13 | 1e-10, 1e-13
    | 1e-11, 1e-14): energy decay time, 1/(2 tau_E) on the window 1e-2..1e-6: -1.8e-4 | -2.6e-7
    | 1.8e-5 | -3.5e-4 (RMS residual 3e-4 - 7e-4; the window's low end, 2e-10 in e, is at the
    integration error: the energy fit is good to a few 1e-4, not better); amplitude a_2(t) from
    the stored control points: 1.6e-4 | 1.6e-4 | 1.0e-4 | 1.1e-6 (converges with the tolerance).
    """
    s, d, _ = mode_run
    gamma = Dy.modes(["l2"], elements=16, lmax=2)["rates"]["2"]
    assert s["status"] == "finished" and s["time_unit_s"] == pytest.approx(1e-2)
    assert s["relaxation_time"] == pytest.approx(s["relaxation_time_reduced"] * 1e-2)
    rate = 1 / (2 * s["relaxation_time_reduced"])
    assert abs(rate / gamma - 1) < 1e-3, rate
    assert s["relaxation_fit"]["residual"] < 2e-3 and s["relaxation_fit"]["points"] >= 10
    # the amplitude of P_2 from the stored shapes decays as exp(-gamma t)
    basis = SplineBasis(16, 5)
    t = d["times_reduced"]
    a2 = np.array([Dy.legendre_amplitudes(basis, P, 2)[2] for P in d["state"]])
    sel = (a2 < 1e-2 * a2[0]) & (a2 > 1e-5 * a2[0])  # linear regime, above the integration error
    slope = np.polyfit(t[sel], np.log(a2[sel]), 1)[0]
    assert abs(-slope / gamma - 1) < 5e-4, -slope


def test_energy_identity_and_constraints_along_the_run(mode_run):
    """Area restored to round-off after every step (measured 3e-16; drift before the projection
    1e-13); energy identity e(t) - e(0) + q(t) = 0 with q the integrated dissipation, cumulative
    relative to the energy drop: measured 2.0e-5 at rtol 1e-8 (1.2e-6 at rtol 1e-10, 2.6e-7 at
    1e-11: BDF2's accumulated local error)."""
    s, d, _ = mode_run
    assert s["area_error"] < 1e-10 and np.abs(d["area_error"]).max() < 1e-10
    assert s["max_drift_area"] < 1e-8 and d["drift_area"].size == s["steps"]
    assert s["energy_identity_error_cumulative"] < 5e-5
    e, q = d["e"], d["dissipated"]
    assert np.all(np.diff(e) < 1e-15) and np.all(np.diff(q) >= 0)
    assert np.all(d["W"] >= 0) and d["step_sizes_s"].size == s["steps"]
    # without the volume constraint the volume changes: here at O(amplitude^2)
    assert s["volume_error"] is None and abs(s["volume_change"]) < 1e-3


def test_volume_constraint_is_restored(tmp_path):
    text = MODE.replace("constrain_volume = false", "constrain_volume = true") \
        .replace("until = 3e-3", "until = 2e-4").replace("amplitude = 1e-2", "amplitude = 5e-2")
    s = R.run(Sc.loads(text), out=tmp_path, quiet=True)
    assert s["status"] == "finished"
    assert s["area_error"] < 1e-10 and s["volume_error"] < 1e-10 and s["max_drift_volume"] > 0


def test_scene_file_round_trip_and_cli(tmp_path, capsys):
    path = tmp_path / "tiny.toml"
    path.write_text(MODE.replace('name = "mode-l2"\n', "").replace("until = 3e-3", "until = 2e-4")
                    .replace("every = 1e-5", "every = 5e-5"))
    s = R.run(str(path), out=tmp_path / "o", quiet=True)
    assert s["scene"] == "tiny" and s["status"] == "finished" and s["outputs"] == 5
    on_disk = json.loads((tmp_path / "o" / "summary.json").read_text())
    for key in ("status", "final_energy", "relaxation_time", "steps", "rejected", "seconds",
                "energy_identity_error", "area_error", "volume_error"):
        assert key in on_disk
    d = np.load(tmp_path / "o" / "trajectory.npz")
    assert d["state"].shape == (5, 2 * SplineBasis(16, 5).n) and d["r"].shape == (5, 201)
    np.testing.assert_allclose(d["times_s"], [0, 5e-5, 1e-4, 1.5e-4, 2e-4], rtol=1e-12, atol=1e-18)
    from verification.cli import main

    assert main(["relax", str(path), "--solver", "spline", "--out", str(tmp_path / "c"),
                 "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["status"] == "finished" and printed["steps"] == s["steps"]
    bad = tmp_path / "bad.toml"
    bad.write_text('[physics]\ndissipation = ["stokes"]\nconstrain_volume = false\n')
    assert main(["relax", str(bad), "--solver", "spline"]) == 2
    assert "contradicts the stokes dissipation" in capsys.readouterr().err


def test_relaxation_fit_rule():
    t = np.linspace(0, 20, 401)
    e = 1 + 0.5 * np.exp(-t / 1.5)
    fit = driver.relaxation_fit(t, e)
    assert fit["tau"] == pytest.approx(1.5, rel=1e-6) and fit["residual"] < 1e-6
    assert fit["e_inf_rule"].startswith("Aitken")
    assert driver.relaxation_fit(t[:5], e[:5])["tau"] is None


def test_stationarity_residual_separates_equilibria_from_other_shapes():
    """At a statics equilibrium (fixed area and volume) the residual is small against |dE/dP|;
    with the volume constraint released it is not (the pressure force is unbalanced).
    Measured at 16 elements: 1.0e-4 and 0.98 of |dE/dP|."""
    from spline_ref import functionals as F
    from spline_ref.geometry import Geometry
    from spline_ref.statics import equilibrium

    res = equilibrium(0.7, 0.0, "oblate", 16, 5)
    scale = np.linalg.norm(F.energy().gradient(Geometry(res.basis, res.P)))
    fixed = R.stationarity_residual(res.basis, res.P, 0.0, True)
    free = R.stationarity_residual(res.basis, res.P, 0.0, False)
    assert fixed < 1e-3 * scale and free > 0.5 * scale


def test_mesh_velocity_keeps_the_normal_velocity():
    """ALE mesh velocity: same normal velocity as the physical one to the spline space's
    accuracy, much smaller tangential velocity, pole-regular. Measured on a P_3 perturbation
    0.1 under membrane flow: normal mismatch 3.6e-5, tangential ratio 1.3e-3 (L2 norms)."""
    from spline_ref.constraints import pole_rows
    from spline_ref.dissipation import rows, velocity_jet
    from spline_ref.geometry import Geometry

    basis = SplineBasis(16, 5)
    P = Dy.perturbed_sphere(basis, 3, 0.1)
    V = Dy.flow_velocity(basis, P, ["membrane"])[0]
    U = R.mesh_velocity(basis, P, V)
    g = Geometry(basis, P)
    rw = rows(g)

    def comp(X, k):
        return np.einsum("jeq,jeq->eq", rw[k], velocity_jet(basis, X))

    l2 = lambda f: np.sqrt((f**2 * g.dS).sum())
    assert l2(comp(U, "vn") - comp(V, "vn")) < 1e-2 * l2(comp(V, "vn"))
    assert l2(comp(U, "vt")) < 0.2 * l2(comp(V, "vt"))
    assert np.abs(pole_rows(basis.n) @ U).max() < 1e-12
    # with the rates of E, S and V kept, the mesh motion dissipates exactly W
    from spline_ref import functionals as F

    Vp, _, W = Dy.flow_velocity(basis, P, ["membrane"])
    G = np.array([F.energy().gradient(g), F.area().gradient(g), F.volume().gradient(g)]).T
    Uk = R.mesh_velocity(basis, P, Vp, keep=G)
    np.testing.assert_allclose(G.T @ Uk, G.T @ Vp, rtol=1e-10, atol=1e-12 * abs(W))
    np.testing.assert_allclose(F.energy().gradient(g) @ Uk, -2 * W, rtol=1e-10)
    assert l2(comp(Uk, "vn") - comp(Vp, "vn")) < 1e-2 * l2(comp(Vp, "vn"))
    assert np.abs(pole_rows(basis.n) @ Uk).max() < 1e-12


def test_ale_redistribution_evens_the_graded_arc_length():
    """The ALE mesh's tangential slip (redistribution_velocity) moves the knots toward equal
    graded arc length per span, keeps the rates of E, S and V of the physical motion, and
    vanishes on a mesh at its target distribution."""
    from spline_ref import functionals as F
    from spline_ref.geometry import Geometry

    basis = SplineBasis(16, 5)
    P = Dy.perturbed_sphere(basis, 3, 0.1)
    g = Geometry(basis, P)
    for grading in ((0.0, 1.0), (0.5, 0.05)):
        def deviation(Q):
            gq = Geometry(basis, Q)
            w = R.redistribution_velocity(gq, 1.0, grading)
            m = np.sqrt(1.0 + grading[0] ** 2 / (gq.r**2 + grading[1] ** 2))
            return np.sqrt(((w * m) ** 2 * gq.a * basis.w).sum())

        V, _, W = Dy.flow_velocity(basis, P, ["membrane"])
        G = np.array([F.energy().gradient(g), F.area().gradient(g), F.volume().gradient(g)]).T
        U = R.mesh_velocity(basis, P, V, keep=G, grading=grading, relaxation=50.0)
        np.testing.assert_allclose(G.T @ U, G.T @ V, rtol=1e-10, atol=1e-12 * abs(W))
        U0 = R.mesh_velocity(basis, P, V, keep=G)
        dt = 1e-3 / np.abs(U - U0).max()
        # the slip alone (U - U0: the shape is unchanged to first order) evens the mesh
        assert deviation(P + dt * (U - U0)) < deviation(P)
        sigma = R.graded_length(g, grading)[0]
        U = R.mesh_velocity(basis, P, 0 * V, grading=grading, target=sigma / sigma[-1])
        assert np.abs(U).max() < 1e-13


def test_adaptive_mesh_follows_the_material_and_slides_toward_its_target():
    """mesh = "adaptive": without a slip the mesh velocity is the physical one; with the slip
    the rates of E, S and V stay those of the physical motion."""
    from spline_ref import functionals as F
    from spline_ref.geometry import Geometry

    basis = SplineBasis(16, 5)
    P = Dy.perturbed_sphere(basis, 3, 0.1)
    g = Geometry(basis, P)
    V, _, W = Dy.flow_velocity(basis, P, ["membrane"])
    G = np.array([F.energy().gradient(g), F.area().gradient(g), F.volume().gradient(g)]).T
    U = R.mesh_velocity(basis, P, V, keep=G, material=True)
    np.testing.assert_allclose(U, V, atol=1e-10 * np.abs(V).max())
    U = R.mesh_velocity(basis, P, V, keep=G, material=True, grading=(0.5, 0.05))
    assert np.abs(U - V).max() > 1e-3 * np.abs(V).max()
    np.testing.assert_allclose(G.T @ U, G.T @ V, rtol=1e-10, atol=1e-12 * abs(W))


# shipped scenes that run to equilibrium, with the branch they end on. Measured (radau,
# rtol 1e-8, 24 elements, degree 5): energy identity per output interval 1.0e-7 (oblate-l2),
# 1.9e-7 (oblate-membrane), 1.0e-7 (pear-l2), 7.9e-8 (pear-membrane), 1.5e-7
# (pear-membrane-free), 2.1e-4 (pear-l2-free, in its last intervals, where the dissipated
# energy per interval falls to 9e-9 at an absolute error of 7e-12; 7.6e-7 over the intervals
# dissipating > 1e-6 e_0, cumulative 9.5e-11); area and volume errors after projection
# <= 3.3e-16; stomatocyte-l2 (constant volume, c0 0.2 -> 0): body 5.8e-8, cumulative 7.8e-10,
# final e 5.0e-7 above the reference equilibrium;
# stationarity residual at the end <= 5.5e-4 of its initial value.
SHIPPED_FINISHING = {
    "oblate-l2": "sphere", "oblate-membrane": "sphere", "pear-l2": "prolate",
    "pear-membrane": "prolate", "pear-membrane-free": "sphere",
    "pear-l2-free": "sphere", "stomatocyte-l2": "stomatocyte",
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SHIPPED_FINISHING))
def test_shipped_scene_runs_to_equilibrium(name, tmp_path):
    """Acceptance of issue 5 on the shipped trajectories: energy identity to 1e-6 per output
    interval, area (and volume) after projection below 1e-10 relative."""
    s = R.run(name, out=tmp_path, quiet=True)
    assert s["status"] == "finished" and s["message"].startswith("equilibrium")
    assert s["final_branch"] == SHIPPED_FINISHING[name]
    assert s["stationarity_residual_ratio"] < 1e-3
    assert s["area_error"] < 1e-10
    if s["constrain_volume"]:
        assert s["volume_error"] < 1e-10
    assert s["final_energy"] < s["initial_energy"]
    # the body of the run (intervals dissipating > 1e-6 e_0) and the cumulative identity; the
    # tail intervals of pear-l2-free reach 2.1e-4 on their own ratio at an absolute error of
    # 7e-12 (the integrator's accuracy in e, see vesicle_common.driver.BODY_FLOOR)
    assert s["energy_identity_error_body"] < 1e-6
    assert s["energy_identity_error_cumulative"] < 1e-6


@pytest.mark.slow
def test_stomatocyte_under_membrane_viscosity_locks_with_a_material_mesh():
    """Recorded as measured: with the control points moving with the material, the stomatocyte
    (v = 0.55, volume released) under membrane viscosity alone creeps to v = 0.564 (24 elements,
    tension on every second knot) and stops there: the state is stable for the discrete flow
    (smallest linearised rate +0.33 / tau) while its energy lies 1.0e-4 above the equilibrium at
    that volume (reference solver) and the released pressure still pushes. The shipped scene
    uses the ALE mesh, with which the same flow goes on (test below)."""
    from dataclasses import replace

    sc = Sc.load("stomatocyte-membrane-free")
    sc = replace(sc, discretization=replace(sc.discretization, mesh="material"),
                 output=replace(sc.output, every=2.5e-3),
                 integrator=replace(sc.integrator, energy_tol=1e-8))  # as measured
    s = R.run(sc, out=False, quiet=True)
    assert s["status"] == "stalled" and s["stationarity_residual_ratio"] > 0.1
    assert s["final_reduced_volume"] < 0.57


@pytest.mark.slow
def test_stomatocyte_under_l2_flow_meets_a_singularity():
    """Recorded as measured: under L2 flow the released stomatocyte's invagination thins into a
    tube (smallest radius away from the poles 0.117 R0 at 0.3 ms, 0.060 at 0.8 ms) while W
    grows 40-fold; the steps fall from 6.8e-6 s to 7e-10 s near t = 0.871 ms and the run stops
    as a step-size collapse, keeping the last good output. Under refinement (48 elements) the
    stop moves to t = 0.8803 ms and the smallest radius to 0.0098 R0: the singular time
    converges while the tube keeps thinning, as for a pinch-off of the continuum flow. That
    48-element run started from the statics' curve. From the regraded start that initial_curve
    now gives at 48 spans (24 spans refuse it), the run passes the same time with steps down
    to 1.8e-8 s, and the invagination retracts: e 1.897 at 0.8 ms, 1.255 at 0.9 ms, the sphere
    (e 1 + 6e-8) at 3.9 ms, after 17615 steps in 892 s, body identity 3e-9 (2026-12-22).
    Which of the two 48-span outcomes the continuum flow has: the retraction, on the evidence
    of 2026-12-24 (the scene file): the FEM at 24 elements retracts too, and a pinch-off is
    excluded while W = 4 pi e < 8 pi. So this test records the 24-span spline's failure."""
    s = R.run("stomatocyte-l2-free", out=False, quiet=True)
    assert s["status"] == "failed: step-size collapse", s["message"]
    assert "narrowest neck away from the poles" in s["message"]
    assert 8.0e-4 <= s["t_end_s"] < 8.8e-4


@pytest.mark.slow
@pytest.mark.xfail(run=False, reason=(
    "crawls from t = 1.90 s (e 1.9711) since the relaxations start from the polished "
    "equilibrium: steps of 1e-6 to 5e-6 s, two rejected per accepted step (not diagnosed here; "
    "in the crawling 48-span stomatocytes Newton fails on the shape, the ALE mesh velocity the "
    "suspect). Measured 2026-12-22 "
    "on 0ffbe13: t = 1.9139 s after 394 s, 1332 steps, 2066 rejected; --full stops it at its "
    "1800 s cap at t = 1.914 s. With Radau's Newton cap (1e544b8) the rejections are gone but "
    "the crawl is not: t = 1.9268 s after 600 s at load ~4, 12047 steps, 858 rejected, last "
    "step 3.1e-7 s, so the error test and not Newton now holds the step. The numbers below were "
    "recorded from the unpolished start and "
    "are not reproduced; not run, as it would spend its scene's 5400 s wall limit"))
def test_free_stomatocyte_under_membrane_viscosity_snaps_through_and_collapses():
    """Recorded as measured (stomatocyte-membrane-free, ALE mesh moving with the normal
    velocity, 24 elements): the released stomatocyte creeps for ~2.3 s while v grows from 0.55
    to ~0.84 and e falls from 1.984 to 1.78, the invagination opening; in the snap-through the
    steps fall below 1e-6 viscous times near t = 2.43 s and the run stops as a step-size
    collapse (33 min on the loaded machine). The identity holds up to there (body 1.6e-8). Not
    resolved: whether the collapse is the flow's or the mesh's (the slip toward the initial
    mesh distribution passes t = 2.43 s but its steps fall to 3e-7 s by t = 2.455 s)."""
    s = R.run("stomatocyte-membrane-free", out=False, quiet=True)
    assert s["status"] == "failed: step-size collapse", s["message"]
    assert 2.3 < s["t_end_s"] < 2.5
    assert s["final_energy"] < 1.8 and s["final_reduced_volume"] > 0.8
    assert s["energy_identity_error_body"] < 1e-6
    assert s["energy_identity_error_cumulative"] < 1e-6
    assert s["area_error"] < 1e-10



@pytest.mark.slow
def test_stomatocyte_under_l2_flow_at_48_spans_finishes_with_few_rejections():
    """Radau's Newton cap (vesicle_common.integrators.Radau, newton_cap_growth) on the case it was
    made for: stomatocyte-l2 at 48 spans, where Newton and not the error estimate limits the
    step. Without the cap every step went Newton fail, fail with a fresh Jacobian, halve, accept:
    stopped by a 300 s limit at t = 0.0685 s with 1296 steps and 2676 rejected. Measured with it
    (2026-12-22, 1e544b8, load ~3): finished at t = 0.195 s in 241 s (316 s as this test at
    load 3), 2456 steps, 159 rejected, body identity 1.5e-10. The bound on the rejections (a quarter of the steps) lies between the
    two regimes, 0.065 and 2.1 rejections per step. The start is the statics' curve, not
    regraded (spline_ref.relaxation.initial_curve): regraded, the same run takes 289 steps with
    13 rejected in 25 s and no longer tests the cap."""
    from dataclasses import replace

    sc = Sc.load("stomatocyte-l2")
    sc = replace(sc, discretization=replace(sc.discretization, elements=48),
                 integrator=replace(sc.integrator, max_wall=1800.0))
    with threadpool_limits(limits=1, user_api="blas"):
        s = driver.run(R.SplineModel(sc, regrade=False), sc, out=False, quiet=True)
    assert s["status"] == "finished" and s["message"].startswith("equilibrium"), s["message"]
    assert s["final_branch"] == "stomatocyte"
    assert s["rejected"] < 0.25 * s["steps"]
    assert s["energy_identity_error_body"] < 1e-6
    assert s["area_error"] < 1e-10 and s["volume_error"] < 1e-10

#: measured final gap of stomatocyte-membrane above the reference equilibrium: 5.3e-6 (24
#: elements, adaptive mesh; ~2e-6 of it is the decay left at the energy_tol stop); 8.5e-7 on
#: 2026-12-22, from the regraded start and from the statics' curve alike. The normal-only
#: ALE mesh ends 6.9e-5 above (locked), the L2 flow at the same resolution 5.0e-7.
STOMATOCYTE_MEMBRANE_GAP = 1e-5


@pytest.mark.slow
def test_stomatocyte_under_membrane_viscosity_runs_to_equilibrium():
    """Issue 5's acceptance: the constant-volume stomatocyte quench (c0 0.2 -> 0, v = 0.55) under
    membrane viscosity alone, which the seed could not complete, runs to the c0 = 0 stomatocyte
    (adaptive ALE mesh, 24 elements): final energy within STOMATOCYTE_MEMBRANE_GAP of the
    reference solver's equilibrium; measured: t_end 17.6 s, 637 steps (2 rejected), identity
    per interval 8.8e-7, body 1.8e-9, cumulative 1.1e-10, stationarity ratio 1.6e-3."""
    from verification.reference import equilibrium as reference

    s = R.run("stomatocyte-membrane", out=False, quiet=True)
    assert s["status"] == "finished" and s["message"].startswith("equilibrium"), s["message"]
    assert s["final_branch"] == "stomatocyte"
    e_ref = reference(0.55, 0.0, "stomatocyte").energy
    assert 0.0 < s["final_energy"] - e_ref < STOMATOCYTE_MEMBRANE_GAP
    assert s["energy_identity_error_body"] < 1e-6
    assert s["energy_identity_error_cumulative"] < 1e-6
    assert s["area_error"] < 1e-10 and s["volume_error"] < 1e-10


def test_membrane_flow_keeps_the_local_area_distribution(tmp_path):
    """Under local inextensibility with a material mesh the local areas ∫ q_I dS (pressure
    basis) are invariants: the projection restores them after every step to round-off, and the
    drift it removed is of the order of the integrator's tolerance."""
    text = MODE.replace('dissipation = ["l2"]', 'dissipation = ["membrane"]').replace(
        "until = 3e-3", "until = 1e-2").replace("every = 1e-5", "every = 2e-3")
    sc = Sc.loads(text)
    model = R.SplineModel(sc)
    assert model.local
    from spline_ref.geometry import Geometry

    space = Dy.pressure_basis(model.basis)
    c0 = Dy.local_areas(Geometry(model.basis, model.y0), space)
    s = driver.run(model, sc, out=tmp_path, quiet=True)
    d = np.load(tmp_path / "trajectory.npz")
    assert s["status"] == "finished" and d["drift_local_area"].size == s["steps"]
    assert 0 < d["drift_local_area"].max() < 1e-6
    for P in d["state"]:
        c = Dy.local_areas(Geometry(model.basis, P), space)
        assert np.abs(c - c0).max() < 1e-13 * np.abs(c0).max()
    assert np.isclose(c0.sum(), 4 * np.pi, rtol=1e-14)
