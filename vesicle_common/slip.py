"""What both solvers' slaved parametrisations share (spline_ref.relaxation.SlavedSlip,
membrane_fem.relaxation.SlavedSlip): the choice of the slip's spacing weight."""
from __future__ import annotations

from typing import Callable, Iterable

import numpy as np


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
