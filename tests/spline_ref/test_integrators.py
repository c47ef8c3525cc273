"""Integrators on linear (stiff) ODEs with known solutions: measured orders, error control,
stability, counters, failures as data."""
import numpy as np
import pytest

from spline_ref.integrators import METHODS, solve

A = np.array([[-1.0, 2.0], [-2.0, -1.0]])  # spiral sink: exact y = e^{At} y0
Y0 = np.array([1.0, 0.5])


def exact(t):
    c, s = np.cos(2 * t), np.sin(2 * t)
    return np.exp(-t) * np.array([c * Y0[0] + s * Y0[1], -s * Y0[0] + c * Y0[1]])


def linear(t, y):
    return A @ y


@pytest.mark.parametrize("method,order", [("euler", 1), ("rk4", 4), ("bdf2", 2)])
def test_fixed_step_orders(method, order):
    errs = []
    for h in (0.02, 0.01, 0.005):
        res = solve(linear, (0.0, 1.0), Y0, method=method, h=h)
        assert res.success and res.t[-1] == 1.0
        errs.append(np.abs(res.y[:, -1] - exact(1.0)).max())
    measured = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(measured - order) < 0.15), measured


def test_fixed_step_counters_and_shapes():
    res = solve(linear, (0.0, 1.0), Y0, method="rk4", h=0.1)
    assert res.y.shape == (2, 11) and res.nsteps == 10 and res.nfev == 40 and res.njev == 0
    assert np.all(np.diff(res.t) > 0)
    res = solve(linear, (0.0, 1.0), Y0, method="euler", h=0.3)  # last step shortened
    assert res.nsteps == 4 and res.t[-1] == 1.0 and res.nfev == 4


def test_bdf2_variable_last_step_keeps_order():
    """h not dividing the interval: the shortened last step uses the variable-step formula."""
    errs = [np.abs(solve(linear, (0.0, 1.0), Y0, method="bdf2", h=h).y[:, -1]
                   - exact(1.0)).max() for h in (0.03, 0.015)]
    assert abs(np.log2(errs[0] / errs[1]) - 2) < 0.2


def test_rk45_error_control():
    errs, steps = [], []
    for tol in (1e-5, 1e-8, 1e-11):
        res = solve(linear, (0.0, 5.0), Y0, method="rk45", rtol=tol, atol=tol)
        assert res.success and res.t[-1] == 5.0
        errs.append(np.abs(res.y[:, -1] - exact(5.0)).max())
        steps.append(res.nsteps)
        # nfev: one f(t0), one for the starting-step estimate, six per attempted step (FSAL)
        assert res.nfev == 2 + 6 * (res.nsteps + res.nrejected)
    assert errs[0] < 1e-4 and errs[2] < 1e-9
    assert errs[1] < 1e-2 * errs[0] and errs[2] < 1e-2 * errs[1]
    # fifth order: steps grow like tol^(-1/5) (measured ratios 3.9 and 4.0 per 1e3 in tol)
    assert 3.0 < steps[1] / steps[0] < 5.5 and 3.0 < steps[2] / steps[1] < 5.5


LAM = 1e4


def stiff(t, y):
    """y' = -LAM (y - cos t) - sin t: exact y = cos t + (y0 - 1) e^{-LAM t}."""
    return -LAM * (y - np.cos(t)) - np.sin(t)


def test_stiff_bdf2_accurate_with_large_steps_and_rk45_limited_by_stability():
    y0 = np.array([2.0])
    res = solve(stiff, (0.0, 2.0), y0, method="bdf2", h=0.02)  # h LAM = 200
    assert res.success and res.nsteps == 100
    # error after the transient: second order in h (the smooth part has y'' = -cos t)
    errs = [abs(solve(stiff, (0.0, 2.0), y0, method="bdf2", h=h).y[0, -1] - np.cos(2.0))
            for h in (0.04, 0.02)]
    assert errs[1] < 1e-6 and abs(np.log2(errs[0] / errs[1]) - 2) < 0.3
    rk = solve(stiff, (0.0, 2.0), y0, method="rk45", rtol=1e-6, atol=1e-9)
    assert rk.success and rk.nsteps > 20 * res.nsteps  # stability bound h < 3.3 / LAM
    eu = solve(stiff, (0.0, 0.1), y0, method="euler", h=0.02)
    assert not eu.success or np.abs(eu.y[0, -1]) > 1e10  # h LAM = 200: explicit Euler explodes


def test_bdf2_is_l_stable():
    """y' = -1e8 y with h = 1: the two-step amplification is ~ 1/(h lambda) -> 0 (L-stability);
    measured |y_k / y_{k-2}| <= 5e-9."""
    res = solve(lambda t, y: -1e8 * y, (0.0, 5.0), np.array([1.0]), method="bdf2", h=1.0)
    y = np.abs(res.y[0])
    assert res.success and np.all(y[2:] <= 1e-7 * y[:-2]) and y[-1] < 1e-20
    assert res.njev >= 1


def test_failures_are_data():
    res = solve(lambda t, y: y * y, (0.0, 2.0), np.array([1.0]), method="rk45")  # blows up at 1
    assert res.status == -1 and res.message and res.t[-1] < 1.0 + 1e-6
    res = solve(linear, (0.0, 1.0), Y0, method="rk45", max_steps=3)
    assert res.status == -1 and "max_steps" in res.message
    res = solve(lambda t, y: y * y, (0.0, 2.0), np.array([1.0]), method="bdf2", h=0.9)
    assert res.status == -1 and res.message


def test_bad_input():
    with pytest.raises(ValueError, match="unknown method"):
        solve(linear, (0.0, 1.0), Y0, method="lsoda")
    with pytest.raises(ValueError, match="fixed step"):
        solve(linear, (0.0, 1.0), Y0, method="rk4")
    with pytest.raises(ValueError, match="t_bound"):
        solve(linear, (1.0, 0.0), Y0, method="rk45")
    assert set(METHODS) == {"euler", "rk4", "rk45", "bdf2"}
