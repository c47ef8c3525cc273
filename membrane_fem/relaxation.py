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

Mesh motion. ``mesh = "material"``: the DOFs move with the physical velocity. ``mesh =
"normal"`` (ALE, :func:`mesh_velocity`): the DOFs move with the physical velocity's normal part
plus a tangential slip, constrained by G^T U = G^T V with G = [dE/dx, dS/dx, dV/dx] so that the
mesh motion changes E, S and V at the physical rates: dE/dt = -2 W then holds exactly for the
integrated state (the former ALE without it missed the identity by 0.16-0.25). The slip relaxes
the node distribution toward arc lengths proportional to the node spacing
(:func:`spacing_slip`, time :data:`MESH_RELAXATION_TIME`), the statics' parametrisation.

``mesh = "adaptive"``: the DOFs follow the material (``mesh_velocity(material=True)``) and
slide toward the INITIAL mesh's arc-length fractions (:func:`arc_length_fractions`) in about one
viscous time (:data:`ADAPTIVE_RELAXATION_TIME`), with the same keep constraint, so dE/dt = -2 W
holds for the integrated state (the spline's mesh = "adaptive", re-derived for the Hermite
DOFs).

Tension space and locking (local inextensibility). With the P2 tension on the velocity's own
elements (2N + 1 constraints against about 2N tangential DOFs) the node distribution is locked:
the discrete energy's O(h^4) tangential force is balanced by a non-uniform tension, and the
flow stops above the discrete minimiser. ``pressure = "P2/2"``
(:class:`membrane_fem.constraints.CoarsePressureSpace`: P2 on pairs of elements) or "P1"
unlock it but leave about N weakly divergence-free tangential motions. Measured (2026-12-14;
reference: the spline's pear-membrane at 48 spans, material and adaptive meshes agree to 7e-8
in tau_E = 1.22310e-2 s and 5e-11 in e = 1.38744049):

* sphere + 0.2 P_2, membrane, volume free (tau_E -> 1/18 tau as the amplitude vanishes): the
  spline at 12 and 24 spans gives tau_E = 5.61978e-2 tau both; the FEM at 24 elements with P2
  (material or adaptive mesh) tau_E within 5e-6 and 1.0e-4 of it but e locked 1.1e-7 and 1.3e-7
  above the sphere (1.8e-6 at 12: O(h^4)); material P2/2 tau_E 4.6e-4 (12: 1.9e-2) off, e
  3e-9 above; ALE ("normal") P2/2 at 12: tau_E 1.6e-5 off, e 3e-9 above.
* pear-membrane, 24 elements: P2 stalls with every mesh (material 2.4e-5, adaptive 1.6e-5
  above the reference e); P2/2 finishes with tau_E 2.0 % (ALE, no slip), 3.3 % (ALE with the
  spacing slip), 19 % (adaptive) and 80 % (material) above the reference. The e(t) of the ALE
  P2/2 runs sits 7e-7 (t = 0.1 s) to 3e-7 (t = 0.18 s) above the spline's: an energy offset
  that drifts within the fit window (whose low end is e - e_inf ~ 2e-7), which is what
  lengthens the fitted tau_E; the local decay time at the outputs agrees with the spline's to
  1e-3 up to t = 0.12 s. The offset is the discrete energy's dependence on the node
  distribution, which the keep-constrained (energy-neutral) slip never relaxes (the L2 flow's
  tangential friction does: pear-l2 at 24/24 differs from the spline by 4.3e-8 in e).

* pear-membrane, ALE P2/2 at 48 elements (214 s): tau_E = 1.22664e-2 s (2.9e-3 long; 24:
  3.3e-2), e 1.6e-8 above (24: 1.5e-7): the bias converges, about like h^3.4, so the 1e-4
  target would need several hundred elements. pear-membrane-free (the spline at 24 and 48
  spans: tau_E = 2.9007e-3 s both, 2.4e-5 apart; its local decay time falls monotonically to
  2.780 ms at the window's end, the sphere's linearised 1/(2 gamma_2) = tau/18 = 2.778 ms):
  ALE P2/2 tau_E 48 % long at 24 elements, 2.1 % at 48, the local decay time turning up again
  at the window's end (to 15 ms at 24, 3.1 ms at 48: the FEM's slow spurious tail).

Neither choice meets the issue's 1e-4 (tau) and 1e-8 (e) at 24 or 48 elements. Tried and
dropped (not in the code): an energy-descending tangential mesh slip (friction 1 and 1e-2,
its numerical dissipation counted in W: 2e-5 of W) made the sphere + 0.2 P_2 mode's tau_E
worse (12 elements, P2: 4.3 % and 6.6 % off instead of 1.2 %, the window's nonlinearity) and
did not lower its locked e (friction 1e-2 against the slip's softest stiffness, 5.5e-7 at 24
elements without the spacing functional, relaxes in ~2e4 tau). What does meet them: the
slaved parametrisation below.

Slaved parametrisation (``pressure = "P2+slaved"``, :class:`SlavedSlip`, material mesh): the
P2 velocity V (no spurious modes) plus a fast slip s of the parametrisation, U = V + s. The
statics' minimiser (E + P_s, P_s the node-spacing functional) is a stationary point of the P2
flow, so the flow only needs its parametrisation carried, fast, to where the discrete energy is
stationary under it. s = Sc a: Sc spans the 2N discrete reparametrisations (Hermite
interpolants of alpha x_u, :func:`reparametrisation_directions`: node positions AND tangent
lengths) plus two compensations (M^-1 dS/dx and a rigid z shift; with the volume M^-1 dV/dx)
that make dS/dx . s = 0 and d(int z dS)/dx . s = 0 exact; a is a Newton step per SLAVED_TIME on
E + P_s along Sc (its Hessian there, made positive definite). Derivation notes, measured:

* the unlock condition: at V = 0, s = 0 the gradient is orthogonal to ker L^T (P2 motions)
  and to Sc; [ker L^T, Sc] must span every area- and centroid-preserving motion (nfree - 2).
  It does (12, 24 elements: 46/48, 94/96). Without the compensations it is two short (44) and
  the sphere mode locked at e = 1 + 9.9e-7 (the Newton step on the missing two directions held
  all of it);
* the slip needs P_s (weight 1): E alone has no minimum in the reparametrisations (discrete
  sphere: softest slip stiffness 3e-4 at 12 elements, -1.3e-3 at 24; with P_s 0.041, 0.014);
* the slip must follow the curve: a slip constrained only by a weak normal condition
  (int (s . n)(v . n) dS = 0 for v in ker L^T, friction 1e-8 of mu, L2 metric) spans the
  right space but blew up within 1.4e-6 s (sphere mode, amplitude 0.2, 12 elements; the
  Jacobian of that slip on its span has rates down to -10/eps at the amplitude-0.01 initial
  state, while the reparametrisation slip's are all positive there, >= 0.078/eps); with the L2
  metric the reparametrisation slip (SLAVED_TIME 1e-4) ran 6.5e-3 s and then failed in a Radau
  step (stiffness ratio ~1e8: the L2 metric spreads the slip rates over 0.03..9e3 / eps); the
  Hessian metric makes them about 1/SLAVED_TIME;
* energy: dE/dt = -2 W - 2 W_slip, W_slip = -(1/2) dE/dx . s (:meth:`FemModel.observe`
  reports it, :meth:`FemModel.velocity_slip` supplies it to the driver, which integrates it
  as a second quadrature: the reported identity is E + Q + Q_slip = E(0), the W-only one
  ``energy_identity_error*_without_slip``). The initial state is slaved first
  (:meth:`SlavedSlip.slave`: 25 Newton steps at 12 elements, 2 at 24, e down by 1.4e-6 and
  8.8e-8 on the sphere mode), which removes the initial slip transient;
* what the slip costs: its directions are not exactly shape preserving (the normal velocity of
  one direction over its speed, unit sphere: node values 0.022, node slopes 0.075 at 16
  elements, first order in h), so under the quenched force the slaving also moves the shape
  at the mesh scale, fast. The initial slaving changed the shape by 4.4e-5 R0 and e by -1.0e-5
  (pear-membrane, 24 elements), 5.6e-5 R0 and -1.7e-5 (pear-membrane-free), and on the
  singular oblate-membrane start 4.3e-3 R0 and -3.5e-3 (not converged in 30 steps);
* the centroid: the slip keeps int z dS (not int s_z dS, the flow's translation column: a
  rigid shift cancelling the tangential slip's int s_z dS drifted pear-membrane-free by 8 R0/s);
* the slip's Hessian must be positive definite: on the quenched stomatocytes (c0 = 0.2 -> 0,
  v = 0.55, 24 elements) K of E + P_s has an eigenvalue -4.6 and the flipped Newton step runs
  away along it (the initial slaving lowered e by 2.6e-4 in 30 clamped steps and raised W from
  0.25 to 1.0e3). ``pressure = "P2+slaved+convex"`` raises the spacing weight by decades until
  K at the initial state is positive definite (:data:`SLAVED_CONVEX_SPACINGS`; 10 there: W
  0.253, e changed by 2.3e-7); the pears keep weight 1. Measured with it at 24/24 against the
  spline: verification.studies.crosscode.fem_settings. That negative direction was K's, not
  F's: K was the Hessian along straight lines, Sc^T H Sc, which misses the curvature of the
  reparametrisations (a direction's second-order part, S(v) b, against the unbalanced normal
  force) and of the constraints. Since 2026-12-25 K is the Hessian along the constrained
  reparametrisations (:meth:`SlavedSlip._curvature`; the former with the option "+straight"):
  the quenched stomatocyte's smallest eigenvalue at weight 1 is +1.4e-3 (24 elements), so
  "+convex" keeps weight 1, and the initial slaving converges in 4 Newton steps without a pole
  stiffness. A weight below 1 is definite too (0.1 at 24 elements, 0.01 at 64) but lets the
  discrete energy's own preference move the nodes: at 24 elements and weight 0.1 the slaving
  moved the DOFs by 0.044 and raised W 72-fold, and the slaved L2 flow (stomatocyte-l2) had
  a growing tangential mode (376 / tau), so :data:`SLAVED_CONVEX_SPACINGS` starts at 1;
* a non-finite flow (a Newton iterate's overflow in the KKT solve) is raised as
  FloatingPointError so the implicit step is retried (stomatocyte-membrane at 48 elements ended
  at t = 0.0747 s on a NaN in Radau's stage solve without it);
* the L2 flow alone (``pressure = "+slaved"``, no tension space) gets the artificial tangential
  friction :data:`vesicle_common.slip.SLAVED_L2_TANGENTIAL` mu_hat instead of mu_hat: the slip
  carries the parametrisation, and the friction's tangential velocity only pulls the nodes off
  its fixed point (at rest V = -s, W = -W_slip). No tension absorbs the tangential force, so
  the shape is at rest when n . U = 0, U = V + s (:meth:`FemModel.stationarity_residual`).

Measured (sphere + 0.2 P_2, membrane, volume free, to 0.06 s with outputs every 1e-3 s; the
spline on this scene: tau_E = 5.616944e-2 tau at 24 spans, 5.616941e-2 at 48, e_inf 1 +
5.2e-9 and 1 + 7e-11): 12 elements tau_E = 5.616979e-2 (6.7e-6 from the spline's 48), e_inf
1 + 6.9e-12 (the discrete sphere's own error: unlocked; P2 alone 1 + 1.8e-6), 21 s (P2 alone
4.3 s); 24 elements 5.616947e-2 (1.1e-6), e_inf 1 + 1.9e-12, 56 s; SLAVED_TIME 1e-4 instead
of 1e-3 changes tau_E by 4e-7. With outputs every 5e-4 s (the setting of the 5.61978e-2
above: the spline at 24 spans gives 5.619783e-2 there; the fitted tau_E moves by 5e-4 with the
sampling of the nonlinear window): 12 elements 5.619817e-2 (6.6e-6), 24 elements 5.619786e-2
(1.0e-6), identity per body interval 3.1e-7 at 24. Energy identity per body interval at 12
elements 5.0e-6 (outputs every 1e-3 s; the slip's share of the dissipation <= 2.6e-6 per
interval, 2.1e-6 of the total; 1.8e-6 with SLAVED_TIME 1e-4) with W alone; with the slip's
share integrated (the driver's second quadrature) 4.7e-11 (to 0.01 s). pear-membrane, 24
elements: tau_E = 1.223086e-2 s (1.1e-5 from the spline's 48 spans), e_inf 1.38744045708 (the
FEM statics' prolate at v = 0.8, 24 elements: 1.38744045708), final e 1.38744051339 (2.3e-8
above the spline's 1.38744049, the stopping rule on each solver's discretisation), identity per
body interval 1.1e-5 (slip share <= 7.7e-7), 92 s; 48 elements: tau_E = 1.223095e-2 s (4.0e-6),
e_inf 1.38744043313 (the statics at 48: 1.38744043313), final e 1.38744048945 (within the
spline's printed 1.38744049), identity per body interval 1.2e-6 with W alone, 1.1e-7 with the
slip's share added (<= 1.2e-6 per interval), 355 s (ALE P2/2: 214 s, tau_E 2.9e-3 long). Through
verification.studies.crosscode.run_case at 24/24 (spline spans / FEM elements):
pear-membrane-free tau_E 1.04e-4 apart (the spline's own 24/48: 2.4e-5; ALE P2/2 48 %), e
5.5e-9, shapes 5.7e-5 R0 (the initial slaving's), FEM 135 s; oblate-membrane tau_E 5.9e-5, e
6.1e-11 (material P2: 4.9e-6, ALE P2/2: 4.5e-8), shapes 4.3e-3 R0 at t = 0 (the initial
slaving), 3.9e-4 at 2.5e-3 s, 8.1e-5 at 7.5e-3 s, then below; FEM 251 s, identity per body
interval 6.7e-5 (the slip's energy in the cap pop-out). pear-membrane-stokes (membrane
viscosity and bulk fluid): the FEM's tau_E = 1.75231e-2 s at 16 elements, 1.75239e-2 at 24
(4.6e-5 apart), e 1.38744086 and 1.38744068 (its statics' minimiser at 24: 1.38744046), 220 s
and 262 s, identity per body interval 2.4e-4 and 1.3e-5; the spline at 16 and 24 spans
(degree 4): 1.98279e-2 and 1.76033e-2 s, e 1.38744895 and 1.38744115, so the pair differs by
11.6 % and 4.5e-3 in tau_E, 8.1e-6 and 4.7e-7 in e (shapes 3.3e-4 and 6.8e-5 R0); the spline
at 48 spans (115 s): 1.752404e-2 s, e 1.38744066179, against which the FEM at 24 is 8.9e-6 in
tau_E and 2.0e-8 in e (16 elements: 5.3e-5): the spline is the unconverged one at 16 and 24.
The FEM at 48 elements: tau_E = 1.752402e-2 s (1.2e-6 from the spline's 48), e
1.38744065785 (3.9e-9), e_inf 1.38744043312 (the statics at 48), identity per body interval
8.8e-7 (2.7e-8 with the slip's share), 641 s.

oblate-membrane (v = 0.7 discocyte, volume released, membrane viscosity alone) starts singular
in the continuum: the meridian is horizontal (z' = 0) on a circle r = 0.775 away from the
poles, and the axial sliding of the dimple cap inside it relative to the rim is not resisted by
membrane viscosity (the initial W grows with resolution in both solvers: spline 4.2e4, 2.1e5,
1.0e6 at 12, 24, 48 spans; FEM 3.0e5, 6.3e6 at 24, 48 elements). The cap pops out within ~3e-5
s, where the FEM takes steps down to 4.9e-12 s; the driver's collapse rule now asks the
geometry (vesicle_common.driver.COLLAPSE_SCALE: the smallest radius away from the poles stays
0.26-0.29 R0, the radius of curvature 0.33 R0; since 2026-12-25 only an interior minimum of r
counts as a neck) and lets the run go on. Measured (24 elements):
material P2 finishes with tau_E = 2.67991e-3 s (spline 24 and 48 spans: 2.67993e-3), e 4.9e-6
above the spline (locked); ALE P2/2 with tau_E = 2.74597e-3 s (2.5 % off), e 4.5e-8 above.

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
import scipy.linalg as sla
from numpy.polynomial import legendre
from threadpoolctl import threadpool_limits

from membrane_fem import functionals as fn
from membrane_fem.dynamics import Flow, FlowOperator
from membrane_fem.geometry import HermiteCurve, make_nodes
from membrane_fem.statics import classify, shape_metrics
from vesicle_common import driver
from vesicle_common.scenes import Scene, load
from vesicle_common.slip import SLAVED_L2_TANGENTIAL, convex_weight, null_combinations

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
        R = lambda t: np.ones_like(t)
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
#: relaxation time of the node distribution under the ALE slip (:func:`spacing_slip`), in the
#: flow's reduced time unit; None: no slip (the mesh moves with the normal velocity only)
MESH_RELAXATION_TIME = 1e-2
#: mesh = "adaptive": relaxation time of the node distribution toward the initial mesh's
#: arc-length fractions (reduced time; one viscous time, as the spline's MESH_RELAXATION)
ADAPTIVE_RELAXATION_TIME = 1.0


def keep_gradients(op, x, q=None) -> np.ndarray:
    """(ndof, 3): dE/dx, dS/dx, dV/dx at x (``op`` a FlowOperator: its tabulation and c0), the
    functionals whose rates the ALE mesh motion shares with the physical one
    (:func:`mesh_velocity`)."""
    q = op.curve.jet(x) if q is None else q
    v = fn.Jet1.variables(q)
    return np.array([op.tab.vector(fn.energy_density(v, c0=op.flow.c0).g),
                     op.tab.vector(fn.area_density(v).g),
                     op.tab.vector(fn.volume_density(v).g)]).T


def arc_length_fractions(op, x, q=None) -> np.ndarray:
    """(nodes,) arc length from the south pole to each node over the meridian's length."""
    q = op.curve.jet(x) if q is None else q
    a = np.sqrt(q[1] ** 2 + q[4] ** 2)
    S = np.concatenate([[0.0], np.cumsum(np.sum(a * op.tab.dx, axis=1))])
    return S / S[-1]


def spacing_slip(op, x, q=None, time: float | None = None, target=None) -> np.ndarray:
    """Tangential mesh velocity T (nelems, nqp) that relaxes the node distribution toward arc
    lengths proportional to the node spacing in u (s(u_k) = u_k at every node k, the
    statics' node-spacing parametrisation, :mod:`membrane_fem.statics`): at node k the arc
    length from the south pole S_k should be L u_k (L the meridian's length); T is the nodal
    mismatch (L u_k - S_k) / ``time`` interpolated linearly on each element (zero at the poles).
    ``time`` in the flow's reduced time unit (default :data:`MESH_RELAXATION_TIME`);
    ``target`` (nodes,) other fractions to relax toward instead of u_k (mesh = "adaptive": the
    initial mesh's, :func:`arc_length_fractions`)."""
    time = MESH_RELAXATION_TIME if time is None else time
    q = op.curve.jet(x) if q is None else q
    a = np.sqrt(q[1] ** 2 + q[4] ** 2)
    le = np.sum(a * op.tab.dx, axis=1)  # (nelems,) element arc lengths
    S = np.concatenate([[0.0], np.cumsum(le)])
    mismatch = S[-1] * (op.curve.nodes if target is None else np.asarray(target)) - S
    mismatch[[0, -1]] = 0.0
    xi = op.curve.basis.X[0]
    return (mismatch[:-1, None] * (1.0 - xi)[None, :] + mismatch[1:, None] * xi[None, :]) / time


def mesh_velocity(op, x, V, weight: float = MESH_TANGENTIAL_WEIGHT, keep=None, slip=None,
                  rates=None, material: bool = False):
    """ALE DOF velocity U (ndof,) for the physical velocity V (ndof,).

    U minimises (1/2) int ((U - V) . n)^2 dS + (weight/2) int (U . t - T)^2 dS over the free
    DOFs (pole regularity built in), T = ``slip`` (nelems, nqp) a target tangential velocity
    (default 0; :func:`spacing_slip`); with ``material`` (mesh = "adaptive") the tangential
    target is V . t + T instead: the nodes follow the material and slide by T only. Subject to
    G^T U = G^T V, G = ``keep`` (ndof, k)
    (default: none; ``rates`` (k,) replaces G^T V as the right-hand side). With G = [dE/dx,
    dS/dx, dV/dx] (:func:`keep_gradients`) the mesh motion
    changes E, S and V at the rates of the physical motion, so dE/dt = dE/dx . U = dE/dx . V =
    -2 W holds exactly for the integrated (mesh) state, and area and volume are kept to first
    order, whatever the slip. The KKT system [[A, G], [G^T, 0]] [U; nu] = [Dn V + weight b;
    G^T V], A = Dn + weight Dt, Dn = int (n .)(n .) dS, Dt = int (t .)(t .) dS
    (:func:`membrane_fem.dissipation.l2_coefficients`), b = int T (t .) dS, is solved with a
    symmetric diagonal equilibration (slope DOFs scale like h)."""
    from membrane_fem.dissipation import l2_coefficients

    q = op.curve.jet(x)
    fr = op.curve.free
    Dn = op.tab.matrix(l2_coefficients(q, 1.0, 0.0))[np.ix_(fr, fr)]
    Dt = op.tab.matrix(l2_coefficients(q, 0.0, 1.0))[np.ix_(fr, fr)]
    A = Dn + weight * Dt
    G = np.zeros((fr.size, 0)) if keep is None else np.asarray(keep)[fr].reshape(fr.size, -1)
    n, m = G.shape
    b = Dn @ V[fr]
    if material:
        b = b + weight * (Dt @ V[fr])
    if slip is not None:
        r, dr, dz = q[0], q[1], q[4]
        w = 2.0 * np.pi * r * slip  # T dS / (a du) times a: T (t . ) dS = T (r', z') 2 pi r du
        Gs = np.zeros((6,) + r.shape)
        Gs[0], Gs[3] = w * dr, w * dz
        b = b + weight * op.tab.vector(Gs)[fr]
    s = np.empty(n + m)
    s[:n] = 1.0 / np.sqrt(np.diag(A))
    if m:
        s[n:] = 1.0 / np.linalg.norm(s[:n, None] * G, axis=0)
    K = np.zeros((n + m, n + m))
    K[:n, :n] = A
    K[:n, n:] = G
    K[n:, :n] = G.T
    K *= s[:, None] * s[None, :]
    rhs = s * np.concatenate([b, G.T @ V[fr] if rates is None else np.asarray(rates, float)])
    sol = s * np.linalg.solve(K, rhs)
    U = np.zeros_like(V)
    U[fr] = sol[:n]
    return U


# ------------------------------------------------------------------------------ slaved parametrisation
#: pressure = "P2+slaved": the slip's friction, in the flow's reduced time unit (the slip relaxes
#: the parametrisation in about this time; measured: tau_E of the sphere mode the same to 4e-7
#: at 1e-3 and 1e-4, module doc)
SLAVED_TIME = 1e-3
#: the suffix of ``pressure`` that turns the slaved slip on ("P2+slaved")
SLAVED_SUFFIX = "+slaved"
#: weight of the node-spacing functional (:func:`membrane_fem.functionals.spacing_penalty`) in
#: the slip's energy: it holds the node positions, as in the statics (without it the discrete
#: sphere's softest slip mode has a stiffness of 3e-4 at 12 elements, -1e-3 at 24: no minimum)
SLAVED_SPACING = 1.0
#: eigenvalues of the slip's Hessian below this fraction of the largest are raised to it (and
#: negative ones flipped) so that the slip metric is positive definite. A floored direction
#: relaxes |eigenvalue| / floor times slower than 1 / SLAVED_TIME, so the floor only guards
#: round-off. Measured on stomatocyte-membrane (P2/2+slaved+convex, spacing weight 10): the
#: softest slip directions at the end are node-slope (tangent-length) changes, which the
#: spacing functional does not see, eigenvalues 1.6e-5 to 1.9e-3 against a largest of 6.7e5
#: (64 elements). The former floor 1e-6 raised them to 0.67 and the flow crept along them (e
#: from 3.94e-8 to 3.74e-8 above the reference between 0.45 and 2.2 s, 3966 steps, W_slip ~
#: -W; fitted tau_E 0.02556 s). With 1e-12 and SLAVED_POLE_STIFFNESS the 64-element run ends
#: at energy_tol 1e-12 (1309 steps, 1079 s) at e_ref + 3.749e-8, the FEM statics' minimiser on
#: the flow's mesh (spacing weight 10: 3.75e-8), fitted tau_E 0.024582 s; at 48 elements (the
#: stiffness scaled by K's largest eigenvalue instead of its largest diagonal entry) 450
#: steps, 288 s, e_ref + 1.5755e-7 (the flow-mesh minimiser 1.5752e-7), tau_E 0.024874 s
SLAVED_FLOOR = 1e-12
#: the two pole slope directions (the tangent lengths at the poles) are near-null and
#: indefinite directions of the slip's Hessian on a quenched start: at floor 1e-12 the initial
#: slaving of stomatocyte-membrane ran along them (30 steps without converging, the shape moved
#: by 1.0e-4 R0 near the south pole at 48, 64 and 96 elements, W 0.249 -> 1.8). Dropping them
#: locks the membrane flow (the sphere mode at 12 elements ends 1 + 5.9e-8 instead of 1 +
#: 8.7e-11: [ker L^T, Sc] is two short). Instead the slip's metric gets this stiffness, a
#: fraction of the largest diagonal entry of K, along the pole slope DOFs: a metric term only,
#: it does not move the slip's fixed point. Measured at 48 elements: the initial slaving
#: converges in 3 steps and moves the shape by 4.7e-6 R0 (the same at 1e-4). The flow's slip
#: keeps it too, unless the option "+fastpoles" gives it :data:`SLAVED_FLOW_POLE_STIFFNESS`.
#: All of this is the straight-line Hessian's ("+straight"). Along the constrained
#: reparametrisations (the default since 2026-12-25, :meth:`SlavedSlip._curvature`) the pole
#: slope directions are definite and the initial slaving takes no pole stiffness: it converges
#: in 4 Newton steps on stomatocyte-membrane at 24 elements (the slip's velocity 7e-8 left,
#: against 5.4e-3 after 30 steps with this stiffness) and in 3 at 64. The flow's slip keeps
#: this one: without any (64 elements, P2+slaved+convex) the steps fell to 5e-4 tau, 1180
#: steps to t = 0.92 tau against 666 for the whole run with it
SLAVED_POLE_STIFFNESS = 1e-6
#: the pole stiffness of the flow's slip with the option "+fastpoles" (pressure
#: "+slaved+convex+fastpoles"; without it the flow keeps SLAVED_POLE_STIFFNESS). A metric
#: stiffness b along a direction where K is k slows the slip there from 1 / SLAVED_TIME to
#: about k / (k + b) / SLAVED_TIME. With the slaving's 1e-6 the two pole slope directions relax
#: at rates of the L2 flow's shape modes: on stomatocyte-l2 at 48 elements the slaved flow's
#: Jacobian at its end state had two tangential modes (normal share 0.002 and 0.000) at 9.9
#: and 16 / tau beside the slowest shape mode's 10.47, and the fitted tau_E was 1.5e-2 above
#: the spline's at 48 and 64 elements (4.811e-4 / 4.809e-4 s against 4.7396e-4 at 128 spans;
#: the slip did 9.9e-5 / -1.6e-4 of the dissipation). The two modes at 1e-7 / 1e-8 / 0: 92
#: and 127 / 457 and over 567 / over 557 / tau. Measured at 64 elements (energy_tol 1e-12):
#: 1e-8 and 0 both fit tau_E 4.75113e-4 s (1.1e-3 from the spline's own 64 spans, 4.7460e-4;
#: the slip's share 2.4e-5 / 2.3e-5), in 903 / 1862 steps (694 / 1121 s): without any stiffness a
#: near-null direction of K (eigenvalue 9e-7 of 5e5, 4 % on the pole rows) stiffens the flow.
#: Why it is an option, not the default (measured 2026-12-24):
#: - stomatocyte-l2-free at 24 elements (the slaved L2 flow) passes its retraction at 0.9 ms
#:   with 1e-6 and collapses there with 1e-7 and 1e-8 (step-size collapse at 0.889 ms,
#:   smallest radius 0.077 R0, smallest radius of curvature 0.20 R0: not a pinch);
#: - stomatocyte-membrane at 64 elements (P2/2, energy_tol 1e-12) is slow with it: tau_E
#:   0.0245816 s with 1e-8 against 0.024582 s with 1e-6 (its shape rate 1.02 / tau lies well
#:   below the pole modes' either way), but 3443 steps and 1784 s against 1309 and 1079 s; with
#:   0 it crawled (steps 4e-5 tau at t = 0.57 tau after 1593 steps).
#: A term of the slip's functional that sees the node slopes (the spacing functional does not)
#: would make these directions stiff by itself; not built
SLAVED_FLOW_POLE_STIFFNESS = 1e-8
#: the option after SLAVED_SUFFIX (and "+convex") that gives the flow's slip
#: SLAVED_FLOW_POLE_STIFFNESS instead of the slaving's SLAVED_POLE_STIFFNESS
SLAVED_FAST_POLES = "+fastpoles"
#: Newton iterations of the initial slaving (the initial state's parametrisation is carried to
#: the slaved one before the flow starts; its shape changes only by the slip's weak normal part)
SLAVED_INITIAL_ITERATIONS = 30
#: pressure = "P2+slaved+convex": the spacing weight is the first of these for which the
#: slip's Hessian K (on its directions, at the initial state and the flow's c0) is positive
#: definite (:meth:`SlavedSlip.convex_spacing`). Measured at 24 elements, smallest eigenvalue
#: of K at the initial state with weights 1 / 10: the pears (membrane, -free, -stokes) 2.6e-3
#: (weight 1 kept), stomatocyte-membrane-free 1.1e-4 (kept), oblate-membrane -1.3e-2 / 1.1e-3,
#: the quenched stomatocytes (c0 = 0.2 -> 0: -membrane, -stokes, -membrane-stokes) -4.6 /
#: 8.5e-4. With a negative direction the slip's Newton step (|eigenvalue|) runs away along
#: it: the initial slaving of stomatocyte-membrane at weight 1 lowered e by 2.6e-4 in 30
#: clamped steps without converging and raised W from 0.25 to 1.0e3 (weight 10: e by 2.3e-7)
SLAVED_CONVEX_SPACINGS = (1.0, 10.0, 100.0, 1000.0)
#: the suffix after SLAVED_SUFFIX that chooses the spacing weight so (pressure "P2+slaved+convex")
SLAVED_CONVEX = "+convex"
#: the option after SLAVED_SUFFIX that gives the slip the Hessian of F along straight lines
#: (``SlavedSlip(curvature=False)``, the slip before 2026-12-25, with SLAVED_POLE_STIFFNESS)
#: instead of along the constrained reparametrisations
SLAVED_STRAIGHT = "+straight"


def node_second_derivatives(curve) -> np.ndarray:
    """(nodes, nfield) linear map of one field's DOFs to its d2/du2 at each node, the mean of
    the two adjacent elements' (one-sided at the poles; the cubic's x'' jumps at a node)."""
    h = np.diff(curve.nodes)
    nn = curve.nodes.size
    val, slo = curve.r_value, curve.r_slope  # field-local indices (the z field: + nfield)
    D = np.zeros((nn, curve.nfield))
    cnt = np.zeros(nn)
    e = np.arange(nn - 1)
    # x''(1) of element e (its right end, node e + 1) and x''(0) (its left end, node e)
    for node, c in ((e + 1, (6.0, 2.0, -6.0, 4.0)), (e, (-6.0, -4.0, 6.0, -2.0))):
        for dof, ci, p in ((val[e], c[0], 2), (slo[e], c[1], 1), (val[e + 1], c[2], 2),
                           (slo[e + 1], c[3], 1)):
            np.add.at(D, (node, dof), ci / h**p)
        np.add.at(cnt, node, 1.0)
    return D / cnt[:, None]


def reparametrisation_directions(curve, x, D2=None) -> np.ndarray:
    """(ndof, 2 N): the Hermite interpolants of alpha x_u, x_u = dx/du, for alpha the cubic
    Hermite basis functions that vanish at the poles (N - 1 interior node values, N + 1 node
    slopes): the infinitesimal reparametrisations u -> u + alpha(u) of the discrete curve. At
    node k the value function moves (x_k, x'_k) by (x'_k, x''_k) (x'' the two-sided mean,
    :func:`node_second_derivatives`), the slope function by (0, x'_k). Linear in x; pole
    regularity is kept (r = 0 and z' = 0 at the poles are not touched)."""
    D2 = node_second_derivatives(curve) if D2 is None else D2
    nf, nn = curve.nfield, curve.nodes.size
    val, slo = curve.r_value, curve.r_slope
    inner = np.arange(1, nn - 1)
    out = np.zeros((curve.ndof, inner.size + nn))
    for off in (0, nf):
        xf = x[off:off + nf]
        xs = xf[slo]  # x'_k
        xss = D2 @ xf  # x''_k
        j = np.arange(inner.size)
        out[off + val[inner], j] = xs[inner]
        out[off + slo[inner], j] = xss[inner]
        out[off + slo, inner.size + np.arange(nn)] = xs
    return out


def reparametrisation_derivatives(curve, w, c, D2=None) -> tuple[np.ndarray, np.ndarray]:
    """The two contractions of :func:`reparametrisation_directions`' S(x) that its
    linearisation needs, S being linear in x: (d(S(x)^T w)/dx (2N, ndof), d(S(x) c)/dx
    (ndof, ndof)) for a fixed w (ndof,) and c (2N,); independent of x."""
    D2 = node_second_derivatives(curve) if D2 is None else D2
    nf, nn = curve.nfield, curve.nodes.size
    val, slo = curve.r_value, curve.r_slope
    inner = np.arange(1, nn - 1)
    ni = inner.size
    Aw = np.zeros((ni + nn, curve.ndof))
    Bc = np.zeros((curve.ndof, curve.ndof))
    ci, cs = c[:ni], c[ni:]
    j = np.arange(ni)
    for off in (0, nf):
        # direction j of inner node i: (x_i, x'_i) += (x'_i, x''_i); slope direction k: x'_k += x'_k
        Aw[j, off + slo[inner]] += w[off + val[inner]]
        Aw[:ni, off:off + nf] += w[off + slo[inner]][:, None] * D2[inner]
        Aw[ni + np.arange(nn), off + slo] += w[off + slo]
        Bc[off + val[inner], off + slo[inner]] += ci
        Bc[off + slo[inner], off:off + nf] += ci[:, None] * D2[inner]
        Bc[off + slo, off + slo] += cs
    return Aw, Bc


class SlavedSlip:
    """The parametrisation's slip of pressure = "P2+slaved": the DOF velocity is U = V + s, V
    the physical (P2) velocity, s a fast relaxation of the parametrisation toward where the
    discrete energy is stationary under it (module doc).

    s = Sc a, Sc (nfree, 2N) the reparametrisation directions (:func:`reparametrisation_
    directions`) plus small compensations (the L2 representatives M^-1 dS/dx, M^-1 dV/dx and,
    with the translation constraint, a rigid z shift) combined so that dS/dx . s = 0 (and
    dV/dx . s = 0, d(int z dS)/dx . s = 0) exactly; a minimises (time/2) a^T K a +
    dF/dx . Sc a, F = E + ``spacing`` P_s, K the Hessian of F along the constrained
    reparametrisations (``curvature``, :meth:`_curvature`; along straight lines, Sc^T H Sc,
    with ``curvature = False``) with a stiffness along the pole slope DOFs (``pole_stiffness``
    in the initial slaving: none with ``curvature``, :data:`SLAVED_POLE_STIFFNESS` without;
    ``flow_pole_stiffness`` in the flow, default :data:`SLAVED_POLE_STIFFNESS`,
    :data:`SLAVED_FLOW_POLE_STIFFNESS` with "+fastpoles"), made positive definite
    (:data:`SLAVED_FLOOR`):
    a Newton step per ``time`` (reduced). Then dE/dt = -2 W - 2 W_slip with W_slip =
    -(1/2) dE/dx . s (:meth:`FemModel.observe`; the driver integrates it, :meth:`FemModel.
    velocity_slip`)."""

    #: where K is floored (an eigenvalue below SLAVED_FLOOR of the largest, or negative),
    #: :meth:`linearisation` holds the floor's change of K fixed (True) or gives no Jacobian
    #: (False: the integrator takes differences)
    floored_jacobian = True

    def __init__(self, op, volume: bool, time: float | None = None,
                 spacing: float | None = None, floor: float | None = None,
                 pole_stiffness: float | None = None, flow_pole_stiffness: float | None = None,
                 curvature: bool = True):
        self.op, self.curve, self.volume = op, op.curve, volume
        #: K along the constrained reparametrisations (True, :meth:`_curvature`) or along the
        #: straight directions (False: the Hessian of F alone, as before 2026-12-25)
        self.curvature = curvature
        self.time = SLAVED_TIME if time is None else time
        self.spacing = SLAVED_SPACING if spacing is None else spacing
        self.floor = SLAVED_FLOOR if floor is None else floor
        # the initial slaving's (slave) and the flow's (__call__) pole stiffness
        if pole_stiffness is None:  # the curvature term makes K definite along them itself
            pole_stiffness = 0.0 if curvature else SLAVED_POLE_STIFFNESS
        self.pole_stiffness = pole_stiffness
        self.flow_pole_stiffness = (SLAVED_POLE_STIFFNESS if flow_pole_stiffness is None
                                    else flow_pole_stiffness)
        free = {int(d): i for i, d in enumerate(self.curve.free)}
        self._pole_rows = [free[int(self.curve.r_slope[0])], free[int(self.curve.r_slope[-1])]]
        self.D2 = node_second_derivatives(self.curve)
        self.ez = np.zeros(self.curve.ndof)
        self.ez[self.curve.z_value] = 1.0

    def directions(self, x, q=None, G=None):
        """(Sc (nfree, 2N), constraint gradients (nfree, k))."""
        Sf, C = self.frame(x, q, G)
        return Sf @ null_combinations(Sf, C), C

    def frame(self, x, q=None, G=None):
        """(Sf (nfree, 2N + k), C (nfree, k)): the reparametrisation directions and the
        compensations before the constraints are imposed, and the constraint gradients; the
        slip's directions are Sf's combinations with C^T Sf c = 0 (:meth:`directions`)."""
        from membrane_fem.dissipation import l2_coefficients

        op, fr = self.op, self.curve.free
        q = self.curve.jet(x) if q is None else q
        if G is None:
            v = fn.Jet1.variables(q)
            C = [op.tab.vector(fn.area_density(v).g)[fr]]
            if self.volume:
                C.append(op.tab.vector(fn.volume_density(v).g)[fr])
        else:
            C = [G[fr, 1]] + ([G[fr, 2]] if self.volume else [])
        S = reparametrisation_directions(self.curve, x, self.D2)[fr]
        M = op.tab.matrix(l2_coefficients(q, 1.0, 1.0))[np.ix_(fr, fr)]
        comp = list(sla.cho_solve(sla.cho_factor(M), np.array(C).T).T)
        if op.flow.translation:
            # the rate of the centroid int z dS, not int s_z dS (the flow's translation
            # column): a tangential slip has int s_z dS != 0 and a rigid shift cancelling it
            # drifted the pear 8 R0/s (pear-membrane-free, 24 elements)
            C.append(op.tab.vector(fn.zmoment_density(fn.Jet1.variables(q)).g)[fr])
            comp.append(self.ez[fr])
        return np.hstack([S, np.array(comp).T]), np.array(C).T

    def _derivatives(self, x, q=None, spacing=None):
        """(dE/dx, dF/dx, d2F/dx2) on the free DOFs, F = E + spacing P_s (``spacing`` default
        ``self.spacing``)."""
        from membrane_fem.functionals import Jet2

        op, fr, curve = self.op, self.curve.free, self.curve
        spacing = self.spacing if spacing is None else spacing
        q = curve.jet(x) if q is None else q
        e = fn.energy_density(Jet2.variables(q), c0=op.flow.c0)
        # the gradient in extended precision, the flow's force's (dynamics.energy_gradient)
        gE = op.energy_gradient(x)
        g, H = gE, op.tab.matrix(e.h)
        if spacing:
            _, gs, Hs, gL = fn.spacing_penalty(curve, x, tab=op.tab)
            g = g + spacing * gs
            H = H + spacing * (Hs - 2.0 * np.outer(gL, gL))
        return gE[fr], g[fr], H[np.ix_(fr, fr)]

    def _constraint_densities(self, q) -> list:
        """The constraints of :meth:`frame` (area, volume if constrained, int z dS with the
        translation constraint), in C's column order, as second-order jets of their densities."""
        from membrane_fem.functionals import Jet2

        J2 = Jet2.variables(q)
        dens = [fn.area_density] + ([fn.volume_density] if self.volume else [])
        if self.op.flow.translation:
            dens.append(fn.zmoment_density)
        return [d(J2) for d in dens]

    def _constraint_hessians(self, q) -> list:
        """The Hessians (nfree, nfree) of the constraints of :meth:`frame`, in C's order."""
        fr, tab = self.curve.free, self.op.tab
        return [tab.matrix(j.h)[np.ix_(fr, fr)] for j in self._constraint_densities(q)]

    def _constraint_hessian_sum(self, q, weights) -> np.ndarray:
        """sum_k weights_k Hess C_k (nfree, nfree), assembled once (the slip's hot path)."""
        fr = self.curve.free
        h = sum(w * j.h for w, j in zip(weights, self._constraint_densities(q)))
        return self.op.tab.matrix(h)[np.ix_(fr, fr)]

    def _curvature(self, x, Sf, C, g, HC=None, parts: bool = False, q=None):
        """(p, p), in the frame's coordinates: what the second-order path adds to Sf^T H Sf,
        so that K = N^T (Sf^T H Sf + this) N is the Hessian of F along the constrained
        reparametrisations rather than along straight lines (H, g F's Hessian and gradient on
        the free DOFs, HC the constraints' Hessians).

        A slip direction v = Sf b is the first-order part of a path x + eps v + eps^2 w / 2
        that reparametrises (w_rep = S(S(x) b_r) b_r, S linear in x: the composition of the
        discrete reparametrisation with itself) and keeps the constraints to second order (w =
        w_rep + R beta, R the compensations, C^T w = -v^T Hess C v). Then d2F/deps2 = v^T (H -
        sum_k mu_k Hess C_k) v + g_L . w_rep, mu = (R^T C)^-1 R^T g, g_L = g - C mu (the
        compensations' own derivative is left out; they carry little of a slip direction).
        Along exact reparametrisations the continuum E is constant, so its part of this Hessian
        is a discretisation error and F's is about the spacing functional's; the straight-line
        Hessian Sc^T H Sc misses -g_L . w_rep, which is of the order of the (unbalanced) normal
        force: at the quenched stomatocyte-membrane start (24 elements) its smallest eigenvalue
        is -22.6 without the spacing functional and -22.0 with weight 0.01, against -1.1e-3 and
        +3.3e-4 with this term (64 elements: -10.1, -9.7 against -8.3e-5, +4.3e-6; the relaxed
        end state -0.24, -0.16 against -9.0e-5, +2.7e-6). Without ``HC`` the sum
        sum_k mu_k Hess C_k is assembled at once from the jet ``q``. With ``parts`` returns
        (that, mu, g_L on the free DOFs, sum_k mu_k Hess C_k)."""
        fr = self.curve.free
        k = C.shape[1]
        ns = Sf.shape[1] - k
        R = Sf[:, ns:]
        mu = np.linalg.solve(R.T @ C, R.T @ g)
        gL = np.zeros(self.curve.ndof)
        gL[fr] = g - C @ mu
        Aw, _ = reparametrisation_derivatives(self.curve, gL, np.zeros(ns), self.D2)
        G = np.zeros((Sf.shape[1],) * 2)
        G[:ns] = Aw[:, fr] @ Sf
        Hmu = (self._constraint_hessian_sum(self.curve.jet(x) if q is None else q, mu)
               if HC is None else sum(m * h for m, h in zip(mu, HC)))
        Kc = 0.5 * (G + G.T) - Sf.T @ (Hmu @ Sf)
        return (Kc, mu, gL[fr], Hmu) if parts else Kc

    def _stiffness(self, x, q=None, G=None, spacing=None):
        """(Sc, dE/dx on the free DOFs, dF/dx . Sc, K): the slip's directions, gradients and
        Hessian of F = E + spacing P_s on them (``spacing`` default ``self.spacing``; along
        the constrained reparametrisations with ``curvature``, :meth:`_curvature`)."""
        q = self.curve.jet(x) if q is None else q
        Sf, C = self.frame(x, q, G)
        N = null_combinations(Sf, C)
        Sc = Sf @ N
        gE, g, H = self._derivatives(x, q, spacing)
        K = Sc.T @ H @ Sc
        if self.curvature:
            K = K + N.T @ self._curvature(x, Sf, C, g, q=q) @ N
        return Sc, gE, Sc.T @ g, K

    def _pole_coefficient(self, K, Sc, pole) -> float:
        """b of the metric stiffness b B^T B along the pole slope DOFs (B = their rows of Sc):
        ``pole`` times K's largest diagonal entry over B's largest squared row."""
        if not pole:
            return 0.0
        B = Sc[self._pole_rows]
        return (pole * float(np.abs(np.diag(K)).max())
                / max(float(np.max(np.sum(B * B, axis=1))), 1e-300))

    def convex_spacing(self, x, weights=SLAVED_CONVEX_SPACINGS) -> tuple[float, list]:
        """(the first spacing weight in ``weights`` whose slip Hessian K at x is positive
        definite, else the last; [(weight, smallest eigenvalue of K)] of those tried)."""
        return convex_weight(weights, lambda w: self._stiffness(x, spacing=w)[3])

    def __call__(self, x, q=None, G=None, time=None, pole_stiffness=None):
        """(s (ndof,), W_slip) at x; ``time`` overrides the relaxation time (1: a Newton step),
        ``pole_stiffness`` the flow's (``flow_pole_stiffness``; :meth:`slave` passes its own)."""
        fr, curve = self.curve.free, self.curve
        Sc, gE, gS, K = self._stiffness(x, q, G)
        K = 0.5 * (K + K.T)
        b = self._pole_coefficient(
            K, Sc, self.flow_pole_stiffness if pole_stiffness is None else pole_stiffness)
        if b:
            B = Sc[self._pole_rows]
            K = K + b * (B.T @ B)
        lam, Q = np.linalg.eigh(K)
        lam = np.maximum(np.abs(lam), self.floor * np.abs(lam).max())
        a = -(Q @ ((Q.T @ gS) / lam)) / (self.time if time is None else time)
        s = np.zeros(curve.ndof)
        s[fr] = Sc @ a
        return s, -0.5 * float(gE @ s[fr])

    def linearisation(self, x, q=None):
        """(s (ndof,), W_slip, J (nfree, nfree)): the flow's slip (:meth:`__call__`) and its
        exact Jacobian ds/dx on the free DOFs. Where the slip's Hessian K is floored (its
        |eigenvalue| or :data:`SLAVED_FLOOR` acts) the floor's change of K is held fixed in the
        frame, which gives the same s and an approximate J (measured 4e-2 relative on an
        indefinite K, its fastest rates within 1 %; test_jacobian.py), or, with
        ``floored_jacobian = False``, J = None (the caller takes differences). Measured: the
        stomatocyte-l2 start at 128 elements is floored (smallest eigenvalue at the floor).

        Basis free: s = Sf c with c, nu solving the slip's KKT system in the frame
        (:meth:`frame`) [[Kf, A^T], [A, 0]] [c; nu] = [-Sf^T g / time; 0], Kf = Sf^T H Sf +
        b Sf_p^T Sf_p (H, g the Hessian and gradient of F = E + spacing P_s, b the pole
        stiffness's coefficient as in :meth:`__call__`, Sf_p the pole slope rows), A = C^T Sf;
        the same s as the null-space form when K is positive definite. Its derivative, with
        dSf from :func:`reparametrisation_derivatives` (S linear in x) and the compensations'
        d(M^-1 C_k) = M^-1 (Hess C_k - d(M z_k)/dx), z_k = M^-1 C_k (the mass matrix's
        derivative by :func:`membrane_fem.dynamics.coefficient_derivative`), d(H s)/dx the
        central difference of H along s (third derivatives are symmetric), and the
        constraints' Hessians Hess C_k from their densities' jets. The pole stiffness's
        coefficient b is held at its value at x (its x dependence, through K's largest diagonal
        entry in the null-space basis, is left out: measured 2.5e-4 of J with the slaving's
        1e-6, 1.8e-6 with the flow's 1e-8, against 8.7e-7 without; test_jacobian.py). With
        ``curvature`` Kf carries :meth:`_curvature`'s term Kc and the right-hand side its
        derivative at fixed c (:meth:`_curvature_derivative`); holding it fixed instead
        left J 1.77 off far from the slip's rest and 1.6e-4 / 2.8e-4 off at the slaved mode
        scene's start (membrane / L2), where Radau then took more evaluations with the model
        Jacobian than with differences."""
        from membrane_fem.dissipation import l2_coefficients
        from membrane_fem.dynamics import coefficient_derivative

        fr, curve, tab = self.curve.free, self.curve, self.op.tab
        q = curve.jet(x) if q is None else q
        Sf, C = self.frame(x, q)
        N = null_combinations(Sf, C)
        Sc = Sf @ N

        gE, g, H = self._derivatives(x, q)
        HC = self._constraint_hessians(q)
        Kf = Sf.T @ H @ Sf
        if self.curvature:
            Kc, mu, gL, Hmu = self._curvature(x, Sf, C, g, HC, parts=True)
            Kf = Kf + Kc
        K = N.T @ Kf @ N
        K = 0.5 * (K + K.T)
        pr = self._pole_rows
        b = self._pole_coefficient(K, Sc, self.flow_pole_stiffness)
        if b:
            K = K + b * (Sc[pr].T @ Sc[pr])
        lam, Q = np.linalg.eigh(K)
        p, k, n, t = Sf.shape[1], C.shape[1], fr.size, self.time
        Sp = Sf[pr]
        Kf = Kf + b * (Sp.T @ Sp)
        floored = lam <= self.floor * np.abs(lam).max()
        if floored.any():
            if not self.floored_jacobian:
                return (*self(x, q), None)
            # the floor's change of K, Q diag(|lam|_floored - lam) Q^T, held fixed in the frame
            d = np.maximum(np.abs(lam), self.floor * np.abs(lam).max()) - lam
            NQ = N @ Q[:, floored]
            Kf = Kf + (NQ * d[floored]) @ NQ.T
        A = C.T @ Sf
        Mk = np.zeros((p + k, p + k))
        Mk[:p, :p] = 0.5 * (Kf + Kf.T)
        Mk[:p, p:] = A.T
        Mk[p:, :p] = A
        lu = sla.lu_factor(Mk, check_finite=False)
        sol = sla.lu_solve(lu, np.concatenate([-(Sf.T @ g) / t, np.zeros(k)]), check_finite=False)
        c, nu = sol[:p], sol[p:]
        sv = Sf @ c  # the slip on the free DOFs
        # the compensations' derivatives (HC: the constraints' Hessians, above)
        M = tab.matrix(l2_coefficients(q, 1.0, 1.0))[np.ix_(fr, fr)]
        Mf = sla.cho_factor(M)
        ns = p - k  # Sf's reparametrisation columns; then the compensations (and ez)
        dcomp = []  # d(M^-1 C_k)/dx, (nfree, nfree), for the compensations built from M
        for i in range(2 if self.volume else 1):  # M^-1 dS/dx (and M^-1 dV/dx)
            z = np.zeros(curve.ndof)
            z[fr] = Sf[:, ns + i]
            dMz = tab.matrix(coefficient_derivative(lambda qq: l2_coefficients(qq, 1.0, 1.0),
                                                    q, curve.jet(z)))[np.ix_(fr, fr)]
            dcomp.append(sla.cho_solve(Mf, HC[i] - dMz))
        Ps = np.zeros(n)
        Ps[pr] = sv[pr]
        w = g / t + H @ sv + C @ nu + b * Ps  # the frozen vector of d(Sf^T w)/dx
        wf = np.zeros(curve.ndof)
        wf[fr] = w
        Aw, Bc = reparametrisation_derivatives(curve, wf, c[:ns], self.D2)

        def dframe(v, Av=None):  # d(Sf^T v)/dx at fixed v (p, nfree)
            if Av is None:
                vf = np.zeros(curve.ndof)
                vf[fr] = v
                Av = reparametrisation_derivatives(curve, vf, c[:ns], self.D2)[0]
            out = np.zeros((p, n))
            out[:ns] = Av[:, fr]
            for i, dz in enumerate(dcomp):
                out[ns + i] = dz.T @ v
            return out

        dSw = dframe(w, Aw)
        dSc = Bc[np.ix_(fr, fr)]
        for i, dz in enumerate(dcomp):
            dSc = dSc + c[ns + i] * dz
        dCs = np.array([sv @ h for h in HC])  # d(C^T s)/dx at fixed s
        es = 1e-6 / max(float(np.abs(sv).max()), 1e-300)
        xp, xm = x.copy(), x.copy()
        xp[fr] += es * sv
        xm[fr] -= es * sv
        dHs = (self._derivatives(xp)[2] - self._derivatives(xm)[2]) / (2.0 * es)
        Hnu = sum(nk * h for nk, h in zip(nu, HC))
        dSp = np.zeros_like(dSc)
        dSp[pr] = dSc[pr]
        r1 = -(dSw + Sf.T @ (H / t + dHs + Hnu) + Sf.T @ (H @ dSc) + b * (Sf.T @ dSp))
        if self.curvature:
            r1 -= self._curvature_derivative(x, Sf, C, H, HC, mu, gL, Hmu, c, sv, dSc, dcomp,
                                             dframe, es)
        r2 = -(dCs + C.T @ dSc)
        dsol = sla.lu_solve(lu, np.vstack([r1, r2]), check_finite=False)
        s = np.zeros(curve.ndof)
        s[fr] = sv
        return s, -0.5 * float(gE @ sv), dSc + Sf @ dsol[:p]

    def _curvature_derivative(self, x, Sf, C, H, HC, mu, gL, Hmu, c, sv, dSc, dcomp, dframe,
                              es):
        """d(Kc c)/dx (p, nfree) at fixed c, Kc = :meth:`_curvature` = (G + G^T) / 2 - Sf^T
        (sum_k mu_k Hess C_k) Sf with G c = [S(s)^T g_L; 0] and G^T c = Sf^T Bc^T g_L (s = Sf c,
        Bc = d(S(x) c_r)/dx, constant): through s (dSc), g_L = g - C mu (d g_L = H_L - C dmu,
        H_L = H - sum mu Hess C, dmu = (R^T C)^-1 (dR^T g_L + R^T H_L), R the compensations,
        dR their derivatives ``dcomp``), the frame (``dframe``) and Hess C (its derivative
        along s: the central difference with step ``es``, third derivatives being symmetric)."""
        curve, fr = self.curve, self.curve.free
        k, p = C.shape[1], Sf.shape[1]
        ns = p - k
        R = Sf[:, ns:]
        HL = H - Hmu
        dRg = np.zeros((k, fr.size))
        for i, dz in enumerate(dcomp):  # the rigid z shift (translation) is constant
            dRg[i] = dz.T @ gL
        dmu = np.linalg.solve(R.T @ C, dRg + R.T @ HL)
        dgL = HL - C @ dmu
        gLf = np.zeros(curve.ndof)
        gLf[fr] = gL
        svf = np.zeros(curve.ndof)
        svf[fr] = sv
        AwL, BcL = reparametrisation_derivatives(curve, gLf, c[:ns], self.D2)
        Ssv = reparametrisation_directions(curve, svf, self.D2)[fr]
        da = np.zeros((p, fr.size))
        da[:ns] = AwL[:, fr] @ dSc + Ssv.T @ dgL
        Bff = BcL[np.ix_(fr, fr)]
        db = dframe(Bff.T @ gL) + Sf.T @ (Bff.T @ dgL)
        xp, xm = x.copy(), x.copy()
        xp[fr] += es * sv
        xm[fr] -= es * sv
        dHmu = (self._constraint_hessian_sum(curve.jet(xp), mu)
                - self._constraint_hessian_sum(curve.jet(xm), mu)) / (2.0 * es)
        HCs = np.column_stack([h @ sv for h in HC])
        dc = dframe(Hmu @ sv) + Sf.T @ (HCs @ dmu + dHmu + Hmu @ dSc)
        return 0.5 * (da + db) - dc

    def centroid(self, x) -> float:
        """int z dS / S, the axial position the translation constraint keeps."""
        return fn.value(self.curve, x, "zmoment") / fn.area(self.curve, x)

    def slave(self, x, projection, maxiter: int = SLAVED_INITIAL_ITERATIONS, tol=1e-13):
        """Carry x's parametrisation to the slaved one: Newton steps s(time = 1), each followed
        by ``projection`` (area, volume), until E changes by less than ``tol`` E in a step
        (measured on the sphere mode at 12 elements: the first three steps take E to 3e-12 of
        its limit, the later ones contract slowly, about 4 % per step, along a soft mode).
        With the translation constraint the centroid int z dS / S is restored after each step
        by a rigid axial shift (the slip keeps it to first order only: oblate-membrane's
        slaved start at 48 elements had its centroid moved by -1.2e-4 R0, measured 2026-12-24).
        Returns (x, iterations, E change of the last step / E)."""
        fr = self.curve.free
        c0 = self.op.flow.c0
        E = fn.energy(self.curve, x, c0)
        centroid = self.centroid(x) if self.op.flow.translation else None
        change = np.inf
        for k in range(maxiter):
            s, _ = self(x, time=1.0, pole_stiffness=self.pole_stiffness)
            big = 0.05 * max(1.0, float(np.abs(x).max()))
            step = float(np.abs(s).max())
            x = x + (s if step <= big else s * (big / step))
            x[fr] = projection(x[fr])[0]
            if centroid is not None:
                x = x - (self.centroid(x) - centroid) * self.ez
            E1 = fn.energy(self.curve, x, c0)
            change, E = abs(E1 - E) / abs(E1), E1
            if change < tol:
                return x, k + 1, change
        return x, maxiter, change


# ------------------------------------------------------------------------------ normal force
class NormalForceOperator(FlowOperator):
    """The flow driven by the NORMAL part of the bending force (ALE mesh only).

    The continuum bending force of a reparametrisation-invariant energy is normal; the discrete
    one, f = -dE/dx, has an O(h^4) tangential remnant, which under local inextensibility is
    balanced by a non-uniform tension and locks the node distribution (module doc). Here
    f_n = Dn M^-1 f on the free DOFs, M = Dn + Dt the L2 mass matrix of the velocity field and
    Dn its normal part (:func:`membrane_fem.dissipation.l2_coefficients`): the dual vector of
    the normal component of f's L2 representative (f_n . W = int (n . v_f)(n . W) dS). The
    flow D V + L lambda = f_n has W = V^T D V / 2 = f_n . V / 2, so the ALE mesh motion keeps
    dE/dt = -2 W exactly by imposing dE/dx . U = -f_n . V (:class:`FemModel`).

    Measured (24 elements, ALE): it does NOT unlock the membrane flows; pear-membrane stalls at
    e = 1.3874464 (P2 and P2/2), pear-membrane-free at 1 + 5.8e-5 (P2 and P2/2, worse than the
    full force's 1 + 6.1e-8 with P2/2). Kept as an option (``force = "normal"``) for the record;
    the default is the full force."""

    def force(self, x, q=None):
        from membrane_fem.dissipation import l2_coefficients

        q = self.curve.jet(x) if q is None else q
        f = super().force(x, q)
        fr = self.free
        Dn = self.tab.matrix(l2_coefficients(q, 1.0, 0.0))[np.ix_(fr, fr)]
        M = Dn + self.tab.matrix(l2_coefficients(q, 0.0, 1.0))[np.ix_(fr, fr)]
        out = np.zeros_like(f)
        out[fr] = Dn @ np.linalg.solve(M, f[fr])
        return out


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
    #: the slaved slip is a reparametrisation: a larger share of the dissipation fails the run
    slip_share_limit = driver.SLIP_SHARE_LIMIT
    #: Radau's full-Newton fallback (vesicle_common.integrators.Radau, "Full Newton"): on the
    #: material mesh the stiffness of the small elements moves with the nodes, and at 96
    #: elements the simplified iteration limited the stomatocyte's steps to ~2e-3 tau (1e-4 s)
    full_newton = True

    def __init__(self, sc: Scene, elements: int | None = None, pressure: str | None = None,
                 mesh_time="default", force: str = "full"):
        if sc.discretization.mesh not in ("material", "normal", "adaptive"):
            raise ValueError(f"[discretization] mesh = {sc.discretization.mesh!r} is not "
                             f"supported by the fem solver (\"material\", \"normal\" or "
                             f"\"adaptive\")")
        self.scene = sc
        self.c0 = sc.physics.c0
        self.volume = sc.physics.constrain_volume
        self.slaved = pressure is not None and SLAVED_SUFFIX in pressure
        convex = fast_poles = straight = False
        if self.slaved:
            pressure, _, option = pressure.partition(SLAVED_SUFFIX)
            pressure = pressure or None
            flags = ["+" + f for f in option.split("+") if f]
            known = (SLAVED_CONVEX, SLAVED_FAST_POLES, SLAVED_STRAIGHT)
            if option and (option.count("+") != len(flags) or set(flags) - set(known)):
                raise ValueError(f"unknown slaved-slip option {option!r} (only "
                                 f"{', '.join(repr(k) for k in known)})")
            convex, fast_poles, straight = (k in flags for k in known)
            if sc.discretization.mesh != "material" or force != "full":
                raise ValueError(f"pressure {pressure or ''}{SLAVED_SUFFIX!r}: the slaved slip is "
                                 f"the mesh motion; it needs [discretization] mesh = "
                                 f"\"material\" and force = 'full'")
        self.curve, x0, self.info = initial_curve(sc, elements)
        visc = reduced_viscosities(sc)
        if self.slaved and tuple(sc.physics.dissipation) == ("l2",):
            # the slip carries the parametrisation; the artificial tangential friction only
            # pulls the nodes off its fixed point (vesicle_common.slip.SLAVED_L2_TANGENTIAL)
            visc["mu_tilde"] = SLAVED_L2_TANGENTIAL * visc["mu_hat"]
        self.flow = Flow(dissipation=tuple(sc.physics.dissipation), c0=self.c0,
                         volume=self.volume, **visc,
                         **({} if pressure is None else {"pressure": pressure}))
        if force not in ("full", "normal"):
            raise ValueError(f"force must be 'full' or 'normal', got {force!r}")
        if force == "normal" and sc.discretization.mesh != "normal":
            raise ValueError("force = 'normal' needs the ALE mesh ([discretization] mesh = "
                             "\"normal\"): with a material mesh the energy identity fails")
        self.normal_force = force == "normal"
        self.op = (NormalForceOperator if self.normal_force else FlowOperator)(self.curve,
                                                                               self.flow)
        self.resolution = {"elements": self.curve.elements, "degree": 3, "force": force,
                           "pressure_space": self.op.pressure.kind if self.op.pressure else None,
                           "mesh": sc.discretization.mesh + (" + slaved slip" if self.slaved
                                                              else "")}
        self.ale = sc.discretization.mesh in ("normal", "adaptive")
        self.adaptive = sc.discretization.mesh == "adaptive"
        self.mesh_weight = MESH_TANGENTIAL_WEIGHT
        self.mesh_time = ((ADAPTIVE_RELAXATION_TIME if self.adaptive else MESH_RELAXATION_TIME)
                          if mesh_time == "default" else mesh_time)
        self.y0 = None if x0 is None else x0[self.curve.free]
        #: mesh = "adaptive": the initial mesh's arc-length fractions, the slip's target
        self.mesh_target = (arc_length_fractions(self.op, x0) if self.adaptive and x0 is not None
                            else None)
        if x0 is not None:
            self.V_init = fn.volume(self.curve, x0)
            self.projection = Projection(self.curve, self.V_init if self.volume else None)
        self.slip = None
        if self.slaved:
            self.slip = SlavedSlip(self.op, self.volume, flow_pole_stiffness=(
                SLAVED_FLOW_POLE_STIFFNESS if fast_poles else None), curvature=not straight)
            self.resolution["slaved_hessian"] = "straight" if straight else "curved"
            self.resolution["slaved_flow_pole_stiffness"] = self.slip.flow_pole_stiffness
            if x0 is not None:
                if convex:
                    self.slip.spacing, tried = self.slip.convex_spacing(x0)
                    self.info["slaved_spacing_tried"] = tried
                self.resolution["slaved_spacing"] = self.slip.spacing
                e0 = fn.energy(self.curve, x0, self.c0)
                x1, its, last = self.slip.slave(x0, self.projection)
                self.info["slaved_initial"] = {
                    "spacing": self.slip.spacing,
                    "iterations": its, "last_energy_change": last,
                    "max_dof_change": float(np.abs(x1 - x0).max()),
                    "energy_change": float((fn.energy(self.curve, x1, self.c0) - e0) / EIGHT_PI)}
                self.y0 = x1[self.curve.free]

    def x(self, y):
        return self.curve.full(np.asarray(y, dtype=float))

    def velocity(self, y):
        return self.velocity_slip(y)[:2]

    def velocity_slip(self, y):
        """(ydot, W, W_slip): the DOF velocity, the physical dissipation potential and the
        slaved slip's share of -dE/dt / 2 (None without the slip; the driver integrates it
        as a second quadrature, :mod:`vesicle_common.driver`). Overflow on a diverging Newton
        iterate is not warned about: it ends in the FloatingPointError below."""
        with np.errstate(over="ignore", invalid="ignore"):
            return self._velocity_slip(y)

    def _velocity_slip(self, y):
        x = self.x(y)
        xdot, _, W = self.op.velocity(x)
        W_slip = None
        if self.slip is not None:
            s, W_slip = self.slip(x)
            xdot = xdot + s
        if self.ale:
            slip = None if self.mesh_time is None else spacing_slip(
                self.op, x, time=self.mesh_time, target=self.mesh_target)
            G = keep_gradients(self.op, x)
            rates = None
            if self.normal_force:  # dE/dt = -2 W of the flow driven by the normal force
                rates = G[self.curve.free].T @ xdot[self.curve.free]
                rates[0] = -2.0 * W
            xdot = mesh_velocity(self.op, x, xdot, self.mesh_weight, keep=G, slip=slip,
                                 rates=rates, material=self.adaptive)
        ydot = xdot[self.curve.free]
        if not (np.all(np.isfinite(ydot)) and np.isfinite(W)):
            # an implicit integrator's Newton iterate far from the accepted states (the KKT
            # solve overflows on a degenerate curve): raised, so that the iteration fails and
            # the step is retried (vesicle_common.integrators.STAGE_ERRORS) instead of the
            # non-finite f reaching the stage solve (stomatocyte-membrane, 48 elements,
            # P2+slaved: "array must not contain infs or NaNs" at t = 0.0747 s)
            raise FloatingPointError("non-finite velocity")
        return ydot, W, W_slip

    @property
    def has_jacobian(self) -> bool:
        """Whether :meth:`jacobian` applies: the material-mesh flows (with or without the
        slaved slip), not the ALE mesh motion nor the normal force."""
        return not (self.ale or self.normal_force)

    def jacobian(self, y):
        """d ydot / dy (n, n) from the flow's and the slip's exact linearisations
        (:meth:`~membrane_fem.dynamics.FlowOperator.linearisation`, :meth:`SlavedSlip.
        linearisation`), for the implicit integrators in place of n forward differences of
        :meth:`velocity` (approximate where the slip's Hessian is floored, or None there with
        ``slip.floored_jacobian = False``: :meth:`SlavedSlip.linearisation`). Measured at 64
        elements (stomatocyte-l2, slaved): 0.03 s against 2 to 3 s, agreeing with the
        differences to their own noise (tests/membrane_fem/test_jacobian.py)."""
        if not self.has_jacobian:
            return None
        with np.errstate(over="ignore", invalid="ignore"):  # a diverging full-Newton iterate
            x = self.x(y)
            J = self.op.linearisation(x)[3]
            if self.slip is not None:
                Js = self.slip.linearisation(x)[2]
                if Js is None:
                    return None
                J = J + Js
        if not np.all(np.isfinite(J)):
            raise FloatingPointError("non-finite Jacobian")
        return J

    def project(self, y):
        return self.projection(y)

    def observe(self, y) -> dict:
        x = self.x(y)
        V = fn.volume(self.curve, x)
        return {"e": fn.energy(self.curve, x, self.c0) / EIGHT_PI,
                "W": self.op.velocity(x)[2],
                "area_error": fn.area(self.curve, x) / S0 - 1.0,
                "volume_error": V / self.V_init - 1.0,
                "reduced_volume": float(V / (4.0 * np.pi / 3.0)),
                # the slaved slip's share of -dE/dt / 2, not in W (None without the slip)
                "W_slip": None if self.slip is None else self.slip(x)[1]}

    def stationarity_residual(self, y) -> float:
        """|dE/dx + sigma dS/dx (- p dV/dx)| over constant multipliers; a slaved L2 flow (no
        tension absorbs the tangential force): the shape's rest condition n . U = 0 (U = V + s),
        (int (n . U)^2 dS)^(1/2). Its tangential part is the parametrisation's own relaxation,
        which may outlast the shape's (stomatocyte-l2-free, 24 elements, at the sphere at 4 ms,
        e - 1 = 2.1e-8: |U| 6.8e-2 of it the slip's 6.8e-2 tangential, n . U 3.4e-3 against
        2.1 at the start; in the full norm the run was "stalled" at a ratio of 3.2e-2)."""
        if self.slip is not None and self.flow.dissipation == ("l2",):
            from membrane_fem.dissipation import l2_coefficients

            x = self.x(y)
            fr = self.curve.free
            U = self.velocity_slip(y)[0]
            A = self.op.tab.matrix(l2_coefficients(self.curve.jet(x), 1.0, 0.0))[np.ix_(fr, fr)]
            return float(np.sqrt(max(U @ A @ U, 0.0)))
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


def run(scene, out=None, quiet=False, elements=None, pressure=None, mesh_time="default",
        force="full") -> dict:
    """Relax ``scene`` (a Scene, a TOML path or a shipped scene name) on ``elements`` Hermite
    elements (default: the scene's); write the trajectory and summary to ``out`` (default
    runs/<name>; ``out=False``: nothing); return the summary dict (:mod:`vesicle_common.driver`).
    ValueError for an invalid scene."""
    sc = load(scene)
    with threadpool_limits(limits=1, user_api="blas"):
        return driver.run(FemModel(sc, elements, pressure, mesh_time, force), sc, out, quiet)
