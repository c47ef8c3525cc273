"""Constrained gradient flows of the curve: constraint matrices and the sphere's relaxation rates.

The flow (seed 3.1.3) is

    D(P) Pdot + L(P) lambda = f(P) = -dE/dP,    L(P)^T Pdot = 0,

with D from :mod:`spline_ref.dissipation` (2n, 2n) and L (2n, m): one column per linear condition
on the velocity. Columns built here:

* pole regularity: rdot = 0 and zdot' = 0 at both poles (:func:`spline_ref.constraints.pole_rows`);
* volume rate ``dV/dt = dV/dP . Pdot`` and global area rate ``dS/dt = dS/dP . Pdot`` (the exact
  gradients of the functionals; continuum: -∫ v_n dS and -∫ H v_n dS);
* local inextensibility ``∫ q div_s v dS = 0`` for every q of a pressure (tension) space Q_h, with
  ``div_s v = (r v_t)'/(a r) - H v_n = (r' rdot' + z' zdot')/a^2 + rdot/r``. Q_h is the B-spline
  space of degree ``p - drop`` on every ``coarsen``-th knot of the velocity's knot vector
  (``drop`` = 1, ``coarsen`` = :data:`PRESSURE_COARSENING` = 2 by default; on the velocity's own
  spans the constraint locks, see :data:`PRESSURE_COARSENING`); its inf-sup constant with the
  velocity space is measured by :func:`inf_sup`;
* axial translation (membrane flow without bulk fluid, where it costs nothing):
  ``∫ zdot dS = 0``, i.e. the centroid does not move (for an inextensible flow
  d/dt ∫ z dS = ∫ zdot dS).

Linearised rates of the sphere (:func:`modes`). At the unit sphere (R0 = 1) with tension sigma and
pressure p = 2 sigma / R0 (stationary), amplitudes of the modes decay as exp(-gamma t) with gamma
the generalised eigenvalues of ``Z^T K Z x = gamma Z^T D Z x``; K is the Hessian of
E + sigma S - p V and Z spans the null space of L^T. Derivation of the reference rates, for an
outward normal displacement h = R u Y_l (Y_l orthonormal on the unit sphere, axisymmetric):

* energy: E + sigma S - p V changes at second order by (1/2) K_l u^2 with
  K_l = (l-1)(l+2) [kappa l(l+1) + sigma R^2] (bending: Helfrich / Milner & Safran 1987; the
  tension part is sigma ∫ (|grad h|^2/2 - h^2) dOmega, from dS and dV at p = 2 sigma/R);
* L2: W = (mu_hat/2) ∫ hdot^2 dS = (mu_hat/2) R^4 udot^2, hence
  gamma_l = (l-1)(l+2) [kappa l(l+1) + sigma R^2] / (mu_hat R^4);
* membrane viscosity: inextensibility div_s v_t + 2 hdot/R = 0 makes the tangential flow a
  gradient, v_t = grad psi with Lap psi = -2 hdot/R, psi = 2 R hdot/(l(l+1)). The rate of
  deformation is d = Hess psi + (hdot/R) g with trace zero, so
  d:d = |Hess psi|^2 - 2 (hdot/R)^2. Bochner on the sphere (Gauss curvature 1/R^2),
  ∫ |Hess psi|^2 = ∫ (Lap psi)^2 - R^-2 ∫ |grad psi|^2, gives
  ∫ d:d dS = 2 (l-1)(l+2) / (l(l+1)) R^2 udot^2, so W = mu ∫ d:d dS = D_l udot^2 / 2 with
  D_l = 4 mu R^2 (l-1)(l+2) / (l(l+1)), and
  gamma_l = K_l / D_l = l(l+1) [kappa l(l+1) + sigma R^2] / (4 mu R^2).
  (l = 1 is the rigid translation: zero dissipation, zero stiffness.)
* both (normal L2 term, no artificial tangential term, plus membrane viscosity, inextensible):
  the damping coefficients add, 1/gamma = 1/gamma_L2 + 1/gamma_membrane.

At the sphere the volume rate is parallel to the area rate (H = 2/R), so a volume constraint
adds nothing to the modes l >= 2 and is not imposed in :func:`modes`.

The nonlinear flow: :func:`flow_velocity` solves the KKT system at one curve; :func:`relax`
integrates it (:mod:`vesicle_common.integrators`) from a P_l perturbation of the sphere and measures
the amplitude's decay rate and the energy identity dE/dt = -2 W along the trajectory.
"""
from __future__ import annotations

import time

import numpy as np
from scipy.linalg import eigh, null_space
from threadpoolctl import threadpool_limits
from numpy.polynomial import legendre

from . import functionals as F
from .basis import SplineBasis
from .constraints import pole_map, pole_rows
from .dissipation import _check_names, damping, rows
from .geometry import Geometry
from .shapes import fit_curve, spheroid

TWO_PI = 2.0 * np.pi
DEFAULT_ELEMENTS = 48  # membrane rates to 7e-8 with the coarse tension space (6e-7 at 40)
DEFAULT_DEGREE = 5


# ------------------------------------------------------------------------------ constraints
#: pressure spans per velocity span: the tension field lives on every PRESSURE_COARSENING-th
#: knot. With the pressure on the velocity's own spans (coarsening 1) the discrete local
#: inextensibility locks non-spherical shapes: the stomatocyte quenched at v = 0.55 (24 elements,
#: degree 5) stops at a state that is stable for the discrete flow (smallest linearised rate
#: +2.4 / tau) but far from stationary (residual 0.56 of the initial one), whereas at that same
#: state a pressure space coarsened by 2, 3 or 4 gives W = 0.209, 0.213, 0.214 (against 4e-6)
#: and the flow goes on. Coarsening keeps the inf-sup condition (a subspace of pressures can
#: only raise the inf-sup constant) and the modes' rates converge as before (tests). The price:
#: weakly divergence-free stretching modes (:func:`stretch` of order 20 / R0) with nearly no
#: restoring force; at the stomatocyte's end state 12 of them relax more slowly than the
#: slowest shape mode at 64 spans (from 0.018 / tau), and the quenched stomatocyte-membrane
#: ends in a tail that decays at their rates (verification.studies.crosscode, FULL_PAIRS).
#: Coarsening 1 there (48 spans, regraded start, adaptive mesh) has none but stalls 5.4e-5
#: above the equilibrium; with the slaved parametrisation (spline_ref.relaxation.SlavedSlip,
#: which sets coarsening 1) it does not stall and has no tail.
PRESSURE_COARSENING = 2


class PressureSpace:
    """The tension (pressure) space of local inextensibility: B-splines of degree ``p - drop``
    on every ``coarsen``-th knot of the velocity's knot vector (nested in the degree ``p - drop``
    splines on the velocity's spans, so everything is evaluated on the velocity's spans and Gauss
    points). ``fine`` is that fine spline basis and ``R`` (fine.n, n) holds the fine
    coefficients of each pressure basis function (the identity for ``coarsen = 1``)."""

    def __init__(self, basis: SplineBasis, drop: int = 1, coarsen: int = PRESSURE_COARSENING):
        q = basis.degree - drop
        if q < 1 or drop < 0:
            raise ValueError(f"pressure degree p - drop must be >= 1 (p={basis.degree}, "
                             f"drop={drop})")
        coarsen = int(coarsen)
        if coarsen < 1 or coarsen > basis.elements:
            raise ValueError(f"pressure coarsening must be in 1..elements, got {coarsen}")
        self.fine = SplineBasis(basis.elements, q, nquad=basis.nquad, nderiv=1)
        self.degree, self.coarsen, self.elements = q, coarsen, basis.elements
        self.R = _coarsening_matrix(basis.elements, q, coarsen)
        self.n = self.R.shape[1]

    @property
    def knots(self) -> np.ndarray:
        """Knot vector of the pressure space."""
        inner = np.arange(1, self.elements)[self.coarsen - 1::self.coarsen] / self.elements
        inner = inner[inner < 1.0]
        q = self.degree
        return np.concatenate([np.zeros(q + 1), inner, np.ones(q + 1)])

    def evaluate(self, u, nderiv: int = 0) -> np.ndarray:
        """(nderiv+1, len(u), n) values (and derivatives) of the pressure basis at ``u``."""
        return self.fine.evaluate(u, nderiv) @ self.R


_COARSENING: dict = {}


def _coarsening_matrix(elements: int, q: int, coarsen: int) -> np.ndarray:
    key = (elements, q, coarsen)
    if key not in _COARSENING:
        from scipy.interpolate import BSpline

        fine = SplineBasis(elements, q)
        if coarsen == 1:
            R = np.eye(fine.n)
        else:
            inner = np.arange(1, elements)[coarsen - 1::coarsen] / elements
            kc = np.concatenate([np.zeros(q + 1), inner, np.ones(q + 1)])
            nc = kc.size - q - 1
            # nested spaces: the fine coefficients are exact (least squares on enough points)
            x = np.linspace(0.0, 1.0, 8 * fine.n)
            Af = np.nan_to_num(BSpline(fine.knots, np.eye(fine.n), q, extrapolate=False)(x))
            Ac = np.nan_to_num(BSpline(kc, np.eye(nc), q, extrapolate=False)(x))
            Af[-1], Ac[-1] = 0.0, 0.0
            Af[-1, -1], Ac[-1, -1] = 1.0, 1.0  # the right end value (BSpline is right-open)
            R = np.linalg.lstsq(Af, Ac, rcond=None)[0]
            R[np.abs(R) < 1e-13] = 0.0
        _COARSENING[key] = R
    return _COARSENING[key]


_PRESSURE_SPACES: dict = {}


def pressure_basis(basis: SplineBasis, drop: int = 1,
                   coarsen: int = PRESSURE_COARSENING) -> PressureSpace:
    """The :class:`PressureSpace` of the velocity basis ``basis`` (one instance per basis,
    ``drop`` and ``coarsen``: its tables are built once, not at every velocity evaluation, which
    cost 7 % of an ALE flow's time)."""
    key = (basis, int(drop), int(coarsen))
    if key not in _PRESSURE_SPACES:
        _PRESSURE_SPACES[key] = PressureSpace(basis, drop, coarsen)
    return _PRESSURE_SPACES[key]


def _velocity_operator(basis: SplineBasis):
    """(elements, nquad, 6, 2(p+1)) map from an element's velocity DOFs to the velocity jet, and
    (elements, 2(p+1)) global DOF indices."""
    p1 = basis.degree + 1
    N = np.moveaxis(basis.N[:3], 0, 2)  # (e, q, 3, p+1)
    B = np.zeros(N.shape[:2] + (6, 2 * p1))
    B[:, :, :3, :p1] = N
    B[:, :, 3:, p1:] = N
    dofs = np.concatenate([basis.conn, basis.conn + basis.n], axis=1)
    return B, dofs


def inextensibility(geom: Geometry, space) -> np.ndarray:
    """(2n, nq) matrix: column I is the velocity gradient of ∫ q_I div_s v dS, q_I the basis of
    ``space`` (a :class:`PressureSpace`, or a SplineBasis on the velocity's spans)."""
    basis = geom.basis
    qbasis, R = (space.fine, space.R) if isinstance(space, PressureSpace) else (space, None)
    if qbasis.elements != basis.elements or qbasis.nquad != basis.nquad:
        raise ValueError("pressure basis must share the spans and Gauss points of the velocity")
    B, dofs = _velocity_operator(basis)
    G = np.einsum("jeq,eqjm->eqm", rows(geom)["div"], B)  # (e, q, 2(p+1))
    loc = np.einsum("eqm,eqk,eq->emk", G, qbasis.N[0], geom.dS)
    L = np.zeros((2 * basis.n, qbasis.n))
    np.add.at(L, (dofs[:, :, None], qbasis.conn[:, None, :]), loc)
    return L if R is None else L @ R


def pressure_mass(geom: Geometry, space) -> np.ndarray:
    """(nq, nq) mass matrix ∫ q_I q_J dS of the pressure space."""
    qbasis, R = (space.fine, space.R) if isinstance(space, PressureSpace) else (space, None)
    Nq = qbasis.N[0]
    loc = np.einsum("eqi,eqj,eq->eij", Nq, Nq, geom.dS)
    M = np.zeros((qbasis.n, qbasis.n))
    np.add.at(M, (qbasis.conn[:, :, None], qbasis.conn[:, None, :]), loc)
    return M if R is None else R.T @ M @ R


def local_areas(geom: Geometry, space) -> np.ndarray:
    """(nq,) the local areas ∫ q_I dS of the pressure basis (their sum is the area); under
    local inextensibility d/dt ∫ q_I dS = ∫ q_I div_s v dS = (L^T Pdot)_I with L of
    :func:`inextensibility`, so the flow keeps them constant."""
    qbasis, R = (space.fine, space.R) if isinstance(space, PressureSpace) else (space, None)
    loc = np.einsum("eqk,eq->ek", qbasis.N[0], geom.dS)
    out = np.zeros(qbasis.n)
    np.add.at(out, qbasis.conn, loc)
    return out if R is None else R.T @ out


def area_rate(geom: Geometry) -> np.ndarray:
    """(2n,) dS/dP: dS/dt = area_rate . Pdot."""
    return F.area().gradient(geom)


def volume_rate(geom: Geometry) -> np.ndarray:
    """(2n,) dV/dP: dV/dt = volume_rate . Pdot."""
    return F.volume().gradient(geom)


def translation_rate(geom: Geometry) -> np.ndarray:
    """(2n,) column of ∫ zdot dS (the axial centroid velocity times the area)."""
    df = np.zeros((6,) + geom.r.shape)
    df[3] = TWO_PI * geom.r * geom.a
    return F.assemble_vector(geom, df)


def constraint_matrix(geom: Geometry, dissipation=("l2",), volume: bool = False,
                      drop: int = 1, coarsen: int = PRESSURE_COARSENING) -> np.ndarray:
    """(2n, m) L for the named flow: poles; local inextensibility and axial translation if the
    membrane term is present, else the global area rate; the volume rate if ``volume``."""
    names = _check_names(dissipation)
    cols = [pole_rows(geom.basis.n).T]
    if "membrane" in names:
        cols.append(inextensibility(geom, pressure_basis(geom.basis, drop, coarsen)))
        cols.append(translation_rate(geom)[:, None])
    else:
        cols.append(area_rate(geom)[:, None])
    if volume:
        cols.append(volume_rate(geom)[:, None])
    return np.concatenate(cols, axis=1)


def admissible_velocities(L: np.ndarray) -> np.ndarray:
    """(2n, k) orthonormal basis Z of {Pdot : L^T Pdot = 0}; ValueError if L is rank deficient."""
    Z = null_space(L.T)
    rank = L.shape[0] - Z.shape[1]
    if rank < L.shape[1]:
        raise ValueError(f"constraint columns are dependent: rank {rank} < {L.shape[1]}")
    return Z


def inf_sup(elements: int, degree: int, drop: int = 1, P=None,
            coarsen: int = PRESSURE_COARSENING) -> float:
    """Discrete inf-sup constant of (velocity splines of degree p, pressure degree p - drop).

    beta = min_q sup_v ∫ q div_s v dS / (|v|_V |q|_0), with |v|_V^2 = 2 W_membrane + ∫ |v|^2 dS
    (= v^T (D_mem + D_L2n + D_L2t) v at unit viscosities) on velocities that keep the poles
    regular, and |q|_0^2 = ∫ q^2 dS. Computed as the square root of the smallest generalised
    eigenvalue of (L^T Z (Z^T A Z)^-1 Z^T L) y = beta^2 M_Q y. Default curve: the unit sphere.
    """
    basis = SplineBasis(elements, degree)
    P = unit_sphere(basis) if P is None else P
    geom = Geometry(basis, P)
    qb = pressure_basis(basis, drop, coarsen)
    A = damping(geom, ["l2", "membrane"], mu_tilde=1.0)
    Z = pole_map(basis.n, fix_translation=False)
    Lz = Z.T @ inextensibility(geom, qb)
    S = Lz.T @ np.linalg.solve(Z.T @ A @ Z, Lz)
    ev = eigh(0.5 * (S + S.T), pressure_mass(geom, qb), eigvals_only=True)
    return float(np.sqrt(max(ev[0], 0.0)))


# ------------------------------------------------------------------------------ the sphere
def unit_sphere(basis: SplineBasis) -> np.ndarray:
    """(2n,) control points of the unit sphere (least-squares fit, polar-angle parametrisation,
    centred at z = 0)."""
    P = spheroid(basis, pole_map(basis.n), 1.0)
    n = basis.n
    P[n:] -= 0.5 * (P[n] + P[-1])
    return P


def _split_stokes(dissipation):
    """(membrane-level names, bool stokes): the bulk term is handled by spline_ref.stokes."""
    if isinstance(dissipation, str):
        dissipation = [d.strip() for d in dissipation.split(",") if d.strip()]
    names = tuple(dissipation)
    rest = tuple(d for d in names if d != "stokes")
    return (_check_names(rest) if rest else ()), ("stokes" in names)


def reference_rate(l, dissipation=("l2",), tension=0.0, kappa=1.0, R0=1.0, mu_hat=1.0, mu=1.0,
                   mu_b=1.0):
    """Amplitude relaxation rate of mode l of the sphere (module docstring), 1/time.

    The frictions of the terms add (all act on the same inextensible velocity field). The bulk
    friction (equal viscosity mu_b inside and outside) follows from the single layer on the
    sphere (Lamb's solution, the 2x2 blocks in :mod:`spline_ref.stokes`) with the tangential
    velocity slaved to the normal one by inextensibility, u_t = 2 u_n / (l (l + 1)):
    D_bulk = mu_b R0^3 (2l + 1)(2l^2 + 2l - 1) / (l (l + 1)), so that bulk fluid alone gives
    gamma_l = kappa (l-1)(l+2) l(l+1) [l(l+1) + sigma R0^2/kappa] / (mu_b R0^3 (2l+1)(2l^2+2l-1)),
    the quasi-spherical result (Milner & Safran, Phys. Rev. A 36, 4371 (1987); Seifert,
    Adv. Phys. 46, 13 (1997)).
    """
    names, stokes = _split_stokes(dissipation)
    l = np.asarray(l, dtype=float)
    K = (l - 1) * (l + 2) * (kappa * l * (l + 1) + tension * R0**2)
    D = 0.0
    if "l2" in names:
        D = D + mu_hat * R0**4
    if "membrane" in names:
        D = D + 4.0 * mu * R0**2 * (l - 1) * (l + 2) / (l * (l + 1))
    if stokes:
        D = D + mu_b * R0**3 * (2 * l + 1) * (2 * l * l + 2 * l - 1) / (l * (l + 1))
    return K / D


def _normal_velocity(basis, geom, V):
    """(k, elements, nquad) normal velocity of the k columns of V (2n, k)."""
    n = basis.n
    loc = V.reshape(2, n, -1)[:, basis.conn]  # (2, e, p+1, k)
    jet = np.einsum("deqj,cejk->kcdeq", basis.N[:3], loc).reshape(V.shape[1], 6, *geom.r.shape)
    return np.einsum("jeq,kjeq->keq", rows(geom)["vn"], jet)


def modes(dissipation=("l2",), tension=0.0, lmax=8, elements=None, degree=None, scene=None,
          drop: int = 1, mu_tilde=None, mu_hat: float = 1.0, mu: float = 1.0,
          mu_b: float = 1.0, coarsen: int = PRESSURE_COARSENING) -> dict:
    """Linearised amplitude relaxation rates gamma_l, l = 2..lmax, of the unit sphere.

    Unit material constants by default (kappa = R0 = 1, mu_hat = mu = mu_b = 1; rates in
    kappa / (mu R0^2), kappa / (mu_b R0^3) or kappa / (mu_hat R0^4)); ``mu_hat``, ``mu``,
    ``mu_b`` are the viscosities in those units. ``scene`` (a Scene, TOML path or shipped name):
    its material constants (SI) instead, and the rates are returned in 1/s (``rates_si``, with
    ``rates`` in 1/tau, tau = the scene's viscous time, also given). ``dissipation``: list (or
    comma string) of ``l2``, ``membrane``, ``stokes``. ``tension``: sigma in kappa / R0^2; the
    pressure is 2 sigma so that the sphere is stationary. Each rate is the eigenvalue whose
    eigenvector's normal velocity has the largest share in P_l(cos theta); ``purity`` is that
    share (1 for a clean mode). Returns a JSON-able dict.
    """
    t0 = time.perf_counter()
    tau = None
    if scene is not None:
        from vesicle_common.scenes import load

        sc = load(scene)
        m = sc.material
        tau = sc.viscous_time()
        mu_hat = m.l2_friction * m.radius**4 / (m.kappa * tau)
        mu = m.membrane_viscosity * m.radius**2 / (m.kappa * tau)
        mu_b = m.bulk_viscosity * m.radius**3 / (m.kappa * tau)
        if elements is None:
            elements = sc.discretization.elements
        if degree is None:
            degree = sc.discretization.degree
    out = _modes(dissipation, tension, lmax, elements, degree, drop, mu_tilde, mu_hat, mu, mu_b,
                 coarsen)
    if tau is not None:
        out["scene"] = sc.name
        out["time_unit_s"] = tau
        out["rates_si"] = {k: v / tau for k, v in out["rates"].items()}
        out["reference_si"] = {k: v / tau for k, v in out["reference"].items()}
        out["rate_units"] = "rates: 1/tau (tau = time_unit_s); rates_si: 1/s"
    out["seconds"] = time.perf_counter() - t0
    return out


def _modes(dissipation, tension, lmax, elements, degree, drop, mu_tilde, mu_hat, mu, mu_b,
           coarsen):
    t0 = time.perf_counter()
    names, stokes = _split_stokes(dissipation)
    elements = DEFAULT_ELEMENTS if elements is None else int(elements)
    degree = DEFAULT_DEGREE if degree is None else int(degree)
    lmax = int(lmax)
    tension = float(tension)
    if not np.isfinite(tension):
        raise ValueError(f"tension must be finite, got {tension}")
    if lmax < 2:
        raise ValueError(f"lmax must be >= 2, got {lmax}")
    if degree < 3:
        raise ValueError(f"degree must be >= 3 (curvature needs C^1 tangents), got {degree}")
    if elements < max(4, lmax):
        raise ValueError(f"need at least max(4, lmax) = {max(4, lmax)} elements, got {elements}")

    basis = SplineBasis(elements, degree)
    P = unit_sphere(basis)
    geom = Geometry(basis, P)
    K = (F.energy().hessian(geom) + tension * F.area().hessian(geom)
         - 2.0 * tension * F.volume().hessian(geom))
    # the damping of the time-dependent flow (bulk fluid through the cached single layer)
    D = flow_damping(basis, geom, P, names + (("stokes",) if stokes else ()), mu_hat=mu_hat,
                     mu_tilde=mu_tilde, mu=mu, mu_b=mu_b)
    if stokes:
        # an inextensible membrane in the fluid: local inextensibility (which implies volume
        # conservation on the sphere, so the flow's volume column would be dependent here), no
        # translation constraint (the fluid holds the vesicle)
        L = np.concatenate([pole_rows(basis.n).T,
                            inextensibility(geom, pressure_basis(basis, drop, coarsen))],
                           axis=1)
    else:
        L = constraint_matrix(geom, names, drop=drop, coarsen=coarsen)
    Z = admissible_velocities(L)
    Kz, Dz = Z.T @ K @ Z, Z.T @ D @ Z
    gam, X = eigh(0.5 * (Kz + Kz.T), 0.5 * (Dz + Dz.T))
    V = Z @ X

    # Legendre content of the normal velocity of every eigenvector
    vn = _normal_velocity(basis, geom, V)
    x = np.clip(geom.z / np.sqrt(geom.area / (4 * np.pi)), -1.0, 1.0)
    Pl = legendre.legvander(x, lmax + 2)  # (e, q, lmax+3)
    dS = geom.dS
    proj = np.einsum("keq,eql,eq->kl", vn, Pl, dS)
    norm_l = np.einsum("eql,eq->l", Pl**2, dS)
    norm_vn = np.einsum("keq,eq->k", vn**2, dS)
    share = proj**2 / norm_l / np.where(norm_vn > 0, norm_vn, np.inf)[:, None]
    rates, purity, errors = {}, {}, {}
    for l in range(2, lmax + 1):
        k = int(np.argmax(share[:, l]))
        rates[str(l)] = float(gam[k])
        purity[str(l)] = float(share[k, l])
        ref = float(reference_rate(l, names + (("stokes",) if stokes else ()), tension,
                                   mu_hat=mu_hat, mu=mu, mu_b=mu_b))
        errors[str(l)] = float(abs(gam[k] - ref) / abs(ref))
    return {
        "solver": "spline",
        "rates": rates,
        "reference": {str(l): float(reference_rate(l, names + (("stokes",) if stokes else ()),
                                                   tension, mu_hat=mu_hat, mu=mu, mu_b=mu_b))
                      for l in range(2, lmax + 1)},
        "relative_error": errors,
        "purity": purity,
        "elements": elements,
        "degree": degree,
        "pressure_degree": degree - drop if ("membrane" in names or stokes) else None,
        "pressure_coarsening": coarsen if ("membrane" in names or stokes) else None,
        "dissipation": list(names) + (["stokes"] if stokes else []),
        "tension": tension,
        "pressure": 2.0 * tension,
        "rate_units": "amplitude rate, kappa/(mu R0^2) (membrane) or kappa/(mu_hat R0^4) (l2)",
        "stationarity_residual": float(np.abs(Z.T @ (F.energy().gradient(geom)
                                                      + tension * F.area().gradient(geom)
                                                      - 2 * tension * F.volume().gradient(geom))
                                              ).max()),
        "seconds": time.perf_counter() - t0,
    }


# ------------------------------------------------------------------------------ the flow
def flow_constraints(geom: Geometry, dissipation=("l2",), volume: bool = False,
                     drop: int = 1, coarsen: int = PRESSURE_COARSENING) -> np.ndarray:
    """(2n, m) L of the flow. Without bulk fluid: :func:`constraint_matrix`. With ``stokes``: the
    poles, local inextensibility and the volume rate (always: the deflated bulk damping of
    :func:`spline_ref.stokes.bulk_damping` needs it), and no translation column (the fluid holds
    the vesicle)."""
    names, stokes = _split_stokes(dissipation)
    if not stokes:
        return constraint_matrix(geom, names, volume=volume, drop=drop, coarsen=coarsen)
    return np.concatenate([pole_rows(geom.basis.n).T,
                           inextensibility(geom, pressure_basis(geom.basis, drop, coarsen)),
                           volume_rate(geom)[:, None]], axis=1)


def flow_damping(basis: SplineBasis, geom: Geometry, P, dissipation=("l2",), mu_hat: float = 1.0,
                 mu_tilde=None, mu: float = 1.0, mu_b: float = 1.0) -> np.ndarray:
    """(2n, 2n) D of the flow: :func:`spline_ref.dissipation.damping` of the membrane-level terms
    plus, with ``stokes``, the bulk damping (the fluid fixes the tangential motion, so no
    artificial L2 tangential term unless ``mu_tilde`` is given)."""
    names, stokes = _split_stokes(dissipation)
    if not stokes:
        return damping(geom, names, mu_hat=mu_hat, mu_tilde=mu_tilde, mu=mu)
    from .stokes import flow_bulk_damping

    D = flow_bulk_damping(basis, P, mu_b=mu_b)
    if names:
        D = D + damping(geom, names, mu_hat=mu_hat, mu_tilde=0.0 if mu_tilde is None else mu_tilde,
                        mu=mu)
    return D


def flow_velocity(basis: SplineBasis, P, dissipation=("l2",), C0: float = 0.0, kappa: float = 1.0,
                  volume: bool = False, drop: int = 1, mu_hat: float = 1.0, mu_tilde=None,
                  mu: float = 1.0, mu_b: float = 1.0, coarsen: int = PRESSURE_COARSENING,
                  geom: Geometry | None = None, gradient=None):
    """Velocity of the constrained gradient flow at the curve P.

    Solves the KKT system [[D, L], [L^T, 0]] [Pdot, lambda] = [-dE/dP, 0] (D of
    :func:`flow_damping`, L of :func:`flow_constraints`). ``dissipation`` may include ``stokes``
    (bulk fluid of viscosity ``mu_b`` inside and outside). Returns (Pdot (2n,), lambda (m,), W)
    with W the dissipation potential; along the flow dE/dt = dE/dP . Pdot = -2 W.
    ``geom`` (the Geometry of P) and ``gradient`` (dE/dP) may be passed by a caller that has them.
    """
    A, f, _ = _flow_system(basis, P, dissipation, C0, kappa, volume, drop, mu_hat, mu_tilde, mu,
                           mu_b, coarsen, geom, gradient)
    sol = _kkt_solve(A, np.concatenate([f, np.zeros(A.shape[0] - f.size)]))
    n2 = f.size
    Pdot, lam = sol[:n2], sol[n2:]
    return Pdot, lam, 0.5 * Pdot @ A[:n2, :n2] @ Pdot


def flow_linearisation(basis: SplineBasis, P, dissipation=("l2",), C0: float = 0.0,
                       kappa: float = 1.0, volume: bool = False, drop: int = 1,
                       mu_hat: float = 1.0, mu_tilde=None, mu: float = 1.0, mu_b: float = 1.0,
                       coarsen: int = PRESSURE_COARSENING, geom: Geometry | None = None,
                       gradient=None):
    """(Pdot, lambda, W, J): :func:`flow_velocity` and J (2n, 2n), its derivative d Pdot/dP
    up to the terms of first order in Pdot: the KKT system with the right-hand sides
    [-(d2E/dP2 + d(L lambda)/dP), 0] (:func:`constraint_curvature`). Left out: dD/dP Pdot and
    d(L^T)/dP Pdot (and with bulk fluid the damping's own derivative), so J is exact where the
    flow is at rest; for the implicit integrators' Newton iterations (measured against central
    differences: tests/spline_ref/test_jacobian.py)."""
    geom = Geometry(basis, P) if geom is None else geom
    A, f, energy = _flow_system(basis, P, dissipation, C0, kappa, volume, drop, mu_hat, mu_tilde,
                                mu, mu_b, coarsen, geom, gradient)
    n2, m = f.size, A.shape[0] - f.size
    sol = _kkt_solve(A, np.concatenate([f, np.zeros(m)]))
    Pdot, lam = sol[:n2], sol[n2:]
    rhs = np.zeros((n2 + m, n2))
    rhs[:n2] = -(energy.hessian(geom) + constraint_curvature(geom, lam, dissipation, volume,
                                                              drop, coarsen))
    return Pdot, lam, 0.5 * Pdot @ A[:n2, :n2] @ Pdot, _kkt_solve(A, rhs)[:n2]


def constraint_curvature(geom: Geometry, lam, dissipation=("l2",), volume: bool = False,
                         drop: int = 1, coarsen: int = PRESSURE_COARSENING) -> np.ndarray:
    """(2n, 2n) d(L lambda)/dP at fixed lambda, L of :func:`flow_constraints` (the same
    columns, the same order): the multipliers times the Hessians of the constrained
    quantities. The pole rows are constant; a local inextensibility column is the gradient of
    the local area ∫ q_I dS (:func:`local_areas`), so together they give the Hessian of
    ∫ sigma dS with sigma = sum_I lambda_I q_I; the global area and the volume give their
    Hessians; the translation column ∫ zdot 2 pi r |C'| du (:func:`translation_rate`) the
    area density's jet derivative on the z rows."""
    basis = geom.basis
    names, stokes = _split_stokes(dissipation)
    lam = np.asarray(lam, dtype=float)
    k = pole_rows(basis.n).shape[0]
    out = np.zeros((2 * basis.n, 2 * basis.n))
    if stokes or "membrane" in names:
        space = pressure_basis(basis, drop, coarsen)
        q = space.R @ lam[k:k + space.n]  # the tension on the fine pressure basis
        sigma = np.einsum("eqk,ek->eq", space.fine.N[0], q[space.fine.conn])
        out += F.assemble_matrix(geom, F.area().second_jet_derivative(geom) * sigma)
        k += space.n
        if not stokes:  # the z rows of the area density's jet derivative
            d2f = np.zeros((6, 6) + geom.r.shape)
            d2f[3] = F.area().pointwise(geom)[1]
            out += lam[k] * F.assemble_matrix(geom, d2f)
            k += 1
    else:
        out += lam[k] * F.area().hessian(geom)
        k += 1
    if volume or stokes:
        out += lam[k] * F.volume().hessian(geom)
        k += 1
    if k != lam.size:
        raise ValueError(f"{lam.size} multipliers for {k} constraint columns")
    return out


def _flow_system(basis, P, dissipation, C0, kappa, volume, drop, mu_hat, mu_tilde, mu, mu_b,
                 coarsen, geom, gradient):
    """(KKT matrix [[D, L], [L^T, 0]], the force -dE/dP, the energy functional)."""
    geom = Geometry(basis, P) if geom is None else geom
    energy = F.energy(C0=C0, kappa=kappa)
    f = -(energy.gradient(geom) if gradient is None else gradient)
    D = flow_damping(basis, geom, P, dissipation, mu_hat=mu_hat, mu_tilde=mu_tilde, mu=mu,
                     mu_b=mu_b)
    L = flow_constraints(geom, dissipation, volume=volume, drop=drop, coarsen=coarsen)
    m = L.shape[1]
    return np.block([[D, L], [L.T, np.zeros((m, m))]]), f, energy


def _kkt_solve(A, rhs):
    try:
        return np.linalg.solve(A, rhs)
    except np.linalg.LinAlgError:
        # dependent constraint columns (e.g. at a sphere, where the volume rate lies in the span
        # of the local inextensibility): the velocity is still unique, the multipliers are not
        return np.linalg.lstsq(A, rhs, rcond=None)[0]


# ------------------------------------------------------------------------------ relaxation
def perturbed_sphere(basis: SplineBasis, l: int = 2, amplitude: float = 1e-3) -> np.ndarray:
    """(2n,) curve rho(theta) = 1 + amplitude P_l(cos theta) (polar-angle parametrisation),
    rescaled to area 4 pi and centred at z = 0 between the poles."""
    c = np.zeros(l + 1)
    c[l] = amplitude

    def rho(u):
        return 1.0 + legendre.legval(-np.cos(np.pi * u), c)

    P = fit_curve(basis, pole_map(basis.n), lambda u: rho(u) * np.sin(np.pi * u),
                  lambda u: -rho(u) * np.cos(np.pi * u))
    n = basis.n
    P[n:] -= 0.5 * (P[n] + P[-1])
    return P


def legendre_amplitudes(basis: SplineBasis, P, lmax: int) -> np.ndarray:
    """(lmax+1,) coefficients a_l of the radius rho(x) = sum a_l P_l(x), x = cos theta, about the
    surface centroid: a_l = (2l+1)/2 ∫_{-1}^{1} rho P_l dx by the curve's quadrature."""
    g = Geometry(basis, P)
    zc = (g.z * g.dS).sum() / g.area
    dz = g.z - zc
    rho = np.sqrt(g.r**2 + dz**2)
    drho = (g.r * g.r1 + dz * g.z1) / rho
    x = dz / rho
    dx = (g.z1 * rho - dz * drho) / rho**2  # dx/du
    V = legendre.legvander(x, lmax)
    return (2 * np.arange(lmax + 1) + 1) / 2 * np.einsum("eql,eq->l", V, rho * dx * basis.w)


def relax(l: int = 2, amplitude: float = 1e-3, dissipation=("l2",), elements: int = 16,
          degree: int = DEFAULT_DEGREE, t_end: float | None = None, method: str = "bdf2",
          h: float | None = None, rtol: float = 1e-8, atol: float = 1e-11,
          volume: bool = False, mu_tilde=None) -> dict:
    """Integrate the flow D Pdot + L lambda = -dE/dP, L^T Pdot = 0 from a P_l perturbation of the
    unit sphere (kappa = 1, C0 = 0, unit viscosities) with :mod:`vesicle_common.integrators`.

    ``t_end`` defaults to 4 / gamma_l (the linearised amplitude rate), ``h`` (fixed-step methods)
    to t_end / 200. Returns arrays t, amplitude (a_l), energy E, dissipation W at the accepted
    steps, and:

    * ``rate``: -slope of a least-squares line through log|a_l| over ALL accepted steps (the
      rule), with ``fit_residual`` the RMS residual of that line; ``rate_reference`` gamma_l;
    * ``energy_identity``: max over the run of |E(t) - E(0) + 2 ∫_0^t W dt| / (E(0) - E(t_end)),
      the integral by the trapezoidal rule (vanishes as the step shrinks; the exact identity
      dE/dP . Pdot = -2 W holds at every state).
    """
    from vesicle_common import integrators

    names = _check_names(dissipation)
    if l < 2:
        raise ValueError(f"l must be >= 2, got {l}")
    basis = SplineBasis(int(elements), int(degree))
    P0 = perturbed_sphere(basis, l, amplitude)
    gamma = float(reference_rate(l, names))
    t_end = 4.0 / gamma if t_end is None else float(t_end)
    if h is None and method != "rk45":
        h = t_end / 200

    def rhs(t, y):
        return flow_velocity(basis, y, names, volume=volume, mu_tilde=mu_tilde)[0]

    t0 = time.perf_counter()
    res = integrators.solve(rhs, (0.0, t_end), P0, method=method, h=h, rtol=rtol, atol=atol)
    E_fun = F.energy()
    amp, E, W = [], [], []
    for k in range(res.y.shape[1]):
        y = res.y[:, k]
        amp.append(legendre_amplitudes(basis, y, l)[l])
        E.append(E_fun.value(Geometry(basis, y)))
        W.append(flow_velocity(basis, y, names, volume=volume, mu_tilde=mu_tilde)[2])
    amp, E, W = np.array(amp), np.array(E), np.array(W)
    t = res.t
    coef = np.polyfit(t, np.log(np.abs(amp)), 1)
    resid = np.log(np.abs(amp)) - np.polyval(coef, t)
    dissipated = np.concatenate([[0.0], np.cumsum(0.5 * (W[1:] + W[:-1]) * np.diff(t))])
    ident = np.abs(E - E[0] + 2 * dissipated).max() / (E[0] - E[-1])
    return {
        "t": t, "amplitude": amp, "energy": E, "dissipation_potential": W,
        "rate": float(-coef[0]), "rate_reference": gamma,
        "fit_residual": float(np.sqrt(np.mean(resid**2))),
        "energy_identity": float(ident),
        "status": res.status, "message": res.message, "nsteps": res.nsteps, "nfev": res.nfev,
        "njev": res.njev, "nrejected": res.nrejected, "method": method, "h": h,
        "elements": basis.elements, "degree": basis.degree, "dissipation": list(names),
        "seconds": time.perf_counter() - t0,
    }


# ------------------------------------------------------------------------------ equilibria
def equilibrium_modes(state, dissipation, elements: int, degree: int, viscosities: dict):
    """Linearised flow at the equilibrium ``state`` = (reduced_volume, c0, branch): the statics
    result, the generalised eigenvalues gamma of Z^T K Z x = gamma Z^T D Z x (ascending; K the
    Hessian of E + sigma S - p V with the statics' multipliers, D = :func:`flow_damping` and the
    admissible velocities Z of :func:`flow_constraints` with the volume, ``viscosities`` the
    mu_hat, mu, mu_b of the flow), each eigenvector's normal share
    int (v.n)^2 dS / int |v|^2 dS and its :func:`stretch`. RuntimeError if the statics did not
    converge. The cross-code end-state cases and the crossover study use it
    (membrane_fem.dynamics.equilibrium_modes is the FEM's)."""
    from .statics import equilibrium

    v, c0, branch = state
    res = equilibrium(v, c0, branch, elements, degree)
    if not res.converged:
        raise RuntimeError(f"spline equilibrium {branch} v = {v} c0 = {c0} did not converge: "
                           f"{res.message}")
    # the dense products and eigh are small: one BLAS thread, as the FEM's and the statics
    with threadpool_limits(limits=1, user_api="blas"):
        basis, P = res.basis, np.array(res.P, dtype=float)
        g = Geometry(basis, P)
        K = (F.energy(C0=c0).hessian(g) + res.tension * F.area().hessian(g)
             - res.pressure * F.volume().hessian(g))
        Z = admissible_velocities(flow_constraints(g, dissipation, volume=True))
        D = flow_damping(basis, g, P, dissipation, **viscosities)
        Kz, Dz = Z.T @ K @ Z, Z.T @ D @ Z
        gam, X = eigh(0.5 * (Kz + Kz.T), 0.5 * (Dz + Dz.T))
        V = Z @ X
        Dn, Da = damping(g, ("l2",), mu_tilde=0.0), damping(g, ("l2",), mu_tilde=1.0)
        share = np.einsum("ik,ij,jk->k", V, Dn, V) / np.einsum("ik,ij,jk->k", V, Da, V)
        st = stretch(g, V)
    return res, gam, share, st


def stretch(geom: Geometry, V: np.ndarray) -> np.ndarray:
    """(k,) relative local area change of each velocity column of ``V`` (2n, k) on the curve of
    ``geom``: ||div_s v||_L2(S) / ||v||_L2(S) (1/R0), div_s v = rdot/r + (r' rdot' + z' zdot')/a^2.
    Zero for a locally inextensible motion; the inextensibility tested only against the
    (coarsened) pressure space leaves the part orthogonal to it."""
    basis = geom.basis
    V = np.asarray(V, dtype=float).reshape(2, basis.n, -1)
    # jets of every column: (coordinate, derivative, element, quadrature point, column)
    d = np.einsum("deqj,cejk->cdeqk", basis.N[:2], V[:, basis.conn])
    rd, zd, rd1, zd1 = d[0, 0], d[1, 0], d[0, 1], d[1, 1]
    div = (rd / geom.r[..., None]
           + (geom.r1[..., None] * rd1 + geom.z1[..., None] * zd1) / (geom.a**2)[..., None])
    w = geom.dS[..., None]
    num = np.sum(div * div * w, axis=(0, 1))
    den = np.sum((rd * rd + zd * zd) * w, axis=(0, 1))
    return np.sqrt(num / np.maximum(den, 1e-300))
