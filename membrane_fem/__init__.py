"""Companion solver on scikit-fem cubic Hermite (C1) elements, written independently of spline_ref.

Modules: ``element`` (Hermite element in reference coordinates), ``geometry`` (meridian DOFs,
pole conditions, quantities at quadrature points), ``functionals`` (energy, area, volume,
parametrisation functionals with exact gradients and Hessians as scikit-fem forms),
``constraints``, ``statics`` (``equilibrium``: the common solver interface), ``convergence``
(the studies behind the slow tests), and the dynamics: ``assembly`` (dense vectorised assembly
on the jet slots), ``dissipation`` (L2 and membrane-viscosity damping), ``dynamics`` (constraints,
tension space, the KKT flow, ``modes``) and ``relaxation`` (the model the shared driver runs).
The bulk fluid: ``stokes`` (the single layer on the Hermite curve, with only the ring kernel and
a quadrature rule taken from ``spline_ref.stokes``, and the bulk damping D_st), added to the flow
by ``dynamics``.
"""
