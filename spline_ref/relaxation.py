"""The spline solver's model of the relaxation flow, run by :mod:`vesicle_common.driver`.

``run(scene, out=None, quiet=False) -> summary dict`` (the CLI's ``vesicle relax --solver
spline``): :class:`SplineModel` of the scene, integrated, analysed and written by
:func:`vesicle_common.driver.run` (units, stopping rules, outputs and the relaxation time are
documented there).

The flow (:func:`spline_ref.dynamics.flow_velocity`): D(P) Pdot + L(P) lambda = -dE/dP,
L(P)^T Pdot = 0 with the scene's dissipations, the volume constraint if declared, and the
quenched spontaneous curvature ``[physics] c0``. The state is the control points P (2n,)
([r_0..r_{n-1}, z_0..z_{n-1}], reduced by R0). With the reduced time t / tau the reduced
viscosities are mu' = mu R0^2 / (kappa tau), mu_hat' = mu_hat R0^4 / (kappa tau) and
mu_b' = mu_b R0^3 / (kappa tau).

Constraints. After every accepted step the area (and the volume if constrained) is restored by a
projection: Newton on c(P) = (S - 4 pi, V - V0) along the constraint gradients restricted to
pole-regular velocities (P += G alpha, G = T T^+ grad c, T = pole map), to round-off. The drift
before the projection is recorded per step. Under membrane viscosity the local inextensibility is
enforced on the velocity only (its distribution is not projected).

Mesh motion: ``[discretization] mesh = "material"`` (default) integrates the physical control
point velocity; ``"normal"`` and ``"adaptive"`` are arbitrary Lagrangian-Eulerian options
(:func:`mesh_velocity`). The membrane fluid is incompressible and uniform, so the shape alone is
the state and the mesh may slide. ``"normal"``: the control points move with the normal part of
the physical velocity only. ``"adaptive"``: they follow the material and slide back toward the
initial mesh's distribution of graded arc length (:func:`redistribution_velocity`, the statics'
neck grading for a necked shape) in about one viscous time. In both the slip is constrained to
leave the rates of E, S (and V) those of the physical motion, so the energy identity
dE/dt = -2 W holds for the mesh motion to the integrator's accuracy. Measured on the
constant-volume stomatocyte (v = 0.55, c0 0.2 -> 0, membrane viscosity, 24 elements): the
material mesh and the normal one lock at e 7e-5 above the reference equilibrium (the inextensible
flow's discrete stationary states include ill-distributed meshes); the adaptive one does not.

Slaved parametrisation (``SplineModel(slip=True)``, ``run(..., slip=True)``; material mesh): the
tension on every span (no weakly divergence-free stretching modes, which the coarsened tension
of :data:`spline_ref.dynamics.PRESSURE_COARSENING` leaves) plus a fast slip of the control
points along the curve toward where E + w A (the statics' parametrisation functional) is
stationary under reparametrisation (:class:`SlavedSlip`; the FEM's
:class:`membrane_fem.relaxation.SlavedSlip`). The tension on every span alone locks the node
distribution (stomatocyte-membrane at 48 spans, adaptive mesh: stalled 5.4e-5 above the
equilibrium); the slip unlocks it. The energy identity is E + Q + Q_slip = E(0), Q_slip the
integrated 2 W_slip (:mod:`vesicle_common.driver`). Measured on stomatocyte-membrane
(2026-12-24), against the adaptive mesh with the coarsened tension, which ends in a tail
e-folding in about 0.4 s: at 48 spans 188 steps in 19 s, e 4.2e-8 above the reference
equilibrium at the end (e_inf 4.0e-8; adaptive: 3.2e-7), fitted tau_E 0.02554 s (adaptive:
0.36 s); at 64 spans 309 steps in 54 s, 2.8e-9 above (e_inf 1.9e-9, its statics' 1.9e-9),
tau_E 0.02455 s (adaptive: 0.16 s); stomatocyte-stokes at 48 spans finishes in 67 s (adaptive:
a crawl at 2e-6 s steps), tau_E 0.05636 s (the FEM at 48: 0.05589 s).
"""
from __future__ import annotations

import numpy as np
from scipy import sparse
from threadpoolctl import threadpool_limits

from vesicle_common import driver
from vesicle_common.scenes import Scene, load
from vesicle_common.slip import SLAVED_L2_TANGENTIAL, convex_weight, null_combinations

from . import dynamics as Dy
from . import functionals as F
from .basis import SplineBasis
from .constraints import pole_map, pole_rows
from .geometry import Geometry, sample
from .shapes import classify, fit_curve, spheroid

S0 = 4.0 * np.pi
EIGHT_PI = 8.0 * np.pi
#: restore the local area distribution after each step under local inextensibility
LOCAL_PROJECTION = True
#: the driver's stall criterion (kept here for the callers of the former layout)
STALL_RATIO = driver.STALL_RATIO


# ------------------------------------------------------------------------------ initial shape
def initial_curve(scene: Scene, regrade: bool = True, polish="auto"):
    """(basis, P (2n,), info) of the scene's initial shape, area 4 pi, centred between poles.

    An equilibrium with a neck narrower than :data:`spline_ref.statics.NARROW_NECK` is
    regraded (:func:`curvature_graded`, unless ``regrade`` is False or the refit would move the
    shape by more than :data:`REGRADE_TOL`; ``info["regraded"]`` says which). Measured on the
    quench of stomatocyte-l2 over its first 2 ms, against 192 regraded spans (which 96 regraded
    spans meet to 4.2e-6 R0), the largest shape error falls from 7.5e-3 to 8.8e-4 R0 at 24
    spans, from 9.0e-4 to 7.8e-5 at 48 and from 5.9e-5 to 4.2e-6 at 96 (the FEM's 48 elements:
    9.5e-5). The 48-span runs to equilibrium take 292 steps instead of 2456 (stomatocyte-l2)
    and 337 instead of a crawl (stomatocyte-membrane, at 1e-5 s steps by t = 0.11 s).
    ``polish``: the statics' option (``False``: the penalised equilibrium, whose
    parametrisation the slaved slip keeps).
    """
    ini, dis = scene.initial, scene.discretization
    if ini.shape == "equilibrium":
        from .statics import equilibrium

        # polished where it pays (e lower by > 1e-5): the equilibrium of the spline space, not of
        # the penalised problem (24 spans put the penalised stomatocyte at c0 = 0.2 1.2e-3 above
        # it; resolved shapes keep their smoother penalised parametrisation; spline_ref.statics)
        res = equilibrium(ini.reduced_volume, ini.c0, ini.branch, dis.elements, dis.degree,
                          polish=polish)
        info = {"equilibrium": res.to_dict()}
        if not res.converged:
            return res.basis, None, {**info, "error": f"initial equilibrium ({ini.branch}, "
                                     f"v = {ini.reduced_volume}, c0 = {ini.c0}) did not "
                                     f"converge: {res.message}"}
        P = np.array(res.P, dtype=float)
        basis = res.basis
        if regrade:
            from .statics import has_narrow_neck

            if has_narrow_neck(basis, P):
                # the statics' radial grading leaves the neck the least resolved part of a
                # relaxation (curvature_graded); the shape moves by the fit error only, and
                # the regrading is kept only if that is below REGRADE_TOL
                Q, rinfo = curvature_graded(basis, P)
                rinfo["applied"] = rinfo["fit"] <= REGRADE_TOL
                if rinfo["applied"]:
                    P = Q
                info["regraded"] = rinfo
    else:
        basis = SplineBasis(dis.elements, dis.degree)
        if ini.shape == "sphere":
            P = Dy.unit_sphere(basis)
        elif ini.shape == "ellipsoid":
            P = spheroid(basis, pole_map(basis.n), ini.aspect)
        else:
            P = Dy.perturbed_sphere(basis, ini.l, ini.amplitude)
        info = {}
    n = basis.n
    P = P * np.sqrt(S0 / Geometry(basis, P).area)
    P[n:] -= 0.5 * (P[n] + P[-1])
    return basis, P, info


# ------------------------------------------------------------------------------ regrading
#: weight (R0^2) of the curvature derivative in the relaxations' initial knot density
#: m = 1 + (lam |dk1/ds|)^(1/2) (:func:`curvature_graded`)
REGRADE_LAMBDA = 10.0
#: width (R0, along arc length) of the Gaussian that smooths |dk1/ds| before it is used
REGRADE_WIDTH = 0.1
#: samples of the curve for arc length, curvature and the inversion s -> u
REGRADE_SAMPLES = 200_000
#: least-squares points per span of the refit
REGRADE_FIT_POINTS = 40
#: the largest fit error (R0) at which :func:`initial_curve` keeps a regrading. Measured fits
#: (lam 10, width 0.1): stomatocyte v 0.55 at c0 0.2 3.8e-5 (24 spans) and 4.8e-6 (48); at
#: c0 0 1.3e-3 (24: its narrower neck and long pole spans, energy up 1.2e-3 relative; kept
#: as the statics graded it) and 3.3e-5 (48)
REGRADE_TOL = 1e-4


def curvature_graded(basis: SplineBasis, P, lam: float = REGRADE_LAMBDA,
                     width: float = REGRADE_WIDTH) -> tuple[np.ndarray, dict]:
    """The same curve with its knots moved to where its meridional curvature changes.

    The statics grade a necked shape's parametrisation toward small r
    (:data:`spline_ref.statics.NECK_GRADING`), which also refines both poles, where the shape is
    smooth; a relaxation on a material mesh keeps that parametrisation, and the neck is then the
    least resolved part of the curve. Here the knots u_k = k / N are moved near the arc lengths
    s_k that equidistribute the density m(s) = 1 + (lam |dk1/ds|)^(1/2) (|dk1/ds| smoothed by a
    Gaussian of ``width`` along arc length, reflected at the poles, where k1 is even). The new
    parametrisation has the speed ds/du = exp(g(u)), g the cubic interpolant of log(N h_k) at
    the span midpoints (h_k = s_{k+1} - s_k), scaled to the curve's length: increasing, and
    smooth across the spans (an interpolant of the s_k themselves can overshoot, and the exact
    inverse of the cumulative density varies too fast within a long span for the fit). The
    spans then hold the density's integral to within 3 % (24 spans). The control points are
    the least-squares fit of C(s(u)) by :func:`spline_ref.shapes.fit_curve` (pole regularity,
    area 4 pi: ``P`` is a unit-area curve), :data:`REGRADE_FIT_POINTS` points per span, with the
    south pole kept where it was. The shape changes only by the fit error, which
    ``info["fit"]`` reports (largest point distance at the same parameters, R0 units).

    Returns (P (2n,), info) with ``info`` = {"fit", "h_min", "h_max"} (the spans' arc lengths).
    """
    from scipy.interpolate import BSpline, make_interp_spline
    from scipy.ndimage import gaussian_filter1d

    n, p, N = basis.n, basis.degree, basis.elements
    P = np.asarray(P, dtype=float)
    cr, cz = BSpline(basis.knots, P[:n], p), BSpline(basis.knots, P[n:], p)
    U = np.linspace(0.0, 1.0, REGRADE_SAMPLES + 1)
    r1, z1 = cr.derivative(1)(U), cz.derivative(1)(U)
    r2, z2 = cr.derivative(2)(U), cz.derivative(2)(U)
    r3, z3 = cr.derivative(3)(U), cz.derivative(3)(U)
    a = np.hypot(r1, z1)
    S = np.concatenate([[0.0], np.cumsum(0.5 * (a[1:] + a[:-1]) * np.diff(U))])
    b, db = r1 * z2 - z1 * r2, r1 * z3 - z1 * r3
    da = (r1 * r2 + z1 * z2) / a
    dk_ds = (db / a**3 - 3.0 * b * da / a**4) / a  # d(b / a^3)/du / a
    grid = np.linspace(0.0, S[-1], REGRADE_SAMPLES + 1)
    smooth = gaussian_filter1d(np.interp(grid, S, np.abs(dk_ds)), width / (grid[1] - grid[0]),
                               mode="reflect")
    m = 1.0 + np.sqrt(lam * smooth)
    M = np.concatenate([[0.0], np.cumsum(0.5 * (m[1:] + m[:-1]) * np.diff(grid))])
    h = np.diff(np.interp(np.linspace(0.0, M[-1], N + 1), M, grid))  # the spans' arc lengths
    # s(u): ds/du = exp(g(u)), g the cubic interpolant of log(N h) at the span midpoints, so that
    # s is increasing and as smooth across the spans as the spline is
    g = make_interp_spline((np.arange(N) + 0.5) / N, np.log(N * h), k=3)
    speed = np.exp(g(U))
    s_new = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(U))])
    s_new *= S[-1] / s_new[-1]
    u_old = make_interp_spline(S, U, k=3)  # s -> u on the old parametrisation

    def old_u(u):
        return u_old(np.interp(u, U, s_new))

    Q = fit_curve(basis, pole_map(n), lambda u: cr(old_u(u)), lambda u: cz(old_u(u)),
                  m=REGRADE_FIT_POINTS * N)
    Q[n:] += P[n]  # fit_curve puts the south pole at z = 0
    ug = np.linspace(0.0, 1.0, REGRADE_FIT_POINTS * N + 1)
    uo = old_u(ug)
    res = np.array(sample(basis, Q, ug)) - np.array([cr(uo), cz(uo)])
    h = np.diff(np.interp(np.unique(basis.knots), U, s_new))
    return Q, {"fit": float(np.hypot(*res).max()), "h_min": float(h.min()),
               "h_max": float(h.max())}


# ------------------------------------------------------------------------------ projection
class Projection:
    """Restore area 4 pi (and volume V0) along pole-regular constraint gradients; with ``local``
    (a :class:`spline_ref.dynamics.PressureSpace`) the local area distribution
    c_I(P) = ∫ q_I dS (q_I the pressure basis, whose sum is 1, so the global area is among them)
    is restored to its initial values instead of the global area alone. The gradients of c_I
    are the local inextensibility columns (d/dt ∫ q dS = ∫ q div_s v dS)."""

    def __init__(self, basis: SplineBasis, V0: float | None, tol: float = 2e-16, maxiter: int = 6,
                 local=None, P0=None):
        self.basis, self.V0, self.tol, self.maxiter = basis, V0, tol, maxiter
        T = pole_map(basis.n, fix_translation=False)
        self.Pi = T @ np.linalg.pinv(T)  # orthogonal projector onto pole-regular vectors
        self.local = local
        if local is not None:
            g0 = Geometry(basis, P0)
            self.c0 = Dy.local_areas(g0, local)
        #: the largest relative error of the local areas before each projection
        self.local_drift = []

    def errors(self, P):
        g = Geometry(self.basis, P)
        ea = g.area / S0 - 1.0
        ev = (g.volume / self.V0 - 1.0) if self.V0 is not None else np.nan
        return ea, ev, g

    def __call__(self, P):
        """(P restored, (relative area error, relative volume error) before the projection)."""
        P = np.array(P, dtype=float)
        ea, ev, g = self.errors(P)
        for it in range(self.maxiter):
            if self.local is None:
                c = [g.area - S0]
                grads = [F.area().gradient(g)[:, None]]
                scale = [S0]
            else:
                cl = Dy.local_areas(g, self.local) - self.c0
                if it == 0:
                    self.local_drift.append(float(np.abs(cl).max() / np.abs(self.c0).max()))
                c = list(cl)
                grads = [Dy.inextensibility(g, self.local)]
                scale = list(np.abs(self.c0))
            if self.V0 is not None:
                c.append(g.volume - self.V0)
                grads.append(F.volume().gradient(g)[:, None])
                scale.append(abs(self.V0))
            c, scale = np.array(c), np.array(scale)
            if np.all(np.abs(c) <= self.tol * scale) or (it > 0 and np.all(
                    np.abs(c) <= 4 * self.tol * scale.max())):
                break
            Gr = np.concatenate(grads, axis=1)  # (2n, m)
            G = self.Pi @ Gr
            P = P - G @ np.linalg.solve(Gr.T @ G, c)
            g = Geometry(self.basis, P)
        return P, (ea, ev)


# ------------------------------------------------------------------------------ mesh motion
#: weight of the tangential mesh velocity against the normal mismatch (mesh = "normal")
MESH_TANGENTIAL_WEIGHT = 1e-2
#: rate of the ALE mesh redistribution, 1 / (reduced time): the graded arc length of the knots
#: relaxes toward its target distribution in about one viscous time. A rate proportional to the
#: speed of the shape (tried first) makes the flow's right-hand side strongly curved where the
#: shape creeps (FD Jacobian differences of 2 %, against 1e-4 without) and Radau's Newton fails
MESH_RELAXATION = 1.0


def mesh_grading(basis: SplineBasis, P) -> tuple[float, float]:
    """Radial monitor (ell, delta) for the ALE mesh of a shape: the statics' neck grading
    (:data:`spline_ref.statics.NECK_GRADING`, last step) if the shape has a neck narrower than
    :data:`spline_ref.statics.NARROW_NECK`, else none (ell = 0: arc length)."""
    from .statics import NECK_GRADING, has_narrow_neck

    if has_narrow_neck(basis, P):
        return NECK_GRADING[-1]
    return (0.0, 1.0)


def graded_length(geom: Geometry, grading=(0.0, 1.0)) -> tuple[np.ndarray, np.ndarray]:
    """sigma (elements + 1,) at the knots and m (elements, nquad): sigma(u) = ∫_0^u m(r) a du with
    the monitor m(r) = sqrt(1 + ell^2 / (r^2 + delta^2)) of
    :func:`spline_ref.functionals.parametrisation_density` (ell = 0: m = 1, arc length)."""
    ell, delta = grading
    m = np.sqrt(1.0 + ell * ell / (geom.r**2 + delta * delta))
    seg = (m * geom.a * geom.basis.w).sum(axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)]), m


def redistribution_velocity(geom: Geometry, rate: float, grading=(0.0, 1.0),
                            target=None) -> np.ndarray:
    """(elements, nquad) tangential velocity (along dC/du) that moves the knots toward a target
    distribution of graded arc length.

    ``target`` (elements + 1,): fractions sigma(u_k) / sigma(1) to reach, from 0 to 1 (default
    uniform, k / elements; the ALE model keeps its initial mesh's fractions). The deviation
    d_k = sigma(1) target_k - sigma(u_k) (:func:`graded_length`, zero at the poles) is
    interpolated linearly within the spans; a point moved along the curve by ds changes sigma
    by m ds, so v_t = rate d / m relaxes d at ``rate``."""
    basis = geom.basis
    ne = basis.elements
    sigma, m = graded_length(geom, grading)
    if target is None:
        target = np.arange(ne + 1) / ne
    d = sigma[-1] * np.asarray(target) - sigma
    xi = basis.u * ne - np.arange(ne)[:, None]  # position in the span, [0, 1]
    dq = d[:-1, None] * (1.0 - xi) + d[1:, None] * xi
    return rate * dq / m


def mesh_velocity(basis: SplineBasis, P, V, weight: float = MESH_TANGENTIAL_WEIGHT, keep=None,
                  grading=None, relaxation: float = MESH_RELAXATION, target=None,
                  material: bool = False, geom: Geometry | None = None):
    """Arbitrary Lagrangian-Eulerian mesh velocity U (2n,) for the physical velocity V (2n,):
    the pole-regular spline velocity minimising
    (1/2) ∫ ((U - V) . n)^2 dS + (weight / 2) ∫ (U . t - w)^2 dS,
    i.e. the shape moves with V's normal velocity (to the spline space's accuracy) while the
    control points do not follow the material tangentially: they slide with w, which is zero
    (``grading=None``) or :func:`redistribution_velocity` at the rate ``relaxation`` toward
    the ``target`` fractions of graded arc length for the monitor ``grading`` = (ell, delta)
    (without it the mesh of a long run with large shape changes degenerates: on the free
    stomatocyte the speed |C'| came to vary 45-fold and the steps collapsed).
    ``keep`` (2n, k): gradients g_j of functionals whose rates must be those of the physical
    motion, g_j . U = g_j . V (the energy, area and volume: then dE/dt = -2 W holds exactly for
    the mesh motion too, and the slip of the mesh changes neither area nor volume to first
    order). Solves the KKT system
    [[Dn + weight Dt, C^T, G], [C, 0, 0], [G^T, 0, 0]] [U, mu, nu] = [Dn V + weight b, 0, G^T V],
    C the pole rows, b = ∫ w (N t) dS.

    ``material=True`` (mesh = "adaptive"): the tangential target is V . t + w, i.e. the control
    points follow the material and slide by w only. The keep constraints then correct the
    slip alone; with the normal-only mesh they must also cancel the energy change of the
    dropped tangential velocity, and near a well-resolved equilibrium (where dE/dP lies almost
    in the span of dS/dP and dV/dP) that correction becomes ill-conditioned: on the
    stomatocyte at 32 elements the linearised flow grew a complex pair with Re = +7 / tau and
    Radau's steps shrank 10-fold.

    Near an equilibrium the energy row of ``keep`` is nearly a combination of the area and
    volume rows: it constrains the slip only along their small residual, whose direction turns
    quickly with P, so U is strongly curved in P there. Measured on stomatocyte-membrane-stokes
    (the former, unpolished initial shape; ratio of the second to the first central difference
    of U along a random direction at a 1e-8 perturbation): 5e-6, 3e-5, 1.2e-4 at t = 1.25, 5,
    10 s, against 1.5e-6, 1.2e-6, 2.4e-7 without the energy row (which, unconstrained, would
    change E at 28 to 645 times the dissipation rate) and 2.1e-6 with the slip's rate cut to
    0.01. That curvature, not round-off, made Radau's Newton fail on steps of ~0.25 s in the
    tail (211 of 213 rejections to t = 20 s were Newton failures)."""
    from .dissipation import l2_normal, l2_tangential, rows

    geom = Geometry(basis, P) if geom is None else geom
    Dn = l2_normal(geom)
    Dt = l2_tangential(geom)
    A = Dn + weight * Dt
    C = pole_rows(basis.n)
    G = np.zeros((V.size, 0)) if keep is None else np.asarray(keep).reshape(V.size, -1)
    B = np.concatenate([C.T, G], axis=1)
    m = B.shape[1]
    K = np.block([[A, B], [B.T, np.zeros((m, m))]])
    f = Dn @ V + (weight * (Dt @ V) if material else 0.0)
    if grading is not None and relaxation > 0.0:
        w = redistribution_velocity(geom, relaxation, grading, target)
        dens = 2.0 * np.pi * geom.r * geom.a
        f = f + weight * F.assemble_vector(geom, rows(geom)["vt"] * (dens * w))
    rhs = np.concatenate([f, np.zeros(C.shape[0]), G.T @ V])
    sol = np.linalg.solve(K, rhs)
    return sol[: V.size]


# ------------------------------------------------------------------------------ slaved slip
#: relaxation time (reduced) of the slaved parametrisation: a Newton step on its functional per
#: SLAVED_TIME (membrane_fem.relaxation uses the same value)
SLAVED_TIME = 1e-3
#: weight of the parametrisation functional in the slip's energy E + w A: the statics' penalty
#: weight (spline_ref.statics.DEFAULT_PENALTY), so that an unpolished equilibrium is slaved
SLAVED_SPACING = 1e-2
#: eigenvalues of the slip's Hessian below this fraction of the largest are raised to it (and
#: negative ones flipped): the slip's metric is positive definite
SLAVED_FLOOR = 1e-6
#: Newton iterations of the initial slaving
SLAVED_INITIAL_ITERATIONS = 30
#: the spacing weight is the first of these for which the slip's Hessian is positive definite
#: at the initial state (SlavedSlip.convex_spacing)
SLAVED_CONVEX_SPACINGS = (1e-2, 1e-1, 1.0, 10.0)


def reparametrisation_directions(basis: SplineBasis, P, geom: Geometry | None = None
                                 ) -> np.ndarray:
    """(2n, n - 2): for each interior B-spline N_j (N_j = 0 at both poles) the control points of
    the L2 (du) projection of N_j(u) C'(u) onto the pole-regular splines (:func:`pole_map`
    without the translation pin): the infinitesimal reparametrisations u -> u + N_j(u) of the
    curve, to the spline space's accuracy. Linear in P. The loads ∫ N_i N_j C' du are assembled
    by :func:`spline_ref.functionals.assemble_matrix` (the r value paired with the r and z
    rows, weighted by r' and z')."""
    g = Geometry(basis, P) if geom is None else geom
    d2f = np.zeros((6, 6) + g.r.shape)
    d2f[0, 0], d2f[3, 0] = g.r1, g.z1
    return _pole_projector(basis) @ F.assemble_matrix(g, d2f)[:, 1:basis.n - 1]


_PROJECTORS: dict = {}


def _pole_projector(basis: SplineBasis) -> np.ndarray:
    """(2n, 2n) T (T^T M T)^-1 T^T, M = ∫ N_i N_k du on both coordinates, T the pole map
    without the translation pin: load vector -> L2 projection (once per basis; M does not
    depend on the curve)."""
    if basis not in _PROJECTORS:
        d2f = np.zeros((6, 6) + basis.u.shape)
        d2f[0, 0] = d2f[3, 3] = 1.0
        M = F.assemble_matrix(Geometry(basis, Dy.unit_sphere(basis)), d2f)
        T = pole_map(basis.n, fix_translation=False)
        _PROJECTORS[basis] = T @ np.linalg.solve(T.T @ M @ T, T.T)
    return _PROJECTORS[basis]


class SlavedSlip:
    """The parametrisation's slip of ``SplineModel(slip=True)``: the control-point velocity is
    U = V + s, V the physical velocity (the tension on every span,
    :class:`spline_ref.dynamics.PressureSpace` with coarsen = 1: no weakly divergence-free
    stretching modes), s a fast relaxation of the parametrisation toward where E + w A is
    stationary under it (A the statics' parametrisation functional ``grading`` = (ell, delta),
    w ``spacing``); the FEM's :class:`membrane_fem.relaxation.SlavedSlip`, re-derived for the
    control points.

    s = Sc a: Sc spans the reparametrisation directions (:func:`reparametrisation_directions`)
    and the L2 representatives M^-1 dS/dP (and M^-1 dV/dP; with the axial translation
    constraint d(int z dS)/dP and a rigid z shift), combined so that dS/dP . s = 0 (and the
    others) exactly; a minimises (time / 2) a^T K a + dF/dP . Sc a, F = E + w A, K the Hessian
    of F on Sc made positive definite (``floor``). Then dE/dt = -2 W - 2 W_slip with
    W_slip = -(1/2) dE/dP . s, which the driver integrates (:mod:`vesicle_common.driver`)."""

    def __init__(self, basis: SplineBasis, volume: bool, translation: bool, c0: float,
                 grading=(0.0, 1.0), spacing: float = SLAVED_SPACING, time: float = SLAVED_TIME,
                 floor: float = SLAVED_FLOOR):
        self.basis, self.volume, self.translation = basis, volume, translation
        self.spacing, self.time, self.floor = float(spacing), float(time), float(floor)
        self.T = pole_map(basis.n, fix_translation=False)
        self.Ts = sparse.csr_matrix(self.T)  # a 0/1 selection: T^T M T without dense products
        self.ez = np.zeros(2 * basis.n)
        self.ez[basis.n:] = 1.0
        self.energy = F.energy(C0=c0)
        self.A = F.parametrisation(*grading)

    def directions(self, P, geom: Geometry | None = None) -> np.ndarray:
        """(2n, k) Sc at P: directions with dS/dP . s = 0 (dV/dP . s = 0, d(int z dS)/dP . s
        = 0) exactly."""
        Sf, C, _ = self.frame(P, geom)
        return Sf @ null_combinations(Sf, C)

    def frame(self, P, geom: Geometry | None = None):
        """(Sf, C, constraints): Sf (2n, n - 2 + k) the reparametrisation directions and the
        compensations, before the constraints are imposed; C (2n, k) the constraint gradients
        (area, volume, int z dS) and the constraint functionals; the slip's directions are Sf's
        combinations c with C^T Sf c = 0 (:meth:`directions`)."""
        g = Geometry(self.basis, P) if geom is None else geom
        S = reparametrisation_directions(self.basis, P, g)
        funcs = [F.area()] + ([F.volume()] if self.volume else [])
        C = [f.gradient(g) for f in funcs]
        comp = list(self._mass_solve(g, np.array(C).T).T)
        if self.translation:
            funcs.append(F.zmoment())
            C.append(funcs[-1].gradient(g))
            comp.append(self.ez)
        return np.hstack([S, np.array(comp).T]), np.array(C).T, funcs

    def _mass_solve(self, g, X):
        """T (T^T M T)^-1 T^T X: the pole-regular L2 representatives of the loads X (2n, k),
        M the mass ∫ U . V dS (the l2 damping at unit normal and tangential weights)."""
        Ts = self.Ts
        M = F.assemble_matrix(g, self._mass_density(g))
        MT = Ts.T @ (Ts.T @ M).T  # T^T M T (M symmetric)
        return Ts @ np.linalg.solve(MT, Ts.T @ X)

    @staticmethod
    def _mass_density(g):
        d2f = np.zeros((6, 6) + g.r.shape)
        d2f[0, 0] = d2f[3, 3] = 2.0 * np.pi * g.r * g.a
        return d2f

    def _frame_derivative(self, g, w, Sf, hessians):
        """G (n - 2 + k, 2n): d(Sf(P)^T w)/dP at fixed w; ``hessians`` those of the compensated
        constraints (area, volume). The directions are linear in P
        (:func:`reparametrisation_directions`: (S^T w)_j = ∫ N_j (v_r r' + v_z z') du, v the
        spline of Pi^T w, Pi the pole projector); a compensation m_i = T (T^T M T)^-1 T^T dC_i/dP
        gives d(m_i . w)/dP = d2C_i/dP2 u - d/dP ∫ m_i . u dS, u = T (T^T M T)^-1 T^T w (the
        derivative of M^-1 at fixed loads; the area density's jet derivative weighted by
        m_i . u); the rigid shift is constant."""
        b = g.basis
        n = b.n

        def fields(x):  # (r, z) of the spline with coefficients x at the quadrature points
            return (np.einsum("eqk,ek->eq", b.N[0], x[:n][b.conn]),
                    np.einsum("eqk,ek->eq", b.N[0], x[n:][b.conn]))

        d2f = np.zeros((6, 6) + g.r.shape)
        d2f[0, 1], d2f[0, 4] = fields(_pole_projector(b).T @ w)
        G = [F.assemble_matrix(g, d2f)[1:n - 1]]
        u = self._mass_solve(g, w[:, None])[:, 0]
        ur, uz = fields(u)
        darea = F.area().pointwise(g)[1]
        for i, Hc in enumerate(hessians):
            mr, mz = fields(Sf[:, n - 2 + i])
            G.append((Hc @ u - F.assemble_vector(g, darea * (mr * ur + mz * uz)))[None])
        if self.translation:
            G.append(np.zeros((1, 2 * n)))
        return np.vstack(G)

    def stiffness(self, P, geom=None, gradient=None, spacing=None):
        """(Sc, dE/dP, Sc^T dF/dP, K = Sc^T d2F/dP2 Sc), F = E + spacing A."""
        g = Geometry(self.basis, P) if geom is None else geom
        Sc = self.directions(P, g)
        gE, gF, H = self._derivatives(g, gradient, spacing)
        return Sc, gE, Sc.T @ gF, Sc.T @ H @ Sc

    def _derivatives(self, g, gradient=None, spacing=None):
        """(dE/dP, dF/dP, d2F/dP2), F = E + spacing A (``spacing`` default ``self.spacing``)."""
        w = self.spacing if spacing is None else spacing
        gE = self.energy.gradient(g) if gradient is None else gradient
        terms = [(1.0, self.energy)] + ([(w, self.A)] if w else [])
        H = F.assemble_matrix(g, F.combined_second_jet_derivative(g, terms))
        gF = gE + (w * self.A.gradient(g) if w else 0.0)
        return gE, gF, H

    def _inverse(self, K):
        """K made positive definite (eigenvalues floored, as :meth:`__call__`), inverted."""
        lam, Q = np.linalg.eigh(0.5 * (K + K.T))
        lam = np.maximum(np.abs(lam), self.floor * np.abs(lam).max())
        return Q @ (Q.T / lam[:, None])

    def linearisation(self, P, geom=None, gradient=None):
        """(s, W_slip, ds/dP (2n, 2n)) at P. The slip is s = Sf c, c minimising
        (time/2) c^T Sf^T H Sf c + dF/dP . Sf c on C^T Sf c = 0 (:meth:`frame`; H = d2F/dP2),
        with multipliers mu. Its derivative, basis-free (the null-space basis of
        :meth:`directions` is not a smooth function of P), with c's own first-order terms left
        out (c = 0 where the parametrisation is slaved):
        ds/dP = -Sc K+ (Sc^T (H + sum_i mu_i d2C_i/dP2) + N^T G) / time, G the derivative of
        Sf(P)^T w at fixed w = dF/dP + C mu (:meth:`_frame_derivative`), K+ the floored
        inverse (:meth:`_inverse`), Sc = Sf N."""
        g = Geometry(self.basis, P) if geom is None else geom
        Sf, C, funcs = self.frame(P, g)
        N = null_combinations(Sf, C)
        Sc = Sf @ N
        gE, gF, H = self._derivatives(g, gradient)
        Kp = self._inverse(Sc.T @ H @ Sc)
        c = N @ (-(Kp @ (Sc.T @ gF)) / self.time)
        s = Sf @ c
        # the multipliers of C^T Sf c = 0 in time Sf^T H Sf c + Sf^T gF + Sf^T C mu = 0
        B = C.T @ Sf
        mu = np.linalg.lstsq(B.T, -(Sf.T @ gF) - self.time * (Sf.T @ (H @ s)), rcond=None)[0]
        w = gF + C @ mu
        Hc = [f.hessian(g) for f in funcs]
        Hs = H + sum(m * h for m, h in zip(mu, Hc))
        # the rigid shift, last when the centroid is kept, is constant: no Hessian for it
        G = self._frame_derivative(g, w, Sf, Hc[:len(Hc) - int(self.translation)])
        J = -Sc @ (Kp @ (Sc.T @ Hs + N.T @ G)) / self.time
        return s, -0.5 * float(gE @ s), J

    def convex_spacing(self, P, weights=SLAVED_CONVEX_SPACINGS) -> tuple[float, list]:
        """(the first weight in ``weights`` whose K at P is positive definite, else the last;
        [(weight, smallest eigenvalue of K)] of those tried)."""
        return convex_weight(weights, lambda w: self.stiffness(P, spacing=w)[3])

    def __call__(self, P, geom=None, gradient=None, time=None):
        """(s (2n,), W_slip) at P; ``time`` overrides the relaxation time (1: a Newton step)."""
        Sc, gE, gF, K = self.stiffness(P, geom, gradient)
        s = Sc @ (-(self._inverse(K) @ gF) / (self.time if time is None else time))
        return s, -0.5 * float(gE @ s)

    def residual(self, P, geom=None) -> float:
        """|Sc^T dF/dP|: zero where the parametrisation is slaved."""
        return float(np.linalg.norm(self.stiffness(P, geom)[2]))

    def slave(self, P, projection, maxiter: int = SLAVED_INITIAL_ITERATIONS, tol: float = 1e-13):
        """Carry P's parametrisation to the slaved one: Newton steps s(time = 1), each at most
        0.05 R0 and followed by ``projection`` (area, volume), until E changes by less than
        ``tol`` E in a step. Returns (P, iterations, E change of the last step / E)."""
        E = self.energy.value(Geometry(self.basis, P))
        change = np.inf
        for k in range(maxiter):
            s, _ = self(P, time=1.0)
            big = 0.05 * max(1.0, float(np.abs(P).max()))
            step = float(np.abs(s).max())
            P = projection(P + (s if step <= big else s * (big / step)))[0]
            E1 = self.energy.value(Geometry(self.basis, P))
            change, E = abs(E1 - E) / abs(E1), E1
            if change < tol:
                return P, k + 1, change
        return P, maxiter, change


# ------------------------------------------------------------------------------ the model
def stationarity_residual(basis: SplineBasis, P, C0: float, volume: bool) -> float:
    """|T^T (dE/dP + sigma dS/dP (- p dV/dP))| minimised over the constant multipliers
    (T: pole-regular directions): zero at a stationary shape of E at fixed area (and volume)."""
    g = Geometry(basis, P)
    T = pole_map(basis.n, fix_translation=False)
    gE = T.T @ F.energy(C0=C0).gradient(g)
    G = [T.T @ F.area().gradient(g)] + ([T.T @ F.volume().gradient(g)] if volume else [])
    G = np.array(G).T
    lam = np.linalg.lstsq(G, -gE, rcond=None)[0]
    return float(np.linalg.norm(gE + G @ lam))


class SplineModel:
    """The spline flow of a scene, in the form :func:`vesicle_common.driver.run` integrates.
    ``regrade``: whether a necked initial equilibrium is regraded (:func:`initial_curve`).

    ``slip=True``: the slaved parametrisation (:class:`SlavedSlip`) with the tension on every
    span; it replaces the scene's mesh motion (the summary's mesh is "material + slaved slip",
    the FEM's name for its own). The L2 flow alone has no tension: its artificial tangential
    friction is raised to :data:`vesicle_common.slip.SLAVED_L2_TANGENTIAL` mu_hat (the slip
    carries the parametrisation; the friction's tangential velocity would pull the control
    points off the slip's fixed point) and its shape is at rest when n . U = 0, U = V + s
    (:meth:`stationarity_residual`). Measured on
    stomatocyte-l2 (c0 0.2 -> 0, v = 0.55), which without the slip drifts in its
    parametrisation after the shape has relaxed (fitted tau_E 0.0209 s at 48 spans, the scene
    file): tau_E 4.857e-4 / 4.7460e-4 / 4.7397e-4 s at 48 / 64 / 96 spans (the end state's
    tau / (2 gamma_1) = 4.777e-4 s), e 3.3e-8 / 1.8e-9 / 5.6e-11 above the reference, 26 /
    53 / 158 s. The
    initial equilibrium is then the statics' penalised one, neither polished nor regraded: its
    parametrisation is near where the slip's E + w A is stationary (a polished start is far:
    the 24-span stomatocyte, polished to weight 1e-6, was slaved 30 steps without converging
    and e rose by 9e-3), and the regraded one is no minimiser of A (K indefinite)."""

    solver = "spline"
    #: the slaved slip is a reparametrisation: a larger share of the dissipation fails the run
    slip_share_limit = driver.SLIP_SHARE_LIMIT

    def __init__(self, sc: Scene, regrade: bool = True, slip: bool = False):
        names = tuple(sc.physics.dissipation)
        mat = sc.material
        tau = sc.viscous_time()
        self.scene = sc
        self.c0 = sc.physics.c0
        self.basis, P0, self.info = initial_curve(sc, regrade and not slip,
                                                  polish=False if slip else "auto")
        self.resolution = {"elements": self.basis.elements, "degree": self.basis.degree,
                           "mesh": "material + slaved slip" if slip else sc.discretization.mesh}
        self.y0 = P0
        self.volume = sc.physics.constrain_volume
        self.kw = dict(dissipation=names, C0=self.c0, volume=self.volume,
                       mu_hat=mat.l2_friction * mat.radius**4 / (mat.kappa * tau),
                       mu=mat.membrane_viscosity * mat.radius**2 / (mat.kappa * tau),
                       mu_b=mat.bulk_viscosity * mat.radius**3 / (mat.kappa * tau))
        self.ale = sc.discretization.mesh in ("normal", "adaptive") and not slip
        self.adaptive = sc.discretization.mesh == "adaptive" and not slip
        self.energy = F.energy(C0=self.c0)
        self.slip = None
        if P0 is not None:
            self.grading = mesh_grading(self.basis, P0) if self.adaptive else None
            self.mesh_target = None
            if self.adaptive:  # the mesh keeps the initial mesh's distribution of graded length
                sigma = graded_length(Geometry(self.basis, P0), self.grading)[0]
                self.mesh_target = sigma / sigma[-1]
            self.V_init = Geometry(self.basis, P0).volume
            # local inextensibility with a material mesh: the local area distribution is an
            # invariant of the flow, restored with the global one (not under ALE motion, where
            # the control points are not material)
            self.local = (("membrane" in names or "stokes" in names) and not self.ale
                          and not slip and LOCAL_PROJECTION)
            space = Dy.pressure_basis(self.basis, self.kw.get("drop", 1)) if self.local else None
            if slip:  # the slip moves the control points along the curve: no local projection
                self._slave(names, P0)
            else:
                self.projection = Projection(self.basis, self.V_init if self.volume else None,
                                             local=space, P0=P0)

    def _slave(self, names, P0):
        """Set up the slaved slip (SplineModel(slip=True)) and slave the initial state. An L2
        flow (no tension) gets the tangential friction SLAVED_L2_TANGENTIAL mu_hat."""
        self.kw["coarsen"] = 1
        if names == ("l2",):
            self.kw["mu_tilde"] = SLAVED_L2_TANGENTIAL * self.kw["mu_hat"]
        self.projection = Projection(self.basis, self.V_init if self.volume else None)
        stokes = "stokes" in names
        self.slip = SlavedSlip(self.basis, self.volume or stokes,
                               "membrane" in names and not stokes, self.c0,
                               grading=mesh_grading(self.basis, P0))
        self.slip.spacing, tried = self.slip.convex_spacing(P0)
        e0 = self.energy.value(Geometry(self.basis, P0))
        self.y0, its, change = self.slip.slave(P0, self.projection)
        self.info["slaved"] = {
            "spacing": self.slip.spacing, "smallest_eigenvalues": tried, "iterations": its,
            "last_change": change,
            "energy_change": float((self.energy.value(Geometry(self.basis, self.y0)) - e0)
                                   / EIGHT_PI)}

    def velocity(self, P):
        if self.slip is not None:
            return self.velocity_slip(P)[:2]
        if not self.ale:
            Pdot, _, W = Dy.flow_velocity(self.basis, P, **self.kw)
            return Pdot, W
        # one geometry and one energy gradient for the flow and the mesh motion
        g = Geometry(self.basis, P)
        gE = self.energy.gradient(g)
        Pdot, _, W = Dy.flow_velocity(self.basis, P, **self.kw, geom=g, gradient=gE)
        keep = [gE, F.area().gradient(g)]
        if self.volume or "stokes" in self.kw["dissipation"]:
            keep.append(F.volume().gradient(g))
        Pdot = mesh_velocity(self.basis, P, Pdot, keep=np.array(keep).T, grading=self.grading,
                             target=self.mesh_target, material=self.adaptive, geom=g)
        return Pdot, W

    def velocity_slip(self, P):
        """(Pdot, W, W_slip): the flow plus the slaved slip, and the slip's share of -dE/dt / 2
        (None without the slip)."""
        if self.slip is None:
            return (*self.velocity(P), None)
        g = Geometry(self.basis, P)
        gE = self.energy.gradient(g)
        V, _, W = Dy.flow_velocity(self.basis, P, **self.kw, geom=g, gradient=gE)
        s, W_slip = self.slip(P, g, gE)
        return V + s, W, W_slip

    @property
    def has_jacobian(self) -> bool:
        """Whether :meth:`jacobian` applies: the slaved slip's flows. Not the material mesh
        without it, where the terms of first order in the velocity that it leaves out are
        large far from equilibrium (at the 24-span starts: relative error 2.3e-4 on pear-l2,
        1.08 on oblate-membrane's pop-out; Radau's Newton contraction with it 1.8 at steps of
        0.1 tau and 1.9e3 at 1e-3 tau), nor the ALE mesh motion (:func:`mesh_velocity`):
        there the integrators take differences."""
        return self.slip is not None

    def jacobian(self, P):
        """d Pdot/dP (2n, 2n) for the implicit integrators, in place of 2n forward differences
        of the velocity: the flow's with its KKT coefficients held fixed
        (:func:`spline_ref.dynamics.flow_linearisation`) plus the slip's
        (:meth:`SlavedSlip.linearisation`); None without the slip (:attr:`has_jacobian`)."""
        if not self.has_jacobian:
            return None
        g = Geometry(self.basis, P)
        gE = self.energy.gradient(g)
        J = Dy.flow_linearisation(self.basis, P, **self.kw, geom=g, gradient=gE)[3]
        return J + self.slip.linearisation(P, g, gE)[2]

    def project(self, P):
        return self.projection(P)

    def observe(self, P) -> dict:
        g = Geometry(self.basis, P)
        return {"e": self.energy.value(g) / EIGHT_PI,
                "W": Dy.flow_velocity(self.basis, P, **self.kw)[2],
                "area_error": g.area / S0 - 1.0,
                "volume_error": g.volume / self.V_init - 1.0,
                "reduced_volume": float(g.volume / (4 * np.pi / 3)),
                # the slaved slip's share of -dE/dt / 2, not in W (None without the slip)
                "W_slip": None if self.slip is None else self.slip(P, g)[1]}

    def stationarity_residual(self, P) -> float:
        """|dE/dP + sigma dS/dP (- p dV/dP)| over constant multipliers (:func:`stationarity_
        residual`). With the slip: the flow's own rest condition, (|T^T (dE/dP + L lambda)|^2
        + |Sc^T dF/dP|^2)^(1/2) minimised over all the flow's multipliers lambda (the tension
        field among them): V = 0 and s = 0. The fixed point carries a non-uniform tension of
        the discretisation's size, which the constant-multiplier residual counts (0.030 of
        1.73 at the start, stomatocyte-membrane at 48 spans, constant over the last 0.2 s)."""
        if self.slip is None:
            return stationarity_residual(self.basis, P, self.c0, self.volume)
        if self.kw["dissipation"] == ("l2",):
            # no tension absorbs the tangential force: the shape's rest condition is n . U = 0
            # (U = V + s), measured as (int (n . U)^2 dS)^(1/2); the tangential part is the
            # parametrisation's relaxation, which may outlast the shape's (membrane_fem.
            # relaxation.FemModel.stationarity_residual: the free stomatocyte at the sphere)
            U = self.velocity_slip(P)[0]
            from .dissipation import damping

            A = damping(Geometry(self.basis, P), ("l2",), mu_hat=1.0, mu_tilde=0.0)
            return float(np.sqrt(max(U @ A @ U, 0.0)))
        g = Geometry(self.basis, P)
        gE = self.energy.gradient(g)
        T = self.slip.T
        L = T.T @ Dy.flow_constraints(g, self.kw["dissipation"], volume=self.volume,
                                      coarsen=self.kw["coarsen"])
        lam = np.linalg.lstsq(L, -T.T @ gE, rcond=None)[0]
        flow = np.linalg.norm(T.T @ gE + L @ lam)
        return float(np.hypot(flow, self.slip.residual(P, g)))

    def classify(self, P) -> str:
        return classify(self.basis, P, self.c0)

    def meridian(self, P, m: int):
        return sample(self.basis, P, np.linspace(0.0, 1.0, m))

    def arrays(self) -> dict:
        return {"knots": self.basis.knots, "degree": self.basis.degree,
                "drift_local_area": np.array(self.projection.local_drift)
                if self.y0 is not None else np.zeros(0)}

    def fields(self, P, m: int) -> dict:
        """Point fields on the meridian samples of :meth:`meridian` (H, v_n, v_t, tension,
        traction; :func:`spline_ref.fields.surface_fields`) for the VTU output."""
        from .fields import surface_fields

        return surface_fields(self, P, m)


def run(scene, out=None, quiet=False, slip: bool = False) -> dict:
    """Relax ``scene`` (a Scene, a TOML path or a shipped scene name); write the trajectory and
    the summary to ``out`` (default runs/<name>; ``out=False``: write nothing); return the
    summary dict (:mod:`vesicle_common.driver`). ValueError for an invalid scene. ``slip``:
    the slaved parametrisation (:class:`SplineModel`)."""
    sc = load(scene)
    with threadpool_limits(limits=1, user_api="blas"):
        return driver.run(SplineModel(sc, slip=slip), sc, out, quiet)
