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
