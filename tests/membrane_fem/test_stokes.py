"""The FEM bulk fluid: single-layer identities on the sphere (with their convergence tables), the
structure of A and D_st, and the bulk rates of the flow against the quasi-spherical theory and
the spline solver.

Measured tables (``python -m membrane_fem.stokes``, exact unit sphere, 6 outer Gauss points,
tanh-sinh step 1/6; relative errors):

    elements   drag     harmonics l<=8   Galerkin l<=4
       8      2.9e-12      9.8e-10          3.5e-05
      16      1.5e-12      2.8e-11          4.0e-07
      32      7.2e-13      1.6e-11          2.5e-09
      64      3.6e-13      8.0e-12          1.5e-11

drag: uniform traction -> rigid translation, F = 6 pi mu_b a U; harmonics: S[q] at the targets
for q = P_l e_r and dP_l/dth e_th, l = 1..8, against the exact 2x2 blocks; Galerkin: the
eigenvalues of the pencil (A, C) of l = 1..4 (both branches), which converge like h^8 (the
Galerkin eigenvalue error is the square of the cubic traction's approximation error). The
quadrature-only errors (drag, harmonics) fall like h log h once the tanh-sinh error is below the
far-field Gauss error, whose relative size per element pair is scale invariant.
"""
import json

import numpy as np
import pytest

from membrane_fem import functionals as fn
from membrane_fem import stokes as st
from membrane_fem.dynamics import Flow, FlowOperator, modes, reference_rate
from membrane_fem.geometry import HermiteCurve, make_nodes
from membrane_fem.statics import spheroid


def _print_table(title, rows):
    print(f"\n{title}\n{'elements':>8s} {'drag':>9s} {'harmonics':>10s} {'Galerkin':>9s}")
    for E, d, h, g in rows:
        print(f"{E:8d} {d:9.1e} {h:10.1e} {g:9.1e}")


@pytest.fixture(scope="module")
def table():
    rows = st.sphere_identities((8, 16, 32))
    _print_table("unit sphere", rows)
    return rows


# --- the exact blocks themselves ----------------------------------------------------------------

def test_sphere_block_gives_stokes_drag_and_milner_safran_friction():
    """l = 1: e_z = P_1 e_r + dP_1/dth e_th moves with u = 2 a q / (3 mu_b) (Stokes drag
    F = 6 pi mu_b a U for q = F / (4 pi a^2)); the block scales as a / mu_b; l >= 2 with the
    inextensible u_t = 2 u_n/(l(l+1)) on the unit sphere: the power q . u per int P_l^2 dS is the
    bulk friction mu_b (2l+1)(2l^2+2l-1)/(l(l+1)) (Milner & Safran 1987)."""
    a, mu = 1.7, 0.3
    assert np.allclose(st.sphere_block(1, a, mu) @ [1.0, 1.0], [2 * a / (3 * mu)] * 2,
                       rtol=1e-15, atol=0)
    assert np.allclose(st.sphere_block(4, a, mu), st.sphere_block(4) * a / mu, rtol=1e-15, atol=0)
    for l in range(2, 9):
        L = l * (l + 1.0)
        u = np.array([1.0, 2.0 / L])
        q = np.linalg.solve(st.sphere_block(l, 1.0, mu), u)
        power = q[0] * u[0] + L * q[1] * u[1]  # int |dP_l/dth|^2 dS = l(l+1) int P_l^2 dS
        assert power == pytest.approx(mu * (2 * l + 1) * (2 * l * l + 2 * l - 1) / L, rel=1e-14)
    with pytest.raises(ValueError):
        st.sphere_block(0)


# --- identities on the exact sphere -------------------------------------------------------------

def test_uniform_traction_translates_the_sphere(table):
    """F = 6 pi mu_b a U to 1e-11 from 8 elements; the error falls with refinement."""
    drag = np.array([r[1] for r in table])
    assert drag.max() < 1e-11
    assert np.all(np.diff(drag) < 0)


def test_single_layer_eigenvalues_on_vector_harmonics(table):
    """S[P_l e_r], S[dP_l/dth e_th], l = 1..8: to 1e-8 at 8 elements, 1e-10 from 16, falling."""
    harm = np.array([r[2] for r in table])
    assert harm[0] < 1e-8 and harm[1:].max() < 1e-10
    assert np.all(np.diff(harm) < 0)


def test_galerkin_eigenvalues_converge_like_h8(table):
    """Pencil (A, C) eigenvalues of l = 1..4 to 1e-8 at 32 elements; measured order 6.5 and 7.3
    between 8, 16, 32 elements."""
    gal = np.array([r[3] for r in table])
    assert gal[2] < 1e-8
    orders = np.log2(gal[:-1] / gal[1:])
    assert orders.min() > 6.0


def test_identities_invariant_under_scaling_translation_and_grading():
    """Radius 2, viscosity 0.5, centre z = 0.7: the unit sphere's accuracy (measured at 16
    elements: drag 1.5e-12, harmonics l <= 6 2.1e-11, Galerkin 4.0e-7). A mesh graded toward the
    poles (grading 0.5, equatorial elements 1.5 times the mean): drag 8.0e-12, 1.7e-12;
    harmonics 1.3e-10, 2.7e-11; Galerkin 3.1e-6, 2.5e-8 at 16, 32 elements."""
    (_, drag, harm, gal), = st.sphere_identities((16,), lmax=6, a=2.0, mu_b=0.5, z0=0.7)
    assert drag < 1e-11 and harm < 1e-10 and gal < 1e-6
    rows = st.sphere_identities((16, 32), lmax=6, grading=0.5)
    _print_table("graded mesh (0.5)", rows)
    (_, d16, h16, g16), (_, d32, h32, g32) = rows
    assert max(d16, d32) < 3e-11 and max(h16, h32) < 5e-10 and g32 < 1e-7
    assert d32 < d16 and h32 < h16 and np.log2(g16 / g32) > 6.0


def test_tanh_sinh_step_converges():
    """The near-field rule's step: harmonics error at 16 elements 4e-7 (step 1/3), 5e-9 (1/4),
    6e-11 (1/5), 2.8e-11 (1/6, the default; there the far-field Gauss floor takes over)."""
    errs = []
    for step in (1 / 3, 1 / 4, 1 / 5):
        layer = st.SingleLayer(HermiteCurve(make_nodes(16)), ts_step=step)
        B = st.sphere_block(3)
        v = layer.velocity(st.sphere_harmonic(3, 1.0, 0.0), shape=st.sphere_shape())
        un, ut = B @ [1.0, 0.0]
        ex = np.array(st.sphere_harmonic(3, un, ut)(layer.u0))
        errs.append(np.abs(v - ex).max() / np.abs(ex).max())
    assert errs[0] > 10 * errs[1] > 100 * errs[2]


# --- structure of the matrices ------------------------------------------------------------------

@pytest.fixture(scope="module")
def prolate():
    curve = HermiteCurve(make_nodes(16))
    return curve, spheroid(curve, 0.8, "prolate")


def test_matrix_agrees_with_the_velocity_quadrature(prolate):
    """A Q = int N_j . S[q_h] dS for the Hermite density q_h of coefficients Q (the same rules):
    the Galerkin assembly (batched, scattered) against the direct sum, to round-off."""
    curve, x = prolate
    layer = st.SingleLayer(curve)
    rng = np.random.default_rng(1)
    Q = rng.standard_normal(curve.ndof)
    Q[curve.fixed] = 0.0
    A = layer.matrix(x)

    def density(u):
        r, z = curve.sample(Q, u)
        return r, z

    # only the targets' own density matters through the rules: sample the Hermite field exactly
    vel = layer.velocity(lambda u: density(np.clip(u, 0.0, 1.0)), x=x)
    r0, _, dr0, dz0 = layer.target_geometry(x)
    v0, _ = layer._target_tables
    W = 2 * np.pi * r0 * np.hypot(dr0, dz0) * layer.w0
    proj = np.zeros(curve.ndof)
    for c in range(2):
        proj[c * curve.nfield:(c + 1) * curve.nfield] = np.bincount(
            layer.ed.ravel(), np.einsum("ieq,eq->ie", v0, W * vel[c]).ravel(),
            minlength=curve.nfield)
    assert np.allclose(A @ Q, proj, rtol=0, atol=1e-12 * np.abs(proj).max())


def test_A_symmetric_positive_semidefinite_with_one_near_null_mode(prolate):
    """A: antisymmetric part 9e-9 of max (near-field quadrature; 4e-9 at 32 elements), the
    symmetric part positive semi-definite with exactly one eigenvalue at error level (the normal
    density: 2.5e-11 of the largest, the next 4.2e-8), whose eigenvector has a volume flux;
    the deflated A_c is positive definite."""
    curve, x = prolate
    layer = st.SingleLayer(curve)
    fr = curve.free
    A = layer.matrix(x)
    assert np.abs(A - A.T).max() < 3e-8 * np.abs(A).max()
    As = 0.5 * (A + A.T)[np.ix_(fr, fr)]
    lam, V = np.linalg.eigh(As)
    assert lam[0] > -1e-14 * lam[-1]
    assert lam[0] < 1e-9 * lam[-1] and lam[1] > 1e3 * lam[0]
    b = layer.volume_flux(x)[fr]
    assert abs(b @ V[:, 0]) / np.linalg.norm(b) > 0.1
    _, Ac, C = st.bulk_damping(layer, x, return_parts=True)
    lc = np.linalg.eigvalsh(Ac)
    assert lc[0] > 1e2 * lam[0]
    assert np.all(np.linalg.eigvalsh(C) > 0)


def test_volume_flux_is_the_volume_gradient(prolate):
    """b . xdot = dV/dt: b equals dV/dx on the free DOFs to round-off."""
    curve, x = prolate
    b = st.SingleLayer(curve).volume_flux(x)
    g = fn.gradient(curve, x, "volume")
    fr = curve.free
    assert np.abs(b[fr] - g[fr]).max() < 1e-14 * np.abs(g).max()


def test_bulk_damping_spd_invariant_and_deflation_independent(prolate):
    """D_st symmetric positive definite on the free DOFs, zero at the pole DOFs, unchanged by a
    translation along z; for volume-conserving velocities the dissipation does not depend on the
    deflation constant (x10: measured change 4e-11)."""
    curve, x = prolate
    layer = st.SingleLayer(curve)
    D = st.bulk_damping(layer, x)
    fr = curve.free
    assert np.all(D[curve.fixed] == 0.0) and np.all(D[:, curve.fixed] == 0.0)
    assert np.array_equal(D, D.T)
    assert np.linalg.eigvalsh(D[np.ix_(fr, fr)])[0] > 0
    xs = x.copy()
    xs[curve.z_value] += 0.4
    assert np.allclose(st.bulk_damping(layer, xs), D, rtol=0, atol=1e-12 * np.abs(D).max())
    b = layer.volume_flux(x)
    rng = np.random.default_rng(0)
    P = rng.standard_normal((curve.ndof, 5))
    P[curve.fixed] = 0.0
    P -= np.outer(b, b @ P) / (b @ b)
    w1 = np.einsum("ik,ij,jk->k", P, D, P)
    c = st.deflation_constant
    try:
        st.deflation_constant = lambda area, mu_b=1.0: 10.0 * c(area, mu_b)
        D10 = st.bulk_damping(layer, x)
    finally:
        st.deflation_constant = c
    w10 = np.einsum("ik,ij,jk->k", P, D10, P)
    assert np.abs(w10 / w1 - 1.0).max() < 1e-9


def test_translation_dissipation_is_stokes_drag():
    """Rigid translation U e_z of a sphere (radius 2, mu_b 0.7): power U^T D_st U = 6 pi mu_b a U^2,
    to 1e-11 on the exact shape at 8 elements; on the Hermite interpolant like h^4 (measured
    3.3e-5, 2.1e-6, 1.3e-7 at 8, 16, 32)."""
    a, mu = 2.0, 0.7
    shape = st.sphere_shape(a, 1.5)
    errs = []
    for E in (8, 16):
        curve = HermiteCurve(make_nodes(E))
        layer = st.SingleLayer(curve)
        U = np.zeros(curve.ndof)
        U[curve.z_value] = 1.0
        exact = U @ st.bulk_damping(layer, shape=shape, mu_b=mu) @ U / (6 * np.pi * mu * a)
        assert abs(exact - 1.0) < 1e-11
        interp = U @ st.bulk_damping(layer, curve.interpolate(shape), mu_b=mu) @ U
        errs.append(abs(interp / (6 * np.pi * mu * a) - 1.0))
    assert 3.5 < np.log2(errs[0] / errs[1]) < 4.5


@pytest.mark.parametrize("a, b", [(2.0, 0.5), (0.3, 1.0)], ids=["prolate", "oblate"])
def test_spheroid_axial_drag(a, b):
    """Rigid axial translation of an exact spheroid (polar semi-axis a, equatorial b), the whole
    D_st path (deflation included): U^T D_st U = F / U with Oberbeck's drag (Happel & Brenner
    1965, section 4.30; Chwang & Wu, J. Fluid Mech. 67, 787 (1975)), e the eccentricity:
    prolate F = 6 pi mu_b a U (8/3) e^3 / ((1 + e^2) ln((1+e)/(1-e)) - 2e), oblate
    F = 8 pi mu_b b U e^3 / (e sqrt(1-e^2) - (1-2e^2) arcsin e) (both -> 6 pi mu_b R U as e -> 0;
    the oblate one -> 16 mu_b b U, the broadside disk). Measured relative errors at 8, 16, 32
    elements: prolate 2:0.5 2.1e-7, 1.2e-10, 4.3e-13; oblate 0.3:1 1.5e-7, 1.3e-10, 9.9e-13."""
    def shape(u):
        return (b * np.sin(np.pi * u), -a * np.cos(np.pi * u), b * np.pi * np.cos(np.pi * u),
                a * np.pi * np.sin(np.pi * u))

    if a > b:
        e = np.sqrt(1.0 - (b / a) ** 2)
        F = 6 * np.pi * a * (8.0 / 3.0) * e**3 / ((1 + e * e) * np.log((1 + e) / (1 - e)) - 2 * e)
    else:
        e = np.sqrt(1.0 - (a / b) ** 2)
        F = 8 * np.pi * b * e**3 / (e * np.sqrt(1 - e * e) - (1 - 2 * e * e) * np.arcsin(e))
    errs = []
    for E in (8, 16):
        curve = HermiteCurve(make_nodes(E))
        U = np.zeros(curve.ndof)
        U[curve.z_value] = 1.0
        errs.append(abs(U @ st.bulk_damping(st.SingleLayer(curve), shape=shape) @ U / F - 1.0))
    assert errs[1] < 1e-9 and errs[0] > 100 * errs[1]


def test_single_layer_input_errors():
    with pytest.raises(ValueError):
        st.SingleLayer(HermiteCurve(make_nodes(2)))


# --- the flow with bulk fluid -------------------------------------------------------------------

@pytest.mark.parametrize("flow", [Flow(("stokes",)), Flow(("membrane", "stokes"), c0=0.5, mu=0.3,
                                                           mu_b=2.0),
                                  Flow(("l2", "stokes"), mu_hat=3.0)],
                         ids=lambda f: "+".join(f.dissipation))
def test_stokes_flow_energy_identity_and_constraints(prolate, flow):
    """dE/dt = -2 W and L^T xdot = 0 to round-off; no translation column; translation-invariant."""
    curve, x = prolate
    op = FlowOperator(curve, flow)
    xdot, _, W = op.velocity(x)
    dE = fn.gradient(curve, x, "energy", c0=flow.c0) @ xdot
    assert W > 0 and abs(dE + 2.0 * W) < 1e-11 * W
    L, names = op.constraints(x)
    assert "volume" in names and "translation" not in names
    assert np.max(np.abs(L.T @ xdot)) < 1e-11 * np.max(np.abs(L)) * np.max(np.abs(xdot))
    xs = x.copy()
    xs[curve.z_value] += 0.3
    assert np.allclose(op.velocity(xs)[0], xdot, rtol=0, atol=1e-10 * np.abs(xdot).max())


def test_stokes_flow_needs_the_volume_constraint():
    with pytest.raises(ValueError, match="volume"):
        Flow(("stokes",), volume=False)


def test_bulk_damping_scales_with_mu_b(prolate):
    curve, x = prolate
    op1 = FlowOperator(curve, Flow(("stokes",), mu_b=1.0))
    op3 = FlowOperator(curve, Flow(("stokes",), mu_b=3.0))
    D1, D3 = op1.damping(x), op3.damping(x)
    assert np.abs(D3 - 3.0 * D1).max() < 1e-13 * np.abs(D3).max()  # measured 1.5e-15


# measured at the default 192 elements, max over l = 2..8: stokes 3.64e-7 (sigma 0), 3.54e-7
# (sigma 2); membrane+stokes the same to two digits; the spline (48 quintic) is at 1.1e-8, so
# the two solvers differ by 3.5e-7
@pytest.mark.parametrize("dissipation, tension", [
    (("stokes",), 0.0), (("stokes",), 2.0), (("membrane", "stokes"), 0.0),
    pytest.param(("membrane", "stokes"), 2.0, marks=pytest.mark.slow),
    pytest.param(("l2", "stokes"), 2.0, marks=pytest.mark.slow)])  # measured 3.5e-7
def test_bulk_rates_match_theory_and_spline(dissipation, tension):
    from spline_ref.dynamics import modes as spline_modes

    res = modes(dissipation, tension, lmax=8)
    assert res["elements"] == 192
    assert max(res["relative_error"].values()) < 1e-6
    assert min(res["purity"].values()) > 0.999
    for l in range(2, 9):
        assert res["reference"][str(l)] == pytest.approx(
            reference_rate(l, dissipation, tension), rel=1e-15)
    sp = spline_modes(dissipation, tension, lmax=8)
    diff = max(abs(res["rates"][k] / sp["rates"][k] - 1.0) for k in sp["rates"])
    assert diff < 1e-6


def test_bulk_rates_converge_h4():
    """Measured l = 2 (sigma 0): 1.54e-5, 1.00e-6 at 16, 32 elements (order 3.94); l = 8 at
    32, 48, 96, 192: 4.6e-4, 9.2e-5, 5.8e-6, 3.6e-7."""
    e = [modes(("stokes",), 0.0, lmax=3, elements=n)["relative_error"]["2"] for n in (16, 32)]
    assert 3.5 < np.log2(e[0] / e[1]) < 4.5


def test_reference_rate_bulk_formula():
    """Bulk alone: gamma = (l-1)(l+2) l(l+1) [l(l+1) + sigma] / (mu_b (2l+1)(2l^2+2l-1)); with
    the membrane the frictions add."""
    for l in range(2, 9):
        L = l * (l + 1.0)
        g = (l - 1) * (l + 2) * L * (L + 2.0) / (0.5 * (2 * l + 1) * (2 * l * l + 2 * l - 1))
        assert reference_rate(l, ("stokes",), 2.0, mu_b=0.5) == pytest.approx(g, rel=1e-14)
        both = 1.0 / (1.0 / reference_rate(l, ("stokes",), 0.0)
                      + 1.0 / reference_rate(l, ("membrane",), 0.0))
        assert reference_rate(l, ("membrane", "stokes"), 0.0) == pytest.approx(both, rel=1e-14)


def test_cli_modes_fem_stokes(capsys):
    """``vesicle modes --solver fem --dissipation membrane,stokes`` gives modes()'s rates."""
    from verification.cli import main

    assert main(["modes", "--solver", "fem", "--dissipation", "membrane,stokes", "--tension",
                 "2", "--lmax", "4", "--elements", "32", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["solver"] == "fem" and d["dissipation"] == ["membrane", "stokes"]
    assert d["rates"] == modes(("membrane", "stokes"), 2.0, lmax=4, elements=32)["rates"]
    assert max(d["relative_error"].values()) < 1e-4  # measured 2.1e-5 (h^4; 1e-6 at 192)
