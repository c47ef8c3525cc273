"""Energy and constraints of the spectral meridian, with exact gradients and Hessians.

Unknowns x = (a_1 .. a_m, L): sine coefficients of psi and the meridian length. Reduced units
(kappa = 1, lengths in R0). With rho = int_0^t cos psi (r = L rho) and A = psi_t - c0 L:

    E = pi  int (A + sin psi / rho)^2 rho dt = pi int (A^2 rho + 2 A sin psi + sin^2 psi / rho) dt
    S = 2 pi L^2 int rho dt
    V = pi L^3 int rho^2 sin psi dt
    C = int cos psi dt = rho(1) = r(1)/L          (closure, must vanish)

Each is F = sum_i w_i g(psi_i, psi_t_i, rho_i, L) with rho = Q cos psi non-local. The chain rule
with the local variables q = (psi, psi_t, rho, L) gives

    grad F = sum_al J_al^T (w g_al)
    hess F = sum_al,be J_al^T diag(w g_al,be) J_be + B^T diag(-cos psi * Q^T (w g_rho)) B

with J_psi = [B 0], J_psit = [D 0], J_rho = Q diag(-sin psi) [B 0], J_L = [0 1].
"""
from __future__ import annotations

import numpy as np

from verification.reference.geometry import Discretisation, angle

#: order of the functionals in the arrays returned by ``evaluate``
NAMES = ("energy", "area", "volume", "closure")
PSI, PSIT, RHO, LEN = range(4)


def _densities(psi, dpsi, rho, L, c0):
    """g (4, nq), first (4, nq, 4) and second (4, nq, 4, 4) partials in q = (psi, psi_t, rho, L)."""
    nq = psi.size
    s, c = np.sin(psi), np.cos(psi)
    A = dpsi - c0 * L
    dt = np.result_type(psi, rho, L)
    g = np.empty((4, nq), dtype=dt)
    g1 = np.zeros((4, nq, 4), dtype=dt)
    g2 = np.zeros((4, nq, 4, 4), dtype=dt)
    pi = np.pi
    # energy: g = pi (A^2 rho + 2 A s + s^2/rho), dA/dpsi_t = 1, dA/dL = -c0
    g[0] = pi * (A * A * rho + 2.0 * A * s + s * s / rho)
    gA = 2.0 * pi * (A * rho + s)
    g1[0, :, PSI] = 2.0 * pi * c * (A + s / rho)
    g1[0, :, PSIT] = gA
    g1[0, :, RHO] = pi * (A * A - s * s / rho**2)
    g1[0, :, LEN] = -c0 * gA
    dA = np.array([0.0, 1.0, 0.0, -c0])              # dA/dq
    gpp = pi * (-2.0 * A * s + 2.0 * np.cos(2.0 * psi) / rho)
    gpA = 2.0 * pi * c
    gpr = -2.0 * pi * s * c / rho**2
    gAA = 2.0 * pi * rho
    gAr = 2.0 * pi * A
    grr = 2.0 * pi * s * s / rho**3
    g2[0, :, PSI, PSI] = gpp
    g2[0, :, PSI, RHO] = g2[0, :, RHO, PSI] = gpr
    g2[0, :, RHO, RHO] = grr
    g2[0] += gAA[:, None, None] * np.outer(dA, dA)[None]
    for q in (PSI, RHO):
        cross = (gpA if q == PSI else gAr)[:, None] * dA[None, :]
        g2[0, :, q, :] += cross
        g2[0, :, :, q] += cross
    # area: g = 2 pi L^2 rho
    g[1] = 2.0 * pi * L * L * rho
    g1[1, :, RHO] = 2.0 * pi * L * L
    g1[1, :, LEN] = 4.0 * pi * L * rho
    g2[1, :, RHO, LEN] = g2[1, :, LEN, RHO] = 4.0 * pi * L
    g2[1, :, LEN, LEN] = 4.0 * pi * rho
    # volume: g = pi L^3 rho^2 s
    g[2] = pi * L**3 * rho * rho * s
    g1[2, :, PSI] = pi * L**3 * rho * rho * c
    g1[2, :, RHO] = 2.0 * pi * L**3 * rho * s
    g1[2, :, LEN] = 3.0 * pi * L * L * rho * rho * s
    g2[2, :, PSI, PSI] = -pi * L**3 * rho * rho * s
    g2[2, :, PSI, RHO] = g2[2, :, RHO, PSI] = 2.0 * pi * L**3 * rho * c
    g2[2, :, PSI, LEN] = g2[2, :, LEN, PSI] = 3.0 * pi * L * L * rho * rho * c
    g2[2, :, RHO, RHO] = 2.0 * pi * L**3 * s
    g2[2, :, RHO, LEN] = g2[2, :, LEN, RHO] = 6.0 * pi * L * L * rho * s
    g2[2, :, LEN, LEN] = 6.0 * pi * L * rho * rho * s
    # closure: g = cos psi
    g[3] = c
    g1[3, :, PSI] = -s
    g2[3, :, PSI, PSI] = -c
    return g, g1, g2


def evaluate(disc: Discretisation, x: np.ndarray, c0: float, order: int = 2, weights=None):
    """Values (4,), gradients (4, n) and, if order == 2, Hessians (4, n, n) of E, S, V, C at x.

    x = (a (m,), L); n = m + 1. Returns (f, grad, hess) with hess None for order < 2. With
    ``weights`` (4,) the Hessian returned is that of sum_f weights_f F_f, shape (n, n) (cheaper).
    """
    a, L = x[:-1], x[-1]
    m = disc.m
    psi, dpsi = angle(disc, a)
    rho = disc.Q @ np.cos(psi)
    g, g1, g2 = _densities(psi, dpsi, rho, L, c0)
    w = disc.w
    f = g @ w
    if order < 1:
        return f, None, None
    Bf = np.zeros((disc.nq, m + 1), dtype=psi.dtype)
    Bf[:, :m] = disc.B
    Df = np.zeros_like(Bf)
    Df[:, :m] = disc.D
    Rf = disc.Q @ (-np.sin(psi)[:, None] * Bf)
    Lf = np.zeros_like(Bf)
    Lf[:, m] = 1.0
    J = (Bf, Df, Rf, Lf)
    wg1 = w[None, :, None] * g1                      # (4, nq, 4)
    grad = sum(wg1[:, :, al] @ J[al] for al in range(4))     # (4, n)
    if order < 2:
        return f, grad, None
    wg2 = w[None, :, None, None] * g2                # (4, nq, 4, 4)
    corr = -np.cos(psi)[None, :] * (wg1[:, :, RHO] @ disc.Q)  # (4, nq): d2 rho through psi
    if weights is not None:
        wts = np.asarray(weights)
        wg2 = np.tensordot(wts, wg2, axes=1)[None]
        corr = (wts @ corr)[None]
    nf = wg2.shape[0]
    Js = np.stack(J, axis=1)                         # (nq, 4, n)
    Jflat = Js.reshape(-1, m + 1)
    T = np.einsum("fnab,nbj->fnaj", wg2, Js)         # (nf, nq, 4, n)
    hess = np.stack([Jflat.T @ T[i].reshape(-1, m + 1) for i in range(nf)])
    hess += np.stack([Bf.T @ (corr[i][:, None] * Bf) for i in range(nf)])
    hess = 0.5 * (hess + hess.transpose(0, 2, 1))
    if weights is not None:
        hess = hess[0]
    return f, grad, hess


def shape_fields(disc: Discretisation, x: np.ndarray, c0: float):
    """Fields at the nodes (dict of (nq,) arrays): psi, psi_t, rho, r, z, k1, k2, H."""
    a, L = x[:-1], float(x[-1])
    psi, dpsi = angle(disc, a)
    rho = disc.Q @ np.cos(psi)
    zeta = disc.Q @ np.sin(psi)
    k1 = dpsi / L
    k2 = np.sin(psi) / (L * rho)
    return dict(psi=psi, psi_t=dpsi, rho=rho, r=L * rho, z=L * zeta, k1=k1, k2=k2, H=k1 + k2)
