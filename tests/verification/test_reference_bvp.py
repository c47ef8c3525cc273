"""Spectral solution against the Euler-Lagrange shape equations solved by solve_bvp."""
import pytest

from verification.reference import equilibrium
from verification.reference.shape_equations import solve

FAST = [("prolate", 0.8, 0.0), ("oblate", 0.8, -1.0)]
SIX = [("prolate", 0.8, 0.0), ("oblate", 0.7, 0.0), ("stomatocyte", 0.55, 0.0),
       ("prolate", 0.8, 1.0), ("oblate", 0.8, -1.0), ("prolate", 0.65, 0.0),
       ("stomatocyte", 0.6, 0.0), ("pear", 0.8, 3.0)]


def _check(branch, v, c0):
    r = equilibrium(v, c0, branch)
    s = solve(r, eps=1e-3, tol=1e-8)
    assert s.converged, s.message
    assert abs(s.energy - r.energy) < 1e-10
    assert abs(s.tension - r.tension) < 1e-8 * max(1.0, abs(r.tension))
    assert abs(s.pressure - r.pressure) < 1e-8 * max(1.0, abs(r.pressure))
    assert abs(s.length - r.length) < 1e-9
    assert s.hamiltonian_max < 1e-8
    return r, s


@pytest.mark.parametrize("branch,v,c0", FAST)
def test_bvp_agrees(branch, v, c0):
    _check(branch, v, c0)


@pytest.mark.slow
@pytest.mark.parametrize("branch,v,c0", SIX)
def test_bvp_agrees_six_cases(branch, v, c0):
    _check(branch, v, c0)


@pytest.mark.slow
def test_bvp_pole_offset_error_is_fourth_order():
    """The BVP's only approximation beyond collocation is the pole offset eps: the e difference
    must fall like eps^4 (measured), which makes the agreement a test of the spectral value."""
    r = equilibrium(0.8, 0.0, "prolate")
    d = [abs(solve(r, eps=eps, tol=1e-8).energy - r.energy) for eps in (1e-2, 5e-3)]
    assert 10.0 < d[0] / d[1] < 22.0
