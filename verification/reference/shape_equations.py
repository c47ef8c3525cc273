"""Cross-check: the Euler-Lagrange shape equations as a boundary value problem (solve_bvp).

Juelicher & Seifert, Phys. Rev. E 49, 4728 (1994): in arc length s the meridian obeys, with
kappa = 1, u = psi', h = u + sin(psi)/r - c0 (h = H - c0) and gamma the multiplier of
r' = cos psi (derived here from L = r h^2/2 + sigma r - p r^2 sin(psi)/2 + gamma (r' - cos psi),
which is (E + sigma S - p V)/(2 pi) per unit length, so sigma and p are those of ``statics``):

    psi'   = u
    u'     = -(p/2) r cos psi + gamma sin psi / r + cos psi (sin psi / r - u) / r
    r'     = cos psi,   z' = sin psi
    gamma' = h^2/2 - h sin psi / r + sigma - p r sin psi
    A'     = 2 pi r,    V' = pi r^2 sin psi,    E' = pi r h^2

and the Hamiltonian u r h + gamma cos psi - r h^2/2 - sigma r + p r^2 sin(psi)/2 vanishes (free
length). The poles are singular points (r = 0); the problem is posed on s in [eps, L - eps] with
the regular expansions psi = u s + O(s^3), r = s - u^2 s^3/6 + O(s^5) at both ends, and the caps'
area, volume and energy (pi eps^2, pi u eps^4/4, pi (2u - c0)^2 eps^2/2) added. The cubic term of
psi is taken from the equations themselves (psi = u eps - u' eps^2 / 3), so the end conditions
are accurate to O(eps^5) (north pole: psi = pi - u eps + u' eps^2 / 3, s measured from the pole). The unknown
parameters are (L, sigma, p). The solver is started from the spectral solution's fields but
shares no discretisation with it: agreement tests the spectral solution against the ODEs.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import cumulative_trapezoid, solve_bvp

from verification.reference.geometry import angle_at

PI = math.pi


@dataclass(frozen=True)
class ShapeEquationResult:
    """BVP solution: energy e (8 pi kappa), tension, pressure, length L, nodes, status."""

    energy: float
    tension: float
    pressure: float
    length: float
    area: float
    volume: float
    nodes: int
    converged: bool
    message: str
    max_residual: float
    seconds: float
    hamiltonian_max: float


def _rhs(tau, y, par, c0, eps):
    L, sigma, p = par
    psi, u, r, z, gam, A, V, E = y
    sn, cs = np.sin(psi), np.cos(psi)
    k2 = sn / r
    h = u + k2 - c0
    ds = L - 2.0 * eps
    return ds * np.vstack([
        u,
        -0.5 * p * r * cs + gam * k2 + cs * (k2 - u) / r,
        cs,
        sn,
        0.5 * h * h - h * k2 + sigma - p * r * sn,
        2.0 * PI * r,
        PI * r * r * sn,
        PI * r * h * h,
    ])


def hamiltonian(y, par, c0):
    L, sigma, p = par
    psi, u, r, z, gam, A, V, E = y
    sn, cs = np.sin(psi), np.cos(psi)
    h = u + sn / r - c0
    return u * r * h + gam * cs - 0.5 * r * h * h - sigma * r + 0.5 * p * r * r * sn


def _bc(ya, yb, par, c0, eps, v):
    psi0, u0, r0, z0, g0, A0, V0, E0 = ya
    psi1, u1, r1, z1, g1, A1, V1, E1 = yb
    cap = lambda u: (PI * eps**2 - PI * u * u * eps**4 / 12.0, PI * u * eps**4 / 4.0,
                     0.5 * PI * (2.0 * u - c0) ** 2 * eps**2)
    Aa, Va, Ea = cap(u0)
    Ab, Vb, _ = cap(u1)
    # psi = u0 s + c3 s^3 + O(s^5) with u = u0 + 3 c3 s^2, u' = 6 c3 s: psi = u eps - u' eps^2/3
    fa = _rhs(None, ya[:, None], par, c0, eps)[:, 0] / (par[0] - 2.0 * eps)
    fb = _rhs(None, yb[:, None], par, c0, eps)[:, 0] / (par[0] - 2.0 * eps)
    return np.array([
        psi0 - (u0 * eps - fa[1] * eps**2 / 3.0),
        r0 - (eps - u0 * u0 * eps**3 / 6.0),
        z0,
        A0 - Aa,
        V0 - Va,
        E0 - Ea,
        hamiltonian(ya[:, None], par, c0)[0],
        psi1 - (PI - u1 * eps + fb[1] * eps**2 / 3.0),
        r1 - (eps - u1 * u1 * eps**3 / 6.0),
        A1 - (4.0 * PI - Ab),
        V1 - (4.0 * PI * v / 3.0 - Vb),
    ])


def initial_guess(result, eps, n=2001):
    """Mesh tau (n,), fields y (8, n) and parameters (L, sigma, p) from a spectral Result."""
    L = result.length
    c0 = result.c0
    tau = np.linspace(0.0, 1.0, n)
    s = eps + (L - 2.0 * eps) * tau
    tt = s / L
    psi, psit = angle_at(result.modes, result.x[:-1], tt)
    r, z = result.sample(tt)
    u = psit / L
    sn = np.sin(psi)
    h = u + sn / r - c0
    sigma, p = result.tension, result.pressure
    dgam = 0.5 * h * h - h * sn / r + sigma - p * r * sn
    gam = cumulative_trapezoid(dgam, s, initial=0.0)
    A = PI * eps**2 + cumulative_trapezoid(2 * PI * r, s, initial=0.0)
    V = cumulative_trapezoid(PI * r * r * sn, s, initial=0.0)
    E = 0.5 * PI * (2 * u[0] - c0) ** 2 * eps**2 + cumulative_trapezoid(PI * r * h * h, s, initial=0.0)
    y = np.vstack([psi, u, r, z - z[0], gam, A, V, E])
    return tau, y, np.array([L, sigma, p])


def solve(result, eps=1e-4, tol=1e-10, max_nodes=200000, n_guess=2001):
    """Solve the shape equations starting from a spectral Result of the same (branch, v, c0)."""
    t0 = time.perf_counter()
    c0, v = result.c0, result.reduced_volume
    tau, y, par = initial_guess(result, eps, n_guess)
    sol = solve_bvp(lambda t, yy, pp: _rhs(t, yy, pp, c0, eps),
                    lambda ya, yb, pp: _bc(ya, yb, pp, c0, eps, v),
                    tau, y, p=par, tol=tol, max_nodes=max_nodes, bc_tol=1e-12)
    yb = sol.y[:, -1]
    u1 = yb[1]
    E = yb[7] + 0.5 * PI * (2.0 * u1 - c0) ** 2 * eps**2
    A = yb[5] + PI * eps**2
    V = yb[6] + PI * u1 * eps**4 / 4.0
    Hm = float(np.max(np.abs(hamiltonian(sol.y, sol.p, c0))))
    return ShapeEquationResult(
        energy=float(E / (8.0 * PI)), tension=float(sol.p[1]), pressure=float(sol.p[2]),
        length=float(sol.p[0]), area=float(A), volume=float(V), nodes=int(sol.x.size),
        converged=bool(sol.success), message=str(sol.message),
        max_residual=float(np.max(sol.rms_residuals)) if sol.rms_residuals.size else 0.0,
        seconds=time.perf_counter() - t0, hamiltonian_max=Hm)
