"""Equilibrium shapes of the spontaneous-curvature model by Newton on the KKT system.

Stationary points of E + sigma S - p V + mu C (reduced units kappa = 1, S = 4 pi, V = 4 pi v / 3,
C = r(1)/L the closure) in the spectral unknowns x = (a, L) of ``geometry``. Up-down symmetric
branches (prolate, oblate) are solved in the symmetric subspace (even modes; closure then holds
identically and is dropped); asymmetric ones (stomatocyte, pear) in the full space. The
axisymmetric stability is always judged in the full space: eigenvalues of the Hessian of the
Lagrangian restricted to the tangent space of the three constraints, relative to the metric
int (delta n)^2 dS of the normal displacement (``reduced_hessian``).

Branches are followed from a seed by natural continuation in v (secant predictor), cached per
(branch, c0), so repeated calls are cheap:
* prolate / oblate: from the sphere (v = 1) along +/- sin(2 pi t);
* stomatocyte: from a cup-shaped guess relaxed by constrained energy minimisation at v = 0.55,
  then continued in v (the stable part of the branch, up to its fold);
* pear: by branch switching where the prolate loses stability to the first up-down asymmetric
  mode, then pseudo-arclength continuation to the first point at the requested v. Where that
  bifurcation is subcritical (found for c0 = 2.5 .. 5) this first pear is the unstable one
  (one negative eigenvalue); the stable pears beyond the fold have narrow necks.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
from scipy import linalg, optimize
from threadpoolctl import threadpool_limits

from verification.reference.geometry import angle_at, discretisation, meridian
from verification.reference.functionals import evaluate

BRANCHES = ("prolate", "oblate", "stomatocyte", "pear")
SYMMETRIC = ("prolate", "oblate")
FOUR_PI = 4.0 * math.pi
#: default number of sine modes (truncation k <= N) per branch
DEFAULT_MODES = {"prolate": 48, "oblate": 48, "stomatocyte": 224, "pear": 96}
MIN_MODES = 8
#: default solves add modes (x1.5) up to this many while the shape is under-resolved
MAX_MODES = 384
#: resolved when the largest |a_k| over the top 10% of modes is below this (measured: the error
#: of e then scales like ~1e2..1e3 * tail^2, i.e. < 1e-9; the canonical cases have tails < 1e-8)
RESOLVED_TAIL = 1e-6
#: modes of the coarse continuation
COARSE_MODES = 32
TOL = 1e-12


def quadrature_size(n_modes: int) -> int:
    """Gauss-Legendre nodes used with truncation k <= n_modes."""
    return 2 * n_modes + 40


def mode_set(n_modes: int, symmetric: bool) -> tuple:
    return tuple(range(2, n_modes + 1, 2)) if symmetric else tuple(range(1, n_modes + 1))


def embed(x: np.ndarray, modes_from: tuple, modes_to: tuple) -> np.ndarray:
    """Copy coefficients of x = (a, L) from one mode set to another (zero-padding, truncating)."""
    out = np.zeros(len(modes_to) + 1)
    pos = {k: i for i, k in enumerate(modes_to)}
    for i, k in enumerate(modes_from):
        if k in pos:
            out[pos[k]] = x[i]
    out[-1] = x[-1]
    return out


# ----------------------------------------------------------------------------------------------
# Newton on the KKT system

@dataclass
class NewtonResult:
    x: np.ndarray
    lam: np.ndarray          # (sigma, p, mu); mu = 0 when closure is not imposed
    converged: bool
    iterations: int
    residual: float
    message: str = ""


def _constraints(f, v):
    return np.array([f[1] - FOUR_PI, f[2] - FOUR_PI * v / 3.0, f[3]])


def kkt_residual(disc, x, lam, v, c0, closure=True):
    """Residual (n + 2 or n + 3,) of the KKT system at (x, lam)."""
    f, g, _ = evaluate(disc, x, c0, order=1)
    return _kkt(f, g, None, lam, v, closure)[0]


def _weights(lam, closure):
    """Weights of (E, S, V, C) in the Lagrangian E + sigma S - p V + mu C."""
    return np.array([1.0, lam[0], -lam[1], lam[2] if closure else 0.0])


def _kkt(f, g, h, lam, v, closure):
    """KKT residual and matrix; h is the Hessian of the Lagrangian (n, n) or None."""
    sigma, p, mu = lam
    grad = g[0] + sigma * g[1] - p * g[2] + (mu * g[3] if closure else 0.0)
    cons = _constraints(f, v)[: 3 if closure else 2]
    res = np.concatenate([grad, cons])
    if h is None:
        return res, None
    H = h
    G = np.stack([g[1], -g[2], g[3]])[: 3 if closure else 2]       # d(cons)/dx, signs of lam
    Gc = np.stack([g[1], g[2], g[3]])[: 3 if closure else 2]
    k = G.shape[0]
    n = H.shape[0]
    K = np.zeros((n + k, n + k))
    K[:n, :n] = H
    K[:n, n:] = G.T
    K[n:, :n] = Gc
    return res, K


def multipliers_guess(disc, x, c0, closure=True):
    """Least-squares multipliers (sigma, p, mu) for given x."""
    f, g, _ = evaluate(disc, x, c0, order=1)
    G = np.stack([g[1], -g[2], g[3]])[: 3 if closure else 2]
    lam = np.linalg.lstsq(G.T, -g[0], rcond=None)[0]
    return np.r_[lam, np.zeros(3 - lam.size)]


def newton(disc, x0, v, c0, lam0=None, closure=True, tol=TOL, maxiter=40):
    """Damped Newton for the KKT system; converged when max |residual| < tol (scaled)."""
    x = np.array(x0, dtype=float)
    lam = multipliers_guess(disc, x, c0, closure) if lam0 is None else np.array(lam0, float)
    k = 3 if closure else 2
    n = x.size
    norm = np.inf
    for it in range(maxiter + 1):
        f, g, h = evaluate(disc, x, c0, weights=_weights(lam, closure))
        res, K = _kkt(f, g, h, lam, v, closure)
        if not np.all(np.isfinite(res)):
            return NewtonResult(x, lam, False, it, np.inf, "non-finite residual")
        norm = np.max(np.abs(res))
        if norm < tol:
            return NewtonResult(x, lam, True, it, norm)
        if it == maxiter:
            break
        try:
            step = np.linalg.solve(K, -res)
        except np.linalg.LinAlgError:
            return NewtonResult(x, lam, False, it, norm, "singular KKT matrix")
        # backtracking on the residual norm; keep r > 0 at the nodes
        alpha = 1.0
        for _ in range(30):
            xt = x + alpha * step[:n]
            lt = lam.copy()
            lt[:k] += alpha * step[n:]
            ft, gt, _ = evaluate(disc, xt, c0, order=1)
            rt = _kkt(ft, gt, None, lt, v, closure)[0]
            rho_ok = np.all(disc.Q @ np.cos(angle_at_nodes(disc, xt)) > 0)
            if rho_ok and np.all(np.isfinite(rt)) and np.max(np.abs(rt)) < (1 - 1e-4 * alpha) * norm:
                break
            if rho_ok and np.all(np.isfinite(rt)) and norm < 1e3 * tol:
                break       # at round-off level: accept the full step
            alpha *= 0.5
        else:
            return NewtonResult(x, lam, False, it, norm, "line search failed")
        x, lam = xt, lt
    return NewtonResult(x, lam, False, maxiter, norm, "no convergence within maxiter")


def angle_at_nodes(disc, x):
    return np.pi * disc.t + disc.B @ x[:-1]


# ----------------------------------------------------------------------------------------------
# geometry of a solution

def classify(modes, x, n_sample=4001):
    """Geometric descriptors of the shape x on mode set ``modes`` (dict).

    z extent, max r, neck radius (smallest interior local minimum of r, None if r has none),
    asymmetry (max |odd coefficient|), z monotone, north pole below the top, self-contact.
    """
    a = x[:-1]
    disc = discretisation(tuple(modes), quadrature_size(max(modes)))
    t = np.linspace(0.0, 1.0, n_sample)
    r, z = meridian(disc, a, x[-1], t)
    psi, _ = angle_at(modes, a, t)
    odd = np.array([k % 2 == 1 for k in modes])
    asym = float(np.max(np.abs(a[odd]))) if odd.any() else 0.0
    # interior local minima of r: cos psi changes sign from - to +
    cp = np.cos(psi)
    idx = np.nonzero((cp[:-1] < 0) & (cp[1:] >= 0))[0]
    necks = []
    for i in idx:
        f = lambda tt: math.cos(float(angle_at(modes, a, tt)[0]))
        try:
            tr = optimize.brentq(f, t[i], t[i + 1], xtol=1e-15)
        except ValueError:
            tr = t[i]
        necks.append(float(meridian(disc, a, x[-1], tr)[0]))
    sp = np.sin(psi[1:-1])
    monotone = bool(np.all(sp >= -1e-12))
    return dict(
        z_extent=float(z.max() - z.min()),
        max_r=float(r.max()),
        neck_radius=min(necks) if necks else None,
        asymmetry=asym,
        z_monotone=monotone,
        north_below_top=bool(z.max() - z[-1] > 1e-9),
        z_north=float(z[-1]),
        min_r_interior=float(r[1:-1].min()),
    )


def is_branch(branch, geo, symmetric_tol=1e-8):
    """Does the geometry match the branch definition of the common brief?"""
    sym = geo["asymmetry"] < symmetric_tol
    if branch == "prolate":
        return sym and geo["z_extent"] > 2.0 * geo["max_r"]
    if branch == "oblate":
        return sym and geo["z_extent"] < 2.0 * geo["max_r"] and geo["z_north"] > 0.0
    if branch == "stomatocyte":
        return (not sym) and geo["north_below_top"] and not geo["z_monotone"]
    if branch == "pear":
        return (not sym) and geo["z_monotone"]
    return False


def normal_metric(disc, x):
    """Gram matrix (n, n) of int (delta n)^2 dS: the squared normal displacement of a change
    delta x of the shape, minimised over rigid translations along z (which the coordinates fix
    by z(0) = 0 and which are no change of shape)."""
    a, L = x[:-1], x[-1]
    psi = np.pi * disc.t + disc.B @ a
    s, c = np.sin(psi), np.cos(psi)
    rho, zeta = disc.Q @ c, disc.Q @ s
    m = disc.m
    Jr = np.zeros((disc.nq, m + 1))
    Jz = np.zeros_like(Jr)
    Jr[:, :m] = L * (disc.Q @ (-s[:, None] * disc.B))      # delta r = L delta rho + rho delta L
    Jr[:, m] = rho
    Jz[:, :m] = L * (disc.Q @ (c[:, None] * disc.B))
    Jz[:, m] = zeta
    Jn = -s[:, None] * Jr + c[:, None] * Jz                 # normal n = (-sin psi, cos psi)
    w = disc.w * 2.0 * np.pi * L * L * rho                  # dS = 2 pi r L dt
    M = Jn.T @ (w[:, None] * Jn)
    b = Jn.T @ (w * c)                                      # translation: delta n = cos psi
    return M - np.outer(b, b) / np.sum(w * c * c)


def reduced_hessian(disc, x, lam, c0, count=None, metric="normal"):
    """Eigenvalues (ascending) and eigenvectors (in x) of the Hessian of the Lagrangian on the
    tangent space of (S, V, C); full mode set required; only the lowest ``count`` if given.

    metric "normal": generalised eigenproblem with the normal-displacement metric
    ``normal_metric`` (eigenvalues in kappa / R0^4, i.e. second variation per int (delta n)^2
    dS; they converge spectrally with the modes). metric "coefficients": Euclidean in (a, L)
    (its eigenvectors are not pole-regular and the values converge only algebraically). The
    inertia (number of negative eigenvalues) is the same for both.
    """
    f, g, H = evaluate(disc, x, c0, weights=_weights(lam, True))
    G = np.stack([g[1], g[2], g[3]])
    # orthonormal basis of the null space of G
    _, sv, Vt = np.linalg.svd(G)
    rank = int(np.sum(sv > 1e-12 * sv[0]))
    Z = Vt[rank:].T
    Hr = Z.T @ H @ Z
    sub = None if count is None else (0, min(count, Hr.shape[0]) - 1)
    Mr = None if metric == "coefficients" else Z.T @ normal_metric(disc, x) @ Z
    ev, W = linalg.eigh(Hr, Mr, subset_by_index=sub)
    return ev, Z @ W


# ----------------------------------------------------------------------------------------------
# seeds and continuation

def _sphere_x(modes):
    x = np.zeros(len(modes) + 1)
    x[-1] = math.pi
    return x


def _scaled(disc, x):
    """Rescale L so that S = 4 pi."""
    f, _, _ = evaluate(disc, x, 0.0, order=0)
    y = x.copy()
    y[-1] *= math.sqrt(FOUR_PI / f[1])
    return y


def _reduced_volume(disc, x):
    f, _, _ = evaluate(disc, _scaled(disc, x), 0.0, order=0)
    return 3.0 * f[2] / FOUR_PI


def _symmetric_seed(branch, v, disc):
    """psi = pi t + d sin(2 pi t), d of the branch's sign with reduced volume v."""
    sgn = 1.0 if branch == "prolate" else -1.0
    i2 = disc.modes.index(2)

    def gap(d):
        x = _sphere_x(disc.modes)
        x[i2] = sgn * d
        return _reduced_volume(disc, x) - v

    d = optimize.brentq(gap, 1e-8, 0.6)
    x = _sphere_x(disc.modes)
    x[i2] = sgn * d
    return _scaled(disc, x)


def _fit_angle(modes, psi_fun, L):
    """Least-squares sine coefficients of psi_fun(t) - pi t; returns x = (a, L)."""
    t = np.linspace(0.0, 1.0, 801)[1:-1]
    Bm = np.sin(np.pi * np.outer(t, modes))
    a = np.linalg.lstsq(Bm, psi_fun(t) - np.pi * t, rcond=None)[0]
    return np.r_[a, L]


def _stomatocyte_guess(modes, v, width=0.04):
    """Smoothed sphere-in-sphere angle profile (the limit shape of the branch): outer sphere R1,
    a U-turn of the tangent at the neck, inverted inner sphere R2; R1^2 + R2^2 = 1,
    R1^3 - R2^3 = v. Returns x = (a, L)."""
    R1 = optimize.brentq(lambda R: R**3 - (1 - R * R) ** 1.5 - v, 1 / math.sqrt(2) + 1e-9, 1.0)
    R2 = math.sqrt(1 - R1 * R1)
    t1 = R1 / (R1 + R2)

    def psi(t):
        outer = np.pi * np.minimum(t / t1, 1.0)
        turn = np.pi * 0.5 * (1 + np.tanh((t - t1) / width))
        inner = np.pi * np.clip((t - t1) / (1 - t1), 0.0, 1.0)
        return outer + turn - inner

    return _fit_angle(modes, psi, math.pi * (R1 + R2))


def _minimise(disc, x0, v, c0):
    """Constrained energy minimisation (trust-constr, exact derivatives) from x0."""
    def fun(x):
        f, g, _ = evaluate(disc, x, c0, order=1)
        return f[0], g[0]

    def hessE(x):
        return evaluate(disc, x, c0)[2][0]

    def cons_f(x):
        return _constraints(evaluate(disc, x, c0, order=0)[0], v)

    def cons_j(x):
        g = evaluate(disc, x, c0, order=1)[1]
        return g[1:4]

    def cons_h(x, w):
        h = evaluate(disc, x, c0)[2]
        return w[0] * h[1] + w[1] * h[2] + w[2] * h[3]

    con = optimize.NonlinearConstraint(cons_f, 0.0, 0.0, jac=cons_j, hess=cons_h)
    res = optimize.minimize(fun, x0, jac=True, hess=hessE, method="trust-constr",
                            constraints=[con], options=dict(maxiter=3000, gtol=1e-9, xtol=1e-12))
    return res.x


# ----------------------------------------------------------------------------------------------
# branch paths (coarse resolution, cached per (branch, c0))

class BranchError(ValueError):
    """The branch cannot be continued to the requested volume (it ends or folds before)."""


@dataclass
class _Path:
    modes: tuple
    closure: bool
    vs: list = field(default_factory=list)
    xs: list = field(default_factory=list)
    lams: list = field(default_factory=list)


_PATHS: dict = {}
#: volume at which the symmetric branches are seeded from the sphere
SEED_V = 0.995
STEP = 0.01
MIN_STEP = 2e-4


def _coarse_modes(branch):
    return mode_set(COARSE_MODES if branch in SYMMETRIC else 40, branch in SYMMETRIC)


def _seed(branch, c0, v_target):
    """First point (v, x, lam) of a branch path at coarse resolution."""
    modes = _coarse_modes(branch)
    disc = discretisation(modes, quadrature_size(max(modes)))
    sym = branch in SYMMETRIC
    if sym:
        v0 = SEED_V
        x0 = _symmetric_seed(branch, v0, disc)
        res = newton(disc, x0, v0, c0, closure=False)
        if res.converged:
            return v0, res.x, res.lam
        raise BranchError(f"could not start the {branch} branch at c0={c0:g} from the sphere")
    if branch == "stomatocyte":
        starts = [(0.55, _stomatocyte_guess(modes, 0.55))]
        if abs(v_target - 0.55) > 1e-9:
            starts.append((v_target, _stomatocyte_guess(modes, v_target)))
    else:
        return _pear_seed(c0, v_target, modes, disc)
    for v0, x0 in starts:
        try:
            xm = _minimise(disc, x0, v0, c0)
        except (ValueError, np.linalg.LinAlgError, FloatingPointError):
            continue
        res = newton(disc, xm, v0, c0)
        if res.converged and is_branch(branch, classify(modes, res.x)):
            return v0, res.x, res.lam
    raise BranchError(f"found no {branch} shape near v={v_target:g} at c0={c0:g}")


def prolate_pear_bifurcation(c0, v_hi=0.99, dv=0.01):
    """v where the prolate branch loses stability to the first up-down asymmetric mode, and the
    critical full-space Result there. Raises BranchError if not found above the branch's end."""
    def lowest(v):
        return _solve("prolate", v, c0, DEFAULT_MODES["prolate"]).stability_eigenvalues[0]

    v, prev = v_hi, None
    while v > 0.3:
        try:
            lv = lowest(v)
        except ValueError:
            break
        if prev is not None and prev[1] > 0 > lv:
            vb = optimize.brentq(lowest, v, prev[0], xtol=1e-12)
            return vb, _solve("prolate", vb, c0, DEFAULT_MODES["prolate"])
        prev = (v, lv)
        v = round(v - dv, 12)
    raise BranchError(f"the prolate branch at c0={c0:g} does not lose up-down stability "
                      f"above v={v:.3g}: no pear branch found")


def _pear_seed(c0, v_target, modes, disc):
    """Pear of (v_target, c0) by branch switching: from the prolate's asymmetric bifurcation
    follow the pear branch (pseudo-arclength) to the first point where it reaches v_target."""
    from verification.reference.continuation import Point, follow

    vb, rb = prolate_pear_bifurcation(c0)
    x = embed(rb.x, rb.modes, modes)
    lam = np.array([rb.tension, rb.pressure, 0.0])
    ev, W = reduced_hessian(disc, x, lam, c0, count=1)
    side = math.copysign(1.0, v_target - vb)

    def stop(q):
        if (q.v - v_target) * side >= 0:
            return "reached"
        g = classify(modes, q.x, n_sample=801)
        if g["neck_radius"] is not None and g["neck_radius"] < 0.08:
            return "neck"
        return None

    pts, reason = follow(disc, Point(vb, x, lam), c0, True, ds=0.01, direction=W[:, 0],
                         stop=stop, ds_max=0.02, max_steps=300)
    if reason != "reached" or len(pts) < 2:
        raise BranchError(f"the pear branch from the prolate bifurcation at v={vb:.6g} "
                          f"(c0={c0:g}) does not reach v={v_target:g}")
    a, b = pts[-2], pts[-1]
    s = (v_target - a.v) / (b.v - a.v)
    res = newton(disc, a.x + s * (b.x - a.x), v_target, c0, lam0=a.lam + s * (b.lam - a.lam))
    if not (res.converged and is_branch("pear", classify(modes, res.x))):
        raise BranchError(f"no pear at v={v_target:g}, c0={c0:g}")
    return v_target, res.x, res.lam


def _path(branch, c0, v_target):
    key = (branch, float(c0))
    if key not in _PATHS:
        modes = _coarse_modes(branch)
        v0, x0, l0 = _seed(branch, c0, v_target)
        _PATHS[key] = _Path(modes, branch not in SYMMETRIC, [v0], [x0], [l0])
    return _PATHS[key]


def _solve_coarse(branch, v, c0):
    """Coarse solution (x, lam) at v, continuing the cached path from its nearest point."""
    path = _path(branch, c0, v)
    disc = discretisation(path.modes, quadrature_size(max(path.modes)))
    vs = np.array(path.vs)
    i = int(np.argmin(np.abs(vs - v)))
    if abs(vs[i] - v) < 1e-14:
        return path.xs[i], path.lams[i]
    # walk from point i toward v; previous point for the secant predictor
    cur_v, cur_x, cur_l = path.vs[i], path.xs[i], path.lams[i]
    direction = math.copysign(1.0, v - cur_v)
    nb = [j for j in range(len(vs)) if (vs[j] - cur_v) * direction < 0]
    prev = None
    if nb:
        j = max(nb, key=lambda j: -abs(vs[j] - cur_v))
        if abs(vs[j] - cur_v) < 3 * STEP:
            prev = (path.vs[j], path.xs[j], path.lams[j])
    h = STEP
    while abs(v - cur_v) > 1e-14:
        nv = cur_v + direction * min(h, abs(v - cur_v))
        if prev is not None and abs(prev[0] - cur_v) > 0:
            s = (nv - cur_v) / (cur_v - prev[0])
            xg = cur_x + s * (cur_x - prev[1])
            lg = cur_l + s * (cur_l - prev[2])
        else:
            xg, lg = cur_x, cur_l
        res = newton(disc, xg, nv, c0, lam0=lg, closure=path.closure, maxiter=25)
        ok = res.converged and is_branch(branch, classify(path.modes, res.x))
        if ok and prev is not None:
            # reject jumps: the step in x must be comparable to the predicted one
            ok = np.linalg.norm(res.x - xg) < 0.5 * np.linalg.norm(xg - cur_x) + 1e-3
        if not ok:
            h *= 0.5
            if h < MIN_STEP:
                raise BranchError(
                    f"the {branch} branch at c0={c0:g} could not be continued from "
                    f"v={cur_v:.6g} to v={v:g}: it ends or folds near v={cur_v:.4g}")
            continue
        prev = (cur_v, cur_x, cur_l)
        cur_v, cur_x, cur_l = nv, res.x, res.lam
        path.vs.append(nv)
        path.xs.append(res.x)
        path.lams.append(res.lam)
        h = min(STEP, 1.5 * h)
    return cur_x, cur_l


# ----------------------------------------------------------------------------------------------
# public interface

@dataclass(frozen=True)
class Result:
    """One reference equilibrium. Lengths in R0, energies in 8 pi kappa, tension kappa/R0^2,
    pressure kappa/R0^3. ``modes``/``x`` give the shape: psi(t) = pi t + sum_k a_k sin(k pi t)
    with x = (a, L); ``sample(u)`` evaluates (r, z) at NORMALISED ARC LENGTH u (z(0) = 0)."""

    branch: str
    reduced_volume: float
    c0: float
    energy: float
    area: float
    volume: float
    tension: float
    pressure: float
    elements: int
    converged: bool
    iterations: int
    kkt_residual: float
    seconds: float
    modes: tuple
    x: np.ndarray
    closure_multiplier: float
    quadrature_nodes: int
    z_extent: float
    max_r: float
    neck_radius: float | None
    stability_eigenvalues: tuple
    unstable_modes: int
    tail: float = 0.0
    resolved: bool = True
    message: str = ""

    @property
    def length(self) -> float:
        return float(self.x[-1])

    def sample(self, u):
        """(r, z) at normalised arc length u in [0, 1] (arrays of u's shape)."""
        disc = discretisation(self.modes, self.quadrature_nodes)
        return meridian(disc, self.x[:-1], self.x[-1], u)

    def to_dict(self) -> dict:
        return dict(
            solver="reference", branch=self.branch, reduced_volume=self.reduced_volume,
            c0=self.c0, energy=self.energy, area=self.area, volume=self.volume,
            tension=self.tension, pressure=self.pressure, elements=self.elements, degree=None,
            seconds=self.seconds, converged=self.converged, iterations=self.iterations,
            kkt_residual=self.kkt_residual, length=self.length,
            quadrature_nodes=self.quadrature_nodes, z_extent=self.z_extent, max_r=self.max_r,
            neck_radius=self.neck_radius,
            stability_eigenvalues=list(self.stability_eigenvalues),
            unstable_modes=self.unstable_modes, tail_coefficient=self.tail,
            resolved=self.resolved, message=self.message,
        )


def _check_input(reduced_volume, c0, branch, elements):
    v = float(reduced_volume)
    if not (math.isfinite(v) and 0.0 < v <= 1.0):
        raise ValueError(f"reduced volume must lie in (0, 1], got {reduced_volume}")
    if not math.isfinite(float(c0)):
        raise ValueError(f"c0 must be finite, got {c0}")
    if branch not in BRANCHES:
        raise ValueError(f"unknown branch {branch!r}; choose one of {', '.join(BRANCHES)}")
    n = DEFAULT_MODES[branch] if elements is None else int(elements)
    if n < MIN_MODES:
        raise ValueError(f"the reference solver needs at least {MIN_MODES} modes, got {n}")
    if branch == "pear" and c0 == 0.0:
        raise ValueError("pear shapes need c0 != 0 (at c0 = 0 use prolate/oblate/stomatocyte)")
    if v == 1.0 and branch not in SYMMETRIC:
        raise ValueError(f"at v = 1 the sphere is the only shape; no {branch} exists")
    return v, float(c0), n


def _finish(branch, v, c0, n, x, lam, it, res, modes, t0, message=""):
    """Build the Result: full-space stability, geometry, branch check."""
    full = mode_set(n, False)
    disc_f = discretisation(full, quadrature_size(n))
    xf = embed(x, modes, full)
    f, _, _ = evaluate(disc_f, xf, c0, order=0)
    lam = np.array(lam, dtype=float)
    if branch in SYMMETRIC and v < 1.0:
        # closure multiplier of the full problem: by symmetry of the solution it vanishes
        lam = lam.copy()
        lam[2] = 0.0
    geo = classify(full, xf)
    if v < 1.0:
        ev, _ = reduced_hessian(disc_f, xf, lam, c0, count=6)
        unstable = int(np.sum(ev < -1e-8 * max(1.0, abs(ev).max())))   # of the lowest six
        evs = tuple(float(e) for e in ev[:6])
    else:
        evs, unstable = (), 0
    xf.setflags(write=False)              # results are cached and shared: keep them immutable
    top = np.asarray(full) > 0.9 * n
    tail = float(np.max(np.abs(xf[:-1][top]))) if top.any() else 0.0
    converged = bool(res < 1e3 * TOL) and (v == 1.0 or is_branch(branch, geo))
    if not converged and not message:
        message = "shape is not on the requested branch" if res < 1e3 * TOL else "no convergence"
    return Result(
        branch=branch, reduced_volume=v, c0=c0, energy=float(f[0] / (8 * math.pi)),
        area=float(f[1]), volume=float(f[2]), tension=float(lam[0]), pressure=float(lam[1]),
        elements=n, converged=converged, iterations=it, kkt_residual=float(res),
        seconds=time.perf_counter() - t0, modes=full, x=xf, closure_multiplier=float(lam[2]),
        quadrature_nodes=quadrature_size(n), z_extent=geo["z_extent"], max_r=geo["max_r"],
        neck_radius=geo["neck_radius"], stability_eigenvalues=evs, unstable_modes=unstable,
        tail=tail, resolved=tail < RESOLVED_TAIL, message=message)


@lru_cache(maxsize=512)
def _solve(branch, v, c0, n):
    t0 = time.perf_counter()
    sym = branch in SYMMETRIC
    modes = mode_set(n, sym)
    disc = discretisation(modes, quadrature_size(n))
    if v == 1.0:
        x = _sphere_x(modes)
        # v = 1: the constraint gradients are parallel; p = 0, sigma from the area alone
        lam = (c0 * (1.0 - c0 / 2.0), 0.0, 0.0)
        f, g, _ = evaluate(disc, x, c0, order=1)
        res = float(np.max(np.abs(g[0] + lam[0] * g[1])))
        return _finish(branch, v, c0, n, x, lam, 0, res, modes, t0)
    cm = _coarse_modes(branch)
    if sym and v > SEED_V:
        # between the seed volume and the sphere: seed directly (amplitude ~ sqrt(1 - v))
        dc = discretisation(cm, quadrature_size(max(cm)))
        o = newton(dc, _symmetric_seed(branch, v, dc), v, c0, closure=False)
        xc, lc = (o.x, o.lam) if o.converged else _solve_coarse(branch, v, c0)
    else:
        xc, lc = _solve_coarse(branch, v, c0)
    # refine through intermediate truncations so that the final Newton needs few iterations
    nc = max(cm)
    while 2 * nc < n:
        nc *= 2
        mid = mode_set(nc, sym)
        dm = discretisation(mid, quadrature_size(nc))
        o = newton(dm, embed(xc, cm, mid), v, c0, lam0=lc, closure=not sym)
        if o.converged:
            xc, lc, cm = o.x, o.lam, mid
    out = newton(disc, embed(xc, cm, modes), v, c0, lam0=lc, closure=not sym)
    return _finish(branch, v, c0, n, out.x, out.lam, out.iterations, out.residual, modes, t0,
                   out.message)


def equilibrium(reduced_volume, c0=0.0, branch="prolate", elements=None, degree=None):
    """Reference equilibrium shape of the spontaneous-curvature model (reduced units).

    reduced_volume: v in (0, 1]; c0: reduced spontaneous curvature C0 R0; branch: prolate,
    oblate, stomatocyte or pear; elements: number of sine modes N (truncation k <= N; the
    symmetric branches use the even ones), default per branch in DEFAULT_MODES; degree: ignored
    (reported as None). At v = 1 returns the exact sphere (prolate or oblate requested) with
    p = 0 and sigma = c0 (1 - c0/2) from the area alone: there the area and volume gradients are
    parallel and p is not determined. Raises ValueError for impossible input or for a branch
    that cannot be continued to v (it ends or folds before). Results are cached on
    (branch, v, c0, N); ``seconds`` is the wall time of the solve that produced the result.

    ``resolved`` says whether the truncation is adequate (largest |a_k| over the top 10% of
    modes < RESOLVED_TAIL). With the default resolution the modes are raised (x1.5, up to
    MAX_MODES) until resolved, and an unresolved result is reported with converged=False; with
    explicit ``elements`` converged only means the discrete KKT system was solved.
    """
    v, c0, n = _check_input(reduced_volume, c0, branch, elements)
    # the dense systems are small (<= ~500 unknowns): threaded BLAS only adds overhead
    with threadpool_limits(limits=1, user_api="blas"):
        r = _solve(branch, v, c0, n)
        if elements is not None:
            return r
        while r.converged and not r.resolved and r.elements < MAX_MODES:
            r = _solve(branch, v, c0, min(MAX_MODES, 2 * ((3 * r.elements) // 4)))
    if r.converged and not r.resolved:
        r = replace(r, converged=False,
                    message=f"under-resolved with {r.elements} modes (tail {r.tail:.1e})")
    return r
