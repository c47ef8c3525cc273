"""Equilibrium shapes: Newton on the KKT system of E + eps P + sigma (S - S0) - p (V - V0).

Unknowns: the free Hermite DOFs of r(u), z(u) (poles held regular), the tension sigma, the
pressure p, the multiplier of the translation condition z(0) + z(1) = 0 and, while a
stomatocyte or pear is being constructed, the multiplier of a temporary asymmetry constraint.

The energy is invariant under reparametrisation; the term eps P removes those null directions.
P is either the seed's A = int (a')^2 dS (seed 2.4.1) or, by default, the node-spacing
functional sum_e l_e^2/h_e - L^2, which vanishes whenever the nodes are equidistributed in arc
length and leaves the tangent lengths to the energy. Measured on the prolate at v = 0.8 (see
tests/membrane_fem/test_statics.py and the report): with A the error is ~h^4 and depends on eps;
with the spacing functional it converges faster (~h^5) and does not depend on eps in [1e-2, 1]
beyond 1e-12 at 64 elements.

Narrow necks (the stomatocyte): after the solve on the uniform mesh, two passes of a posteriori
mesh adaptation (:func:`adapted_mesh`: nodes equidistribute 1 + (lam |[k1]| / h^2)^(1/2), the
jump of the meridional curvature at the nodes being the error indicator), each followed by
Newton on the new mesh. Measured on the stomatocyte at v = 0.55: 64 elements give e to 3.2e-9
(1.1e-7 on the uniform mesh). The spline solver's a priori grading toward small r does not pay
here (convergence.neck_monitor_study).

Reduced units: kappa = 1, S0 = 4 pi (R0 = 1), e = E / (8 pi), V0 = v 4 pi / 3.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.optimize import brentq

from membrane_fem import constraints as cons
from membrane_fem import functionals as fn
from membrane_fem.element import hermite_reference
from membrane_fem.geometry import DEFAULT_INTORDER, HermiteCurve, make_nodes

BRANCHES = ("prolate", "oblate", "stomatocyte", "pear")
S0 = 4.0 * np.pi
DEFAULT_ELEMENTS = {"stomatocyte": 64, "pear": 64}  # 32 for the other branches
DEFAULT_PARAMETRISATION = "spacing"
DEFAULT_WEIGHTS = {"spacing": 1.0, "seed": 1e-2}
PATH_PENALTY = 1e-2  # weight of the seed functional while the shape is found (robust Newton)
PATH_PENALTY_STOMATOCYTE = 3e-2  # measured: more robust from the cup guess
CUP_ANGLES = (55.0, 65.0, 60.0)  # rim angles (degrees) of the stomatocyte guesses, tried in turn
NECK_MIN = 0.01  # a neck thinner than this (R0 units) counts as pinched: not a valid shape
MONITOR_SCALE = {"stomatocyte": 0.3}  # curvature weight of the node spacing (default 0)
SEED_FADE = (1e-2, 1e-3, 1e-4)  # seed weights alongside the spacing term on the way to it alone
DEFAULT_GRADING = 0.0
DIRECT_MAXITER = 8  # Newton iterations allowed for the direct switch to the final parametrisation
PATH_TOL = 1e-6  # KKT residual at which the intermediate (path) solves stop
STEP_TOL = 1e-11  # relative size of a Newton correction at rounding level
ADAPT_NECK = 0.2  # a posteriori mesh adaptation only for shapes with a neck narrower than this
ADAPT_PASSES = 2  # measured: the second pass gains 3x at 64 elements, a third nothing
ADAPT_LAMBDA = 10.0  # R0^3: weight of the curvature-jump density in the mesh monitor
ADAPT_POWER = 0.5  # monitor 1 + (ADAPT_LAMBDA K)^ADAPT_POWER, K = [k1] / h^2 at the nodes
PEAR_ANCHOR_STEP = 0.04  # if the push misses the pear at v, push at v - k * step and continue
PEAR_ANCHOR_TRIES = 2  # measured: c0 = 3, v = 0.84 and 0.88 need it (0.76 .. 0.80 do not)
SYMMETRY_TOL = 1e-6  # |centroid - pole midpoint| / z extent below this counts as up-down symmetric


# --- Newton on the KKT system -------------------------------------------------------------------

@dataclass
class KKTSolution:
    x: np.ndarray  # full DOF vector (ndof,)
    multipliers: np.ndarray  # one per constraint, in order
    converged: bool
    iterations: int
    residual: float  # inf-norm of the KKT residual
    message: str


@dataclass(frozen=True)
class Penalty:
    """The parametrisation term ``spacing * P_s + seed * A`` added to the energy.

    P_s = sum_e l_e^2/h_e - L^2 (:func:`membrane_fem.functionals.spacing_penalty`, with the
    curvature weight ``scale``); A = int (a')^2 dS (seed 2.4.1). Weights are >= 0.
    """

    spacing: float = 0.0
    seed: float = 0.0
    scale: float = 0.0

    @property
    def kind(self) -> str:
        return "spacing" if self.spacing > 0.0 else "seed"

    @property
    def weight(self) -> float:
        return self.spacing if self.spacing > 0.0 else self.seed

    def parts(self, curve, x, hessian=True):
        """(gradient (ndof,), Hessian sparse or None, rank-one part (g, coef) or None)."""
        g = np.zeros(curve.ndof)
        H = sp.csr_matrix((curve.ndof, curve.ndof)) if hessian else None
        rank1 = None
        if self.spacing > 0.0:
            _, gs, Hs, gL = fn.spacing_penalty(curve, x, self.scale)
            g = g + self.spacing * gs
            if hessian:
                H = H + self.spacing * Hs
            rank1 = (gL, -2.0 * self.spacing)
        if self.seed > 0.0:
            j = fn.jet2(curve, x, "param")
            g = g + self.seed * fn.assemble_gradient(curve, j.g)
            if hessian:
                H = H + self.seed * fn.assemble_hessian(curve, j.h)
        return g, H, rank1


def _kkt_parts(curve, x, c0, penalty, constraints, mult, hessian=True):
    """Gradient of the Lagrangian, constraint values and gradients, (optionally) its Hessian.

    Returns (grad L (ndof,), signed constraint values (m,), constraint gradients (m, ndof),
    Hessian of L without its rank-one part (sparse or None), rank-one part (g, coef) or None).
    """
    jE = fn.jet2(curve, x, "energy", c0=c0)
    G = jE.g.copy()
    D = jE.h.copy() if hessian else None
    cvals, cgrads = [], []
    for c, m in zip(constraints, mult):
        j = c.jet(curve, x)
        cval = c.value(curve, x) if j is None else float(np.sum(j.v * curve.basis.dx)) - c.target
        cvals.append(c.sign * cval)  # row sign * c keeps the KKT matrix symmetric
        cgrads.append(c.gradient(curve, x, j))
        if j is not None:
            G += (c.sign * m) * j.g
            if hessian:
                D += (c.sign * m) * j.h
    gL = fn.assemble_gradient(curve, G)
    # linear constraints contribute to grad L directly
    for c, m, g in zip(constraints, mult, cgrads):
        if c.density == "midpoint":
            gL = gL + c.sign * m * g
    Hs = fn.assemble_hessian(curve, D) if hessian else None
    gP, HP, rank1 = penalty.parts(curve, x, hessian)
    gL = gL + gP
    if hessian:
        Hs = Hs + HP
    return gL, np.array(cvals), np.array(cgrads), Hs, rank1


def _residual(gL, cvals, free):
    return np.concatenate([gL[free], cvals])


def initial_multipliers(curve, x, c0, penalty, constraints):
    """Least-squares multipliers for a given shape: min |grad E + sum sign m grad c|."""
    zeros = np.zeros(len(constraints))
    gL, _, cg, _, _ = _kkt_parts(curve, x, c0, penalty, constraints, zeros, hessian=False)
    A = (cg * np.array([c.sign for c in constraints])[:, None])[:, curve.free].T
    m, *_ = np.linalg.lstsq(A, -gL[curve.free], rcond=None)
    return m


def _kkt_solve(Hff, J, rank1, R, mu):
    """Solve the (bordered) KKT system for the step; mu > 0 adds mu I to the DOF block."""
    nf, nm = Hff.shape[0], J.shape[0]
    A = Hff if mu == 0.0 else Hff + mu * sp.identity(nf, format="csr")
    if rank1 is None:
        K = sp.bmat([[A, J.T], [J, None]], format="csc")
        rhs = -R
    else:
        # H + c g g^T as a bordered system [[H, g], [g^T, -1/c]] (t = c g^T dx eliminated)
        g1 = sp.csr_matrix(rank1[0][None, :])
        K = sp.bmat([[A, J.T, g1.T], [J, None, None],
                     [g1, None, sp.csr_matrix([[-1.0 / rank1[1]]])]], format="csc")
        rhs = np.append(-R, 0.0)
    with np.errstate(all="ignore"):
        try:
            step = spla.spsolve(K, rhs)[:nf + nm]
        except RuntimeError:  # singular factor
            return None
    return step if np.all(np.isfinite(step)) else None


def newton_kkt(curve: HermiteCurve, x0, c0, penalty, constraints, mult0=None, tol=1e-10,
               maxiter=60) -> KKTSolution:
    """Newton on the KKT system, globalised on the residual norm |R|_2.

    Each iteration backtracks along the Newton step until |R| decreases; if no step length
    does, Levenberg-Marquardt steps (mu I added to the Hessian block, mu increasing).
    Converged when |R|_inf < tol, or when |R|_inf < 1000 tol and the Newton correction of the
    DOFs is below STEP_TOL relative (rounding level on fine meshes), or when no decrease is
    possible below 100 tol.
    """
    free = curve.free
    x = np.array(x0, dtype=float)
    mult = initial_multipliers(curve, x, c0, penalty, constraints) if mult0 is None \
        else np.array(mult0, dtype=float)
    signs = np.array([c.sign for c in constraints])
    nf = free.size

    def evaluate(xv, mv, hessian):
        with np.errstate(all="ignore"):
            parts = _kkt_parts(curve, xv, c0, penalty, constraints, mv, hessian=hessian)
        Rv = _residual(parts[0], parts[1], free)
        nv = np.linalg.norm(Rv)
        return parts, Rv, (nv if np.isfinite(nv) else np.inf)

    def trial(step, alpha):
        xt = x.copy()
        xt[free] += alpha * step[:nf]
        mt = mult + alpha * step[nf:]
        _, _, nt = evaluate(xt, mt, False)
        return xt, mt, nt

    (gL, cv, cg, Hs, rank1), R, norm = evaluate(x, mult, True)
    message = "maximum number of iterations reached"
    converged = np.linalg.norm(R, np.inf) < tol
    it = 0
    while not converged and it < maxiter:
        it += 1
        J = sp.csr_matrix((cg * signs[:, None])[:, free])
        Hff = Hs[free][:, free]
        r1 = None if rank1 is None else (rank1[0][free], rank1[1])
        step = _kkt_solve(Hff, J, r1, R, 0.0)
        if step is not None and np.max(np.abs(step[:nf])) < STEP_TOL * max(1.0, np.max(np.abs(x))) \
                and np.linalg.norm(R, np.inf) < 1e3 * tol:
            # the Newton correction is at rounding level: the residual cannot improve further
            converged = True
            message = "Newton step at rounding level"
            break
        accepted = None
        if step is not None:
            alpha = 1.0
            while alpha > 1e-6:
                xt, mt, nt = trial(step, alpha)
                if nt <= (1.0 - 1e-4 * alpha) * norm:
                    accepted = (xt, mt)
                    break
                alpha *= 0.5
        if accepted is None:
            scale = float(np.mean(np.abs(Hff.diagonal()))) or 1.0
            for mu in scale * 10.0 ** np.arange(-6.0, 3.0, 1.5):
                sl = _kkt_solve(Hff, J, r1, R, mu)
                if sl is None:
                    continue
                xt, mt, nt = trial(sl, 1.0)
                if nt <= (1.0 - 1e-4) * norm:
                    accepted = (xt, mt)
                    break
        if accepted is None:
            if np.linalg.norm(R, np.inf) < 100 * tol:
                converged = True
                message = "residual at rounding level"
            else:
                message = "no step decreases the KKT residual"
            break
        x, mult = accepted
        (gL, cv, cg, Hs, rank1), R, norm = evaluate(x, mult, True)
        if np.linalg.norm(R, np.inf) < tol:
            converged = True
            message = "converged"
    if converged and message.startswith("maximum"):
        message = "converged"
    return KKTSolution(x, mult, bool(converged), it, float(np.linalg.norm(R, np.inf)), message)


# --- initial shapes ------------------------------------------------------------------------------

_GAUSS200 = np.polynomial.legendre.leggauss(200)


def _spheroid_sv(ratio: float):
    """Area and volume of the spheroid with equatorial radius 1 and half-axis ``ratio``."""
    t, w = _GAUSS200
    th = 0.5 * np.pi * (t + 1.0)
    w = 0.5 * np.pi * w
    r, dr = np.sin(th), np.cos(th)
    dz = ratio * np.sin(th)
    S = np.sum(w * 2.0 * np.pi * r * np.hypot(dr, dz))
    V = np.sum(w * np.pi * r * r * dz)
    return S, V


def _reduced_volume(S, V):
    return V / (4.0 * np.pi / 3.0 * (S / (4.0 * np.pi)) ** 1.5)


def spheroid(curve: HermiteCurve, reduced_volume: float, kind: str) -> np.ndarray:
    """Hermite interpolant of the spheroid (area 4 pi) of the given reduced volume.

    ``kind`` "prolate" (polar half-axis longer) or "oblate"; r = A sin(pi u), z = -C cos(pi u).
    """
    v = reduced_volume
    if v >= 1.0:
        ratio = 1.0
    elif kind == "prolate":
        ratio = brentq(lambda q: _reduced_volume(*_spheroid_sv(q)) - v, 1.0, 1e3)
    else:
        ratio = brentq(lambda q: _reduced_volume(*_spheroid_sv(q)) - v, 1e-4, 1.0)
    S, _ = _spheroid_sv(ratio)
    A = np.sqrt(4.0 * np.pi / S)
    C = ratio * A

    # arc-length parametrisation: u = s(theta)/L, theta the polar angle of r = A sin, z = -C cos
    th = np.linspace(0.0, np.pi, 4001)
    speed = np.hypot(A * np.cos(th), C * np.sin(th))
    s_arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(th))])
    L = s_arc[-1]

    def curve_fn(u):
        t = np.interp(u * L, s_arc, th)
        dt = L / np.hypot(A * np.cos(t), C * np.sin(t))
        return A * np.sin(t), -C * np.cos(t), A * np.cos(t) * dt, C * np.sin(t) * dt

    return curve.interpolate(curve_fn)


def _cup_pieces(ratio: float, phi: float):
    """Arc pieces of the cup meridian with outer radius 1: (lengths (3,), evaluator)."""
    Ro, Ri = 1.0, ratio
    t = 0.5 * (Ro - Ri)
    lengths = np.array([Ro * (phi + 0.5 * np.pi), np.pi * t, Ri * (phi + 0.5 * np.pi)])
    c = (Ro - t) * np.array([np.cos(phi), np.sin(phi)])

    def at(s):
        """Position (2, n) and unit tangent (2, n) at arc length s (n,)."""
        s = np.asarray(s, dtype=float)
        pos = np.empty((2, s.size))
        tan = np.empty((2, s.size))
        k0 = s <= lengths[0]
        k1 = (~k0) & (s <= lengths[0] + lengths[1])
        k2 = ~(k0 | k1)
        al = -0.5 * np.pi + s[k0] / Ro
        pos[:, k0] = Ro * np.array([np.cos(al), np.sin(al)])
        tan[:, k0] = np.array([-np.sin(al), np.cos(al)])
        be = phi + (s[k1] - lengths[0]) / t
        pos[:, k1] = c[:, None] + t * np.array([np.cos(be), np.sin(be)])
        tan[:, k1] = np.array([-np.sin(be), np.cos(be)])
        ga = phi - (s[k2] - lengths[0] - lengths[1]) / Ri
        pos[:, k2] = Ri * np.array([np.cos(ga), np.sin(ga)])
        tan[:, k2] = np.array([np.sin(ga), -np.cos(ga)])
        return pos, tan

    return lengths, at


def _cup_sv(ratio: float, phi: float):
    lengths, at = _cup_pieces(ratio, phi)
    t, w = _GAUSS200
    # integrate piece by piece (the curvature jumps between pieces)
    S = V = 0.0
    edges = np.concatenate([[0.0], np.cumsum(lengths)])
    for a, b in zip(edges[:-1], edges[1:]):
        s = a + 0.5 * (b - a) * (t + 1.0)
        ws = 0.5 * (b - a) * w
        pos, tan = at(s)
        S += np.sum(ws * 2.0 * np.pi * pos[0])
        V += np.sum(ws * np.pi * pos[0] ** 2 * tan[1])
    return S, V


def cup(curve: HermiteCurve, reduced_volume: float, phi: float = np.radians(65.0)) -> np.ndarray:
    """Hermite interpolant of a cup (stomatocyte guess) of area 4 pi and the given v.

    Meridian: an outer circle arc from the south pole up to polar angle ``phi``, a semicircular
    rim, and a concentric inner arc down to the north pole, which lies inside, below the rim.
    The ratio of the inner to the outer radius is solved for v; parametrised by arc length.
    """
    lo, hi = 1e-3, 0.999
    f = lambda q: _reduced_volume(*_cup_sv(q, phi)) - reduced_volume
    if f(lo) * f(hi) > 0.0:
        raise ValueError(f"no cup-shaped initial guess at v = {reduced_volume}")
    ratio = brentq(f, lo, hi)
    S, _ = _cup_sv(ratio, phi)
    scale = np.sqrt(4.0 * np.pi / S)
    lengths, at = _cup_pieces(ratio, phi)
    L = lengths.sum()

    def curve_fn(u):
        pos, tan = at(u * L)
        return scale * pos[0], scale * pos[1], scale * L * tan[0], scale * L * tan[1]

    x = curve.interpolate(curve_fn)
    shift = 0.5 * (x[curve.south[0]] + x[curve.north[0]])
    x[curve.z_value] -= shift
    return x


# --- a posteriori mesh adaptation (narrow necks) -------------------------------------------------

def curvature_jumps(curve: HermiteCurve, x: np.ndarray) -> np.ndarray:
    """|[k1]| at the interior nodes, shape (elements - 1,) (1/R0 units).

    The cubic Hermite meridian is C1, so k1 = b/a^3 jumps at the nodes; the jump falls like h^2
    times a derivative of the curvature and serves as the local error indicator.
    """
    h = np.diff(curve.nodes)
    scale = np.array([np.ones_like(h), h, np.ones_like(h), h])
    k1 = []
    for xi in (0.0, 1.0):
        _, d1, d2 = hermite_reference(np.array([xi]))
        (dr, ddr), (dz, ddz) = [
            (np.sum(c * d1, axis=0) / h, np.sum(c * d2, axis=0) / (h * h))
            for c in (fld[curve.basis.element_dofs] * scale
                      for fld in (x[:curve.nfield], x[curve.nfield:]))]
        k1.append((dr * ddz - ddr * dz) / np.hypot(dr, dz) ** 3)
    return np.abs(k1[1][:-1] - k1[0][1:])


def jump_density(curve: HermiteCurve, x: np.ndarray, lam: float = ADAPT_LAMBDA,
                 power: float = ADAPT_POWER) -> np.ndarray:
    """Mesh density at the nodes, 1 + (lam K)^power, K = |[k1]| / h_s^2, shape (elements + 1,).

    h_s is the mean arc length of the two elements at the node; the pole values copy their
    neighbours. With the indicator ~ h^2 times a curvature derivative, K estimates that
    derivative; power 1/2 is the equidistribution exponent measured best (1/3, 0.4 worse).
    """
    le = fn.element_lengths(curve, x)
    K = curvature_jumps(curve, x) / (0.5 * (le[1:] + le[:-1])) ** 2
    return 1.0 + (lam * np.concatenate([[K[0]], K, [K[-1]]])) ** power


def radius_density(curve: HermiteCurve, x: np.ndarray, ell: float, delta: float) -> np.ndarray:
    """Mesh density sqrt(1 + ell^2 / (r^2 + delta^2)) at the nodes, shape (elements + 1,): the
    a priori grading toward small r of the spline solver (a study here: measured not to pay)."""
    r = x[curve.r_value]
    return np.sqrt(1.0 + ell * ell / (r * r + delta * delta))


def remesh(curve: HermiteCurve, x: np.ndarray, elements: int, density: np.ndarray,
           samples_per_element: int = 200):
    """Mesh graded by a density along arc length, and the shape transferred to it.

    ``density`` (elements of ``curve`` + 1,) is given at the old nodes and taken linear in arc
    length between them; the new nodes equidistribute int m ds and sit at u_k = s_k / L, so that
    the node-spacing functional with plain arc length (l_e = L h_e at its minimum) keeps them
    there. The returned DOF vector is the Hermite interpolant of the old shape at the new nodes
    with speed L (arc-length parametrisation). Returns (HermiteCurve, x (ndof,)).
    """
    le = fn.element_lengths(curve, x)
    s_nodes = np.concatenate([[0.0], np.cumsum(le)])
    L = s_nodes[-1]
    m = np.asarray(density, dtype=float)
    W = np.concatenate([[0.0], np.cumsum(0.5 * (m[1:] + m[:-1]) * le)])
    sk = np.interp(np.linspace(0.0, W[-1], elements + 1), W, s_nodes)
    # old parameter at the arc lengths sk (trapezoidal arc length on a fine grid, rescaled to L)
    uu = np.linspace(0.0, 1.0, curve.elements * samples_per_element + 1)
    _, _, dr, dz = curve.evaluate(x, uu)
    a = np.hypot(dr, dz)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(uu))])
    uk = np.interp(sk, s * (L / s[-1]), uu)
    nodes = sk / L
    nodes[0], nodes[-1] = 0.0, 1.0
    new = HermiteCurve(nodes, intorder=curve.intorder)
    rk, zk, drk, dzk = curve.evaluate(x, uk)
    ak = np.hypot(drk, dzk)
    return new, new.interpolate(lambda _: (rk, zk, L * drk / ak, L * dzk / ak))


def adapted_mesh(curve: HermiteCurve, x: np.ndarray, elements: int, lam: float = ADAPT_LAMBDA,
                 power: float = ADAPT_POWER):
    """:func:`remesh` with the curvature-jump density :func:`jump_density`."""
    return remesh(curve, x, elements, jump_density(curve, x, lam, power))


def refine(curve, x, c0, penalty, constraints, mult, branch, elements, density, passes, tol):
    """``passes`` rounds of remesh-and-solve; ``density(curve, x)`` gives the mesh density.

    Returns (curve, KKTSolution, passes done, Newton iterations); stops at the first pass whose
    Newton solve fails or leaves the branch and keeps the last good shape (``mult`` and the
    input solution stand for pass 0).
    """
    sol = KKTSolution(x, np.asarray(mult), True, 0, np.nan, "input")
    done, its = 0, 0
    for _ in range(int(passes)):
        ca, xa = remesh(curve, sol.x, elements, density(curve, sol.x))
        sa = newton_kkt(ca, xa, c0, penalty, constraints, mult0=sol.multipliers, tol=tol)
        its += sa.iterations
        if not (sa.converged and _is_branch(ca, sa.x, branch)):
            break
        curve, sol, done = ca, sa, done + 1
    return curve, sol, done, its


def neck_radius(curve: HermiteCurve, x: np.ndarray, samples: int = 4001) -> float:
    """Smallest interior local minimum of r(u) (R0 units), inf if r has none (no neck)."""
    r, _ = curve.sample(x, np.linspace(0.0, 1.0, samples))
    i = np.flatnonzero((r[1:-1] < r[:-2]) & (r[1:-1] <= r[2:])) + 1
    return float(r[i].min()) if i.size else np.inf


# --- branch recognition --------------------------------------------------------------------------

def shape_metrics(curve: HermiteCurve, x: np.ndarray, samples: int = 2001) -> dict:
    """Geometric descriptors used to recognise the branch (lengths in R0 = 1 units)."""
    u = np.linspace(0.0, 1.0, samples)
    r, z = curve.sample(x, u)
    zext = float(z.max() - z.min())
    Z = fn.value(curve, x, "zmoment")
    S = fn.value(curve, x, "area")
    mid = 0.5 * (z[0] + z[-1])
    asym = (Z / S - mid) / zext
    monotone = bool(np.all(np.diff(z) >= -1e-12 * zext))
    inner = (u >= 0.05) & (u <= 0.95)
    return {"z_extent": zext, "max_r": float(r.max()), "asymmetry": float(asym),
            "neck": float(r[inner].min()),
            "z_monotone": monotone, "north_below_top": float(z.max() - z[-1]),
            "r_min_interior": float(r[1:-1].min())}


def _is_branch(curve, x, branch) -> bool:
    """The shape is a valid meridian of the requested branch: r > 0 inside and no neck pinched
    to the axis (min r over u in [0.05, 0.95] above NECK_MIN)."""
    m = shape_metrics(curve, x)
    return m["r_min_interior"] > 0.0 and m["neck"] > NECK_MIN and classify(m) == branch


def classify(metrics: dict) -> str:
    """Branch name from the geometry (PHYSICS.md rules)."""
    if abs(metrics["asymmetry"]) < SYMMETRY_TOL:
        return "prolate" if metrics["z_extent"] > 2.0 * metrics["max_r"] else "oblate"
    return "pear" if metrics["z_monotone"] else "stomatocyte"


# --- results -------------------------------------------------------------------------------------

@dataclass
class EquilibriumResult:
    """An equilibrium shape of the FEM solver; ``sample(u)`` evaluates at parameters u in [0, 1]."""

    branch: str
    reduced_volume: float
    c0: float
    energy: float
    area: float
    volume: float
    tension: float
    pressure: float
    elements: int
    degree: int
    seconds: float
    converged: bool
    iterations: int
    kkt_residual: float
    message: str
    branch_detected: str
    parametrisation: str
    penalty: float
    grading: float
    curve: HermiteCurve = field(repr=False)
    x: np.ndarray = field(repr=False)
    metrics: dict = field(default_factory=dict, repr=False)
    adapt_passes: int = 0

    solver = "fem"

    def to_dict(self) -> dict:
        keys = ("branch", "reduced_volume", "c0", "energy", "area", "volume", "tension",
                "pressure", "elements", "degree", "seconds", "converged", "iterations",
                "kkt_residual", "message", "branch_detected", "parametrisation", "penalty",
                "grading", "adapt_passes")
        d = {"solver": self.solver}
        d.update({k: getattr(self, k) for k in keys})
        d["reduced_volume_computed"] = _reduced_volume(self.area, self.volume)
        # plain Python scalars: json.dumps works without a default hook
        return {k: (v.item() if isinstance(v, np.generic) else v) for k, v in d.items()}

    def sample(self, u):
        """(r, z) at parameters u in [0, 1], arrays of u's shape.

        u is the Hermite parameter, not arc length; with the default node-spacing functional
        the nodes are equidistributed in (curvature-weighted) arc length, so u is close to
        normalised arc length only when monitor_scale = 0, and after mesh adaptation
        (adapt_passes > 0, node u_k at arc length u_k L).
        """
        return self.curve.sample(self.x, u)


def _result(branch, v, c0, curve, sol, mults_named, t0, penalty, grading, iterations):
    x = sol.x
    E = fn.energy(curve, x, c0)
    S = fn.area(curve, x)
    V = fn.volume(curve, x)
    metrics = shape_metrics(curve, x)
    detected = classify(metrics)
    ok = sol.converged and (detected == branch or v >= 1.0) and metrics["r_min_interior"] > 0.0 \
        and metrics["neck"] > NECK_MIN
    msg = sol.message
    if sol.converged and not ok:
        msg = (f"converged to a {detected} shape, not the requested {branch}"
               if detected != branch else "the meridian touches or crosses the axis inside")
    return EquilibriumResult(
        branch=branch, reduced_volume=v, c0=c0, energy=E / (8.0 * np.pi), area=S, volume=V,
        tension=mults_named.get("area", np.nan), pressure=mults_named.get("volume", 0.0),
        elements=curve.elements, degree=3, seconds=time.perf_counter() - t0, converged=bool(ok),
        iterations=iterations, kkt_residual=sol.residual, message=msg, branch_detected=detected,
        parametrisation=penalty.kind, penalty=penalty.weight, grading=grading, curve=curve, x=x,
        metrics=metrics)


def _validate(reduced_volume, c0, branch, elements, degree):
    v = float(reduced_volume)
    if not (np.isfinite(v) and 0.0 < v <= 1.0):
        raise ValueError(f"reduced volume must lie in (0, 1], got {reduced_volume}")
    if not np.isfinite(c0):
        raise ValueError(f"c0 must be finite, got {c0}")
    if branch not in BRANCHES:
        raise ValueError(f"unknown branch {branch!r}; choose one of {', '.join(BRANCHES)}")
    if degree is not None and degree != 3:
        raise ValueError(f"the FEM solver uses cubic Hermite elements: degree must be 3, got {degree}")
    if elements is not None and (int(elements) != elements or elements < 4):
        raise ValueError(f"need at least 4 elements, got {elements}")
    if v >= 1.0 and branch in ("stomatocyte", "pear"):
        raise ValueError(f"the {branch} branch does not exist at v = 1 (only the sphere does)")
    if branch == "pear" and c0 == 0.0:
        raise ValueError("the pear branch needs c0 != 0")
    return v


def equilibrium(reduced_volume, c0=0.0, branch="prolate", elements=None, degree=None, *,
                parametrisation=DEFAULT_PARAMETRISATION, penalty=None, monitor_scale=None,
                grading=DEFAULT_GRADING, adapt=None,
                intorder=DEFAULT_INTORDER, tol=1e-10) -> EquilibriumResult:
    """Equilibrium shape of reduced volume v and reduced spontaneous curvature c0 on a branch.

    ``elements`` cubic Hermite elements (default 32, 64 for the stomatocyte and the pear) on a mesh of u in
    [0, 1] (``grading`` > 0 refines toward the poles, < 0 toward the equator; measured not to
    pay); ``degree`` must be None or 3. ``parametrisation`` "spacing" (default: node-spacing
    functional, weight ``penalty``, default 1, arc length weighted by curvature with
    ``monitor_scale``, default 0.3 for the stomatocyte and 0 otherwise) or "seed"
    (A = int (a')^2 dS, default weight 1e-2). The path to the shape (spheroid or cup guess,
    continuation in (v, c0)) runs with the seed functional, which is robust, to a KKT residual of
    PATH_TOL; the final Newton solve (tolerance ``tol`` on |R|_inf) uses the requested
    parametrisation, through a fading seed term if the direct switch fails.
    At v = 1 the sphere is the only admissible shape and the area and volume gradients are
    parallel: only the area is constrained, p = 0 is reported and sigma comes from the area alone
    (c0 (1 - c0/2) in the continuum). ``result.sample(u)`` evaluates at the Hermite parameter u.
    ``adapt`` passes of a posteriori mesh adaptation (:func:`adapted_mesh`, curvature-jump
    monitor) follow; default None: ADAPT_PASSES when the shape has a neck (interior local minimum
    of r) narrower than ADAPT_NECK, else none. Measured on the stomatocyte at v = 0.55: the
    error in e at 64 elements falls from 1.1e-7 (uniform mesh) to 3.2e-9.
    """
    t0 = time.perf_counter()
    v = _validate(reduced_volume, c0, branch, elements, degree)
    n = DEFAULT_ELEMENTS.get(branch, 32) if elements is None else int(elements)
    if parametrisation not in DEFAULT_WEIGHTS:
        raise ValueError(f"unknown parametrisation {parametrisation!r}; use 'spacing' or 'seed'")
    eps = DEFAULT_WEIGHTS[parametrisation] if penalty is None else float(penalty)
    if not (np.isfinite(eps) and eps > 0.0):
        raise ValueError(f"penalty must be positive, got {penalty}")
    if adapt is not None and (int(adapt) != adapt or adapt < 0
                              or (adapt > 0 and parametrisation != "spacing")):
        raise ValueError(f"adapt must be a number of passes >= 0 (with the spacing "
                         f"parametrisation), got {adapt}")
    path = Penalty(seed=PATH_PENALTY_STOMATOCYTE if branch == "stomatocyte" else PATH_PENALTY)
    if monitor_scale is None:
        monitor_scale = MONITOR_SCALE.get(branch, 0.0)
    if parametrisation == "spacing":
        final = Penalty(spacing=eps, scale=monitor_scale)
        # homotopy from the path's parametrisation: the seed term fades out
        schedule = [Penalty(spacing=eps, seed=w, scale=monitor_scale) for w in SEED_FADE] + [final]
    else:
        final = Penalty(seed=eps)
        schedule = [final]
    curve = HermiteCurve(make_nodes(n, grading), intorder=intorder)
    V0 = v * 4.0 * np.pi / 3.0

    ptol = max(tol, PATH_TOL)
    if v >= 1.0:
        cl = [cons.area(S0), cons.translation()]
        names = ("area", "translation")
        sol = newton_kkt(curve, spheroid(curve, 1.0, "prolate"), c0, path, cl, tol=ptol)
        its = sol.iterations
    else:
        cl = [cons.area(S0), cons.volume(V0), cons.translation()]
        names = ("area", "volume", "translation")
        if branch in ("prolate", "oblate"):
            sol, its = _symmetric_branch(curve, v, c0, branch, path, cl, ptol)
        else:
            sol, its = _asymmetric_branch(curve, v, c0, branch, path, cl, ptol)
    if sol.converged:
        # straight to the final parametrisation; if Newton does not make it, fade the seed term
        start = sol
        sol = newton_kkt(curve, start.x, c0, final, cl, mult0=start.multipliers, tol=tol,
                         maxiter=DIRECT_MAXITER)
        its += sol.iterations
        if not (sol.converged and (v >= 1.0 or _is_branch(curve, sol.x, branch))) \
                and final != path:
            sol = start
            for k, pen in enumerate(schedule):
                last = k == len(schedule) - 1
                sol = newton_kkt(curve, sol.x, c0, pen, cl, mult0=sol.multipliers,
                                 tol=tol if last else ptol)
                its += sol.iterations
                if not sol.converged:
                    break
    passes = 0
    if adapt is None:
        adapt = ADAPT_PASSES if sol.converged and v < 1.0 and parametrisation == "spacing" \
            and neck_radius(curve, sol.x) < ADAPT_NECK else 0
    if sol.converged and adapt > 0:
        # the mesh carries the grading: plain arc-length node spacing on the adapted mesh
        final = Penalty(spacing=eps)
        ca, sa, passes, k = refine(curve, sol.x, c0, final, cl, sol.multipliers, branch, n,
                                   jump_density, adapt, tol)
        its += k
        if passes:
            curve, sol = ca, sa
    named = dict(zip(names, sol.multipliers))
    res = _result(branch, v, c0, curve, sol, named, t0, final, grading, its)
    res.adapt_passes = passes
    return res


def continuation(curve, x, mult, start, end, penalty, tol, max_halvings=12):
    """Follow (v, c0) linearly from ``start`` (where x, mult solve the KKT system) to ``end``.

    Adaptive steps: halve after a failed Newton solve, double after an easy one. Returns the
    last KKTSolution (converged at ``end`` or the failure) and the total Newton iterations.
    """
    (v_a, c_a), (v_b, c_b) = start, end
    t, dt, its = 0.0, 1.0, 0
    sol = None
    halvings = 0
    while t < 1.0:
        tn = min(1.0, t + dt)
        vk, ck = v_a + tn * (v_b - v_a), c_a + tn * (c_b - c_a)
        cl = [cons.area(S0), cons.volume(vk * 4.0 * np.pi / 3.0), cons.translation()]
        sk = newton_kkt(curve, x, ck, penalty, cl, mult0=mult, tol=tol, maxiter=25)
        its += sk.iterations
        if sk.converged:
            t, x, mult, sol = tn, sk.x, sk.multipliers, sk
            if sk.iterations <= 5:
                dt *= 2.0
        else:
            dt *= 0.5
            halvings += 1
            if halvings > max_halvings or dt < 1e-3:
                return sk, its
    return sol, its


def _symmetric_branch(curve, v, c0, branch, penalty, base, tol):
    """Newton from the spheroid of volume v; if that fails or lands on another branch,
    continuation in (v, c0) from (0.97, 0)."""
    x0 = spheroid(curve, v, branch)
    sol = newton_kkt(curve, x0, c0, penalty, base, tol=tol, maxiter=30)
    its = sol.iterations
    # Newton on the KKT system is not a descent method: accept its result only if it is the
    # requested branch and lies below the spheroid it started from
    if sol.converged and _is_branch(curve, sol.x, branch) \
            and fn.energy(curve, sol.x, c0) < fn.energy(curve, x0, c0):
        return sol, its
    v_start = max(0.97, v)
    s0 = newton_kkt(curve, spheroid(curve, v_start, branch), 0.0, penalty,
                    [cons.area(S0), cons.volume(v_start * 4.0 * np.pi / 3.0), cons.translation()],
                    tol=tol)
    its += s0.iterations
    if not s0.converged:
        return s0, its
    sol, k = continuation(curve, s0.x, s0.multipliers, (v_start, 0.0), (v, c0), penalty, tol)
    return sol, its + k


def _asymmetric_branch(curve, v, c0, branch, penalty, base, tol):
    """Stomatocyte from a cup-shaped guess; pear from the prolate by a temporary asymmetry push.

    Stomatocyte: Newton from :func:`cup` with the rim angles CUP_ANGLES in turn, accepting the
    first valid stomatocyte (measured: 55 degrees with PATH_PENALTY_STOMATOCYTE converges for
    16..96 elements at v = 0.55). Pear (:func:`_pear_push`): the asymmetry (area-weighted mean
    height minus pole midpoint) is continued from 0 with an extra constraint on the prolate of
    the same (v, c0) and released at each step until Newton without it lands on a pear. Near the
    fold of the pear branch in v the constrained path folds before it reaches the pear (c0 = 3,
    v = 0.84: the offset turns at 0.346 with its multiplier still -0.45); then the push is made
    at v - PEAR_ANCHOR_STEP (and twice that) and the pear continued in v back to the target.
    """
    if branch == "stomatocyte":
        its, sol = 0, None
        for phi in CUP_ANGLES:
            try:
                x0 = cup(curve, v, np.radians(phi))
            except ValueError:
                continue
            sol = newton_kkt(curve, x0, c0, penalty, base, tol=tol)
            its += sol.iterations
            if sol.converged and _is_branch(curve, sol.x, branch):
                return sol, its
        if sol is None:
            raise ValueError(f"the stomatocyte branch is not available at v = {v} (no cup guess)")
        return sol, its
    sol, its = _pear_push(curve, v, c0, penalty, base, tol)
    if sol.converged and _is_branch(curve, sol.x, branch):
        return sol, its
    # near the fold of the pear branch the push misses it: push at smaller v, continue back in v
    for k in range(1, PEAR_ANCHOR_TRIES + 1):
        va = v - k * PEAR_ANCHOR_STEP
        if va <= 0.0:
            break
        ba = [cons.area(S0), cons.volume(va * 4.0 * np.pi / 3.0), cons.translation()]
        sa, ka = _pear_push(curve, va, c0, penalty, ba, tol)
        its += ka
        if not (sa.converged and _is_branch(curve, sa.x, branch)):
            continue
        sc, kc = continuation(curve, sa.x, sa.multipliers, (va, c0), (v, c0), penalty, tol)
        its += kc
        if sc is not None and sc.converged and _is_branch(curve, sc.x, branch):
            return sc, its
    return sol, its


def _pear_push(curve, v, c0, penalty, base, tol):
    """Prolate of (v, c0), then the asymmetry constraint at offsets 0.01, 0.02, .. 0.3, released
    after each step; returns the first release that lands on a pear (or the last attempt)."""
    sol, its = _symmetric_branch(curve, v, c0, "prolate", penalty, base, tol)
    if not sol.converged:
        return sol, its
    x, mult = sol.x, sol.multipliers
    best = sol
    direction = 1.0  # fixed by the first offset that converges
    for off in np.linspace(0.01, 0.3, 30):
        for sign in (1.0, -1.0) if off == 0.01 else (direction,):
            cl = base + [cons.asymmetry(sign * off, S0)]
            sk = newton_kkt(curve, x, c0, penalty, cl, mult0=np.append(mult, 0.0), tol=tol)
            its += sk.iterations
            if sk.converged:
                direction = sign
                break
        if not sk.converged:
            break
        x, mult = sk.x, sk.multipliers[:3]
        sr = newton_kkt(curve, x, c0, penalty, base, mult0=mult, tol=tol)
        its += sr.iterations
        if sr.converged and _is_branch(curve, sr.x, "pear"):
            return sr, its
        best = sr
    return best, its
