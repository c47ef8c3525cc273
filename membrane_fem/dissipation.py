"""Dissipation potentials W = (1/2) xdot^T D xdot on the Hermite DOFs, derived here from the seed
(ch. 2-3) and PHYSICS.md (not from spline_ref).

The surface velocity is the Hermite field V(u) = (rdot(u), zdot(u)) with DOFs xdot (ndof,), the
same layout as the configuration x (pole conditions rdot = zdot' = 0 by the same fixed DOFs). Its
jet qdot = (rdot, rdot', rdot'', zdot, zdot', zdot'') enters W through a pointwise quadratic form,

    W = (1/2) int qdot^T C(q) qdot du,    D = assemble_hessian(C)    (C (6, 6, nelems, nqp)),

so D is assembled by the same forms as the energy Hessian (:func:`membrane_fem.functionals.
assemble_hessian`, or the dense :meth:`membrane_fem.assembly.Tabulation.matrix`).

L2 (Willmore) friction, with t = (r', z')/a and n = (-z', r')/a (inward):

    W_L2 = (mu_hat/2) int v_n^2 dS + (mu_tilde/2) int v_t^2 dS,
    v_n = (-z' rdot + r' zdot)/a,  v_t = (r' rdot + z' zdot)/a,  dS = 2 pi r a du.

In-membrane viscosity (surface Stokes). On the surface of revolution X = (r cos phi, r sin phi, z)
moving with V = rdot e_r + zdot e_z, the surface rate of deformation has no shear component and

    d_ss     = t . dV/ds = (r' rdot' + z' zdot') / a^2     (= v_t'/a - k1 v_n),
    d_phiphi = rdot / r                                      (= r' v_t/(a r) - k2 v_n),
    W_mem    = mu int (d_ss^2 + d_phiphi^2) dS.

Its trace is the surface divergence, div_s V dS = d(dS)/dt = 2 pi (a rdot + r (r' rdot' +
z' zdot')/a) du: the jet gradient of the area density (used by the inextensibility constraint in
:mod:`membrane_fem.dynamics`). rdot/r is finite at the poles (rdot = 0 there) and no quadrature
point sits on a pole.

Units: reduced (kappa = R0 = 1); mu_hat, mu_tilde, mu are the reduced viscosities of the scene
(``membrane_fem.relaxation``). W is half the dissipated power, so dE/dt = -2 W along the flow.
"""
from __future__ import annotations

import numpy as np

from membrane_fem import functionals as fn


def _geometry(q):
    r, dr, _, _, dz, _ = q
    a = np.sqrt(dr * dr + dz * dz)
    return r, dr, dz, a, 2.0 * np.pi * r * a


def l2_coefficients(q: np.ndarray, mu_hat: float = 1.0, mu_tilde: float = 0.0) -> np.ndarray:
    """C (6, 6, nelems, nqp) of W_L2: mu_hat dS n n^T + mu_tilde dS t t^T in the (rdot, zdot)
    slots (0, 3)."""
    r, dr, dz, a, dS = _geometry(q)
    C = np.zeros((6, 6) + r.shape)
    w = dS / (a * a)
    C[0, 0] = w * (mu_hat * dz * dz + mu_tilde * dr * dr)
    C[3, 3] = w * (mu_hat * dr * dr + mu_tilde * dz * dz)
    C[0, 3] = C[3, 0] = w * (mu_tilde - mu_hat) * dr * dz
    return C


def membrane_coefficients(q: np.ndarray, mu: float = 1.0) -> np.ndarray:
    """C (6, 6, nelems, nqp) of W_mem = mu int (d_ss^2 + d_phiphi^2) dS: 2 mu dS (g g^T + h h^T)
    with d_ss = g . qdot, g = (0, r'/a^2, 0, 0, z'/a^2, 0), and d_phiphi = h . qdot, h = (1/r) e_0."""
    r, dr, dz, a, dS = _geometry(q)
    C = np.zeros((6, 6) + r.shape)
    w = 2.0 * mu * dS
    a4 = a**4
    C[1, 1] = w * dr * dr / a4
    C[4, 4] = w * dz * dz / a4
    C[1, 4] = C[4, 1] = w * dr * dz / a4
    C[0, 0] = w / (r * r)
    return C


def mass_coefficients(q: np.ndarray) -> np.ndarray:
    """C of int |V|^2 dS (the L2 norm of the velocity; the inf-sup test's lower-order term)."""
    r, _, _, _, dS = _geometry(q)
    C = np.zeros((6, 6) + r.shape)
    C[0, 0] = C[3, 3] = dS
    return C


def divergence_weights(q: np.ndarray) -> np.ndarray:
    """G (6, nelems, nqp) with div_s V dS / du = G . qdot (the jet gradient of 2 pi r a)."""
    r, dr, dz, a, _ = _geometry(q)
    G = np.zeros((6,) + r.shape)
    G[0] = 2.0 * np.pi * a
    G[1] = 2.0 * np.pi * r * dr / a
    G[4] = 2.0 * np.pi * r * dz / a
    return G


def mu_tilde_for(dissipation) -> float:
    """The artificial tangential L2 friction (in units of mu_hat): 1 when L2 is the only
    dissipation (it then fixes the otherwise free tangential velocity), else 0."""
    return 1.0 if tuple(dissipation) == ("l2",) else 0.0


def coefficients(q, dissipation, mu_hat=1.0, mu=1.0, mu_tilde=None) -> np.ndarray:
    """Sum of the local dissipations named in ``dissipation`` ("l2", "membrane"; the bulk fluid,
    "stokes", is not local: its damping D_st comes from :mod:`membrane_fem.stokes` and
    :class:`membrane_fem.dynamics.FlowOperator` adds it). ``mu_tilde``: the L2 term's
    tangential friction (default :func:`mu_tilde_for` times mu_hat)."""
    C = np.zeros((6, 6) + q.shape[1:])
    if "l2" in dissipation:
        C += l2_coefficients(q, mu_hat, mu_tilde_for(dissipation) * mu_hat if mu_tilde is None
                             else mu_tilde)
    if "membrane" in dissipation:
        C += membrane_coefficients(q, mu)
    return C


def damping(curve, x, dissipation=("l2",), mu_hat=1.0, mu=1.0):
    """D (ndof, ndof), scikit-fem sparse, of the local dissipations at configuration x."""
    return fn.assemble_hessian(curve, coefficients(curve.jet(x), dissipation, mu_hat, mu))


def power(curve, x, xdot, dissipation=("l2",), mu_hat=1.0, mu=1.0) -> float:
    """W evaluated pointwise from the velocity's jet (independent of the matrix assembly)."""
    q, qd = curve.jet(x), curve.jet(xdot)
    r, dr, dz, a, dS = _geometry(q)
    rd, drd, _, zd, dzd, _ = qd
    W = np.zeros_like(r)
    if "l2" in dissipation:
        vn = (-dz * rd + dr * zd) / a
        vt = (dr * rd + dz * zd) / a
        W += 0.5 * mu_hat * (vn * vn + mu_tilde_for(dissipation) * vt * vt) * dS
    if "membrane" in dissipation:
        dss = (dr * drd + dz * dzd) / (a * a)
        dpp = rd / r
        W += mu * (dss * dss + dpp * dpp) * dS
    return float(np.sum(W * curve.basis.dx))
