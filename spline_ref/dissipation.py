"""Damping matrices: Hessians of the dissipation potentials in the control-point velocities.

A velocity of the curve is a spline ``Pdot = [rdot_0 .. rdot_{n-1}, zdot_0 .. zdot_{n-1}]`` in the
same basis as the shape. Every potential here is quadratic,

    W(Pdot) = Pdot^T D Pdot / 2,    D (2n, 2n) symmetric positive semi-definite,

so that the gradient flow ``D Pdot + L lambda = -dE/dP`` dissipates ``dE/dt = -2 W``
(PHYSICS.md, "Dissipation potentials"). Each potential is a weighted sum of squares of quantities
that are LINEAR in the velocity jet ``(rdot, rdot', rdot'', zdot, zdot', zdot'')`` at a quadrature
point: ``W = sum_k (c_k / 2) ∫ (g_k . jet)^2 dS``. A row ``g_k`` is (6, elements, nquad); the
pointwise quadratic form ``sum_k c_k 2 pi r a g_k g_k^T`` is scattered by
:func:`spline_ref.functionals.assemble_matrix` (vectorised over elements and points).

Rows (u-derivatives, a = |C'|, a' = (r' r'' + z' z'')/a, k1 = b/a^3, k2 = z'/(r a)):

* normal velocity      v_n = (-z' rdot + r' zdot) / a        (n inward)
* tangential velocity  v_t = ( r' rdot + z' zdot) / a
* its derivative       v_t' = (r'' rdot + r' rdot' + z'' zdot + z' zdot') / a - v_t a' / a
* rate of deformation  d_ss = v_t' / a - k1 v_n,   d_phiphi = r' v_t / (a r) - k2 v_n
  (d_sphi = 0 without swirl). Equivalently, in Cartesian form, d_ss = t . dV/ds =
  (r' rdot' + z' zdot') / a^2 and d_phiphi = rdot / r; the tests check both forms and the
  seed's expanded W_D against the matrices.
* surface divergence   div_s v = d_ss + d_phiphi = (r v_t)' / (a r) - H v_n.

Potentials (viscosities in units of the caller's choice; unit defaults):

* ``l2_normal``:      W = (mu_hat / 2) ∫ v_n^2 dS
* ``l2_tangential``:  W = (mu_tilde / 2) ∫ v_t^2 dS   (only fixes the parametrisation)
* ``membrane``:       W = mu ∫ (d_ss^2 + d_phiphi^2) dS   (Arroyo & DeSimone 2009)
"""
from __future__ import annotations

import numpy as np

from .functionals import assemble_matrix
from .geometry import Geometry, as_points

TWO_PI = 2.0 * np.pi
#: dissipation names accepted by :func:`damping`
NAMES = ("l2", "membrane")


def velocity_jet(basis, Pdot) -> np.ndarray:
    """(6, elements, nquad) jet (rdot, rdot', rdot'', zdot, zdot', zdot'') of a velocity."""
    V = as_points(Pdot, basis.n)
    loc = V[:, basis.conn]  # (2, e, p+1)
    der = np.einsum("deqj,cej->cdeq", basis.N[:3], loc)  # (2, 3, e, q)
    return der.reshape(6, *der.shape[2:])


def rows(geom: Geometry) -> dict:
    """Linear maps from the velocity jet to the kinematic quantities, each (6, elements, nquad).

    Keys: ``vn``, ``vt``, ``dvt`` (= v_t'), ``dss``, ``dpp`` (d_phiphi), ``div`` (div_s v).
    """
    r, r1, r2, z1, z2, a, da = geom.r, geom.r1, geom.r2, geom.z1, geom.z2, geom.a, geom.da
    zero = np.zeros_like(r)
    vn = np.stack([-z1 / a, zero, zero, r1 / a, zero, zero])
    vt = np.stack([r1 / a, zero, zero, z1 / a, zero, zero])
    dvt = np.stack([r2 / a - r1 * da / a**2, r1 / a, zero, z2 / a - z1 * da / a**2, z1 / a, zero])
    dss = dvt / a - geom.k1 * vn
    dpp = r1 * vt / (a * r) - geom.k2 * vn
    return {"vn": vn, "vt": vt, "dvt": dvt, "dss": dss, "dpp": dpp, "div": dss + dpp}


def _quadratic(geom: Geometry, terms) -> np.ndarray:
    """D = sum_k c_k ∫ g_k g_k^T dS for ``terms`` = [(c_k, g_k)], assembled (2n, 2n)."""
    dens = TWO_PI * geom.r * geom.a  # dS / du
    Q = 0.0
    for c, g in terms:
        Q = Q + (c * dens) * g[:, None] * g[None, :]
    return assemble_matrix(geom, Q)


def l2_normal(geom: Geometry, mu_hat: float = 1.0) -> np.ndarray:
    """(2n, 2n) Hessian of (mu_hat / 2) ∫ v_n^2 dS."""
    return _quadratic(geom, [(mu_hat, rows(geom)["vn"])])


def l2_tangential(geom: Geometry, mu_tilde: float = 1.0) -> np.ndarray:
    """(2n, 2n) Hessian of (mu_tilde / 2) ∫ v_t^2 dS."""
    return _quadratic(geom, [(mu_tilde, rows(geom)["vt"])])


def membrane(geom: Geometry, mu: float = 1.0) -> np.ndarray:
    """(2n, 2n) Hessian of mu ∫ d:d dS = mu ∫ (d_ss^2 + d_phiphi^2) dS."""
    g = rows(geom)
    return _quadratic(geom, [(2.0 * mu, g["dss"]), (2.0 * mu, g["dpp"])])


def damping(geom: Geometry, dissipation=("l2",), mu_hat: float = 1.0, mu_tilde: float | None = None,
            mu: float = 1.0) -> np.ndarray:
    """Sum of the damping matrices named in ``dissipation`` (subset of :data:`NAMES`).

    ``"l2"`` brings the normal term and the artificial tangential term; ``"membrane"`` the
    in-membrane viscosity ``mu``. ``mu_tilde`` defaults to ``mu_hat`` (the seed's choice) for L2
    alone and to 0 when the membrane term is present (it then fixes the tangential velocity
    physically, and an artificial term would change the physics).
    """
    names = _check_names(dissipation)
    D = 0.0
    if "l2" in names:
        mt = _mu_tilde(names, mu_hat, mu_tilde)
        g = rows(geom)
        D = D + _quadratic(geom, [(mu_hat, g["vn"]), (mt, g["vt"])])
    if "membrane" in names:
        D = D + membrane(geom, mu)
    return D


def potential(geom: Geometry, Pdot, dissipation=("l2",), mu_hat: float = 1.0,
              mu_tilde: float | None = None, mu: float = 1.0) -> float:
    """W(Pdot) by quadrature of the potential (the same rows and defaults as :func:`damping`)."""
    names = _check_names(dissipation)
    jet = velocity_jet(geom.basis, Pdot)
    g = rows(geom)
    val = {k: np.einsum("jeq,jeq->eq", g[k], jet) for k in ("vn", "vt", "dss", "dpp")}
    dS = geom.dS
    W = 0.0
    if "l2" in names:
        mt = _mu_tilde(names, mu_hat, mu_tilde)
        W += 0.5 * (dS * (mu_hat * val["vn"] ** 2 + mt * val["vt"] ** 2)).sum()
    if "membrane" in names:
        W += mu * (dS * (val["dss"] ** 2 + val["dpp"] ** 2)).sum()
    return float(W)


def _mu_tilde(names, mu_hat, mu_tilde):
    if mu_tilde is not None:
        return mu_tilde
    return 0.0 if "membrane" in names else mu_hat


def _check_names(dissipation):
    if isinstance(dissipation, str):
        dissipation = [d.strip() for d in dissipation.split(",") if d.strip()]
    names = tuple(dissipation)
    if not names:
        raise ValueError("no dissipation given: choose from l2, membrane")
    for d in names:
        if d == "stokes":
            raise ValueError("stokes (bulk fluid) dissipation is not available in spline_ref yet")
        if d not in NAMES:
            raise ValueError(f"unknown dissipation {d!r}: choose from {', '.join(NAMES)}")
    return names
