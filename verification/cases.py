"""Canonical equilibrium cases shared by every solver's tests and by the cross-code comparison.

Each case is (branch, reduced_volume, c0). Reduced units: kappa = 1, R0 = 1.
"""
from __future__ import annotations

#: the acceptance cases of the statics issues (c0 = 0 and c0 != 0)
STATIC_CASES = (
    ("prolate", 0.8, 0.0),
    ("oblate", 0.7, 0.0),
    ("stomatocyte", 0.55, 0.0),
    ("prolate", 0.8, 1.0),
    ("oblate", 0.8, -1.0),
    # an unstable pear (one negative axisymmetric eigenvalue) on the branch that bifurcates from
    # the prolate at v = 0.7526 and folds near v = 0.8905 (reference solver, issue 3)
    ("pear", 0.8, 3.0),
)
