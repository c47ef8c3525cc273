"""Point fields of the spline flow on the meridian samples, for the VTU surfaces of a run.

:func:`surface_fields` (called by :meth:`spline_ref.relaxation.SplineModel.fields`, once per
output time) returns, at u = linspace(0, 1, m) (the samples of ``SplineModel.meridian``), the
(m,) arrays, all reduced (lengths R0, energies kappa, time the scene's tau):

* ``H``: mean curvature k1 + k2 (PHYSICS.md, sphere of radius R: 2/R), 1/R0; at the poles, where
  k2 = z'/(r a) is 0/0, its limit k1;
* ``v_n``, ``v_t``: the flow's velocity v (the spline with coefficients Pdot of
  :func:`spline_ref.dynamics.flow_velocity`; the physical velocity, also under the ALE mesh
  option) on the inward normal n = (-z', r')/a and the tangent t = (r', z')/a (south to north),
  R0 / tau;
* ``tension``: the membrane tension sigma, kappa / R0^2, with the sign of E + sigma S (positive:
  the membrane pulls). Under membrane viscosity or bulk fluid it is the field
  sum_I lambda_I q_I(u) of the local inextensibility multipliers in the pressure space
  :func:`spline_ref.dynamics.pressure_basis` (with the flow's ``drop`` and ``coarsen``; its basis
  is a partition of unity, so q = 1 is the global area rate and a constant field
  sigma is the tension of E + sigma S); under L2 flow it is the single multiplier of the global
  area constraint, the same at every sample. It includes the viscous (dynamic) part: it is the
  multiplier of the flow, not of a static problem; at rest it is the static tension;
* ``traction``: the normal bending force density f_n = g . n, kappa / R0^3, where g is the
  L2(dS) Riesz representative in the spline space of the bending force -dE/dP (``M g = -dE/dP``,
  M_IJ = ∫ N_I N_J dS per coordinate): the force per area that the bending energy exerts on the
  membrane, positive along the inward normal. At an equilibrium it balances the tension and
  the pressure, f_n = p - sigma H (from dE + sigma dS - p dV = 0 with dS = -∫ H psi dS,
  dV = -∫ psi dS for a displacement psi n), which the tests check.

Cost: one :func:`flow_velocity` (the model's KKT solve), one (n, n) mass matrix and three
dense (m, n) basis tables.
"""
from __future__ import annotations

import numpy as np

from . import dynamics as Dy
from . import functionals as F
from .geometry import Geometry, as_points


def mass_matrix(geom: Geometry) -> np.ndarray:
    """(n, n) M_IJ = ∫ N_I N_J dS of the curve's spline basis (one coordinate)."""
    basis = geom.basis
    N = basis.N[0]
    loc = np.einsum("eqi,eqj,eq->eij", N, N, geom.dS)
    M = np.zeros((basis.n, basis.n))
    np.add.at(M, (basis.conn[:, :, None], basis.conn[:, None, :]), loc)
    return M


def surface_fields(model, P, m: int) -> dict:
    """{name: (m,) array} of H, v_n, v_t, tension, traction at u = linspace(0, 1, m) for the
    spline model ``model`` (``basis``, ``kw`` of flow_velocity, ``c0``) at control points P."""
    basis = model.basis
    n = basis.n
    P = np.asarray(P, dtype=float)
    Q = as_points(P, n)
    u = np.linspace(0.0, 1.0, m)
    B = basis.evaluate(u, 2)  # (3, m, n)
    r, r1, r2 = B @ Q[0]
    _, z1, z2 = B @ Q[1]
    a = np.hypot(r1, z1)
    k1 = (-r2 * z1 + r1 * z2) / a**3
    pole = r <= 1e-12 * np.abs(r).max()
    with np.errstate(divide="ignore", invalid="ignore"):
        k2 = np.where(pole, k1, z1 / (r * a))
    Pdot, lam, _ = Dy.flow_velocity(basis, P, **model.kw)
    vr, vz = B[0] @ Pdot[:n], B[0] @ Pdot[n:]
    nr, nz = -z1 / a, r1 / a
    names = tuple(model.kw.get("dissipation", ()))
    npole = 4
    if "membrane" in names or "stokes" in names:
        kw = {k: model.kw[k] for k in ("drop", "coarsen") if k in model.kw}
        qb = Dy.pressure_basis(basis, **kw)
        tension = qb.evaluate(u, 0)[0] @ lam[npole:npole + qb.n]
    else:
        tension = np.full(m, lam[npole])
    geom = Geometry(basis, P)
    f = -F.energy(C0=model.kw.get("C0", 0.0), kappa=model.kw.get("kappa", 1.0)).gradient(geom)
    M = mass_matrix(geom)
    g = np.linalg.solve(M, f.reshape(2, n).T)  # (n, 2): coefficients of g_r, g_z
    gr, gz = B[0] @ g[:, 0], B[0] @ g[:, 1]
    return {"H": k1 + k2, "v_n": nr * vr + nz * vz, "v_t": (r1 * vr + z1 * vz) / a,
            "tension": tension, "traction": nr * gr + nz * gz}
