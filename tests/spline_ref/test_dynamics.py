"""Constraint matrices against direct quadrature and finite differences, inf-sup stability of the
pressure space, the flow's energy identity, and the sphere's relaxation rates against the
derived formulas (spline_ref/dynamics.py docstring)."""
import json

import numpy as np
import pytest

from spline_ref import dynamics as Dy
from spline_ref import functionals as F
from spline_ref.basis import SplineBasis
from spline_ref.geometry import Geometry
from spline_ref.testing import wobbly_curve, random_velocity




def direct_fields(basis, P, V):
    """div_s v (Cartesian form), v_n, H, dS at the Gauss points from dense basis tables."""
    u, w = basis.u.ravel(), basis.w.ravel()
    B = basis.evaluate(u, 2)
    n = basis.n
    r, r1, r2 = (B[d] @ P[:n] for d in range(3))
    z1, z2 = B[1] @ P[n:], B[2] @ P[n:]
    rd, rd1, zd, zd1 = B[0] @ V[:n], B[1] @ V[:n], B[0] @ V[n:], B[1] @ V[n:]
    a = np.hypot(r1, z1)
    H = (-r2 * z1 + r1 * z2) / a**3 + z1 / (r * a)
    div = (r1 * rd1 + z1 * zd1) / a**2 + rd / r
    vn = (-z1 * rd + r1 * zd) / a
    return dict(div=div, vn=vn, H=H, zd=zd, dS=2 * np.pi * r * a * w, u=u)


@pytest.mark.parametrize("degree,drop,coarsen", [(3, 1, 1), (4, 1, 1), (5, 1, 1), (5, 2, 1),
                                                 (4, 1, 2), (5, 1, 2), (5, 1, 3)])
def test_inextensibility_against_direct_quadrature(degree, drop, coarsen):
    basis = SplineBasis(9, degree)
    P = wobbly_curve(basis)
    geom = Geometry(basis, P)
    qb = Dy.pressure_basis(basis, drop, coarsen)
    L = Dy.inextensibility(geom, qb)
    rng = np.random.default_rng(1)
    for seed in range(3):
        V = random_velocity(basis.n, seed)
        qc = rng.standard_normal(qb.n)
        d = direct_fields(basis, P, V)
        q = qb.evaluate(d["u"], 0)[0] @ qc
        np.testing.assert_allclose(qc @ L.T @ V, (q * d["div"] * d["dS"]).sum(), rtol=1e-12)
        # the seed's form (r v_t)'/(a r) - H v_n, via a finite-difference (r v_t)'
        h = 1e-6

        def rvt(x):
            B = basis.evaluate(x, 1)
            n = basis.n
            r1, z1 = B[1] @ P[:n], B[1] @ P[n:]
            return (B[0] @ P[:n]) * (r1 * (B[0] @ V[:n]) + z1 * (B[0] @ V[n:])) / np.hypot(r1, z1)

        u = d["u"]
        r = basis.evaluate(u, 0)[0] @ P[: basis.n]
        a = d["dS"] / (2 * np.pi * r * basis.w.ravel())
        div_seed = (rvt(u + h) - rvt(u - h)) / (2 * h) / (a * r) - d["H"] * d["vn"]
        np.testing.assert_allclose(div_seed, d["div"], rtol=1e-6,
                                   atol=1e-7 * np.abs(d["div"]).max())
    # dilation: div_s v = 2, so L^T P = 2 ∫ q dS
    ones = np.ones(qb.n)  # B-splines are a partition of unity
    np.testing.assert_allclose(ones @ L.T @ P, 2 * geom.area, rtol=1e-12)
    # the coarse space is nested in the fine one: its functions are exactly reproduced
    x = np.linspace(0.0, 1.0, 37)[:-1]
    from scipy.interpolate import BSpline

    np.testing.assert_allclose(qb.evaluate(x, 0)[0],
                               BSpline(qb.knots, np.eye(qb.n), qb.degree)(x), atol=1e-13)


def test_rates_of_global_quantities():
    # many Gauss points: the continuum forms below hold after an integration by parts, which the
    # quadrature of the non-polynomial integrands only approximates
    # measured gap: 9e-6 (6 points), 6e-10 (16), 3e-16 (32)
    basis = SplineBasis(10, 4, nquad=32)
    P = wobbly_curve(basis, 2)
    V = random_velocity(basis.n, 5)
    geom = Geometry(basis, P)
    d = direct_fields(basis, P, V)
    h = 1e-6

    def fd(fun):
        return (fun.value(Geometry(basis, P + h * V))
                - fun.value(Geometry(basis, P - h * V))) / (2 * h)

    np.testing.assert_allclose(Dy.area_rate(geom) @ V, fd(F.area()), rtol=1e-8)
    np.testing.assert_allclose(Dy.volume_rate(geom) @ V, fd(F.volume()), rtol=1e-8)
    # continuum forms (closed surface, inward normal): dS/dt = -∫ H v_n dS, dV/dt = -∫ v_n dS
    np.testing.assert_allclose(Dy.area_rate(geom) @ V, -(d["H"] * d["vn"] * d["dS"]).sum(),
                               rtol=1e-10)
    np.testing.assert_allclose(Dy.volume_rate(geom) @ V, -(d["vn"] * d["dS"]).sum(), rtol=1e-10)
    np.testing.assert_allclose(Dy.translation_rate(geom) @ V, (d["zd"] * d["dS"]).sum(), rtol=1e-12)


@pytest.mark.parametrize("degree", [3, 5])
def test_inf_sup_does_not_collapse(degree):
    """Pressure degree p - 1 on the sphere; measured 0.67 - 0.71 for 8 - 128 elements, p = 3..5."""
    betas = [Dy.inf_sup(e, degree, drop=1) for e in (8, 16, 32, 64)]
    assert min(betas) > 0.6
    assert betas[-1] > 0.99 * betas[-2]


@pytest.mark.slow
def test_inf_sup_on_equilibrium_shapes():
    """On a prolate (v = 0.8) and an oblate discocyte (v = 0.6) the p - 1 pair stays bounded away
    from zero up to 128 elements and converges to its limit (the decrements shrink), while
    p - 0 and p - 2 decay under refinement on the prolate. Measured 2026-12-22 (16, 32, 64, 128
    elements): oblate 0.776, 0.748, 0.722, 0.711 (decrements 0.028, 0.026, 0.011); the prolate
    0.865 at 64 and 128. (The 0.69 - 0.71 recorded on 2026-12-13 were other shapes: the oblate
    at 128 spans did not converge from 2026-12-1x until the statics' round-off-floor rule,
    483c80b, so this test failed at ``res.converged`` in between.)"""
    from spline_ref.statics import equilibrium

    for v, branch in ((0.8, "prolate"), (0.6, "oblate")):
        betas = []
        for e in (16, 32, 64, 128):
            res = equilibrium(v, branch=branch, elements=e, degree=5)
            assert res.converged, (branch, e, res.message)
            betas.append(Dy.inf_sup(e, 5, drop=1, P=res.P))
        steps = -np.diff(betas)
        assert min(betas) > 0.65
        # converging: the last change is small and smaller than half the one before it (or the
        # sequence has already settled to round-off)
        assert abs(steps[-1]) < 0.02 and (abs(steps[-1]) < 0.5 * abs(steps[-2])
                                          or abs(steps[-1]) < 1e-8), betas


@pytest.mark.parametrize("dissipation", [["l2"], ["membrane"], ["l2", "membrane"]])
def test_energy_identity_of_the_flow(dissipation):
    """dE/dt (finite difference along Pdot) = -2 W, and the constraints hold."""
    basis = SplineBasis(12, 5)
    P = wobbly_curve(basis, 3)
    Pdot, lam, W = Dy.flow_velocity(basis, P, dissipation, C0=0.4, volume=True)
    h = 1e-6 / np.abs(Pdot).max()
    E = F.energy(C0=0.4)
    dE = (E.value(Geometry(basis, P + h * Pdot)) - E.value(Geometry(basis, P - h * Pdot))) / (2 * h)
    assert W > 0
    np.testing.assert_allclose(dE, -2 * W, rtol=1e-7)
    L = Dy.constraint_matrix(Geometry(basis, P), dissipation, volume=True)
    assert np.abs(L.T @ Pdot).max() < 1e-10 * np.abs(Pdot).max()


SPHERE_TOL = 1e-6  # brief's acceptance; measured max over l = 2..8 at 48 elements: 6e-9 - 1e-8


@pytest.mark.parametrize("tension", [0.0, 3.0, -1.5])
@pytest.mark.parametrize("dissipation", [["l2"], ["membrane"], ["l2", "membrane"], ["stokes"],
                                         ["stokes", "membrane"], ["stokes", "l2", "membrane"]])
def test_sphere_rates(dissipation, tension):
    """Bulk fluid (equal viscosities, inextensible membrane): measured max error over l = 2..8 at
    48 elements 6.7e-9 (sigma = 3), 7.0e-9 with l2 and membrane added (sigma = -1.5)."""
    d = Dy.modes(dissipation, tension=tension, lmax=8, elements=48, degree=5)
    assert list(d["rates"]) == [str(l) for l in range(2, 9)]
    for l in range(2, 9):
        ref = Dy.reference_rate(l, dissipation, tension)
        assert abs(d["rates"][str(l)] - ref) < SPHERE_TOL * abs(ref), (l, d["rates"][str(l)], ref)
        assert d["purity"][str(l)] > 1 - 1e-9
    json.dumps(d, allow_nan=False)


@pytest.mark.parametrize("dissipation", [["l2"], ["membrane"]])
def test_sphere_rate_convergence_order(dissipation):
    """Rate error ~ h^(2(p-1)) for the fourth-order problem; measured ~ h^9.5 - h^10.6 at p = 5
    from 16 to 32 elements: assert at least order 8."""
    e16 = max(Dy.modes(dissipation, elements=16)["relative_error"].values())
    e32 = max(Dy.modes(dissipation, elements=32)["relative_error"].values())
    assert e16 / e32 > 2.0**8


def test_l2_rates_do_not_depend_on_the_artificial_tangential_viscosity():
    base = Dy.modes(["l2"], elements=48)["rates"]
    for mt in (1e-2, 1e2):
        r = Dy.modes(["l2"], elements=48, mu_tilde=mt)["rates"]
        for l in base:
            assert abs(r[l] - base[l]) < 1e-7 * base[l]


def test_reference_rates_closed_forms():
    l = np.arange(2, 9)
    np.testing.assert_allclose(Dy.reference_rate(l, ["l2"]), (l - 1) * l * (l + 1) * (l + 2))
    np.testing.assert_allclose(Dy.reference_rate(l, ["membrane"]), l**2 * (l + 1) ** 2 / 4)
    both = 1 / (1 / Dy.reference_rate(l, ["l2"], 2.0) + 1 / Dy.reference_rate(l, ["membrane"], 2.0))
    np.testing.assert_allclose(Dy.reference_rate(l, ["l2", "membrane"], 2.0), both)
    # Milner & Safran (1987) / Seifert (1997), equal viscosities, sigma in kappa / R0^2
    sig = 2.0
    ms = (l - 1) * (l + 2) * l * (l + 1) * (l * (l + 1) + sig) / ((2 * l + 1) * (2 * l**2 + 2 * l - 1))
    np.testing.assert_allclose(Dy.reference_rate(l, ["stokes"], sig), ms)
    both = 1 / (1 / ms + 1 / Dy.reference_rate(l, ["membrane"], sig))
    np.testing.assert_allclose(Dy.reference_rate(l, ["stokes", "membrane"], sig), both)


@pytest.mark.parametrize("kwargs,match", [
    (dict(dissipation=["viscous"]), "unknown dissipation"),
    (dict(dissipation=["l2"], scene="a.toml"), "scene"),
    (dict(dissipation=["l2"], lmax=1), "lmax"),
    (dict(dissipation=["l2"], lmax=12, elements=8), "elements"),
    (dict(dissipation=["l2"], degree=2), "degree"),
    (dict(dissipation=["membrane"], degree=3, drop=3), "pressure degree"),
])
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Dy.modes(**kwargs)


def test_cli_modes(capsys):
    from verification.cli import main

    assert main(["modes", "--solver", "spline", "--dissipation", "membrane,l2", "--tension", "1",
                 "--lmax", "5", "--elements", "32", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["dissipation"] == ["membrane", "l2"] and d["elements"] == 32
    for l in range(2, 6):
        ref = Dy.reference_rate(l, ["l2", "membrane"], 1.0)
        assert abs(d["rates"][str(l)] - ref) < 1e-5 * ref
    assert main(["modes", "--solver", "spline", "--dissipation", "stokes", "--lmax", "4",
                 "--elements", "32", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["dissipation"] == ["stokes"]
    for l in range(2, 5):
        assert abs(d["rates"][str(l)] - Dy.reference_rate(l, ["stokes"])) < 1e-6 * d["rates"][str(l)]
    assert main(["modes", "--solver", "spline", "--dissipation", "viscous"]) == 2


def test_perturbed_sphere_and_its_legendre_amplitudes():
    basis = SplineBasis(16, 5)
    a = Dy.legendre_amplitudes(basis, Dy.perturbed_sphere(basis, 3, 2e-3), 6)
    # area rescaling changes a_0 and a_3 at O(amplitude^2); measured |a_1| = 1e-9 (the centroid,
    # O(amplitude^2)), the others 1e-11 (fit error)
    np.testing.assert_allclose(a[3], 2e-3, rtol=1e-5)
    assert abs(a[0] - 1) < 1e-5 and abs(a[1]) < 1e-8
    assert np.abs(np.delete(a, [0, 1, 3])).max() < 1e-10


def test_relax_l2_decays_at_the_linearised_rate_with_the_energy_identity():
    """P_2 perturbation 1e-4 of the unit sphere, L2 flow, BDF2 with 200 and 400 steps over
    4 / gamma_2. Measured: rate errors 1.1e-4 and 8.9e-6 (BDF2, O(h^2)); their Richardson
    extrapolation -2.4e-5 (the O(amplitude) nonlinearity: -2.0e-4 at amplitude 1e-3);
    energy-identity defects 5.9e-4 and 1.5e-4 (trapezoidal rule in time, O(h^2))."""
    gamma = Dy.reference_rate(2, ["l2"])
    runs = [Dy.relax(2, 1e-4, ["l2"], elements=16, h=4 / gamma / m) for m in (200, 400)]
    for d in runs:
        assert d["status"] == 0 and d["nsteps"] in (200, 400)
        assert np.all(np.diff(d["energy"]) < 0) and np.all(d["dissipation_potential"] >= 0)
        assert abs(d["amplitude"][-1] / d["amplitude"][0] - np.exp(-4)) < 1e-3 * np.exp(-4)
    r200, r400 = runs[0]["rate"], runs[1]["rate"]
    assert abs(r400 - gamma) < 1e-4 * gamma
    r_ex = r400 + (r400 - r200) / 3
    assert abs(r_ex - gamma) < 5e-5 * gamma
    i200, i400 = runs[0]["energy_identity"], runs[1]["energy_identity"]
    assert i400 < 2e-4 and 3.5 < i200 / i400 < 4.5


@pytest.mark.slow
def test_relax_membrane_decays_at_the_linearised_rate():
    """Membrane viscosity, local inextensibility: gamma_2 = 9 (measured 8.99944 at 400 steps)."""
    gamma = Dy.reference_rate(2, ["membrane"])
    d = Dy.relax(2, 1e-4, ["membrane"], elements=16, h=4 / gamma / 400)
    assert d["status"] == 0
    assert abs(d["rate"] - gamma) < 1e-4 * gamma and d["energy_identity"] < 2e-4


@pytest.mark.slow
@pytest.mark.parametrize("degree", [4, 5])
@pytest.mark.parametrize("dissipation", [["l2"], ["membrane"]])
def test_sphere_rate_asymptotic_order(dissipation, degree):
    """From 32 to 64 elements the max rate error (l = 2..8) falls as h^(2(p-1)); measured orders
    6.4 (p = 4) and 8.7 - 8.2 (p = 5)."""
    e = [max(Dy.modes(dissipation, elements=m, degree=degree)["relative_error"].values())
         for m in (32, 64)]
    assert np.log2(e[0] / e[1]) > 2 * (degree - 1) - 0.3


def test_modes_with_scene_material_in_si():
    """--scene: the scene's SI constants; membrane + L2 rates in 1/s against the formula with
    kappa, mu, mu_hat, R0 of the scene (seed Table 4.1 values in oblate-membrane)."""
    from vesicle_common.scenes import load

    sc = load("oblate-membrane")
    m = sc.material
    d = Dy.modes(["membrane", "l2"], lmax=5, elements=24, degree=5, scene="oblate-membrane")
    for l in range(2, 6):
        K = (l - 1) * (l + 2) * m.kappa * l * (l + 1)
        D = (m.l2_friction * m.radius**4
             + 4 * m.membrane_viscosity * m.radius**2 * (l - 1) * (l + 2) / (l * (l + 1)))
        assert abs(d["rates_si"][str(l)] / (K / D) - 1) < 1e-6
    assert d["time_unit_s"] == sc.viscous_time()


def test_stretch_of_a_dilation_and_a_translation():
    """stretch = ||div_s v|| / ||v||: v = X (the control points as velocity) has div_s v = 2
    everywhere (its norm from the curve's own geometry), a translation along z none."""
    basis = SplineBasis(12, 4)
    P = wobbly_curve(basis)
    g = Geometry(basis, P)
    expected = 2.0 * np.sqrt(g.dS.sum() / np.sum((g.r**2 + g.z**2) * g.dS))
    shift = np.concatenate([np.zeros(basis.n), np.ones(basis.n)])
    got = Dy.stretch(g, np.column_stack([P, shift]))
    assert got[0] == pytest.approx(expected, rel=1e-12)
    assert got[1] < 1e-13
