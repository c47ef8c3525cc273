"""Independent reference solver for axisymmetric equilibrium shapes (spectral tangent angle).

``equilibrium(reduced_volume, c0, branch, elements, degree)`` is the common solver interface;
``elements`` is the number of sine modes, ``degree`` is ignored. See ``statics`` for the method
and ``shape_equations`` for the Euler-Lagrange cross-check.
"""
from verification.reference.statics import Result, equilibrium

__all__ = ["equilibrium", "Result"]
