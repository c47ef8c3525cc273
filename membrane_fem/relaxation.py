"""The FEM solver's model of the relaxation flow, run by :mod:`vesicle_common.driver`.

``run(scene, out=None, quiet=False, elements=None) -> summary dict`` (the CLI's ``vesicle relax
--solver fem``): :class:`FemModel` of the scene, integrated, analysed and written by
:func:`vesicle_common.driver.run` (units, stopping, outputs, relaxation time: see there).

The flow is :class:`membrane_fem.dynamics.FlowOperator` (D xdot + L lambda = -dE/dx,
L^T xdot = 0) with the scene's dissipations, the volume constraint if declared and the quenched
``[physics] c0``. State: the FREE Hermite DOFs y = x[curve.free] (reduced by R0; the four pole
DOFs are zero). Reduced viscosities with the scene's time unit tau
(:meth:`vesicle_common.scenes.Scene.viscous_time`): mu' = mu R0^2 / (kappa tau),
mu_hat' = mu_hat R0^4 / (kappa tau), mu_b' = mu_b R0^3 / (kappa tau).

Discretisation: cubic Hermite (C1) elements; the scene's ``[discretization] degree`` is the
SPLINE degree and is ignored here (degree 3 is fixed). ``elements`` defaults to the scene's
number; the initial equilibrium shapes come from :func:`membrane_fem.statics.equilibrium` on
that many elements (its mesh, adapted for necked shapes, is kept for the flow).

Mesh motion: ``mesh = "material"`` only: the DOFs move with the physical velocity. With the P2
tension the area element of every element is then nearly conserved, which locks the node
distribution of the initial shape into the final one (measured at 24 elements: oblate-membrane
ends at e = 1 + 4.9e-6 instead of the discrete sphere's 1 + O(1e-10); pear-membrane and
pear-membrane-free stall 2.6e-5 and 3.8e-5 above the spline's final energy; pear-membrane on
48 elements finishes 2.0e-6 above the reference prolate's e: the locking falls like ~h^4, it
is a discretisation error). ``mesh =
"normal"`` (ALE, :func:`mesh_velocity`: DOFs move with V's normal velocity and a small
tangential one) was tried and is refused: measured on oblate-membrane it stalls at
e = 1 + 1.9e-5 (weight 1e-2) and 1 + 5.5e-5 (weight 1e-5) with energy identity errors 0.16 and
0.25 (no Hermite field has exactly V's normal velocity and no tangential part, so the shape
drifts from the physical one).

Initial shapes (area normalised to 4 pi, centred so that z(0) + z(1) = 0): ``sphere``;
``ellipsoid`` r = sin t, z = -aspect cos t; ``mode`` r(theta) = 1 + amplitude P_l(cos theta) in
polar form (theta from the north pole); all three parametrised by arc length; ``equilibrium``
(branch, reduced_volume, c0 through the statics).

Projection after every accepted step: Newton on (S - 4 pi, V - V0) along the constraint
gradients on the free DOFs, to round-off; local inextensibility (membrane, bulk) is enforced on
the velocity only (the distribution of the area element is not projected).
"""
from __future__ import annotations

import numpy as np
from numpy.polynomial import legendre
from threadpoolctl import threadpool_limits

from vesicle_common import driver
from vesicle_common.scenes import Scene, load

from membrane_fem import functionals as fn
from membrane_fem.dynamics import Flow, FlowOperator
from membrane_fem.geometry import HermiteCurve, make_nodes
from membrane_fem.statics import classify, shape_metrics

S0 = 4.0 * np.pi
EIGHT_PI = 8.0 * np.pi
#: a shape whose reduced volume is 1 to this is reported as "sphere" (as the spline model does)
SPHERE_TOL = 1e-6


def reduced_viscosities(sc: Scene) -> dict:
    """mu_hat, mu, mu_b in the scene's reduced units (kappa = R0 = 1, time tau)."""
    m = sc.material
    tau = sc.viscous_time()
    return {"mu_hat": m.l2_friction * m.radius**4 / (m.kappa * tau),
            "mu": m.membrane_viscosity * m.radius**2 / (m.kappa * tau),
            "mu_b": m.bulk_viscosity * m.radius**3 / (m.kappa * tau)}


# ------------------------------------------------------------------------------ initial shapes
def _arc_length_curve(R, theta_south=np.pi, n=20001):
    """Hermite-interpolable meridian of the polar curve rho(theta) = R(theta) (theta from the
    north pole; u = 0 at theta = pi) parametrised by normalised arc length: returns curve(u)."""
    th = np.linspace(theta_south, 0.0, n)
    h = 1e-6

    def pos(t):
        rho = R(t)
        return rho * np.sin(t), rho * np.cos(t)

    def dpos(t):
        (r1, z1), (r0, z0) = pos(t + h), pos(t - h)
        return (r1 - r0) / (2 * h), (z1 - z0) / (2 * h)

    dr, dz = dpos(th)
    speed = np.hypot(dr, dz)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.abs(np.diff(th)))])
    L = s[-1]

    def curve(u):
        t = np.interp(u * L, s, th)
        r, z = pos(t)
        a, b = dpos(t)
        sp = np.hypot(a, b)
        # d/du = L d/ds, d/ds = (d/dtheta) / |d pos / dtheta| (theta decreases along u)
        return r, z, -a * L / sp, -b * L / sp

    return curve


def _normalise(curve: HermiteCurve, x: np.ndarray) -> np.ndarray:
    x = x * np.sqrt(S0 / fn.area(curve, x))
    shift = 0.5 * (x[curve.south[0]] + x[curve.north[0]])
    x[curve.z_value] -= shift
    return x


def initial_curve(sc: Scene, elements: int | None = None):
    """(curve, x (ndof,) or None, info) of the scene's initial shape."""
    ini = sc.initial
    n = sc.discretization.elements if elements is None else int(elements)
    if ini.shape == "equilibrium":
        from membrane_fem.statics import equilibrium

        res = equilibrium(ini.reduced_volume, ini.c0, ini.branch, elements=n)
        info = {"equilibrium": res.to_dict()}
        if not res.converged:
            return res.curve, None, {**info, "error": f"initial equilibrium ({ini.branch}, "
                                     f"v = {ini.reduced_volume}, c0 = {ini.c0}) did not "
                                     f"converge: {res.message}"}
        return res.curve, _normalise(res.curve, np.array(res.x, dtype=float)), info
    curve = HermiteCurve(make_nodes(n))
    if ini.shape == "sphere":
        R = lambda t: np.ones_like(t)  # noqa: E731
    elif ini.shape == "ellipsoid":
        c = ini.aspect

        def R(t):
            return 1.0 / np.sqrt(np.sin(t) ** 2 + (np.cos(t) / c) ** 2)
    else:
        coef = np.zeros(ini.l + 1)
        coef[ini.l] = ini.amplitude

        def R(t):
            return 1.0 + legendre.legval(np.cos(t), coef)
    x = curve.interpolate(_arc_length_curve(R))
    return curve, _normalise(curve, x), {}


# ------------------------------------------------------------------------------ projection
class Projection:
    """Restore area 4 pi (and volume V0) along the constraint gradients on the free DOFs."""

    def __init__(self, curve: HermiteCurve, V0: float | None, tol: float = 2e-16,
                 maxiter: int = 6):
        self.curve, self.V0, self.tol, self.maxiter = curve, V0, tol, maxiter

    def __call__(self, y):
        curve = self.curve
        x = curve.full(np.array(y, dtype=float))
        S, V = fn.area(curve, x), fn.volume(curve, x)
        drift = (S / S0 - 1.0, (V / self.V0 - 1.0) if self.V0 is not None else np.nan)
        fr = curve.free
        for _ in range(self.maxiter):
            c = [S - S0] + ([V - self.V0] if self.V0 is not None else [])
            scale = [S0] + ([abs(self.V0)] if self.V0 is not None else [])
            if np.all(np.abs(c) <= self.tol * np.array(scale)):
                break
            G = [fn.jet1(curve, x, "area")] + ([fn.jet1(curve, x, "volume")]
                                               if self.V0 is not None else [])
            G = np.array([fn.assemble_gradient(curve, j.g)[fr] for j in G]).T  # (nfree, m)
            x[fr] -= G @ np.linalg.solve(G.T @ G, np.array(c))
            S, V = fn.area(curve, x), fn.volume(curve, x)
        return x[fr], drift


# ------------------------------------------------------------------------------ mesh motion
#: weight of the tangential mesh velocity against the normal mismatch (mesh = "normal")
MESH_TANGENTIAL_WEIGHT = 1e-2


def mesh_velocity(op, x, V, weight: float = MESH_TANGENTIAL_WEIGHT):
    """ALE DOF velocity U (ndof,) for the physical velocity V (ndof,): on the free DOFs,
    (Dn + weight Dt) U = Dn V with Dn = int (n . ) (n . ) dS and Dt = int (t . ) (t . ) dS."""
    from membrane_fem.dissipation import l2_coefficients

    q = op.curve.jet(x)
    fr = op.curve.free
    A = op.tab.matrix(l2_coefficients(q, 1.0, weight))[np.ix_(fr, fr)]
    Dn = op.tab.matrix(l2_coefficients(q, 1.0, 0.0))[np.ix_(fr, fr)]
    U = np.zeros_like(V)
    U[fr] = np.linalg.solve(A, Dn @ V[fr])
    return U


# ------------------------------------------------------------------------------ the model
def stationarity_residual(curve: HermiteCurve, x, c0: float, volume: bool) -> float:
    """|dE/dx + sigma dS/dx (- p dV/dx)| on the free DOFs, minimised over constant sigma, p."""
    fr = curve.free
    gE = fn.assemble_gradient(curve, fn.jet1(curve, x, "energy", c0=c0).g)[fr]
    names = ["area"] + (["volume"] if volume else [])
    G = np.array([fn.assemble_gradient(curve, fn.jet1(curve, x, k).g)[fr] for k in names]).T
    lam = np.linalg.lstsq(G, -gE, rcond=None)[0]
    return float(np.linalg.norm(gE + G @ lam))


class FemModel:
    """The FEM flow of a scene, in the form :func:`vesicle_common.driver.run` integrates."""

    solver = "fem"

    def __init__(self, sc: Scene, elements: int | None = None, pressure: str | None = None):
        if sc.discretization.mesh != "material":
            raise ValueError(f"[discretization] mesh = {sc.discretization.mesh!r} is not "
                             f"supported by the fem solver (only \"material\"; see "
                             f"membrane_fem.relaxation)")
        if "stokes" in sc.physics.dissipation:
            raise ValueError("the bulk fluid (stokes) is not implemented in membrane_fem: "
                             "use the spline solver")
        self.scene = sc
        self.c0 = sc.physics.c0
        self.volume = sc.physics.constrain_volume
        self.curve, x0, self.info = initial_curve(sc, elements)
        self.flow = Flow(dissipation=tuple(sc.physics.dissipation), c0=self.c0,
                         volume=self.volume, **reduced_viscosities(sc),
                         **({} if pressure is None else {"pressure": pressure}))
        self.op = FlowOperator(self.curve, self.flow)
        self.resolution = {"elements": self.curve.elements, "degree": 3,
                           "pressure_space": self.op.pressure.kind if self.op.pressure else None,
                           "mesh": sc.discretization.mesh}
        self.ale = sc.discretization.mesh == "normal"
        self.mesh_weight = MESH_TANGENTIAL_WEIGHT
        self.y0 = None if x0 is None else x0[self.curve.free]
        if x0 is not None:
            self.V_init = fn.volume(self.curve, x0)
            self.projection = Projection(self.curve, self.V_init if self.volume else None)

    def x(self, y):
        return self.curve.full(np.asarray(y, dtype=float))

    def velocity(self, y):
        x = self.x(y)
        xdot, _, W = self.op.velocity(x)
        if self.ale:
            xdot = mesh_velocity(self.op, x, xdot, self.mesh_weight)
        return xdot[self.curve.free], W

    def project(self, y):
        return self.projection(y)

    def observe(self, y) -> dict:
        x = self.x(y)
        V = fn.volume(self.curve, x)
        return {"e": fn.energy(self.curve, x, self.c0) / EIGHT_PI,
                "W": self.op.velocity(x)[2],
                "area_error": fn.area(self.curve, x) / S0 - 1.0,
                "volume_error": V / self.V_init - 1.0,
                "reduced_volume": float(V / (4.0 * np.pi / 3.0))}

    def stationarity_residual(self, y) -> float:
        return stationarity_residual(self.curve, self.x(y), self.c0, self.volume)

    def classify(self, y) -> str:
        """"sphere" if the reduced volume is 1 to SPHERE_TOL, else the statics' branch name."""
        x = self.x(y)
        S, V = fn.area(self.curve, x), fn.volume(self.curve, x)
        if abs(V / (4.0 * np.pi / 3.0 * (S / S0) ** 1.5) - 1.0) < SPHERE_TOL:
            return "sphere"
        return classify(shape_metrics(self.curve, x))

    def meridian(self, y, m: int):
        return self.curve.sample(self.x(y), np.linspace(0.0, 1.0, m))

    def arrays(self) -> dict:
        return {"nodes": self.curve.nodes, "degree": 3}


def run(scene, out=None, quiet=False, elements=None, pressure=None) -> dict:
    """Relax ``scene`` (a Scene, a TOML path or a shipped scene name) on ``elements`` Hermite
    elements (default: the scene's); write the trajectory and summary to ``out`` (default
    runs/<name>; ``out=False``: nothing); return the summary dict (:mod:`vesicle_common.driver`).
    ValueError for an invalid scene."""
    sc = load(scene)
    with threadpool_limits(limits=1, user_api="blas"):
        return driver.run(FemModel(sc, elements, pressure), sc, out, quiet)
