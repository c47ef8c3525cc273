"""Companion solver on scikit-fem cubic Hermite (C1) elements (independent of spline_ref)."""
