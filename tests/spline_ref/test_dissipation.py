"""Damping matrices against direct quadrature of the potentials written independently (Cartesian
rate of deformation, the seed's expanded W_D, a finite-difference v_t'), and their kernels."""
import numpy as np
import pytest

from spline_ref import dissipation as Dm
from spline_ref.basis import SplineBasis
from spline_ref.constraints import pole_map
from spline_ref.geometry import Geometry
from spline_ref.shapes import spheroid
from spline_ref.testing import wobbly_curve, random_velocity




def pointwise(basis, P, V, u):
    """Curve and velocity quantities at parameters u from dense basis tables (independent of
    Geometry and of the rows in dissipation.py)."""
    B = basis.evaluate(u, 2)
    n = basis.n
    r, r1, r2 = (B[d] @ P[:n] for d in range(3))
    z, z1, z2 = (B[d] @ P[n:] for d in range(3))
    rd, rd1 = B[0] @ V[:n], B[1] @ V[:n]
    zd, zd1 = B[0] @ V[n:], B[1] @ V[n:]
    a = np.hypot(r1, z1)
    return dict(r=r, r1=r1, r2=r2, z1=z1, z2=z2, rd=rd, rd1=rd1, zd=zd, zd1=zd1, a=a)


def direct(basis, P, V):
    """W_L2n, W_L2t, W_mem (Cartesian d), W_mem (seed's W_D with a finite-difference v_t')."""
    u, w = basis.u.ravel(), basis.w.ravel()
    q = pointwise(basis, P, V, u)
    r, r1, r2, z1, z2, a = q["r"], q["r1"], q["r2"], q["z1"], q["z2"], q["a"]
    dS = 2 * np.pi * r * a * w
    vn = (-z1 * q["rd"] + r1 * q["zd"]) / a
    vt = (r1 * q["rd"] + z1 * q["zd"]) / a
    dss = (r1 * q["rd1"] + z1 * q["zd1"]) / a**2  # t . dV/ds
    dpp = q["rd"] / r  # e_phi . dV/dphi / r
    Wn = 0.5 * (vn**2 * dS).sum()
    Wt = 0.5 * (vt**2 * dS).sum()
    Wc = ((dss**2 + dpp**2) * dS).sum()

    h = 1e-6

    def vt_at(x):
        s = pointwise(basis, P, V, x)
        return (s["r1"] * s["rd"] + s["z1"] * s["zd"]) / s["a"]

    dvt = (vt_at(u + h) - vt_at(u - h)) / (2 * h)
    b = -r2 * z1 + r1 * z2
    k1, k2 = b / a**3, z1 / (r * a)
    H, K = k1 + k2, k1 * k2
    WD = ((dvt / a) ** 2 + (r1 * vt / (a * r)) ** 2
          - 2 * vn / a * (b / a**3 * dvt + z1 * r1 / (a * r**2) * vt) + (H**2 - 2 * K) * vn**2)
    Wseed = (WD * dS).sum()
    return Wn, Wt, Wc, Wseed


@pytest.mark.parametrize("degree", [3, 5])
def test_matrices_equal_direct_quadrature(degree):
    basis = SplineBasis(9, degree)
    P = wobbly_curve(basis)
    geom = Geometry(basis, P)
    Dn, Dt, Dmem = Dm.l2_normal(geom), Dm.l2_tangential(geom), Dm.membrane(geom)
    for seed in range(3):
        V = random_velocity(basis.n, seed)
        Wn, Wt, Wc, Wseed = direct(basis, P, V)
        np.testing.assert_allclose(0.5 * V @ Dn @ V, Wn, rtol=1e-12)
        np.testing.assert_allclose(0.5 * V @ Dt @ V, Wt, rtol=1e-12)
        np.testing.assert_allclose(0.5 * V @ Dmem @ V, Wc, rtol=1e-12)
        # the seed's expanded form with a central-difference v_t' (error ~ h^2)
        np.testing.assert_allclose(0.5 * V @ Dmem @ V, Wseed, rtol=1e-7)
        # the quadrature in potential() agrees with the matrices
        np.testing.assert_allclose(Dm.potential(geom, V, ["l2", "membrane"], mu_hat=2.0,
                                                mu_tilde=0.5, mu=3.0),
                                   2 * Wn + 0.5 * Wt + 3 * Wc, rtol=1e-12)
        D = Dm.damping(geom, ["l2", "membrane"], mu_hat=2.0, mu_tilde=0.5, mu=3.0)
        np.testing.assert_allclose(0.5 * V @ D @ V, 2 * Wn + 0.5 * Wt + 3 * Wc, rtol=1e-12)


@pytest.mark.parametrize("name", ["l2_normal", "l2_tangential", "membrane"])
def test_symmetric_positive_semidefinite(name):
    basis = SplineBasis(10, 4)
    geom = Geometry(basis, wobbly_curve(basis, 2))
    D = getattr(Dm, name)(geom)
    scale = np.abs(D).max()
    np.testing.assert_allclose(D, D.T, atol=1e-14 * scale)
    T = pole_map(basis.n, fix_translation=False)
    ev = np.linalg.eigvalsh(T.T @ D @ T)
    assert ev.min() > -1e-12 * scale


def test_l2_is_definite_on_regular_velocities():
    basis = SplineBasis(10, 4)
    geom = Geometry(basis, wobbly_curve(basis, 2))
    T = pole_map(basis.n, fix_translation=False)
    ev = np.linalg.eigvalsh(T.T @ Dm.damping(geom, ["l2"]) @ T)
    assert ev.min() > 1e-6 * ev.max()


def test_membrane_kernel_is_axial_translation():
    """Rigid translation along z costs nothing; it is the only kernel on regular velocities."""
    basis = SplineBasis(12, 5)
    geom = Geometry(basis, wobbly_curve(basis, 4))
    D = Dm.membrane(geom)
    n = basis.n
    ez = np.concatenate([np.zeros(n), np.ones(n)])
    assert np.abs(D @ ez).max() < 1e-13 * np.abs(D).max()
    T = pole_map(n, fix_translation=False)
    ev = np.linalg.eigvalsh(T.T @ D @ T)
    assert abs(ev[0]) < 1e-12 * ev[-1]
    assert ev[1] > 1e-8 * ev[-1]


def test_membrane_dilation():
    """V = (r, z): d = identity, so W = mu ∫ 2 dS = 2 mu S on any curve; div_s v = 2."""
    basis = SplineBasis(9, 4)
    P = wobbly_curve(basis, 5)
    geom = Geometry(basis, P)
    np.testing.assert_allclose(0.5 * P @ Dm.membrane(geom, mu=1.7) @ P, 2 * 1.7 * geom.area,
                               rtol=1e-12)
    div = np.einsum("jeq,jeq->eq", Dm.rows(geom)["div"], Dm.velocity_jet(basis, P))
    np.testing.assert_allclose(div, 2.0, rtol=1e-12)


def test_l2_normal_dilation_of_sphere():
    """Unit sphere centred at the origin, V = (r, z): v_n = -1, W = S / 2 (to the fit error)."""
    basis = SplineBasis(32, 5)
    P = spheroid(basis, pole_map(basis.n), 1.0)
    n = basis.n
    P[n:] -= 0.5 * (P[n] + P[-1])
    geom = Geometry(basis, P)
    vn = np.einsum("jeq,jeq->eq", Dm.rows(geom)["vn"], Dm.velocity_jet(basis, P))
    np.testing.assert_allclose(vn, -1.0, atol=1e-8)
    np.testing.assert_allclose(0.5 * P @ Dm.l2_normal(geom) @ P, 0.5 * geom.area, rtol=1e-8)


def test_scaling():
    """Shape scaled by s at fixed Pdot: W_mem is invariant, W_L2 scales as s^2."""
    basis = SplineBasis(8, 4)
    P = wobbly_curve(basis, 6)
    V = random_velocity(basis.n, 7)
    s = 1.9
    g1, g2 = Geometry(basis, P), Geometry(basis, s * P)
    np.testing.assert_allclose(V @ Dm.membrane(g2) @ V, V @ Dm.membrane(g1) @ V, rtol=1e-12)
    np.testing.assert_allclose(V @ Dm.l2_normal(g2) @ V, s**2 * (V @ Dm.l2_normal(g1) @ V),
                               rtol=1e-12)


def test_bad_names():
    basis = SplineBasis(6, 3)
    geom = Geometry(basis, wobbly_curve(basis))
    with pytest.raises(ValueError, match="unknown dissipation"):
        Dm.damping(geom, ["viscous"])
    with pytest.raises(ValueError, match="stokes"):
        Dm.damping(geom, ["stokes"])
    with pytest.raises(ValueError, match="no dissipation"):
        Dm.damping(geom, [])
