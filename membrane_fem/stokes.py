"""Bulk fluid on the Hermite curve: the axisymmetric single layer and the bulk damping matrix.

Equal viscosity mu_b inside and outside (PHYSICS.md, "Bulk fluid"). A force density q (force per
unit area exerted BY the membrane ON the fluid) gives the surface velocity

    u(x0) = S[q](x0) = (1 / (8 pi mu_b)) ∫ M(x, x0) q(x) dl(x),    dl = a du,

with M the ring Stokeslet (the 3D Stokeslet integrated over the azimuth of the source ring,
complete elliptic integrals), taken from :func:`spline_ref.stokes.ring_kernel`: a pure kernel
function verified on its own there (issue 7 allows exactly that import, and
:func:`spline_ref.stokes.tanh_sinh`, a quadrature rule; nothing else comes from spline_ref).
``M[..., a, b]``: velocity component a at the target ring x0, force component b at the source
ring x (0 = r, 1 = z); M carries the source radius (M ~ r / distance), M = 0 at coincident rings,
and where the rings meet M_rr, M_zz ~ -2 log|x - x0| (M_rz, M_zr ~ dz log|x - x0|). S is
positive: on a sphere of radius a a uniform q = F e_z / (4 pi a^2) moves it rigidly with
U = F / (6 pi mu_b a).

Traction space
--------------
The same C1 cubic Hermite space as the velocity, both components, with the velocity's pole
conditions (q_r = 0 and dq_z/du = 0 at both poles): a regular axisymmetric traction has them
(q is single-valued on the axis and q_z is even in the distance from it). Why this space:
the coupling C (the mass matrix, ∫ N_i N_k dS) is then square and SPD, D_st = C A^-1 C^T is the
Galerkin approximation of the single layer's inverse on exactly the velocity space, and the
Galerkin quadratic form Pdot^T D_st Pdot is variational (errors in the traction enter it
squared). The pole conditions also drop the two radial traction functions living where
r ~ 0: with them the smallest eigenvalue of the deflated A_c falls 15-fold (measured on the
prolate spheroid v = 0.8: 4.2e-8 -> 2.8e-9 of the largest at 16 elements, 2.8e-9 -> 1.9e-10 at
32).
Unknowns: the free DOFs of :class:`membrane_fem.geometry.HermiteCurve` (4N on N elements).

Singular quadrature
-------------------
Targets are the Gauss points (``nouter`` per element, default 6) of an outer rule; sources on
elements at least two elements away from the target's element use the same Gauss rule, so that
reciprocity (r0 M_ab(x, x0) = r M_ba(x0, x)) makes that part of the Galerkin matrix exactly
symmetric and its kernel is evaluated once per unordered element pair. The logarithmic
singularity is split off by splitting the target's own element at the target u0: on each
piece, and on the two neighbouring elements (near-singular at their shared node), the
tanh-sinh rule puts its nodes double-exponentially close to the piece ends, so the log (and the
d log d terms behind it) at the ends costs only an exponentially small error (rule step
``ts_step``; the error is measured against the step in tests/membrane_fem/test_stokes.py). The
outer integral of the inner one, summed over all source elements, is smooth inside each element
(its singularities sit at the nodes, where the C1 Hermite functions' second derivatives jump),
so the fixed outer Gauss rule converges algebraically under refinement. Every reference-
coordinate table (Hermite values at targets and near nodes, pair lists, scatter indices)
depends only on the mesh and is built once per :class:`SingleLayer` (:func:`single_layer`
caches one per mesh). The neighbour blocks are computed both ways (targets in e with sources in
e + 1, and targets in e + 1 with sources in e) and A is symmetrised; taking one of them and its
transpose instead (reciprocity) was measured worse: Galerkin eigenvalue error at 64 elements
1.1e-10 against 1.5e-11, converging like h^4 instead of h^8 (the leading errors of the two
rules cancel in the average) for no measurable saving. Limitation: two sheets of the surface
closer than about one element length in space but far apart along the meridian (a tight neck)
are integrated by the far Gauss rule without near-singular treatment (on the stomatocyte
v = 0.55, c0 = 0.2, neck gap 0.16 R0, 24 and 48 elements, the dissipation of the flow velocity
changes by 1.6e-9 and 3.6e-10 relative from 6 to 12 outer points).

Near-null space and the volume
------------------------------
∫ M(x, x0) n(x) dl(x) = 0 for the normal density of a closed surface (a uniform pressure moves
no fluid: incompressibility), so the Galerkin matrix A has one eigenvalue at discretisation-error
level (the projection of n onto the traction space). :func:`bulk_damping` deflates it:
A_c = A + c b b^T with b_k = ∫ N_k . n_out dS (the volume flux of traction function k,
n_out = (z', -r')/a) and c = 2 R / (3 mu_b S) (R = sqrt(S / 4 pi)), which gives the normal
density the eigenvalue of the sphere's translation, 2 R / (3 mu_b). In the continuum the flux
condition of S[q] = v - c b(q) n_out gives b(q) = (dV/dt) / (c S): for a volume-conserving
velocity the traction is the one with zero mean pressure and its dissipation is unchanged,
while a volume change costs a finite (dV/dt)^2 / (c S^2) instead of the fluid's infinite one.
The flow therefore keeps the discrete volume constraint b . Pdot = dV/dt = 0 (the same b on the
velocity side is exactly dV/dt of the Hermite curve): :class:`membrane_fem.dynamics.Flow`
refuses the bulk fluid without it.

Matrices (full DOF layout of the curve, (ndof, ndof); the r field then the z field):

* ``A_{(a j),(b k)} = (1/(8 pi mu_b)) ∫ N_j(x0) ∫ M_ab(x, x0) N_k(x) dl(x) dS(x0)``;
* ``C_{(a i),(b k)} = delta_ab ∫ N_i N_k dS``;
* ``D_st = C A_c^-1 C^T`` on the free DOFs (zero rows and columns at the four pole DOFs):
  with A Q = C^T Pdot the traction's coefficients, the power ∫ q . v dS = Pdot^T D_st Pdot is
  the fluid's dissipation 2 mu_b ∫ D:D dV, so W = Pdot^T D_st Pdot / 2 = mu_b ∫ D:D dV.

Units: lengths in R0 (reduced), mu_b the reduced bulk viscosity (mu_b R0^3 / (kappa tau)).
``python -m membrane_fem.stokes`` prints the sphere identities (:func:`sphere_identities`) and
the assembly time against elements (:func:`assembly_times`); measured on this shared 2-core
machine (loaded, best of 7, one BLAS thread) D_st at 16, 32, 64 elements: 3.1, 7.6, 24 ms CPU
(spline_ref quintic: 2.9, 7.6, 23 ms in the same process).
"""
from __future__ import annotations

import time
from functools import cached_property

import numpy as np
from scipy.linalg import cholesky, solve_triangular

from membrane_fem.element import hermite_reference
from membrane_fem.geometry import HermiteCurve, make_nodes
from spline_ref.stokes import ring_kernel, tanh_sinh

TWO_PI = 2.0 * np.pi
DEFAULT_NOUTER = 6
DEFAULT_TS_STEP = 1.0 / 6.0
DEFAULT_TS_SPAN = 3.0


def gauss01(n: int):
    """Gauss-Legendre nodes and weights on [0, 1], each (n,)."""
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (x + 1.0), 0.5 * w


class SingleLayer:
    """Galerkin single layer on the Hermite space of ``curve``'s mesh (module docstring).

    Geometry is given either as the curve's DOF vector ``x`` (ndof,) or, for tests on exact
    shapes, as ``shape(u) -> (r, z, dr/du, dz/du)`` (arrays of u's shape). Tables built here
    depend only on the mesh: reuse one instance for every configuration on it.
    """

    def __init__(self, curve: HermiteCurve, nouter: int = DEFAULT_NOUTER,
                 ts_step: float = DEFAULT_TS_STEP, ts_span: float = DEFAULT_TS_SPAN):
        if curve.elements < 3:
            raise ValueError(f"the single layer needs at least 3 elements, got {curve.elements}")
        self.curve = curve
        self.nodes = curve.nodes.copy()
        self.E = curve.elements
        self.h = np.diff(self.nodes)  # (E,)
        self.nouter = int(nouter)
        self.xi, self.wxi = gauss01(self.nouter)
        self.ts = tanh_sinh(ts_step, ts_span)
        ed = curve.basis.element_dofs  # (4, E) DOFs of one field
        self.ed = ed
        self.nfield = curve.nfield
        self.ndof = curve.ndof
        self.free = curve.free
        #: (4, E) Hermite scale factors: value functions 1, slope functions h
        self.scale = np.array([np.ones(self.E), self.h, np.ones(self.E), self.h])

    # ------------------------------------------------------------------ layout (mesh only)
    @cached_property
    def u0(self) -> np.ndarray:
        """(E, nouter) target parameters."""
        return self.nodes[:-1, None] + self.h[:, None] * self.xi[None, :]

    @cached_property
    def w0(self) -> np.ndarray:
        """(E, nouter) outer weights in u."""
        return self.h[:, None] * self.wxi[None, :]

    @cached_property
    def _target_tables(self):
        """Hermite values and u-derivatives at the targets, each (4, E, nq), scaled."""
        val, d1, _ = hermite_reference(self.xi)  # (4, nq)
        v = val[:, None, :] * self.scale[:, :, None]
        d = d1[:, None, :] * (self.scale / self.h[None, :])[:, :, None]
        return v, d

    @cached_property
    def near(self):
        """Near-node layout of every target q: four groups of k tanh-sinh nodes, the left
        neighbour, the own element's pieces [0, xi_q] and [xi_q, 1] (split at the target), the
        right neighbour. Returns ``offset`` (Nn,) the source element relative to the target's,
        ``ref`` (nq, Nn) reference coordinates in the source element, ``wref`` (nq, Nn) weights
        in reference units, ``k``; Nn = 4 k."""
        t, tc, w = self.ts
        xi = self.xi[:, None]
        k = t.size
        one = np.ones((self.nouter, 1))
        groups = [(-1, one * t[None, :], one * w[None, :]),            # left: singular at 1
                  (0, xi * tc[None, :], xi * w[None, :]),               # [0, xi]: singular at xi
                  (0, xi + (1.0 - xi) * t[None, :], (1.0 - xi) * w[None, :]),  # [xi, 1]
                  (1, one * tc[None, :], one * w[None, :])]             # right: singular at 0
        off = np.concatenate([np.full(k, g[0]) for g in groups])
        ref = np.concatenate([g[1] for g in groups], axis=1)  # (nq, Nn)
        wref = np.concatenate([g[2] for g in groups], axis=1)
        return {"offset": off, "ref": ref, "wref": wref, "k": k}

    @cached_property
    def _near_tables(self):
        """Source element of every near node (E, Nn), validity mask (E, Nn), Hermite values and
        u-derivatives (4, E, nq, Nn) scaled by the source element, u-weights (E, nq, Nn)."""
        nr = self.near
        E = self.E
        s = np.arange(E)[:, None] + nr["offset"][None, :]
        valid = (s >= 0) & (s < E)
        s = np.clip(s, 0, E - 1)
        val, d1, _ = hermite_reference(nr["ref"])  # (4, nq, Nn)
        sc = self.scale[:, s]  # (4, E, Nn)
        hs = self.h[s]  # (E, Nn)
        v = val[:, None] * sc[:, :, None, :]
        d = d1[:, None] * (sc / hs[None])[:, :, None, :]
        wu = nr["wref"][None] * (hs * valid)[:, None, :]
        return s, valid, v, d, wu

    @cached_property
    def _far_pairs(self):
        """Element pairs (i, j) with j >= i + 2, each (npairs,)."""
        return np.triu_indices(self.E, 2)

    @cached_property
    def _scatter(self):
        """Flat (ndof^2) indices of the far blocks (pairs, 2, 2, 4, 4) and of the near blocks
        (E, 2, 2, 4, 4) of each near offset (-1, 0, 1)."""
        nf, nd, ed = self.nfield, self.ndof, self.ed
        comp = np.arange(2) * nf
        i, j = self._far_pairs

        def idx(e, s):
            rows = comp[None, :, None, None, None] + ed.T[e][:, None, None, :, None]
            cols = comp[None, None, :, None, None] + ed.T[s][:, None, None, None, :]
            return (rows * nd + cols).ravel()

        E = self.E
        e = np.arange(E)
        near = {o: idx(e, np.clip(e + o, 0, E - 1)) for o in (-1, 0, 1)}
        return idx(i, j), near

    # ------------------------------------------------------------------ geometry
    def _points(self, x, v, d, elem):
        """(r, z, r', z') of the DOF vector x at points with Hermite tables v, d (4, ...) of the
        elements ``elem`` (an index array broadcasting against the point axes after the first)."""
        lr = x[:self.nfield][self.ed][:, elem]  # (4, ...) local DOFs of the r field
        lz = x[self.nfield:][self.ed][:, elem]
        return tuple(np.einsum("i...,i...->...", c, t) for c, t in ((lr, v), (lz, v), (lr, d),
                                                                      (lz, d)))

    def target_geometry(self, x=None, shape=None):
        """(r, z, r', z') at the targets, each (E, nq)."""
        if shape is not None:
            return tuple(np.asarray(c, dtype=float) for c in shape(self.u0))
        v, d = self._target_tables
        return self._points(np.asarray(x, dtype=float), v, d,
                            np.arange(self.E)[:, None])

    def near_geometry(self, x=None, shape=None):
        """(r, z, a) at the near nodes, each (E, nq, Nn)."""
        s, _, v, d, _ = self._near_tables
        if shape is not None:
            u = self.nodes[s][:, None, :] + self.h[s][:, None, :] * self.near["ref"][None]
            r, z, dr, dz = (np.asarray(c, dtype=float) for c in shape(u))
        else:
            r, z, dr, dz = self._points(np.asarray(x, dtype=float), v, d, s[:, None, :])
        return r, z, np.hypot(dr, dz)

    # ------------------------------------------------------------------ operators
    def _kernels(self, x=None, shape=None, tgt=None):
        """Target geometry, far kernel (pairs, nq_t, nq_s, 2, 2) for sources in element j >= i+2
        of targets in element i, near kernel (E, nq, Nn, 2, 2) times the near u-weights and a.
        ``tgt``: the target geometry if already evaluated."""
        r0, z0, dr0, dz0 = self.target_geometry(x, shape) if tgt is None else tgt
        i, j = self._far_pairs
        Mf = ring_kernel(r0[j][:, None, :], z0[j][:, None, :],
                         r0[i][:, :, None], z0[i][:, :, None])
        rn, zn, an = self.near_geometry(x, shape)
        Mn = ring_kernel(rn, zn, r0[:, :, None], z0[:, :, None])
        Mn *= (self._near_tables[4] * an)[..., None, None]
        return (r0, z0, dr0, dz0), Mf, Mn

    def matrix(self, x=None, shape=None, mu_b: float = 1.0, tgt=None) -> np.ndarray:
        """(ndof, ndof) Galerkin single layer A on the full DOF layout (not symmetrised; its
        antisymmetric part is near-field quadrature error)."""
        (r0, _, dr0, dz0), Mf, Mn = self._kernels(x, shape, tgt)
        a0 = np.hypot(dr0, dz0)
        v0, _ = self._target_tables  # (4, E, nq)
        Tt = v0 * (TWO_PI * r0 * a0 * self.w0)[None]  # target functions times dS weights
        Ts = v0 * (a0 * self.w0)[None]  # source functions times dl weights
        i, j = self._far_pairs
        # far: Z[p, a, b, m, n] = sum_{q, s} Tt[m, i, q] Mf[p, q, s, a, b] Ts[n, j, s]
        Mp = np.moveaxis(Mf, (3, 4), (1, 2))  # (pairs, 2, 2, nq, nq)
        Zf = (np.transpose(Tt[:, i], (1, 0, 2))[:, None, None] @ Mp) \
            @ np.transpose(Ts[:, j], (1, 2, 0))[:, None, None]  # (pairs, 2, 2, 4, 4)
        # near: Y[e, q, a, b, n] = sum_k Mn[e, q, k, a, b] Nn[n, e, q, k], per offset
        vn = self._near_tables[2]
        off = self.near["offset"]
        far_idx, near_idx = self._scatter
        nd = self.ndof
        out = np.bincount(far_idx, Zf.ravel(), minlength=nd * nd).reshape(nd, nd)
        out = out + out.T
        TtT = np.transpose(Tt, (1, 0, 2))  # (E, 4, nq)
        for o in (-1, 0, 1):
            sel = off == o
            Mo = np.moveaxis(Mn[:, :, sel], (3, 4), (2, 3))  # (E, nq, 2, 2, k)
            No = np.transpose(vn[:, :, :, sel], (1, 2, 3, 0))  # (E, nq, k, 4)
            Y = Mo @ No[:, :, None]  # (E, nq, 2, 2, 4)
            Z = np.einsum("emq,eqabn->eabmn", TtT, Y)  # (E, 2, 2, 4, 4)
            out += np.bincount(near_idx[o], Z.ravel(), minlength=nd * nd).reshape(nd, nd)
        return out / (8.0 * np.pi * mu_b)

    def velocity(self, density, x=None, shape=None, mu_b: float = 1.0) -> np.ndarray:
        """(2, E, nq) velocity S[q] at the targets for a force density on the fluid given as a
        function of the parameter, ``density(u) -> (q_r, q_z)`` (the quadrature of
        :meth:`matrix` applied to a smooth density; for the sphere identities)."""
        (r0, _, dr0, dz0), Mf, Mn = self._kernels(x, shape)
        a0 = np.hypot(dr0, dz0)
        i, j = self._far_pairs
        q = np.asarray(density(self.u0), dtype=float)  # (2, E, nq)
        ws = a0 * self.w0
        u = np.zeros((2, self.E, self.nouter))
        # sources in j of targets in i, and (reciprocity) sources in i of targets in j
        np.add.at(u, (slice(None), i), np.einsum("pqsab,bps->apq", Mf, (q * ws)[:, j]))
        ratio = r0[i][:, :, None] / r0[j][:, None, :]  # (pairs, q in i, s in j)
        Mt = np.swapaxes(Mf, 3, 4) * ratio[..., None, None]  # M(x_i, x_j) for targets in j
        np.add.at(u, (slice(None), j), np.einsum("pqsab,bpq->aps", Mt, (q * ws)[:, i]))
        s, _, _, _, _ = self._near_tables
        un = self.nodes[s][:, None, :] + self.h[s][:, None, :] * self.near["ref"][None]
        qn = np.asarray(density(un), dtype=float)  # (2, E, nq, Nn)
        u += np.einsum("eqkab,beqk->aeq", Mn, qn)
        return u / (8.0 * np.pi * mu_b)

    def coupling(self, x=None, shape=None, tgt=None) -> np.ndarray:
        """(ndof, ndof) C = blockdiag(∫ N_i N_k dS, same), outer rule."""
        r0, _, dr0, dz0 = self.target_geometry(x, shape) if tgt is None else tgt
        v0, _ = self._target_tables
        W = TWO_PI * r0 * np.hypot(dr0, dz0) * self.w0
        loc = np.einsum("ieq,eq,jeq->ije", v0, W, v0)  # (4, 4, E)
        nf, nd = self.nfield, self.ndof
        Mm = np.bincount((self.ed[:, None, :] * nf + self.ed[None, :, :]).ravel(), loc.ravel(),
                         minlength=nf * nf).reshape(nf, nf)
        C = np.zeros((nd, nd))
        C[:nf, :nf] = Mm
        C[nf:, nf:] = Mm
        return C

    def volume_flux(self, x=None, shape=None, tgt=None) -> np.ndarray:
        """(ndof,) b_(a k) = ∫ N_k n_out,a dS, n_out = (z', -r')/a: b . Pdot = dV/dt exactly for
        a Hermite velocity on the Hermite curve x (integrand of degree 8 on each element, exact
        for nouter >= 5)."""
        r0, _, dr0, dz0 = self.target_geometry(x, shape) if tgt is None else tgt
        v0, _ = self._target_tables
        W = TWO_PI * r0 * self.w0
        nf = self.nfield
        out = np.zeros(self.ndof)
        for c, g in ((0, dz0), (1, -dr0)):
            out[c * nf:(c + 1) * nf] = np.bincount(
                self.ed.ravel(), np.einsum("ieq,eq->ie", v0, W * g).ravel(), minlength=nf)
        return out


_LAYERS: dict = {}


def single_layer(curve: HermiteCurve) -> SingleLayer:
    """The :class:`SingleLayer` of ``curve``'s mesh (default rules), built once per mesh."""
    key = (curve.nodes.tobytes(), curve.ndof)
    if key not in _LAYERS:
        if len(_LAYERS) >= 8:  # ~15 MB of tables each at 192 elements
            _LAYERS.clear()
        _LAYERS[key] = SingleLayer(curve)
    return _LAYERS[key]


def deflation_constant(area: float, mu_b: float = 1.0) -> float:
    """c = 2 R / (3 mu_b S), R = sqrt(S / (4 pi)) (module docstring)."""
    return 2.0 * np.sqrt(area / (4.0 * np.pi)) / (3.0 * mu_b * area)


def bulk_damping(layer: SingleLayer, x=None, shape=None, mu_b: float = 1.0,
                 deflation: bool = True, return_parts: bool = False):
    """(ndof, ndof) D_st = C A_c^-1 C^T on the free DOFs (zero at the pole DOFs);
    W = xdot^T D_st xdot / 2 = mu_b ∫ D:D dV for volume-conserving xdot.

    A is symmetrised, (A + A^T)/2, restricted to the free (traction) DOFs and deflated
    (module docstring; ``deflation=False`` leaves the nearly singular A). Cholesky: raises
    numpy.linalg.LinAlgError if A_c is not positive definite (a curve far from admissible).
    ``return_parts`` also returns (A_c, C) on the free DOFs (nfree, nfree).
    """
    fr = layer.free
    tgt = layer.target_geometry(x, shape)
    A = layer.matrix(x, shape, mu_b, tgt)
    A = 0.5 * (A + A.T)[np.ix_(fr, fr)]
    C = layer.coupling(x, shape, tgt)[np.ix_(fr, fr)]
    if deflation:
        b = layer.volume_flux(x, shape, tgt)[fr]
        r0, _, dr0, dz0 = tgt
        area = float(np.sum(TWO_PI * r0 * np.hypot(dr0, dz0) * layer.w0))
        A = A + deflation_constant(area, mu_b) * np.outer(b, b)
    # D = C A_c^-1 C = G^T G with G = Lc^-1 C, A_c = Lc Lc^T: symmetric by construction
    G = solve_triangular(cholesky(A, lower=True, check_finite=False), C, lower=True,
                         check_finite=False)
    D = np.zeros((layer.ndof, layer.ndof))
    Df = G.T @ G
    D[np.ix_(fr, fr)] = 0.5 * (Df + Df.T)
    return (D, A, C) if return_parts else D


def flow_bulk_damping(curve: HermiteCurve, x, mu_b: float = 1.0) -> np.ndarray:
    """D_st of configuration x (ndof,) on the cached layer of ``curve``'s mesh."""
    return bulk_damping(single_layer(curve), x, mu_b=mu_b)


# ------------------------------------------------------------------------------ sphere identities
def sphere_block(l: int, a: float = 1.0, mu_b: float = 1.0) -> np.ndarray:
    """(2, 2) single layer of a sphere of radius a on the axisymmetric vector harmonics of degree
    l >= 1: q = q_n P_l(cos th) e_r + q_t dP_l/dth e_th (e_r outward, th the polar angle) gives
    u = u_n P_l e_r + u_t dP_l/dth e_th, (u_n, u_t) = block @ (q_n, q_t), with

        block = a / (mu_b (2l-1)(2l+1)(2l+3)) [[2l(l+1), 3l(l+1)], [3, 2l^2+2l+3]].

    Source: Lamb's general solution inside and outside the sphere (Happel & Brenner, "Low
    Reynolds number hydrodynamics", 1965, section 3.2), q the traction jump; the closed form is
    the one derived in spline_ref.stokes.sphere_block (written out here, not imported). Checks
    (tests/membrane_fem/test_stokes.py): l = 1 gives the Stokes drag (e_z = P_1 e_r + dP_1/dth
    e_th moves with u = 2 a q / (3 mu_b)); with u_t = 2 u_n / (l(l+1)) (inextensibility) the power
    gives the quasi-spherical bulk friction mu_b a^3 (2l+1)(2l^2+2l-1)/(l(l+1)) (Milner & Safran
    1987).
    """
    if l < 1:
        raise ValueError(f"need l >= 1 (l = 0, the normal density, is the null space), got {l}")
    L = l * (l + 1.0)
    return (a / (mu_b * (2 * l - 1.0) * (2 * l + 1.0) * (2 * l + 3.0))
            * np.array([[2.0 * L, 3.0 * L], [3.0, 2.0 * L + 3.0]]))


def sphere_shape(a: float = 1.0, z0: float = 0.0):
    """``shape(u) -> (r, z, r', z')`` of the sphere of radius a centred at z0, th = pi (1 - u)."""
    def shape(u):
        u = np.asarray(u, dtype=float)
        return (a * np.sin(np.pi * u), z0 - a * np.cos(np.pi * u),
                a * np.pi * np.cos(np.pi * u), a * np.pi * np.sin(np.pi * u))
    return shape


def sphere_harmonic(l: int, cn: float, ct: float):
    """``density(u) -> (q_r, q_z)`` of cn P_l(cos th) e_r + ct dP_l/dth e_th on
    :func:`sphere_shape` (th = pi (1 - u))."""
    from numpy.polynomial import legendre

    c = np.zeros(l + 1)
    c[l] = 1.0
    dc = legendre.legder(c)

    def density(u):
        th = np.pi * (1.0 - np.asarray(u, dtype=float))
        ct_, st_ = np.cos(th), np.sin(th)
        P = legendre.legval(ct_, c)
        dP = -st_ * legendre.legval(ct_, dc)
        # e_r = (sin th, cos th), e_th = (cos th, -sin th) in (r, z) components
        return (cn * P * st_ + ct * dP * ct_, cn * P * ct_ - ct * dP * st_)
    return density


def sphere_identities(elements=(8, 16, 32, 64), lmax: int = 8, lgal: int = 4, a: float = 1.0,
                      mu_b: float = 1.0, z0: float = 0.0, grading: float = 0.0) -> list:
    """Relative errors of the single layer on the exact sphere (radius a, centre z0), per number
    of elements: rows (elements, drag, harmonics, galerkin).

    ``drag``: uniform traction q = e_z / (4 pi a^2) must move the sphere with
    U = 1 / (6 pi mu_b a) (max over targets, both components, of |u - U e_z| / U);
    ``harmonics``: the quadrature's S[q] at the targets for the 2 (lmax) densities of
    :func:`sphere_harmonic` against :func:`sphere_block` (max relative error);
    ``galerkin``: the generalised eigenvalues of the Galerkin pencil (A, C) on the free DOFs
    matched (nearest) to the 2 lgal exact eigenvalues of l = 1..lgal (max relative error).
    """
    import scipy.linalg as sla

    shape = sphere_shape(a, z0)
    # the block is not symmetric in this (non-normalised) basis; its eigenvalues are real
    exact = [e.real for l in range(1, lgal + 1)
             for e in np.linalg.eigvals(sphere_block(l, a, mu_b))]
    rows = []
    for E in elements:
        layer = SingleLayer(HermiteCurve(make_nodes(E, grading)))
        U = 1.0 / (6.0 * np.pi * mu_b * a)
        q0 = 1.0 / (4.0 * np.pi * a * a)
        u = layer.velocity(lambda uu, q0=q0: (np.zeros_like(uu), np.full_like(uu, q0)),
                           shape=shape, mu_b=mu_b)
        drag = max(np.abs(u[1] / U - 1.0).max(), np.abs(u[0] / U).max())
        harm = 0.0
        for l in range(1, lmax + 1):
            B = sphere_block(l, a, mu_b)
            for cn, ct in ((1.0, 0.0), (0.0, 1.0)):
                v = layer.velocity(sphere_harmonic(l, cn, ct), shape=shape, mu_b=mu_b)
                un, ut = B @ np.array([cn, ct])
                ex = np.array(sphere_harmonic(l, un, ut)(layer.u0))
                harm = max(harm, np.abs(v - ex).max() / np.abs(ex).max())
        fr = layer.free
        A = layer.matrix(shape=shape, mu_b=mu_b)
        A = 0.5 * (A + A.T)[np.ix_(fr, fr)]
        C = layer.coupling(shape=shape)[np.ix_(fr, fr)]
        lam = sla.eigh(A, C, eigvals_only=True)
        idx = [int(np.argmin(np.abs(lam - e))) for e in exact]
        if len(set(idx)) != len(idx):
            gal = np.inf  # two exact eigenvalues matched to one discrete one: unresolved
        else:
            gal = max(abs(lam[i] / e - 1.0) for i, e in zip(idx, exact))
        rows.append((E, float(drag), float(harm), float(gal)))
    return rows


# ------------------------------------------------------------------------------ benchmark
def assembly_times(elements=(16, 32, 64), repeat: int = 5):
    """Rows (elements, A wall s, A cpu s, D_st wall s, D_st cpu s): best of ``repeat`` on the
    Hermite interpolant of the unit sphere, tables cached (as in a time step), one BLAS thread."""
    from threadpoolctl import threadpool_limits

    from membrane_fem.dynamics import unit_sphere

    rows = []
    with threadpool_limits(limits=1, user_api="blas"):
        for E in elements:
            curve = HermiteCurve(make_nodes(E))
            x = unit_sphere(curve)
            layer = SingleLayer(curve)
            bulk_damping(layer, x)  # builds the tables

            def best(f):
                w = c = np.inf
                for _ in range(repeat):
                    t0, c0 = time.perf_counter(), time.process_time()
                    f()
                    w = min(w, time.perf_counter() - t0)
                    c = min(c, time.process_time() - c0)
                return w, c

            wa, ca = best(lambda lay=layer, y=x: (lay.matrix(y), lay.coupling(y)))
            wd, cd = best(lambda lay=layer, y=x: bulk_damping(lay, y))
            rows.append((E, wa, ca, wd, cd))
    return rows


def main() -> None:
    print("single-layer identities on the exact unit sphere (relative errors)")
    print(f"{'elements':>8s} {'drag':>9s} {'harmonics l<=8':>15s} {'Galerkin l<=4':>14s}")
    for E, d, h, g in sphere_identities():
        print(f"{E:8d} {d:9.1e} {h:15.1e} {g:14.1e}")
    print()
    print("FEM single layer (cubic Hermite, 6 outer Gauss points, tanh-sinh near field), "
          "unit sphere, best of 5, one BLAS thread")
    print(f"{'elements':>8s} {'A+C wall ms':>12s} {'A+C cpu ms':>11s} "
          f"{'D_st wall ms':>13s} {'D_st cpu ms':>12s}")
    for E, wa, ca, wd, cd in assembly_times():
        print(f"{E:8d} {1e3 * wa:12.1f} {1e3 * ca:11.1f} {1e3 * wd:13.1f} {1e3 * cd:12.1f}")


if __name__ == "__main__":
    main()
