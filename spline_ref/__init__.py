"""Isogeometric B-spline solver for axisymmetric vesicles (the seed's method, made tight).

Modules: ``basis`` (B-splines at Gauss points), ``geometry`` (curve quantities at quadrature
points), ``functionals`` (E, S, V, A with exact derivatives), ``constraints`` (pole conditions),
``shapes`` (initial curves, branch classification), ``statics`` (equilibrium shapes).
"""
__all__ = ["equilibrium"]


def equilibrium(*args, **kwargs):
    from .statics import equilibrium as _eq

    return _eq(*args, **kwargs)
