"""Constraints of the statics: area, volume, translation along z, optional up-down asymmetry.

Pole regularity (r = 0, z' = 0 at both poles) is not here: those are DOFs held at zero in
:class:`membrane_fem.geometry.HermiteCurve`.

Each :class:`Constraint` is ``c(x) = F[x] - target = 0`` with ``F`` one of the functionals of
:mod:`membrane_fem.functionals` (or the linear pole-midpoint functional), and enters the Lagrangian
as ``sign * multiplier * c(x)``. Signs follow PHYSICS.md: the stationarity of
``E + sigma S - p V`` makes the area multiplier the tension sigma (sign +1) and the volume
multiplier the pressure p (sign -1).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from membrane_fem import functionals as fn


@dataclass(frozen=True)
class Constraint:
    """``c(x) = F[x] - target``; ``density`` names a functional, or "midpoint" for z(0) + z(1)."""

    name: str
    density: str
    target: float
    sign: float = 1.0

    def value(self, curve, x) -> float:
        if self.density == "midpoint":
            return float(x[curve.south[0]] + x[curve.north[0]]) - self.target
        return fn.value(curve, x, self.density) - self.target

    def jet(self, curve, x):
        """Pointwise Jet2 of the density, or None for a linear constraint."""
        if self.density == "midpoint":
            return None
        return fn.jet2(curve, x, self.density)

    def gradient(self, curve, x, jet=None) -> np.ndarray:
        """dc/dx, shape (ndof,)."""
        if self.density == "midpoint":
            g = np.zeros(curve.ndof)
            g[curve.south[0]] = g[curve.north[0]] = 1.0
            return g
        if jet is None:
            jet = self.jet(curve, x)
        return fn.assemble_gradient(curve, jet.g)


def area(target: float = 4.0 * np.pi) -> Constraint:
    """S = target (reduced units: 4 pi); multiplier = tension sigma."""
    return Constraint("area", "area", target, +1.0)


def volume(target: float) -> Constraint:
    """V = target (reduced units: v 4 pi / 3); multiplier = pressure p."""
    return Constraint("volume", "volume", target, -1.0)


def translation() -> Constraint:
    """z(0) + z(1) = 0: the pole midpoint sits at z = 0 (fixes translation along z)."""
    return Constraint("translation", "midpoint", 0.0, +1.0)


def asymmetry(offset: float, area_target: float = 4.0 * np.pi) -> Constraint:
    """Area-weighted mean height minus pole midpoint = ``offset``.

    With the translation constraint (midpoint at 0) and the area at ``area_target`` this reads
    ``int z dS = offset * area_target``. Zero for every up-down symmetric shape; used as a
    temporary constraint to push the oblate branch onto the stomatocyte or the prolate onto the
    pear branch.
    """
    return Constraint("asymmetry", "zmoment", offset * area_target, +1.0)


# --- coarse tension spaces of the local inextensibility ---------------------------------------------

class CoarsePressureSpace:
    """Continuous piecewise-quadratic tension on MACRO elements of ``coarsen`` consecutive mesh
    elements (the same interface as :class:`membrane_fem.dynamics.PressureSpace`: ``psi``
    (3, nelems, nqp) the values on each element's quadrature points, ``dofs`` (3, nelems) their
    global indices, ``n`` the dimension, ``kind``).

    Why: with the P2 tension on the velocity's own elements (2N + 1 constraints against about
    2N tangential Hermite DOFs) the discrete local inextensibility fixes the node distribution
    (the discrete energy is not reparametrisation invariant, its O(h^4) tangential force is
    balanced by a non-uniform tension): the membrane flows stall above the discrete minimiser.
    P1 (N + 1) unlocks them but approximates the tension poorly. This space has P1's count
    (N/coarsen) * 2 + 1 with quadratic accuracy, like the spline solver's tension on every 2nd
    knot (spline_ref.dynamics.PRESSURE_COARSENING; re-derived here for C0 quadratics on the
    Hermite mesh). Macro element k covers mesh elements [k c, (k+1) c) (the last one takes the
    remainder); its quadratic is the Lagrange interpolant in u on its end nodes and its
    midpoint in u. Constants are in the space, so the global area is implied.
    """

    def __init__(self, curve, coarsen: int = 2):
        coarsen = int(coarsen)
        nel = curve.elements
        if coarsen < 1 or coarsen > nel:
            raise ValueError(f"tension coarsening must be in 1..{nel}, got {coarsen}")
        self.kind = f"P2/{coarsen}"
        nmac = max(1, nel // coarsen)
        e = np.arange(nel)
        mac = np.minimum(e // coarsen, nmac - 1)  # macro element of every element
        starts = np.array([coarsen * k for k in range(nmac)] + [nel])
        u0 = curve.nodes[starts[mac]]
        u1 = curve.nodes[starts[mac + 1]]
        xi = curve.basis.X[0]  # reference points of each element, (nqp,)
        ua, ub = curve.nodes[e], curve.nodes[e + 1]
        u = ua[:, None] + (ub - ua)[:, None] * xi[None, :]  # (nelems, nqp)
        s = (u - u0[:, None]) / (u1 - u0)[:, None]  # macro reference coordinate in [0, 1]
        self.psi = np.array([(1.0 - s) * (1.0 - 2.0 * s), s * (2.0 * s - 1.0),
                             4.0 * s * (1.0 - s)])
        self.dofs = np.array([mac, mac + 1, nmac + 1 + mac])
        self.n = 2 * nmac + 1
        self.coarsen = coarsen
