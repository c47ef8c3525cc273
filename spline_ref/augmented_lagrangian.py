"""The seed's augmented-Lagrangian method (2.4.1) for the constrained minimisation.

    Phi(x) = E + k3 A + sum_i [ c_i^2 / (2 beta) - lambda_i c_i ],   c = (S - S0, V - V0),

minimised over the free control values x by Newton's method with the exact Hessian shifted to
be positive definite (``H + mu I``, mu from its smallest eigenvalue) and a backtracking line
search on Phi, so that every step descends and saddles repel; followed by the multiplier update ``lambda <- lambda - c / beta``. At
convergence the KKT multipliers are ``-lambda`` (sigma = -lambda_S, p = +lambda_V).

Used (i) as the seed-faithful alternative to Newton on the KKT system (``method=
"augmented-lagrangian"``, continuation from the sphere in v), and (ii) to descend from a
constrained path to a minimum (the stomatocyte), after which Newton polishes the result.
"""
from __future__ import annotations

import numpy as np
from scipy import optimize
from . import functionals as F
from .geometry import Geometry


def minimise(solver, x, constraints, lam=None, beta=1e-3, ctol=1e-9, outer=30, gtol=1e-9):
    """Augmented-Lagrangian minimisation. Returns (x, kkt_multipliers, info dict)."""
    from .statics import KKTInfo, _valid, lagrangian_hessian

    basis, T, penalty = solver.basis, solver.T, solver.penalty
    A = solver.A
    nc = len(constraints)
    lam_al = np.zeros(nc) if lam is None else -np.asarray(lam, dtype=float)
    iterations = 0

    def parts(x):
        geom = Geometry(basis, T @ x)
        if not _valid(geom):
            return None
        fE, dE = solver.E.pointwise(geom)
        fA, dA = A.pointwise(geom)
        w = basis.w
        val = ((fE + penalty * fA) * w).sum()
        d1 = dE + penalty * dA
        return geom, val, d1

    def objective(x, lam_al):

        def fun(x):
            p = parts(x)
            if p is None:
                return np.inf
            geom, val, _ = p
            for i, c in enumerate(constraints):
                ci = c.parts(geom)[0]
                val += ci * ci / (2 * beta) - lam_al[i] * ci
            return val

        def jac(x):
            p = parts(x)
            if p is None:  # only ever asked at rejected trial points
                return np.zeros(T.shape[1])
            geom, _, d1 = p
            g = F.assemble_vector(geom, d1)
            for i, c in enumerate(constraints):
                ci, gi = c.parts(geom)
                g = g + (ci / beta - lam_al[i]) * gi
            return T.T @ g

        def hess(x):
            p = parts(x)
            if p is None:
                return np.eye(T.shape[1])
            geom = p[0]
            cg = [c.parts(geom) for c in constraints]
            weights = [ci / beta - lam_al[i] for i, (ci, _) in enumerate(cg)]
            H = lagrangian_hessian(geom, solver.E, A, penalty, constraints, weights)
            H = H + sum(np.outer(gi, gi) for _, gi in cg) / beta
            return T.T @ H @ T

        return fun, jac, hess

    cval = np.full(nc, np.inf)
    for k in range(outer):
        fun, jac, hess = objective(x, lam_al)
        res = optimize.minimize(fun, x, jac=jac, hess=hess, method="trust-exact",
                                options={"gtol": gtol, "maxiter": 500})
        x, nit = res.x, res.nit
        iterations += nit
        geom = Geometry(basis, T @ x)
        cval = np.array([c.parts(geom)[0] for c in constraints])
        lam_al = lam_al - cval / beta
        if np.abs(cval).max() < ctol:
            break
    solver.iterations += iterations
    ok = bool(np.abs(cval).max() < ctol)
    info = KKTInfo(ok, iterations, float(np.abs(cval).max()),
                   "converged" if ok else "augmented Lagrangian did not meet the constraints",
                   -lam_al)
    return x, info


def _descend(fun, jac, hess, x, gtol, maxiter=200):
    """Minimise fun by Newton steps on the positive-definite shift of the Hessian."""
    f = fun(x)
    for it in range(1, maxiter + 1):
        g = jac(x)
        if np.abs(g).max() < gtol:
            return x, it
        H = hess(x)
        lmin = np.linalg.eigvalsh(H)[0]
        scale = max(1.0, np.abs(H).max())
        mu = 0.0 if lmin > 1e-10 * scale else -lmin + 1e-6 * scale
        step = -np.linalg.solve(H + mu * np.eye(H.shape[0]), g)
        t = 1.0
        while t > 1e-10:
            fn = fun(x + t * step)
            if fn <= f + 1e-4 * t * (g @ step):
                break
            t *= 0.5
        else:
            return x, it
        x, f = x + t * step, fn
    return x, maxiter


def solve(solver, branch, v):
    """The seed's path: continuation from the sphere to v by augmented-Lagrangian minimisation
    (prolate and oblate branches), each step started from the previous shape."""
    from .statics import area_constraint, volume_constraint, S0

    if branch not in ("prolate", "oblate"):
        raise ValueError("the augmented-Lagrangian path is implemented for prolate and oblate only")
    # a slightly deformed sphere picks the branch; then step v down
    v_first = min(0.99, max(v, 0.95)) if v < 1.0 else 1.0
    x = solver.spheroid(v_first, branch)
    lam = None
    vs = list(np.arange(v_first, v, -0.05)) + [v]
    info = None
    for vk in vs:
        cons = [area_constraint()] + ([volume_constraint(vk * S0 / 3.0)] if vk < 1.0 else [])
        x, info = minimise(solver, x, cons, lam=lam)
        lam = info.multipliers
    return x, info
