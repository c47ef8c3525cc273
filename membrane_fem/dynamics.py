"""The gradient flow on Hermite DOFs: constraints, the KKT velocity, and the linearised modes.

The flow (seed ch. 2.2-2.4; PHYSICS.md): find xdot and multipliers lambda with

    D(x) xdot + L(x) lambda = -dE/dx,    L(x)^T xdot = 0,

on the FREE DOFs (pole regularity r = 0, z' = 0 at both poles is built into the DOF layout of
:class:`membrane_fem.geometry.HermiteCurve`: those four DOFs of x and xdot are zero), with
D from :mod:`membrane_fem.dissipation` (L2, membrane viscosity) plus, with "stokes", the bulk
damping D_st = C A_c^-1 C^T of :mod:`membrane_fem.stokes` (viscosity mu_b; no artificial
tangential L2 friction then: the fluid fixes the tangential motion), and the constraint
columns L:

* global area dS/dx (when the membrane is not locally inextensible, i.e. L2 alone);
* local inextensibility int q div_s V dS = 0 for every q in the pressure space (membrane
  viscosity or bulk fluid). The constants are in every pressure space offered, so the global area
  is implied and not added again. Default space: continuous piecewise QUADRATIC tension
  ("P2", 2N + 1 DOFs on N elements) against the C1 cubic velocity (4N free DOFs, about 2N of
  them tangential). In the continuum inextensibility fixes v_t from v_n entirely; P2 removes as
  many constraints as there are tangential DOFs. With "P1" (N + 1) about N weakly
  divergence-free tangential motions survive: the discrete energy is nearly invariant under them
  (reparametrisation), so they relax slowly and were measured to dominate the late energy decay
  of relaxations (tests/membrane_fem/test_relaxation.py). :func:`inf_sup` measures the discrete
  inf-sup constant: on the sphere, 8..64 elements, P0 0.829, P1 0.894, P2 0.706, constant to
  three digits (no collapse; tests/membrane_fem/test_dynamics.py);
* volume dV/dx (if the scene constrains it; always with the bulk fluid, whose deflated single
  layer charges volume changes only a finite dissipation: :mod:`membrane_fem.stokes`);
* axial translation int zdot dS = 0 when membrane viscosity is the only dissipation (nothing else
  resists a rigid translation along z; the area-weighted centroid then stays put). The bulk
  fluid resists it (Stokes drag), so no translation column with "stokes".

The KKT matrix [[D, L], [L^T, 0]] is dense (a few hundred unknowns) and solved by LU.
W = xdot^T D xdot / 2 and dE/dt = dE/dx . xdot = -2 W exactly for the semi-discrete flow.

:func:`modes`: linearised rates of a sphere's axisymmetric shape modes, the generalised
eigenproblem K phi = gamma D phi on the null space of the constraints, K the Hessian of
E + sigma S - p V with p = 2 sigma (R0 = 1), the eigenvector of mode l picked by its normal
displacement's Legendre content (purity). Reference (amplitude rates, PHYSICS.md / Seifert 1997):
gamma_l = (l-1)(l+2)[l(l+1) + sigma] / sum(D) with D_L2 = mu_hat,
D_mem = 4 mu (l-1)(l+2)/(l(l+1)), D_bulk = mu_b (2l+1)(2l^2+2l-1)/(l(l+1)) (see
:func:`reference_rate`). Measured (tests/membrane_fem/test_stokes.py): the bulk rates converge
like h^4 (l = 8: 4.6e-4, 9.2e-5, 5.8e-6, 3.6e-7 at 32, 48, 96, 192 elements).

:func:`equilibrium_modes`: the same eigenproblem at an equilibrium shape (the cross-code
end-state cases), with the P2 tension on element pairs (:data:`END_PRESSURE`; P2 on every
element locks at the stomatocyte's neck) and each eigenvector's :func:`stretch`, which tells
the shape modes from the weakly divergence-free stretching modes that space admits.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.linalg as sla
from numpy.polynomial import legendre
from threadpoolctl import threadpool_limits

from membrane_fem import dissipation as dis
from membrane_fem import functionals as fn
from membrane_fem.assembly import Tabulation
from membrane_fem.geometry import DEFAULT_INTORDER, HermiteCurve, make_nodes

PRESSURE_SPACES = ("P0", "P1", "P2")
DEFAULT_PRESSURE = "P2"
#: default elements of :func:`modes`: measured (test_dynamics, test_stokes) to give every rate
#: l = 2..8 to 1e-6 relative; L2 rates converge like h^6, those with local inextensibility
#: (membrane, stokes, both) like h^4 (stokes at 192: 3.6e-7)
DEFAULT_MODE_ELEMENTS = {"l2": 64, "local": 192}
DISSIPATIONS = ("l2", "membrane", "stokes")


# --- pressure space -------------------------------------------------------------------------------

class PressureSpace:
    """Pressure (membrane tension) space on the curve's mesh, tabulated on its quadrature points.

    "P0": one constant per element; "P1": continuous piecewise linear (hats at the nodes);
    "P2": continuous piecewise quadratic (nodes, then element midpoints).
    ``psi`` (nloc, nelems, nqp), ``dofs`` (nloc, nelems), ``n`` the dimension.
    """

    def __init__(self, curve: HermiteCurve, kind: str = DEFAULT_PRESSURE):
        if kind not in PRESSURE_SPACES:
            raise ValueError(f"unknown pressure space {kind!r}; choose one of "
                             f"{', '.join(PRESSURE_SPACES)}")
        self.kind = kind
        xi = curve.basis.X[0]  # reference points in [0, 1], shape (nqp,)
        nel = curve.elements
        ones = np.ones((nel, 1))
        e = np.arange(nel)
        if kind == "P0":
            vals = [np.ones_like(xi)]
            self.dofs = e[None, :]
            self.n = nel
        elif kind == "P1":
            vals = [1.0 - xi, xi]
            self.dofs = np.array([e, e + 1])
            self.n = nel + 1
        else:
            vals = [(1.0 - xi) * (1.0 - 2.0 * xi), xi * (2.0 * xi - 1.0), 4.0 * xi * (1.0 - xi)]
            self.dofs = np.array([e, e + 1, nel + 1 + e])
            self.n = 2 * nel + 1
        self.psi = np.array([ones * v[None, :] for v in vals])

    def mass(self, dS: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """int psi_k psi_l dS, dense (n, n)."""
        loc = np.einsum("keq,leq,eq->kle", self.psi, self.psi, dS * dx)
        idx = self.dofs[:, None, :] * self.n + self.dofs[None, :, :]
        return np.bincount(idx.ravel(), weights=loc.ravel(),
                           minlength=self.n**2).reshape(self.n, self.n)


def pressure_space(curve: HermiteCurve, kind: str = DEFAULT_PRESSURE):
    """The tension space named ``kind``: one of :data:`PRESSURE_SPACES` (:class:`PressureSpace`)
    or "P2/k", P2 on macro elements of k mesh elements
    (:class:`membrane_fem.constraints.CoarsePressureSpace`)."""
    if isinstance(kind, str) and kind.startswith("P2/"):
        if not kind[3:].isdigit():
            raise ValueError(f"unknown pressure space {kind!r}: the coarse tension space is "
                             f"P2/k with an integer k (or one of {', '.join(PRESSURE_SPACES)})")
        from membrane_fem.constraints import CoarsePressureSpace

        return CoarsePressureSpace(curve, int(kind[3:]))
    return PressureSpace(curve, kind)


# --- the flow ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Flow:
    """The physics of one flow (reduced units: kappa = R0 = 1, time in the scene's unit).

    ``dissipation`` any of "l2", "membrane", "stokes"; ``c0`` the (quenched) spontaneous
    curvature; ``volume`` constrain the volume; viscosities mu_hat (L2), mu (membrane), mu_b
    (bulk); ``pressure`` the pressure space of the local inextensibility
    (:func:`pressure_space`); ``mu_tilde`` the artificial tangential L2 friction (default
    :func:`membrane_fem.dissipation.mu_tilde_for` times mu_hat).
    """

    dissipation: tuple = ("l2",)
    c0: float = 0.0
    volume: bool = True
    mu_hat: float = 1.0
    mu: float = 1.0
    mu_b: float = 1.0
    pressure: str = DEFAULT_PRESSURE
    mu_tilde: float | None = None

    def __post_init__(self):
        d = tuple(self.dissipation)
        if not d or any(x not in DISSIPATIONS for x in d) or len(set(d)) != len(d):
            raise ValueError(f"dissipation must be a non-empty list of distinct "
                             f"{', '.join(DISSIPATIONS)}, got {list(self.dissipation)}")
        object.__setattr__(self, "dissipation", d)
        if "stokes" in d and not self.volume:
            raise ValueError("the bulk fluid conserves the volume: a flow with stokes needs "
                             "volume=True (the deflated single layer charges volume changes "
                             "only a finite dissipation; membrane_fem.stokes)")

    @property
    def local_area(self) -> bool:
        """Local inextensibility (membrane viscosity or bulk fluid) instead of the global area."""
        return "membrane" in self.dissipation or "stokes" in self.dissipation

    @property
    def translation(self) -> bool:
        return self.dissipation == ("membrane",)


class FlowOperator:
    """Assembles D, L and the force of a :class:`Flow` on one curve (mesh tabulated once)."""

    def __init__(self, curve: HermiteCurve, flow: Flow):
        self.curve, self.flow = curve, flow
        self.tab = Tabulation(curve)
        self.free = curve.free
        self.pressure = pressure_space(curve, flow.pressure) if flow.local_area else None
        self.stokes = None
        if "stokes" in flow.dissipation:
            from membrane_fem.stokes import single_layer

            self.stokes = single_layer(curve)
        #: the local (pointwise) dissipations, assembled by jet-slot coefficients
        self._local = any(d in flow.dissipation for d in ("l2", "membrane"))
        self._gradient = None  # (x, dE/dx) of the last energy_gradient call

    def damping(self, x: np.ndarray, q=None) -> np.ndarray:
        """D (ndof, ndof), dense."""
        q = self.curve.jet(x) if q is None else q
        f = self.flow
        D = np.zeros((self.curve.ndof, self.curve.ndof))
        if self._local:
            # the full tuple: with "stokes" present the L2 term gets no artificial tangential
            # friction (the fluid fixes the tangential motion; dis.mu_tilde_for)
            D += self.tab.matrix(dis.coefficients(q, f.dissipation, f.mu_hat, f.mu,
                                                  f.mu_tilde))
        if self.stokes is not None:
            from membrane_fem.stokes import bulk_damping

            D += bulk_damping(self.stokes, x, mu_b=f.mu_b)
        return D

    def constraints(self, x: np.ndarray, q=None) -> tuple[np.ndarray, list[str]]:
        """L (ndof, m) and the column names (pressure columns are "p0", "p1", ...)."""
        q = self.curve.jet(x) if q is None else q
        cols, names = [], []
        if self.pressure is not None:
            ps = self.pressure
            B = self.tab.mixed(ps.psi, ps.dofs, ps.n, dis.divergence_weights(q))
            cols.append(B.T)
            names += [f"p{k}" for k in range(ps.n)]
        else:
            cols.append(self.tab.vector(fn.area_density(fn.Jet1.variables(q)).g)[:, None])
            names.append("area")
        if self.flow.volume:
            cols.append(self.tab.vector(fn.volume_density(fn.Jet1.variables(q)).g)[:, None])
            names.append("volume")
        if self.flow.translation:
            G = np.zeros((6,) + q.shape[1:])
            r, dr, dz = q[0], q[1], q[4]
            G[3] = 2.0 * np.pi * r * np.sqrt(dr * dr + dz * dz)
            cols.append(self.tab.vector(G)[:, None])
            names.append("translation")
        return np.hstack(cols), names

    def force(self, x: np.ndarray, q=None) -> np.ndarray:
        """-dE/dx (ndof,), E = (1/2) int (H - c0)^2 dS, in extended precision from x
        (:func:`energy_gradient`; ``q`` is not used: a float64 jet would bring the rounding
        back)."""
        return -self.energy_gradient(x)

    def energy_gradient(self, x: np.ndarray) -> np.ndarray:
        """dE/dx (ndof,) by :func:`energy_gradient`, kept for the last x (read-only): the flow's
        force and the slaved slip's gradient are taken at the same state in each evaluation."""
        kept = self._gradient
        if kept is not None and np.array_equal(kept[0], x):
            return kept[1]
        g = energy_gradient(self.tab, x, self.flow.c0)
        g.setflags(write=False)
        self._gradient = (np.array(x, dtype=float), g)
        return g

    def velocity(self, x: np.ndarray):
        """(xdot (ndof,), multipliers (m,), W) of the constrained flow at x."""
        return self._solve(x)[:3]

    def _solve(self, x: np.ndarray, q=None):
        """(xdot, multipliers, W, solve): ``solve(rhs)`` applies the KKT inverse (its LU,
        equilibrated) to a (n + m, k) right-hand side, for :meth:`linearisation`."""
        q = self.curve.jet(x) if q is None else q
        fr = self.free
        D = self.damping(x, q)[np.ix_(fr, fr)]
        L, _ = self.constraints(x, q)
        L = L[fr]
        f = self.force(x, q)[fr]
        n, m = L.shape
        # symmetric diagonal equilibration: measured condition 1.4e8 -> 54 (pear-l2, 48
        # elements; slope DOFs carry basis functions ~h); the unscaled solve's 1e-10 relative
        # noise is amplified 1e8 times by the integrators' finite-difference Jacobians
        s = np.empty(n + m)
        s[:n] = 1.0 / np.sqrt(np.maximum(np.diag(D), np.finfo(float).tiny))
        s[n:] = 1.0 / np.linalg.norm(s[:n, None] * L, axis=0)
        K = np.zeros((n + m, n + m))
        K[:n, :n] = D
        K[:n, n:] = L
        K[n:, :n] = L.T
        K *= s[:, None] * s[None, :]
        lu = sla.lu_factor(K, check_finite=False)

        def solve(rhs):
            return (s * sla.lu_solve(lu, (s * rhs.T).T, check_finite=False).T).T

        sol = solve(np.concatenate([f, np.zeros(m)]))
        xdot = np.zeros(self.curve.ndof)
        xdot[fr] = sol[:n]
        W = 0.5 * float(sol[:n] @ D @ sol[:n])
        return xdot, sol[n:], W, solve

    def linearisation(self, x: np.ndarray):
        """(xdot (ndof,), multipliers, W, J (nfree, nfree)): the flow's velocity and its exact
        Jacobian d xdot / dx on the free DOFs, for the implicit integrators (in place of n
        forward differences of the whole KKT solve). Differentiating D v + L lambda = f,
        L^T v = 0 at x:

            [D  L] [dv     ]     [ -(H_E + d(L lambda)/dx + d(D v)/dx) ]
            [L^T 0] [dlambda] =  [ -d(L^T v)/dx                         ],

        H_E the energy's Hessian; d(L lambda)/dx = sum_k lambda_k Hess C_k with C_k the
        constraint functionals (area, volume, int psi_k dS for the tension dofs: their
        Hessians from the densities' exact jets, :class:`~membrane_fem.functionals.Jet2`;
        the translation column's by its density's gradient); d(D v)/dx of the local
        dissipations from central differences of their slot coefficients in each of the six
        jet slots, pointwise at the quadrature points (twelve evaluations of the coefficients,
        vectorised over the points, instead of n KKT solves). The bulk fluid's d(D_st v)/dx is
        left out: with "stokes" J is that of the flow with D_st frozen at x (the Newton
        iteration's matrix, not its residual; measured in tests/membrane_fem/test_jacobian.py)."""
        curve, tab, fr, f = self.curve, self.tab, self.free, self.flow
        q = curve.jet(x)
        xdot, lam, W, solve = self._solve(x, q)
        n = fr.size
        qv = curve.jet(xdot)
        J2 = fn.Jet2.variables(q)
        A = tab.matrix(fn.energy_density(J2, c0=f.c0).h)
        area = fn.area_density(J2)
        rows = []
        k = 0
        if self.pressure is not None:
            ps = self.pressure
            lq = np.einsum("keq,ke->eq", ps.psi, lam[:ps.n][ps.dofs])  # the tension field
            A += tab.matrix(lq * area.h)
            rows.append(tab.mixed(ps.psi, ps.dofs, ps.n, np.einsum("steq,seq->teq", area.h, qv)))
            k = ps.n
        else:
            A += lam[0] * tab.matrix(area.h)
            rows.append(tab.vector(np.einsum("steq,seq->teq", area.h, qv))[None])
            k = 1
        if f.volume:
            vol = fn.volume_density(J2)
            A += lam[k] * tab.matrix(vol.h)
            rows.append(tab.vector(np.einsum("steq,seq->teq", vol.h, qv))[None])
            k += 1
        if f.translation:  # column int zdot dS: the z-value slot weighted by 2 pi r a
            C = np.zeros((6, 6) + q.shape[1:])
            C[3] = lam[k] * area.g
            A += tab.matrix(C)
            rows.append(tab.vector(qv[3] * area.g)[None])
        if self._local:
            A += tab.matrix(coefficient_derivative(
                lambda z: dis.coefficients(z, f.dissipation, f.mu_hat, f.mu, f.mu_tilde), q, qv))
        rows = np.vstack(rows)
        dsol = solve(np.vstack([-A[np.ix_(fr, fr)], -rows[:, fr]]))
        return xdot, lam, W, dsol[:n]


def energy_gradient(tab, x: np.ndarray, c0: float) -> np.ndarray:
    """dE/dx (ndof,) of E = (1/2) int (H - c0)^2 dS, the jet, the density's gradient and the
    assembly carried in np.longdouble, rounded to float64 at the end.

    Why: each DOF's force is a sum of element integrals against basis second derivatives
    (~1/h^2) that cancel to O(1), so its float64 rounding grows as the elements shrink, and the
    KKT solve amplifies it into the velocity. Measured (stomatocyte-membrane, 96 elements, P2 +
    slaved slip, t = 0.25 s, the neck's elements 0.003 long in u; rounding = the symmetric
    second difference f(y + d) + f(y - d) - 2 f(y), |d| = 1e-15 .. 1e-11): force 1e-9 of |f|
    0.34 in float64, 5e-13 here; velocity 1.3e-5 of |V| 2.4 -> 4e-9; the slaved slip (whose
    gradient this also is) 5e-7 -> 1e-9. For 1.1 ms against 0.2 ms per force (the velocity
    takes 39 ms). It did not cause that run's small steps (that was the simplified Newton:
    vesicle_common.integrators.Radau, "Full Newton"). Where np.longdouble is float64 (Windows,
    macOS on ARM) this is the float64 gradient."""
    xe = np.asarray(x, dtype=np.longdouble)
    q = tab.curve.jet(xe)
    g = fn.energy_density(fn.Jet1.variables(q), c0=c0).g
    return np.asarray(tab.vector_extended(g), dtype=float)


def coefficient_derivative(coefficients, q: np.ndarray, qv: np.ndarray,
                           step: float = 1e-6) -> np.ndarray:
    """C' (6, 6, nelems, nqp), C'_su = sum_t (dC_st/dq_u) qv_t: the slot coefficients of
    d(D(x) v)/dx for D = ``tab.matrix(coefficients(q))`` and v's jet ``qv``, by central
    differences in each jet slot u (relative step ``step``, at least ``step`` absolute) at every
    quadrature point. Measured against forward differences of D(x) v over the DOFs (test_
    jacobian.py); the truncation error is ~ step^2 relative, below the DOF differences'."""
    out = np.zeros((6, 6) + q.shape[1:])
    for u in range(6):
        d = step * np.maximum(1.0, np.abs(q[u]))
        qp, qm = q.copy(), q.copy()
        qp[u] += d
        qm[u] -= d
        out[:, u] = np.einsum("steq,teq->seq", (coefficients(qp) - coefficients(qm)) / (2 * d), qv)
    return out


def flow_velocity(curve: HermiteCurve, x: np.ndarray, flow: Flow | None = None, **kw):
    """(xdot (ndof,), multipliers, W) of the flow at configuration x (full DOF vector).

    ``flow`` a :class:`Flow`, or its fields as keywords (dissipation, c0, volume, mu_hat, mu,
    mu_b, pressure). For repeated calls build one :class:`FlowOperator` instead.
    """
    flow = Flow(**kw) if flow is None else flow
    return FlowOperator(curve, flow).velocity(x)


# --- inf-sup ------------------------------------------------------------------------------------------

def inf_sup(curve: HermiteCurve, x: np.ndarray, kind: str = DEFAULT_PRESSURE) -> float:
    """Discrete inf-sup constant of b(q, V) = int q div_s V dS on the free velocity DOFs:

        beta = min_q max_V b(q, V) / (|q|_L2(S) |V|_X),  |V|_X^2 = int (2 d:d + |V|^2) dS,

    i.e. beta^2 = smallest eigenvalue of B X^-1 B^T against the pressure mass matrix
    (|V|_X is the membrane dissipation norm plus the L2 norm, which makes it a norm: the
    dissipation alone vanishes on the axial translation).
    """
    tab = Tabulation(curve)
    q = curve.jet(x)
    ps = pressure_space(curve, kind)
    fr = curve.free
    B = tab.mixed(ps.psi, ps.dofs, ps.n, dis.divergence_weights(q))[:, fr]
    X = tab.matrix(dis.membrane_coefficients(q, 1.0) + dis.mass_coefficients(q))[np.ix_(fr, fr)]
    r, dr, dz = q[0], q[1], q[4]
    Mp = ps.mass(2.0 * np.pi * r * np.sqrt(dr * dr + dz * dz), curve.basis.dx)
    S = B @ np.linalg.solve(X, B.T)
    lam = sla.eigh(0.5 * (S + S.T), Mp, eigvals_only=True)
    return float(np.sqrt(max(lam[0], 0.0)))


# --- linearised modes of a sphere ---------------------------------------------------------------------

def unit_sphere(curve: HermiteCurve) -> np.ndarray:
    """Hermite interpolant of the unit sphere, r = sin(pi u), z = -cos(pi u) (arc length)."""
    return curve.interpolate(lambda u: (np.sin(np.pi * u), -np.cos(np.pi * u),
                                        np.pi * np.cos(np.pi * u), np.pi * np.sin(np.pi * u)))


@lru_cache(maxsize=8)
def _sphere_on_uniform_mesh(elements: int, tol: float) -> np.ndarray:
    curve = HermiteCurve(make_nodes(elements))
    return _discrete_sphere(curve, tol)


def discrete_sphere(curve: HermiteCurve, tol: float = 1e-10) -> np.ndarray:
    """The discrete sphere on ``curve`` (cached for uniform meshes; see :func:`_discrete_sphere`)."""
    if np.array_equal(curve.nodes, make_nodes(curve.elements)) \
            and curve.intorder == DEFAULT_INTORDER:
        return _sphere_on_uniform_mesh(curve.elements, tol).copy()
    return _discrete_sphere(curve, tol)


def _discrete_sphere(curve: HermiteCurve, tol: float = 1e-10) -> np.ndarray:
    """The discrete sphere: stationary point of E + sigma S at area 4 pi (Newton from the
    interpolant, node-spacing parametrisation, which vanishes with its gradient at the uniform
    arcs). Measured: the L2 rates from it converge like h^6, from the plain interpolant
    (not stationary: its discrete energy gradient is O(h^4)) like h^4."""
    from membrane_fem import constraints as cons
    from membrane_fem.statics import Penalty, newton_kkt

    sol = newton_kkt(curve, unit_sphere(curve), 0.0, Penalty(spacing=1.0),
                     [cons.area(4.0 * np.pi), cons.translation()], tol=tol)
    if not (sol.converged or sol.residual < 100.0 * tol):  # rounding floor on fine meshes
        raise RuntimeError(f"discrete sphere did not converge: {sol.message}")
    return sol.x


def reference_rate(l: int, dissipation, tension=0.0, mu_hat=1.0, mu=1.0, mu_b=1.0) -> float:
    """Amplitude rate of mode l of a quasi-spherical vesicle (R0 = kappa = 1), frictions added.

    Stiffness (l-1)(l+2)[l(l+1) + sigma] (Helfrich; Milner & Safran, Phys. Rev. A 36, 4371
    (1987)). Frictions per unit normal amplitude: L2 mu_hat; membrane viscosity
    4 mu (l-1)(l+2)/(l(l+1)) (tangential flow slaved by inextensibility, u_t = 2 u_n/(l(l+1)) on
    the harmonics (P_l e_r, dP_l/dth e_th)); bulk fluid of equal viscosity mu_b inside and out
    mu_b (2l+1)(2l^2+2l-1)/(l(l+1)) (Milner & Safran 1987; Seifert, Adv. Phys. 46, 13 (1997)),
    which is also what the sphere's single layer (:func:`membrane_fem.stokes.sphere_block`)
    gives with that slaved tangential velocity: the power q . u of u = (1, 2/(l(l+1))) with
    q = block^-1 u. All act on the same inextensible velocity, so the frictions add.
    """
    ll = l * (l + 1.0)
    Dsum = 0.0
    if "l2" in dissipation:
        Dsum += mu_hat
    if "membrane" in dissipation:
        Dsum += 4.0 * mu * (l - 1.0) * (l + 2.0) / ll
    if "stokes" in dissipation:
        Dsum += mu_b * (2.0 * l + 1.0) * (2.0 * l * l + 2.0 * l - 1.0) / ll
    return (l - 1.0) * (l + 2.0) * (ll + tension) / Dsum


def _normal_legendre(curve, x, vecs, lmax, npts=200):
    """Legendre content of the normal displacement of each column of vecs (ndof, k) on the
    curve x (u = theta / pi on the sphere): (purity (lmax+1, k), normal fraction (k,))."""
    t, w = legendre.leggauss(npts)
    u = 0.5 * (t + 1.0)  # u = theta / pi on the sphere interpolant
    wu = 0.5 * w
    r, _, dr, dz = curve.evaluate(x, u)
    a = np.hypot(dr, dz)
    nr, nz = -dz / a, dr / a
    dS = r * a  # 2 pi dropped: ratios only
    dn_all, tot_all = [], []
    for k in range(vecs.shape[1]):
        rr, zz, _, _ = curve.evaluate(vecs[:, k], u)
        dn = nr * rr + nz * zz
        dn_all.append(dn)
        tot_all.append(np.sum((rr * rr + zz * zz) * dS * wu))
    dn_all = np.array(dn_all)  # (k, npts)
    zeta = -np.cos(np.pi * u)
    P = np.array([legendre.legval(zeta, np.eye(lmax + 1)[l]) for l in range(lmax + 1)])
    norm2 = np.sum(dn_all**2 * dS * wu, axis=1)
    coef = (dn_all * dS * wu) @ P.T  # (k, lmax+1): int dn P_l dS
    pn = np.array([np.sum(P[l] ** 2 * dS * wu) for l in range(lmax + 1)])
    purity = (coef**2 / pn[None, :]) / np.maximum(norm2, 1e-300)[:, None]
    return purity.T, norm2 / np.maximum(np.array(tot_all), 1e-300)


def modes(dissipation=("l2",), tension=0.0, lmax=8, elements=None, degree=None, scene=None,
          pressure=DEFAULT_PRESSURE) -> dict:
    """Linearised amplitude rates (see :func:`_modes`); dense LAPACK on one thread (measured
    7x faster than the default thread pool on this shared 2-core machine)."""
    with threadpool_limits(limits=1, user_api="blas"):
        return _modes(dissipation, tension, lmax, elements, degree, scene, pressure)


def _modes(dissipation=("l2",), tension=0.0, lmax=8, elements=None, degree=None, scene=None,
           pressure=DEFAULT_PRESSURE) -> dict:
    """Linearised amplitude rates of the sphere's axisymmetric modes l = 2..lmax (module doc).

    Unit material constants (kappa = R0 = mu_hat = mu = mu_b = 1) unless ``scene`` (a Scene,
    TOML path or shipped name) gives them: then its viscosities in its reduced time unit
    (:func:`membrane_fem.relaxation.reduced_viscosities`) and rates in 1/tau. ``degree`` must be
    None or 3 (cubic Hermite). Returns solver, rates, reference, relative_error, purity (the
    Legendre purity of the chosen eigenvector's normal displacement), elements, degree, pressure
    space, dissipation, tension, pressure (= 2 sigma), seconds.
    """
    t0 = time.perf_counter()
    dissipation = tuple(dissipation)
    if degree is not None and degree != 3:
        raise ValueError(f"the FEM solver uses cubic Hermite elements: degree must be 3, got {degree}")
    if int(lmax) != lmax or lmax < 2:
        raise ValueError(f"lmax must be an integer >= 2, got {lmax}")
    if not np.isfinite(tension):
        raise ValueError(f"tension must be finite, got {tension}")
    if elements is None:
        n = DEFAULT_MODE_ELEMENTS["l2" if dissipation == ("l2",) else "local"]
    else:
        n = int(elements)
    if n < max(4, lmax):
        raise ValueError(f"need at least max(4, lmax) = {max(4, lmax)} elements, got {n}")
    visc = {"mu_hat": 1.0, "mu": 1.0, "mu_b": 1.0}
    if scene is not None:
        from membrane_fem.relaxation import reduced_viscosities
        from vesicle_common.scenes import load

        visc = reduced_viscosities(load(scene))
    flow = Flow(dissipation=dissipation, c0=0.0, volume=True, pressure=pressure, **visc)
    curve = HermiteCurve(make_nodes(n))
    x = discrete_sphere(curve)
    p = 2.0 * tension
    op = FlowOperator(curve, flow)
    fr = curve.free
    K = (fn.hessian(curve, x, "energy") + tension * fn.hessian(curve, x, "area")
         - p * fn.hessian(curve, x, "volume")).toarray()[np.ix_(fr, fr)]
    D = op.damping(x)[np.ix_(fr, fr)]
    L, _ = op.constraints(x)
    Z = sla.null_space(L[fr].T, rcond=1e-10)
    Kz = Z.T @ K @ Z
    Dz = Z.T @ D @ Z
    gam, vec = sla.eigh(0.5 * (Kz + Kz.T), 0.5 * (Dz + Dz.T))
    full = np.zeros((curve.ndof, vec.shape[1]))
    full[fr] = Z @ vec
    purity, normal = _normal_legendre(curve, x, full, lmax)
    rates, ref, err, pur = {}, {}, {}, {}
    for l in range(2, lmax + 1):
        k = int(np.argmax(purity[l] * normal))
        rates[str(l)] = float(gam[k])
        ref[str(l)] = reference_rate(l, dissipation, tension, **visc)
        err[str(l)] = abs(rates[str(l)] / ref[str(l)] - 1.0)
        pur[str(l)] = float(purity[l, k])
    return {"solver": "fem", "rates": rates, "reference": ref, "relative_error": err,
            "purity": pur, "elements": n, "degree": 3, "pressure_space": pressure,
            "dissipation": list(dissipation), "tension": float(tension), "pressure": p,
            "viscosities": visc,
            "rate_units": "amplitude rate, kappa/(mu R0^2) (membrane), kappa/(mu_hat R0^4) "
                          "(l2), kappa/(mu_b R0^3) (stokes); unit constants unless a scene",
            "seconds": time.perf_counter() - t0}


# --- equilibria -------------------------------------------------------------------------------

#: the tension space of :func:`equilibrium_modes` under local inextensibility: P2 on element
#: pairs (:class:`membrane_fem.constraints.CoarsePressureSpace`). The P2 tension on the
#: velocity's own elements locks at the stomatocyte's neck (measured 2026-12-22, slowest shape
#: rate of stomatocyte-membrane, P2 / P2/2 / spline of degree 5: 1.057474 / 1.024701 / 1.024995
#: at 64 elements, 1.037605 / 1.024622 / 1.024591 at 96, 1.031029 / 1.024565 / 1.024574 at 128:
#: P2 approaches from above like h^2.3, P2/2 scatters by about 1e-4 around the spline's limit);
#: the prolate's rates agree to 4e-6 with either space at 64
END_PRESSURE = "P2/2"


def stretch(curve: HermiteCurve, x: np.ndarray, vecs: np.ndarray) -> np.ndarray:
    """(k,) relative local area change of each velocity column of ``vecs`` (ndof, k) on the
    curve x: ||div_s V||_L2(S) / ||V||_L2(S) (1/R0). Zero for a locally inextensible motion;
    a discrete inextensibility tested only against a tension space leaves the part orthogonal
    to it."""
    tab = Tabulation(curve)
    q = curve.jet(x)
    r, dr, dz = q[0], q[1], q[4]
    dS = 2.0 * np.pi * r * np.sqrt(dr * dr + dz * dz)  # per unit u
    qd = np.einsum("sjeq,jek->seqk", tab.phi, vecs[tab.dofs])  # velocity jets
    div = np.einsum("seq,seqk->eqk", dis.divergence_weights(q), qd) / dS[..., None]
    w = (dS * tab.dx)[..., None]
    num = np.sum(div * div * w, axis=(0, 1))
    den = np.sum((qd[0] ** 2 + qd[3] ** 2) * w, axis=(0, 1))
    return np.sqrt(num / np.maximum(den, 1e-300))


def equilibrium_modes(state, dissipation, elements: int, viscosities: dict, samples: int = 2000,
                      pressure: str | None = None):
    """Linearised flow at the equilibrium ``state`` = (reduced_volume, c0, branch) on
    ``elements`` Hermite elements: the statics result, the generalised eigenvalues gamma of
    Z^T K Z x = gamma Z^T D Z x (ascending; K the Hessian of E + sigma S - p V with the statics'
    multipliers, D and Z those of :class:`FlowOperator`, ``viscosities`` the mu_hat, mu, mu_b),
    each eigenvector's normal share (``samples`` Gauss points, :func:`_normal_legendre`) and
    its :func:`stretch`. Under local inextensibility the tension space is ``pressure``
    (:func:`pressure_space`; default :data:`END_PRESSURE`). Only c0 = 0 (the energy's Hessian form has no c0); RuntimeError if
    the statics did not converge. As spline_ref.dynamics.equilibrium_modes."""
    from membrane_fem.statics import equilibrium

    v, c0, branch = state
    if c0 != 0.0:
        raise ValueError("equilibrium_modes: end states with c0 != 0 are not built")
    pressure = END_PRESSURE if pressure is None else pressure
    with threadpool_limits(limits=1, user_api="blas"):
        res = equilibrium(v, c0, branch, elements)
        if not res.converged:
            raise RuntimeError(f"FEM equilibrium {branch} v = {v} c0 = {c0} did not converge: "
                               f"{res.message}")
        curve, x = res.curve, np.asarray(res.x, dtype=float)
        fr = curve.free
        K = (fn.hessian(curve, x, "energy") + res.tension * fn.hessian(curve, x, "area")
             - res.pressure * fn.hessian(curve, x, "volume")).toarray()[np.ix_(fr, fr)]
        op = FlowOperator(curve, Flow(dissipation=tuple(dissipation), c0=c0, volume=True,
                                      pressure=pressure, **viscosities))
        D = op.damping(x)[np.ix_(fr, fr)]
        L, _ = op.constraints(x)
        Z = sla.null_space(L[fr].T, rcond=1e-10)
        Kz, Dz = Z.T @ K @ Z, Z.T @ D @ Z
        gam, vec = sla.eigh(0.5 * (Kz + Kz.T), 0.5 * (Dz + Dz.T))
        full = np.zeros((curve.ndof, vec.shape[1]))
        full[fr] = Z @ vec
        _, share = _normal_legendre(curve, x, full, 2, npts=samples)
        st = stretch(curve, x, full)
    return res, gam, share, st
