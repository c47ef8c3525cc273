"""Generic test configurations shared by the test suite (in the spirit of ``numpy.testing``)."""
from __future__ import annotations

import numpy as np

from .constraints import pole_map


def wobbly_curve(basis, seed=0):
    """A generic admissible curve: a perturbed, non-uniformly parametrised ellipse, as the flat
    control-point vector (2n,) with r = 0 at both poles (z' at the poles is left free)."""
    rng = np.random.default_rng(seed)
    g = basis.greville()
    th = np.pi * (g + 0.08 * np.sin(2 * np.pi * g))
    r = 0.9 * np.sin(th) * (1 + 0.05 * rng.standard_normal(g.size))
    z = -1.3 * np.cos(th) + 0.03 * rng.standard_normal(g.size)
    r[0] = r[-1] = 0.0
    return np.concatenate([r, z])


def random_velocity(n, seed=3):
    """Random control-point velocity (2n,) that keeps the poles regular (rdot = 0, zdot' = 0)."""
    rng = np.random.default_rng(seed)
    T = pole_map(n, fix_translation=False)
    return T @ rng.standard_normal(T.shape[1])
