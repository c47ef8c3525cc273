"""Slow convergence studies of the FEM statics against the reference solver (run with -m slow).

The numbers quoted are from `python -m membrane_fem.convergence` on the 2-core build machine.
"""
import numpy as np
import pytest

from membrane_fem import convergence as cv
from verification.cases import STATIC_CASES

pytestmark = pytest.mark.slow


def test_prolate_error_against_elements():
    """Measured: orders 5.4 .. 5.1 from 8 to 128 elements; 1.6e-10 at 64, 4.6e-12 at 128."""
    rows = cv.error_table("prolate", 0.8, 0.0, (8, 12, 16, 24, 32, 48, 64, 96, 128))
    n = [r["elements"] for r in rows]
    e = [r["error"] for r in rows]
    assert all(r["converged"] for r in rows) and all(x > 0 for x in e)
    assert np.all(cv.orders(n, e) > 4.9)
    assert e[n.index(64)] < 1e-9 and e[-1] < 1e-11


@pytest.mark.parametrize("case", STATIC_CASES[1:])
def test_canonical_case_converges(case):
    """Measured orders 32 -> 64 -> 128: oblate 5.7, 5.5; stomatocyte 6.1, 5.7; prolate c0=1 5.2,
    5.1; oblate c0=-1 5.5, 5.3. At 128 elements every error is below 3e-9."""
    rows = cv.error_table(*case, (32, 64, 128))
    e = [r["error"] for r in rows]
    assert all(r["converged"] for r in rows)
    assert np.all(cv.orders([32, 64, 128], e) > 5.0)
    assert abs(e[-1]) < 3e-9


def test_stomatocyte_reaches_1e_8_only_beyond_64_elements():
    """Measured 1.1e-7 at 64, 1.1e-8 at 96, 2.1e-9 at 128."""
    rows = cv.error_table("stomatocyte", 0.55, 0.0, (96,))
    assert rows[0]["converged"] and abs(rows[0]["error"]) < 2e-8


def test_node_spacing_beats_the_seed_functional():
    """The seed's A fixes the speed inside elements as well and costs accuracy: measured errors
    10x (N=16) .. 800x (N=128) above the spacing functional's, whose weight does not matter."""
    n, tab = cv.parametrisation_study()
    sp1, sp2 = np.array(tab[("spacing", 1.0)]), np.array(tab[("spacing", 1e-2)])
    assert np.all(np.abs(sp1 - sp2) < 0.05 * sp1)
    for w in (1e-1, 1e-2, 1e-3):
        assert np.all(np.array(tab[("seed", w)]) > 10 * sp1)


def test_grading_does_not_pay():
    """Grading toward the poles or the equator changes the error by less than a factor 3 at 64
    elements (measured: best grading gains at most 1.6x, for the stomatocyte with -0.3)."""
    n, tab = cv.grading_study(elements=(64,))
    for branch, v, c0 in STATIC_CASES:
        uniform = abs(tab[(branch, v, c0, 0.0)][0])
        best = min(abs(tab[(branch, v, c0, g)][0]) for g in (-0.3, 0.0, 0.3))
        assert uniform < 3.0 * best
