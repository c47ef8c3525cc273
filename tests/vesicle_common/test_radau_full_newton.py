"""Radau's full-Newton fallback (vesicle_common.integrators.Radau, "Full Newton"): where the
stiff part of f changes across a step, simplified Newton (one J for the three stages) fails at
steps the error estimate allows; Newton with each stage's own Jacobian converges there."""
import numpy as np
import pytest

from vesicle_common import integrators as I

#: the stiffness k exp(3 y1) grows e^9 ~ 8000-fold over the run, by e^(3h) across a step
K = 1e4


def flow(t, y):
    """y0' = -lam (y0 - cos y1) - sin y1, y1' = 1 with lam = K exp(3 y1): y0 = cos t is exact
    (from y0(0) = 1), the slow manifold of a stiffness that changes along it."""
    lam = K * np.exp(3.0 * y[1])
    return np.array([-lam * (y[0] - np.cos(y[1])) - np.sin(y[1]), 1.0])


def jac(t, y):
    lam = K * np.exp(3.0 * y[1])
    return np.array([[-lam, -3.0 * lam * (y[0] - np.cos(y[1])) - lam * np.sin(y[1])
                      - np.cos(y[1])], [0.0, 0.0]])


def integrate(full: bool, t_end=3.0, stop_after=None):
    r = I.Radau(flow, 0.0, np.array([1.0, 0.0]), t_end, rtol=1e-6, atol=1e-9, jac=jac)
    r.full_newton = full
    while r.status == "running" and (stop_after is None or r.nsteps < stop_after):
        r.step()
    return r


def test_full_newton_takes_the_steps_the_error_allows():
    """Measured: simplified Newton 67 steps (6 rejected, 2331 f), the fallback 7 steps (none
    rejected, 114 f); both on y0 = cos t to < 1e-9."""
    simple, full = integrate(False), integrate(True)
    for r in (simple, full):
        assert r.status == "finished"
        assert abs(r.y[0] - np.cos(r.y[1])) < 1e-8
    assert simple.nfull == 0 and full.nfull > 0
    assert full.nsteps * 4 < simple.nsteps
    assert full.nfev * 4 < simple.nfev


def test_full_newton_needs_the_models_jacobian():
    """Without ``jac`` (forward differences) the fallback is off: three difference Jacobians
    per iteration would cost more than the halved step."""
    r = I.Radau(flow, 0.0, np.array([1.0, 0.0]), 3.0, rtol=1e-6, atol=1e-9)
    r.full_newton = True
    while r.status == "running":
        r.step()
    assert r.status == "finished" and r.nfull == 0


def test_the_hold_is_part_of_the_state():
    """A run continued from get_state() mid-hold takes the same steps as the uninterrupted one."""
    ref = integrate(True)
    part = integrate(True, stop_after=5)
    assert part._full_left > 0
    cont = I.Radau.from_state(flow, part.get_state(), jac=jac)
    while cont.status == "running":
        cont.step()
    assert cont.nsteps == ref.nsteps and cont.nfull == ref.nfull
    np.testing.assert_allclose(cont.y, ref.y, rtol=0, atol=1e-14)


@pytest.mark.parametrize("full", [False, True])
def test_off_by_default_and_the_same_result_either_way(full):
    assert I.Radau.full_newton is False
    r = integrate(full)
    np.testing.assert_allclose(r.y[0], np.cos(3.0), rtol=1e-8)
