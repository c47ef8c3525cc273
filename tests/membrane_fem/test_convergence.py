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
    """Measured orders 32 -> 64 -> 128: oblate 5.7, 5.5; stomatocyte (adapted mesh) 5.5, 5.5;
    prolate c0=1 5.2, 5.1; oblate c0=-1 5.5, 5.3; pear 5.55, 5.05. At 128 elements every error
    is below 3e-9 (stomatocyte 7.2e-11, pear 6.6e-11)."""
    rows = cv.error_table(*case, (32, 64, 128))
    e = [r["error"] for r in rows]
    assert all(r["converged"] for r in rows)
    assert np.all(cv.orders([32, 64, 128], e) > 5.0)
    assert abs(e[-1]) < 3e-9


def test_adaptation_beats_the_uniform_mesh_on_the_stomatocyte():
    """Measured e - e_ref adapted / uniform: 16: 9.5e-6 / 9.0e-5, 32: 1.4e-7 / 7.8e-6,
    64: 3.2e-9 / 1.1e-7, 128: 7.2e-11 / 2.1e-9: 10x to 55x; 1e-8 is reached at 64 elements
    adapted, beyond 96 uniform (1.13e-8 at 96)."""
    adapted, uniform = cv.adaptation_study((16, 32, 64, 128))
    for a, u in zip(adapted, uniform):
        assert a["converged"] and u["converged"]
        assert 0.0 < a["error"] < u["error"] / 8.0
    assert adapted[2]["error"] < 1e-8 < uniform[2]["error"]


def test_pear_error_against_elements():
    """Measured 3.3e-6 (16), 1.0e-7 (32), 1.0e-8 (48), 2.2e-9 (64), 6.6e-11 (128): orders
    4.4 .. 6.0 between neighbouring N; 1e-8 first met at 48 elements."""
    rows = cv.error_table("pear", 0.8, 3.0, (16, 32, 48, 64, 128))
    e = [r["error"] for r in rows]
    assert all(r["converged"] for r in rows) and all(x > 0 for x in e)
    assert np.all(cv.orders([16, 32, 48, 64, 128], e) > 4.0)
    assert e[3] < 1e-8 and e[-1] < 2e-10


def test_neck_monitor_grading_does_not_pay_in_the_fem():
    """The spline solver's grading toward small r (continuation (0.2, 0.1) -> (0.3, 0.05) ->
    (0.5, 0.05)) by remeshing: measured at 64 elements 1.1e-7 uniform, then 3.6e-7, 2.1e-7,
    1.3e-7: no gain (it spends nodes on the poles, where r is small too, and on the neck itself,
    while the error sits on the inner flank of the neck, r 0.1 .. 0.37)."""
    tab = cv.neck_monitor_study(elements=(64,))
    errs = tab[64]
    assert len(errs) == 4 and np.all(np.isfinite(errs))
    assert min(errs[1:]) > 0.8 * errs[0]


def test_node_spacing_beats_the_seed_functional():
    """The seed's A fixes the speed inside elements as well and costs accuracy: measured errors
    10x (N=16) .. 800x (N=128) above the spacing functional's, whose weight does not matter."""
    n, tab = cv.parametrisation_study()
    sp1, sp2 = np.array(tab[("spacing", 1.0)]), np.array(tab[("spacing", 1e-2)])
    assert np.all(np.abs(sp1 - sp2) < 0.05 * sp1)
    for w in (1e-1, 1e-2, 1e-3):
        assert np.all(np.array(tab[("seed", w)]) > 10 * sp1)


def test_grading_does_not_pay():
    """Without adaptation, grading toward the poles or the equator changes the error by less than
    a factor 3 at 64 elements (measured: best grading gains at most 1.6x, for the stomatocyte
    with -0.3)."""
    n, tab = cv.grading_study(elements=(64,))
    for branch, v, c0 in STATIC_CASES:
        uniform = abs(tab[(branch, v, c0, 0.0)][0])
        best = min(abs(tab[(branch, v, c0, g)][0]) for g in (-0.3, 0.0, 0.3))
        assert uniform < 3.0 * best


@pytest.mark.parametrize("v", [0.84, 0.88])
def test_pear_near_the_fold_by_continuation_in_v(v):
    """c0 = 3 near the fold of the pear branch (v = 0.8905): the asymmetry push at v misses the
    pear, the push at v - 0.04 and continuation in v find it. Measured at 64 elements: e - e_ref
    1.1e-8 at 0.84 (neck 0.25, uniform mesh), 2.1e-9 at 0.88 (neck 0.15, adapted mesh)."""
    from membrane_fem.statics import equilibrium, neck_radius
    from verification.reference import equilibrium as ref_equilibrium

    ref = ref_equilibrium(v, 3.0, "pear").to_dict()
    r = equilibrium(v, 3.0, "pear", elements=64)
    assert ref["converged"] and r.converged and r.branch_detected == "pear"
    assert abs(r.energy - ref["energy"]) < 3e-8
    assert abs(neck_radius(r.curve, r.x) - ref["neck_radius"]) < 1e-4
    assert r.adapt_passes == (2 if ref["neck_radius"] < 0.2 else 0)
