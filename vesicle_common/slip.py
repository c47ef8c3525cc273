"""What both solvers' slaved parametrisations share (spline_ref.relaxation.SlavedSlip,
membrane_fem.relaxation.SlavedSlip): the slip's directions as combinations of its frame, the
choice of the slip's spacing weight, and the tangential friction of a slaved L2 flow."""
from __future__ import annotations

from typing import Callable, Iterable

import numpy as np


#: a slaved L2 flow (L2 dissipation alone, with the slip): the artificial tangential L2 friction
#: mu_tilde in units of mu_hat (1 without the slip, the seed's choice). The slip carries the
#: parametrisation; the friction's tangential velocity only pulls the nodes off the slip's fixed
#: point (a tug of war: at rest V = -s, W = -W_slip), by an amount that falls as 1 / mu_tilde
SLAVED_L2_TANGENTIAL = 1e3


def null_combinations(Sf, C) -> np.ndarray:
    """Orthonormal N with C^T Sf N = 0: the slip's directions Sc = Sf N, the frame's columns Sf
    combined so that the constraints with gradients C hold to first order."""
    from scipy.linalg import null_space

    return null_space(C.T @ Sf, rcond=1e-13)


def convex_weight(weights: Iterable[float], stiffness: Callable[[float], np.ndarray]
                  ) -> tuple[float, list]:
    """(the first weight w in ``weights`` whose ``stiffness(w)`` (a square matrix, symmetrised)
    is positive definite, else the last; [(weight, smallest eigenvalue)] of those tried)."""
    tried = []
    for w in weights:
        K = stiffness(w)
        tried.append((float(w), float(np.linalg.eigvalsh(0.5 * (K + K.T)).min())))
        if tried[-1][1] > 0.0:
            break
    if not tried:
        raise ValueError("no spacing weights to try")
    return tried[-1][0], tried
