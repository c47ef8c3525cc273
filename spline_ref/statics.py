"""Equilibrium shapes: stationary points of E + k3 A at fixed area and volume.

Two methods, both on the control points with the pole conditions eliminated
(``P = T x``, :func:`spline_ref.constraints.pole_map`):

* ``newton`` (default): Newton on the KKT system of ``L = E + k3 A + sigma (S - S0) - p (V - V0)``
  with the exact Hessian, a backtracking line search on the KKT residual, and continuation in v
  when a direct solve from a spheroid does not converge;
* ``augmented-lagrangian``: the seed's method (2.4.1): minimise
  ``E + k3 A + |c|^2 / (2 beta) - lambda . c`` over x by a trust-region Newton method, then update
  ``lambda <- lambda - c / beta``; polished by a few KKT Newton steps only if ``polish`` is set.

Reduced units: kappa = 1, S0 = 4 pi (R0 = 1), V0 = v 4 pi / 3, C0 = c0. The reported tension and
pressure are the multipliers sigma and p above (reduced by kappa / R0^2 and kappa / R0^3).

The parametrisation penalty ``k3 A`` (seed: A = ∫ (a')^2 dS) removes the reparametrisation null
space. On a shape the spline space resolves, its bias of the energy is second order in k3 and
below 1e-12 at the default weight (``tests/spline_ref/test_statics.py``). On an under-resolved one
it is first order and large: the stomatocyte at v = 0.55 on 24 quintic spans has e 1.19e-3 above
the reference solver's at c0 = 0.2 (its neck, 0.21, is wide enough to escape the neck grading)
and 1.02e-4 above at c0 = 0 (graded), because the penalty fixes a parametrisation in which the
24 spans cannot resolve the neck. ``polish=True`` (Newton method only) therefore ends with a
continuation of the weight down to :data:`PENALTY_FLOOR` (factors of :data:`PENALTY_STEP`, each
Newton started from the last solution; it stops at the first level that does not converge and
keeps the last one that did). ``polish="auto"`` keeps the polished shape only where it lowers e
by more than :data:`POLISH_GAIN` (1e-5) relative, and otherwise the penalised one, whose
parametrisation is smoother: on the prolate v = 0.8 the polish lowers e by 9.7e-8 (12 spans) and
1.6e-11 (24) but changes the local fields (at 24 spans the tension field's error falls while
the traction balance's away from the poles rises to 1.9e-2; the 12-to-24 convergence that
tests/vesicle_common/test_spline_fields.py checks is lost). The relaxations start from
``polish="auto"`` shapes (:func:`spline_ref.relaxation.initial_curve`). Polishing is not the default: it lowers the error at
every resolution but spoils the a-priori order the convergence studies check (prolate v = 0.8,
degree 3, 16/24/32 spans: e errors 1.82e-5, 3.21e-6, 9.75e-7, order 4.3, polished 5.13e-6,
1.40e-6, 6.20e-7, order ~3). Measured (errors of e against the reference solver,
verification.reference, at v = 0.55): c0 = 0.2, 24 spans 1.19e-3 -> 3.45e-7, 48 spans 1.44e-8 ->
7.2e-9; c0 = 0, 24 spans 1.02e-4 -> 1.36e-6. Below 1e-6 Newton no longer converges on 24 spans
(the reparametrisation directions become singular). The result's ``penalty`` is the weight
reached, and the reduced-Hessian eigenvalues are those at that weight: the parametrisation ones
are ~k3 > 0 (prolate v = 0.8, 24 spans: the smallest falls from 0.88 to 1.2e-4), so
``min_reduced_eigenvalue`` still tells a stable shape (> 0) from an unstable one (< 0) but is no
longer the shape's own smallest eigenvalue. Shapes the spline space resolves move by little
(prolate v = 0.8 and oblate v = 0.7 on 24 spans: e changes by -2e-11 and -1e-10).

Branches: prolate and oblate from spheroids; the stomatocyte from the oblate by continuation of an
extra constraint on the up-down asymmetry ``alpha = (z_S + z_N)/2 - z_centroid`` until the released
problem converges to an asymmetric shape; the pear likewise from the prolate at c0 != 0.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from . import functionals as F
from .basis import SplineBasis
from .constraints import pole_map
from .geometry import Geometry, sample as sample_curve
from .shapes import classify, describe, spheroid_for_volume

BRANCHES = ("prolate", "oblate", "stomatocyte", "pear")
DEFAULT_ELEMENTS = 48
DEFAULT_DEGREE = 5
MIN_ELEMENTS = 4
#: weight of the parametrisation penalty, in units of kappa / R0^2 (see module docstring)
DEFAULT_PENALTY = 1e-2
#: the Newton method continues the weight down to this (module docstring)
PENALTY_FLOOR = 1e-6
PENALTY_STEP = 10.0
#: polish = "auto" keeps the polished shape only if it lowers e by more than this (relative): the
#: penalised shape is then within it of the spline space's equilibrium in e. Measured gains: the
#: stomatocyte v = 0.55 at 24 spans 1.2e-3 (c0 = 0.2) and 1.0e-4 (c0 = 0), the pear (0.8, 3) at
#: 16 spans 3.7e-4 (polished); the same pear at 24 spans 3.6e-6 and the prolate v = 0.8 at 12
#: spans 9.7e-8 (kept penalised). At 1e-6 the 24-span pear was polished and pear-l2-free's
#: energy identity over its body intervals rose from 7.6e-7 to 1.28e-6, above the 1e-6 the
#: relaxations are held to (tests/spline_ref/test_relaxation.py); not investigated further
POLISH_GAIN = 1e-5
S0 = 4.0 * np.pi
#: c0 = 0 branch ends from the reference solver's phase diagram (issue 3): the stomatocyte fold
#: and the reduced volume where the oblate's poles touch
STOMATOCYTE_FOLD = 0.660850327
OBLATE_CONTACT = 0.502670058


class Constraint:
    """``c(P) = sum_k coef_k F_k(P) + lin . P - target`` with value, gradient and Hessian."""

    def __init__(self, name, terms, target=0.0, linear=None):
        self.name = name
        self.terms = tuple(terms)  # (coef, Functional)
        self.target = float(target)
        self.linear = linear

    def parts(self, geom: Geometry):
        """(value, gradient (2n,)); the Hessian enters through :func:`lagrangian_hessian`."""
        val, grad = -self.target, 0.0
        for coef, fun in self.terms:
            f, df = fun.pointwise(geom)
            val = val + coef * (f * geom.basis.w).sum()
            grad = grad + coef * F.assemble_vector(geom, df)
        if self.linear is not None:
            val += self.linear @ geom.P.ravel()
            grad = grad + self.linear
        return val, grad


def lagrangian_hessian(geom, energy, A, penalty, constraints, weights) -> np.ndarray:
    """(2n, 2n) Hessian of energy + penalty A + sum_i weights_i c_i (the linear parts of the
    constraints drop out): one complex step of the summed densities, assembled once."""
    terms = [(1.0, energy), (penalty, A)]
    terms += [(w * coef, fun) for w, c in zip(weights, constraints) for coef, fun in c.terms]
    return F.assemble_matrix(geom, F.combined_second_jet_derivative(geom, terms))


def area_constraint(target=S0):
    return Constraint("area", [(1.0, F.area())], target)


def volume_constraint(target):
    return Constraint("volume", [(1.0, F.volume())], target)


def asymmetry_constraint(n, target):
    """alpha = (z_0 + z_{n-1})/2 - (∫ z dS)/S0 = target (S = S0 holds at the solution)."""
    lin = np.zeros(2 * n)
    lin[n] = lin[2 * n - 1] = 0.5
    return Constraint("asymmetry", [(-1.0 / S0, F.zmoment())], target, linear=lin)


@dataclass
class KKTInfo:
    converged: bool
    iterations: int
    residual: float
    message: str
    multipliers: np.ndarray


def kkt_newton(basis, T, x, constraints, energy, penalty, lam=None, tol=1e-10, maxiter=60,
               A=None):
    """Newton on the KKT system of energy + penalty * A with the given constraints.
    Returns (x, KKTInfo). ``tol`` bounds the residual's max norm."""
    A = F.parametrisation() if A is None else A
    nc = len(constraints)

    def evaluate(x, lam, need_jac=True):
        geom = Geometry(basis, T @ x)
        if not _valid(geom):
            return None
        _, dE = energy.pointwise(geom)
        _, dA = A.pointwise(geom)
        g = F.assemble_vector(geom, dE + penalty * dA)
        cv = np.empty(nc)
        G = np.empty((g.size, nc))
        for i, c in enumerate(constraints):
            cv[i], G[:, i] = c.parts(geom)
        res = np.concatenate([T.T @ (g + G @ lam), cv])
        if not np.all(np.isfinite(res)):
            return None
        jac = None
        if need_jac:
            H = lagrangian_hessian(geom, energy, A, penalty, constraints, lam)
            TG = T.T @ G
            jac = np.block([[T.T @ H @ T, TG], [TG.T, np.zeros((nc, nc))]])
        return res, jac, g, G

    if lam is None:
        ev = evaluate(x, np.zeros(nc), need_jac=False)
        if ev is None:
            return x, KKTInfo(False, 0, np.inf, "initial curve is not admissible", np.zeros(nc))
        _, _, g, G = ev
        lam = np.linalg.lstsq(T.T @ G, -(T.T @ g), rcond=None)[0]
    lam = np.asarray(lam, dtype=float)
    ev = evaluate(x, lam)
    if ev is None:
        return x, KKTInfo(False, 0, np.inf, "initial curve is not admissible", lam)
    res, jac, _, _ = ev
    merit = np.linalg.norm(res)
    merits = [merit]
    it = 0
    for it in range(1, maxiter + 1):
        try:
            step = np.linalg.solve(jac, -res)
        except np.linalg.LinAlgError:
            return x, KKTInfo(False, it, float(np.abs(res).max()), "singular KKT matrix", lam)
        t, accepted = 1.0, False
        while t > 1e-8:
            xn, ln = x + t * step[: x.size], lam + t * step[x.size :]
            evn = evaluate(xn, ln)
            if evn is not None:
                mn = np.linalg.norm(evn[0])
                if mn < (1.0 - 1e-4 * t) * merit or (mn <= merit and merit < 1e2 * tol):
                    accepted = True
                    break
            t *= 0.5
        if not accepted:
            # no decrease possible: converged if the residual sits at its round-off floor
            r = float(np.abs(res).max())
            ok = r < 1e2 * tol
            return x, KKTInfo(ok, it, r, "converged (round-off floor)" if ok else
                              "line search failed", lam)
        x, lam, (res, jac, _, _), merit = xn, ln, evn, mn
        merits.append(merit)
        if np.abs(res).max() < tol:
            return x, KKTInfo(True, it, float(np.abs(res).max()), "converged", lam)
        if (t == 1.0 and np.abs(step[: x.size]).max() < 1e-12 * max(1.0, np.abs(x).max())
                and np.abs(res).max() < 1e3 * tol):
            # a full Newton step of round-off size: the residual is at its floor (fine meshes)
            return x, KKTInfo(True, it, float(np.abs(res).max()), "converged (step)", lam)
        # accepted steps that no longer reduce the residual, within 1e2 tol: its round-off floor
        # (the same rule as a failed line search above), taken as soon as it holds. Measured:
        # the stomatocyte at 128 spans, degree 3, wandered at 1.9e-10 for the rest of the
        # iterations and was returned ungraded as failed; at degree 5 four of its continuation
        # steps ran all 60 iterations at the floor (57 s of the 69 s solve)
        r = float(np.abs(res).max())
        if r < 1e2 * tol and len(merits) > STAGNATION and \
                min(merits[-STAGNATION:]) > 0.5 * merits[-STAGNATION - 1]:
            return x, KKTInfo(True, it, r, "converged (round-off floor)", lam)
    r = float(np.abs(res).max())
    if r < tol:
        return x, KKTInfo(True, it, r, "converged", lam)
    return x, KKTInfo(False, it, r, "iteration limit", lam)


#: Newton iterations without halving the residual that mark its round-off floor (kkt_newton)
STAGNATION = 5


def _valid(geom: Geometry) -> bool:
    r, a = geom.r, geom.a
    return bool(np.all(np.isfinite(r)) and np.all(r > 0) and np.all(a > 0))


# --------------------------------------------------------------------------------- result
@dataclass
class EquilibriumResult:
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
    method: str = "newton"
    message: str = ""
    detected_branch: str = ""
    #: smallest eigenvalue of the reduced Hessian (> 0: stable against axisymmetric modes)
    min_reduced_eigenvalue: float = float("nan")
    P: np.ndarray = field(default=None, repr=False)
    basis: SplineBasis = field(default=None, repr=False)
    solver: str = "spline"
    #: the parametrisation penalty's weight at the returned shape (module docstring)
    penalty: float = float("nan")

    def sample(self, u):
        """(r, z) of the meridian at parameters u in [0, 1] (u = 0 south pole)."""
        return sample_curve(self.basis, self.P, u)

    def to_dict(self) -> dict:
        keys = ("solver", "branch", "reduced_volume", "c0", "energy", "area", "volume",
                "tension", "pressure", "elements", "degree", "seconds", "converged",
                "iterations", "kkt_residual", "method", "message", "detected_branch",
                "min_reduced_eigenvalue", "penalty")
        d = {k: getattr(self, k) for k in keys}
        for k, v in d.items():
            if isinstance(v, (np.floating, np.integer, np.bool_)):
                d[k] = v.item()
        return d


# ------------------------------------------------------------------------------ branches
def _check_inputs(reduced_volume, c0, branch, elements, degree):
    if not (np.isfinite(reduced_volume) and 0.0 < reduced_volume <= 1.0):
        raise ValueError(f"reduced volume must lie in (0, 1], got {reduced_volume}")
    if not np.isfinite(c0):
        raise ValueError(f"c0 must be finite, got {c0}")
    if branch not in BRANCHES:
        raise ValueError(f"unknown branch {branch!r}; choose one of {', '.join(BRANCHES)}")
    if int(degree) != degree or degree < 3:
        raise ValueError(f"degree must be an integer >= 3 (curvature needs C2 splines), got {degree}")
    if int(elements) != elements or elements < MIN_ELEMENTS:
        raise ValueError(f"elements must be an integer >= {MIN_ELEMENTS}, got {elements}")
    if branch in ("stomatocyte", "pear") and reduced_volume >= 1.0:
        raise ValueError(f"the {branch} branch does not exist at v = 1 (only the sphere does)")
    if branch == "pear" and c0 == 0.0:
        raise ValueError("the pear branch needs c0 != 0 (at c0 = 0 there are no stationary pears)")
    # branch ends at c0 = 0 located by the reference solver (verification/phase_diagram.py)
    if c0 == 0.0 and branch == "stomatocyte" and reduced_volume > STOMATOCYTE_FOLD:
        raise ValueError(f"the stomatocyte branch at c0 = 0 exists only for v <= "
                         f"{STOMATOCYTE_FOLD} (its fold), got v = {reduced_volume}")
    if c0 == 0.0 and branch == "oblate" and reduced_volume < OBLATE_CONTACT:
        raise ValueError(f"the oblate branch at c0 = 0 ends at v = {OBLATE_CONTACT} where its poles "
                         f"touch, got v = {reduced_volume}")


class Solver:
    """Continuation and Newton for one discretisation (basis) and spontaneous curvature."""

    def __init__(self, basis: SplineBasis, c0: float, penalty: float = DEFAULT_PENALTY,
                 tol: float = 1e-10):
        self.basis = basis
        self.c0 = float(c0)
        self.penalty = penalty
        self.tol = tol
        self.T = pole_map(basis.n)
        self.E = F.energy(C0=c0)
        self.A = F.parametrisation()
        self.iterations = 0

    def x_of(self, P):
        return np.linalg.lstsq(self.T, np.asarray(P).ravel(), rcond=None)[0]

    def newton(self, x, v, lam=None, extra=(), tol=None):
        cons = [area_constraint()]
        if v < 1.0:
            cons.append(volume_constraint(v * S0 / 3.0))
        cons.extend(extra)
        x, info = kkt_newton(self.basis, self.T, x, cons, self.E, self.penalty, lam=lam,
                             tol=self.tol if tol is None else tol, A=self.A)
        self.iterations += info.iterations
        return x, info

    def continuation(self, x, v_from, v_to, lam=None, dv=0.05, extra=()):
        """Follow the branch from a solution (x, lam) at v_from to v_to with a secant predictor;
        the step shrinks on failure and grows on success. Returns (x, info)."""
        v, info = v_from, None
        prev = None  # (x, lam, v) of the previous point on the branch, for the predictor
        step = np.sign(v_to - v_from) * dv
        while True:
            v_next = v_to if abs(v_to - v) <= abs(step) else v + step
            if prev is not None and prev[2] != v:
                s = (v_next - v) / (v - prev[2])
                xg, lg = x + s * (x - prev[0]), lam + s * (lam - prev[1])
            else:
                xg, lg = x, lam
            xn, info_n = self.newton(xg, v_next, lam=lg, extra=extra)
            if not info_n.converged and prev is not None:  # retry without the predictor
                xn, info_n = self.newton(x, v_next, lam=lam, extra=extra)
            if info_n.converged:
                prev = (x, lam, v)
                x, v, info, lam = xn, v_next, info_n, info_n.multipliers
                if v == v_to:
                    return x, info
                step = np.sign(step) * min(abs(step) * 1.5, dv)
            else:
                step *= 0.5
                if abs(step) < 1e-4:
                    return xn, info_n

    def spheroid(self, v, shape):
        P = spheroid_for_volume(self.basis, self.T, v, shape)
        return self.x_of(P)

    #: below these v a spheroid is too far from the equilibrium for a direct Newton solve
    DIRECT_LIMIT = {"prolate": 0.75, "oblate": 0.9}

    def symmetric(self, branch, v):
        """Prolate or oblate: Newton from the spheroid of volume v, or continuation in v from
        the spheroid at the lowest v where that is reliable."""
        v_start = max(v, self.DIRECT_LIMIT[branch])
        x, info = self.newton(self.spheroid(v_start, branch), v_start)
        if not info.converged or v_start == v:
            return x, info
        return self.continuation(x, v_start, v, lam=info.multipliers)

    def reduced_hessian_eigenvalues(self, x, lam, v):
        """Eigenvalues of the Hessian of the Lagrangian on the tangent space of the constraints
        (the axisymmetric stability of the stationary shape; the smallest few belong to the
        parametrisation and are ~penalty > 0)."""
        cons = [area_constraint()] + ([volume_constraint(v * S0 / 3.0)] if v < 1.0 else [])
        geom = Geometry(self.basis, self.T @ x)
        G = [c.parts(geom)[1] for c in cons]
        H = self.T.T @ lagrangian_hessian(geom, self.E, self.A, self.penalty, cons, lam) @ self.T
        TG = self.T.T @ np.array(G).T
        q, _ = np.linalg.qr(TG, mode="complete")
        Z = q[:, TG.shape[1]:]
        return np.linalg.eigvalsh(Z.T @ H @ Z)

    def asymmetric(self, branch, v, start_branch, v_start, direction, release="descent"):
        """Stomatocyte or pear: from the symmetric shape, continue an extra constraint on the
        up-down asymmetry alpha away from 0. Its multiplier changes sign where the constrained
        path crosses a stationary point of the free problem; the first such point beyond the
        symmetric shape is the saddle that separates the branches. Past it the constraint is
        released and either the energy minimised (``release="descent"``: augmented Lagrangian,
        which descends and so does not return to the saddle; then Newton polishes the minimum) or
        Newton applied directly (``release="newton"``: converges to the stationary shape the
        path crosses, stable or not, as for the pear branch that bifurcates from an unstable
        prolate)."""
        from .augmented_lagrangian import minimise

        x, info = self.symmetric(start_branch, v_start)
        if not info.converged:
            return x, info
        n = self.basis.n
        lam = np.append(info.multipliers, 0.0)
        dalpha = 0.02 * direction
        alpha = 0.0
        prev_mult = None
        last = None  # (x, lam, alpha) of the previous point, for a secant predictor
        for _ in range(400):
            alpha += dalpha
            cons = [asymmetry_constraint(n, alpha)]
            xn, info_n = None, None
            if last is not None:
                sc = (alpha - last[2]) / (alpha - dalpha - last[2])
                xn, info_n = self.newton(x + (sc - 1) * (x - last[0]), v_start,
                                         lam=lam + (sc - 1) * (lam - last[1]), extra=cons)
            if info_n is None or not info_n.converged:
                xn, info_n = self.newton(x, v_start, lam=lam, extra=cons)
            if not info_n.converged:
                alpha -= dalpha
                dalpha *= 0.5
                if abs(dalpha) < 1e-4:
                    return xn, info_n
                continue
            x_prev, lam_prev = x, lam
            last = (x, lam, alpha - dalpha)
            x, lam = xn, info_n.multipliers
            mult = lam[-1]
            if prev_mult is not None and np.sign(mult) != np.sign(prev_mult):
                if release == "newton":
                    # the free stationary point lies where the multiplier vanishes: interpolate
                    s = prev_mult / (prev_mult - mult)
                    x = x_prev + s * (x - x_prev)
                    lam = lam_prev + s * (lam - lam_prev)
                if release == "descent":  # past the saddle: descend freely, then polish
                    cons = [area_constraint(), volume_constraint(v_start * S0 / 3.0)]
                    xm, info_m = minimise(self, x, cons, lam=lam[:-1])
                    xr, info_r = self.newton(xm, v_start, lam=info_m.multipliers)
                else:
                    xr, info_r = self.newton(x, v_start, lam=lam[:-1])
                if info_r.converged and classify(self.basis, self.T @ xr, self.c0) == branch:
                    xr, info_r = _graded(self, xr, info_r, v_start)
                    if v_start == v:
                        return xr, info_r
                    return self.continuation(xr, v_start, v, lam=info_r.multipliers, dv=0.02)
                found = classify(self.basis, self.T @ xr, self.c0)
                why = (f"reached {found}, not {branch}" if found != branch else
                       f"did not converge at the {branch} (Newton residual {info_r.residual:.2e})")
                return xr, KKTInfo(False, info_r.iterations, info_r.residual,
                                   f"descent past the saddle {why}", info_r.multipliers)
            prev_mult = mult
            dalpha = np.sign(dalpha) * min(abs(dalpha) * 1.25, 0.02)
        return x, KKTInfo(False, 0, np.inf, "asymmetric continuation did not find the branch", lam)


#: continuation of the radial grading (ell, delta) of the parametrisation, for shapes with a neck:
#: measured on the stomatocyte at v = 0.55 (64 elements, degree 5) the e error falls from 2.5e-4
#: (uniform speed) to 2e-9 at the last step
NECK_GRADING = ((0.2, 0.1), (0.3, 0.05), (0.5, 0.05))


#: necks narrower than this (R0 units) get the graded parametrisation
NARROW_NECK = 0.2


def has_narrow_neck(basis: SplineBasis, P) -> bool:
    """Whether the curve has a neck (interior minimum of r) of radius at most NARROW_NECK: the
    shapes that get a graded parametrisation here and in the relaxations."""
    neck = describe(basis, P)["neck_radius"]
    return neck is not None and neck <= NARROW_NECK


def _graded(solver: Solver, x, info, v):
    """Re-solve with the parametrisation graded toward small radius, step by step, if the shape
    has a narrow neck (a wide one, as on the pears, is resolved already, and there the graded
    Newton can jump to another stationary shape)."""
    if not has_narrow_neck(solver.basis, solver.T @ x):
        return x, info
    for ell, delta in NECK_GRADING:
        solver.A = F.parametrisation(ell, delta)
        xn, info_n = solver.newton(x, v, lam=info.multipliers)
        if not info_n.converged:
            break
        x, info = xn, info_n
    return x, info


def _solve_branch(solver: Solver, branch, v):
    if v >= 1.0:
        x0 = solver.spheroid(1.0, "prolate")
        return solver.newton(x0, 1.0)
    if branch in ("prolate", "oblate"):
        return solver.symmetric(branch, v)
    if branch == "stomatocyte":
        v_start = min(max(v, 0.55), 0.6)  # where the oblate exists and the path is known to work
        # the up-down asymmetric mode of the discocyte: poles move down relative to the rim
        x, info = solver.asymmetric("stomatocyte", v, "oblate", v_start, direction=-1.0)
    else:
        # pear: the prolate made up-down asymmetric (the sign picks one of two mirror images)
        x, info = solver.asymmetric("pear", v, "prolate", v, direction=1.0, release="newton")
    return x, info


def equilibrium(reduced_volume, c0=0.0, branch="prolate", elements=None, degree=None,
                method="newton", penalty=DEFAULT_PENALTY, tol=1e-10, nquad=None, polish=False):
    # the dense systems are small (~100-300 unknowns): multithreaded BLAS only adds overhead
    with threadpool_limits(limits=1, user_api="blas"):
        return _equilibrium(reduced_volume, c0, branch, elements, degree, method, penalty, tol,
                            nquad, polish)


def _relax_penalty(solver: Solver, branch, x, info, v):
    """Continue the penalty weight down to PENALTY_FLOOR from a converged (x, info); returns
    the last converged (x, info), with ``solver.penalty`` left at its weight (module
    docstring)."""
    k = solver.penalty
    while k / PENALTY_STEP >= PENALTY_FLOOR * (1.0 - 1e-9):
        solver.penalty = k / PENALTY_STEP
        xn, info_n = solver.newton(x, v, lam=info.multipliers)
        geom = Geometry(solver.basis, solver.T @ xn)
        if not (info_n.converged and _valid(geom)
                and classify(solver.basis, solver.T @ xn, solver.c0) == branch):
            break
        x, info, k = xn, info_n, solver.penalty
    solver.penalty = k
    return x, info


def _equilibrium(reduced_volume, c0, branch, elements, degree, method, penalty, tol, nquad,
                 polish=False):
    """Equilibrium shape on ``branch`` at reduced volume v and reduced spontaneous curvature c0.

    Returns an :class:`EquilibriumResult` (energy e = E / 8 pi kappa, multipliers, counters,
    ``sample(u)``). Raises ValueError for impossible input. ``converged`` is False when Newton
    did not converge or the shape found is not on the requested branch.
    At v = 1 the sphere is returned; its tension is the area multiplier alone and p = 0
    (the two constraint gradients are parallel there, so only one multiplier is determined).
    """
    elements = DEFAULT_ELEMENTS if elements is None else elements
    degree = DEFAULT_DEGREE if degree is None else degree
    _check_inputs(reduced_volume, c0, branch, elements, degree)
    if method not in ("newton", "augmented-lagrangian"):
        raise ValueError(f"unknown method {method!r}; choose newton or augmented-lagrangian")
    t0 = time.perf_counter()
    basis = SplineBasis(int(elements), int(degree), nquad=nquad)
    solver = Solver(basis, c0, penalty=penalty, tol=tol)
    v = float(reduced_volume)
    if method == "newton":
        x, info = _solve_branch(solver, branch, v)
        if polish and info.converged and v < 1.0:
            k0 = solver.penalty
            xp, info_p = _relax_penalty(solver, branch, x, info, v)
            if polish == "auto":  # keep the polish only where it pays (POLISH_GAIN)
                e_pen, e_pol = (solver.E.value(Geometry(basis, solver.T @ y)) for y in (x, xp))
                if e_pol >= e_pen - POLISH_GAIN * abs(e_pen):
                    xp, info_p, solver.penalty = x, info, k0
            x, info = xp, info_p
    else:
        from .augmented_lagrangian import solve as al_solve

        x, info = al_solve(solver, branch, v)
    P = solver.T @ x
    return _result(solver, branch, v, P, info, time.perf_counter() - t0, method)


def _result(solver, branch, v, P, info, seconds, method):
    basis = solver.basis
    geom = Geometry(basis, P)
    E = solver.E.value(geom) if _valid(geom) else np.nan
    lam = info.multipliers
    tension = float(lam[0]) if lam.size else np.nan
    pressure = float(-lam[1]) if (v < 1.0 and lam.size > 1) else 0.0
    detected = classify(basis, P, solver.c0) if _valid(geom) else "invalid"
    wanted = "sphere" if v >= 1.0 else branch
    converged = bool(info.converged and detected == wanted)
    msg = info.message
    ev_min = float("nan")
    if info.converged and lam.size:
        ev_min = float(solver.reduced_hessian_eigenvalues(solver.x_of(P), lam, v)[0])
    if info.converged and detected != wanted:
        msg = f"converged to a {detected} shape, not the requested {wanted}"
    return EquilibriumResult(
        branch=branch, reduced_volume=v, c0=solver.c0, energy=float(E / (8 * np.pi)),
        area=float(geom.area), volume=float(geom.volume), tension=tension, pressure=pressure,
        elements=basis.elements, degree=basis.degree, seconds=seconds, converged=converged,
        iterations=solver.iterations, kkt_residual=float(info.residual), method=method,
        message=msg, detected_branch=detected, min_reduced_eigenvalue=ev_min, P=P, basis=basis,
        penalty=float(solver.penalty),
    )
