"""Integrators on linear (stiff) ODEs with known solutions: measured orders, error control,
stability, counters, failures as data."""
import numpy as np
import pytest

from vesicle_common.integrators import METHODS, solve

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
    assert set(METHODS) == {"euler", "rk4", "rk23", "rk45", "cash-karp", "dop853", "bdf2",
                            "radau"}


# ----------------------------------------------------------------------- embedded pairs, BDF2
def logistic(t, y):
    return y * (1 - y)


YL = np.array([0.1, 0.3, 0.7])


def logistic_exact(t):
    return 1 / (1 + (1 / YL - 1) * np.exp(-t))


@pytest.mark.parametrize("method", ["rk23", "rk45", "cash-karp", "dop853"])
def test_tableaux_are_consistent(method):
    cls = METHODS[method]
    if method == "dop853":
        cls._load()
    for s in range(1, len(cls.C)):
        assert abs(cls.A[s][:s].sum() - cls.C[s]) < 1e-14
    assert abs(cls.B.sum() - 1) < 1e-14


@pytest.mark.parametrize("method,order,hs", [
    ("rk23", 3, (0.1, 0.05, 0.025)),
    ("rk45", 5, (0.2, 0.1, 0.05)),
    ("cash-karp", 5, (0.2, 0.1, 0.05)),
    ("dop853", 8, (0.5, 0.25, 0.125)),
    ("bdf2", 2, (0.05, 0.025, 0.0125)),
    ("radau", 5, (0.4, 0.2, 0.1)),
])
def test_orders_on_a_nonlinear_ode(method, order, hs):
    """Fixed steps on the logistic equation; measured orders rk23 3.04/3.02, rk45 5.47/4.92
    (at h 0.2..0.05), cash-karp 5.6/5.2, dop853 8.1/7.7 (h 0.5..0.125), bdf2 1.97/1.99,
    radau 4.97/4.99."""
    errs = []
    for h in hs:
        res = solve(logistic, (0.0, 4.0), YL, method=method, h=h)
        assert res.success and res.nrejected == 0
        errs.append(np.abs(res.y[:, -1] - logistic_exact(4.0)).max())
    measured = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(measured - order) < 0.6), measured


@pytest.mark.parametrize("method,order", [("rk23", 3), ("rk45", 5), ("cash-karp", 5),
                                          ("dop853", 8), ("bdf2", 2), ("radau", 5)])
def test_adaptive_error_control(method, order):
    """Error falls with the tolerance and steps grow like tol^(-1/order): the fitted slope of
    log(error) against log(steps) over tol = 1e-6 .. 1e-10 is -order (measured rk23 -3.0,
    rk45 -5.3..-6.4, cash-karp -5.7..-6.2, bdf2 -2.0..-2.1, dop853 -6.7 over 1e-8..1e-10,
    radau -4.6 with 19, 55, 170 steps at 1e-6, 1e-8, 1e-10: Radau's steps follow its
    3rd-order estimate, tol^(-1/4))."""
    tols = (1e-8, 1e-10, 1e-12) if method == "dop853" else (1e-6, 1e-8, 1e-10)
    steps, errs = [], []
    for tol in tols:
        res = solve(logistic, (0.0, 4.0), YL, method=method, rtol=tol, atol=tol)
        assert res.success and res.t[-1] == 4.0 and res.message == "reached t_bound"
        steps.append(res.nsteps)
        errs.append(np.abs(res.y[:, -1] - logistic_exact(4.0)).max())
    assert errs[1] < 0.1 * errs[0] and errs[2] < 0.1 * errs[1]
    slope = np.polyfit(np.log(steps), np.log(errs), 1)[0]
    assert abs(slope + order) < 0.3 * order + 0.5, (slope, steps, errs)


def stiff_system():
    """y' = -M (y - g(t)) + g'(t), M = Q diag(1, 1e3, 1e6) Q^T: y = g + e^{-Mt}(y0 - g(0))."""
    from vesicle_common.testing import stiff_linear_flow

    y0 = np.array([2.0, -1.0, 0.5])
    f, exact = stiff_linear_flow(y0)
    return f, y0, exact


def test_radau_error_estimate_is_fourth_order_in_h():
    """One step of the embedded estimate from the same state: ratios 15.8, 16.1, 16.1 per
    halving of h (local error of the embedded 3rd-order solution ~ h^4)."""
    from vesicle_common.integrators import Radau, lu_factor, lu_solve

    est = []
    for h in (0.4, 0.2, 0.1, 0.05):
        r = Radau(logistic, 0.0, YL, 10.0, rtol=1.0, atol=1.0)
        r._jacobian(0.0, YL)
        ok, Z = r._newton(0.0, YL, h, np.full(3, 1e-12))
        assert ok
        M = lu_factor(np.eye(3) - h * r.G * r.J)
        est.append(np.abs(lu_solve(M, r.G * (h * r.f + r.E @ Z))).max())
    ratios = np.array(est[:-1]) / np.array(est[1:])
    assert np.all(np.abs(np.log2(ratios) - 4) < 0.15), ratios


@pytest.mark.parametrize("method", ["bdf2", "radau"])
def test_implicit_methods_are_l_stable_with_error_control(method):
    """y' = -1e8 (y - cos t) - sin t from y0 = 2: after the transient the adaptive steps are
    set by the smooth solution, h lambda >> 1 (measured: bdf2 225 steps, h max 1.96, error
    4.5e-9; radau 50 steps, h max 2.69, error 2.2e-10)."""
    fun = lambda t, y: -1e8 * (y - np.cos(t)) - np.sin(t)
    res = solve(fun, (0.0, 5.0), np.array([2.0]), method=method, rtol=1e-6, atol=1e-9)
    assert res.success and abs(res.y[0, -1] - np.cos(5.0)) < 1e-5
    assert np.diff(res.t).max() * 1e8 > 1e6 and res.nsteps < 500


@pytest.mark.parametrize("method", ["bdf2", "radau"])
def test_adaptive_implicit_on_a_stiff_system(method):
    """Stiffness ratio 1e6: adaptive BDF2 follows the transient and then takes steps far beyond
    the explicit stability limit (h lambda_max up to ~1e5), with the error set by rtol;
    RK45 is held at h < 3.3e-6 by stability. Measured (rtol 1e-6 | 1e-8): bdf2 1080 steps (33
    rejected, most in the transient), max h 0.079 (h lambda_max = 8e4), one Jacobian, error
    2.9e-5 | 6590 steps, 4.5e-7; radau 158 steps, max h 0.20, error 3.4e-7 | 534 steps (39
    rejected), 1.4e-9 (2e-10 and 21 rejected before Hairer's second estimate; still far below
    the 0.05 err asserted)."""
    fun, y0, exact = stiff_system()
    res = solve(fun, (0.0, 10.0), y0, method=method, rtol=1e-6, atol=1e-8)
    assert res.success and res.njev >= 1
    err = np.abs(res.y[:, -1] - exact(10.0)).max()
    assert err < 1e-3
    h = np.diff(res.t)
    assert h.max() * 1e6 > 1e4 and res.nsteps < 2000  # rk45 would need ~ 3e6 steps
    res8 = solve(fun, (0.0, 10.0), y0, method=method, rtol=1e-8, atol=1e-10)
    assert np.abs(res8.y[:, -1] - exact(10.0)).max() < 0.05 * err
    rk = solve(fun, (0.0, 0.01), y0, method="rk45", rtol=1e-6, atol=1e-8)
    assert rk.success and np.diff(rk.t).max() < 4e-6  # stability bound ~ 3.3 / lambda_max


def test_projection_hook_and_extend():
    """project() is applied after every accepted step; extend() continues with the history."""
    calls = []

    def project(t, y):
        calls.append(t)
        return y / np.linalg.norm(y)  # stay on the unit circle

    rot = np.array([[0.0, -1.0], [1.0, 0.0]])
    for method in ("rk45", "bdf2", "radau", "rk4"):
        calls.clear()
        kw = dict(h=0.01) if method == "rk4" else {}
        res = solve(lambda t, y: rot @ y, (0.0, 1.0), np.array([1.0, 0.0]), method=method,
                    project=project, **kw)
        assert res.success and len(calls) == res.nsteps
        assert np.allclose(np.linalg.norm(res.y, axis=0), 1.0, atol=1e-14)
    integ = METHODS["bdf2"](lambda t, y: -y, 0.0, np.array([1.0]), 1.0)
    while integ.status == "running":
        integ.step()
    n1 = integ.nsteps
    integ.extend(2.0)
    while integ.status == "running":
        integ.step()
    assert integ.t == 2.0 and integ.nsteps > n1 and abs(integ.y[0] - np.exp(-2)) < 1e-4


@pytest.mark.parametrize("method", ["bdf2", "radau"])
def test_model_error_on_a_newton_iterate_fails_the_iteration_not_the_run(method):
    """A model that cannot be evaluated on a Newton iterate (as when an iterate's curve crosses
    the axis) makes that iteration fail; the step is retried and the run ends with the right
    answer. Here the model raises once, on its 8th evaluation (inside the first Newton solve)."""
    from vesicle_common import integrators as I

    calls = {"n": 0}

    def f(t, y):
        calls["n"] += 1
        if calls["n"] == 8:
            raise ValueError("not admissible")
        return -50.0 * (y - np.cos(t))

    solver = I.METHODS[method](f, 0.0, np.array([1.0]), 2.0, rtol=1e-8, atol=1e-10)
    while solver.status == "running":
        solver.step()
    assert solver.status == "finished" and solver.nstage_errors == 1
    # y' = -50 (y - cos t), y(0) = 1
    exact = (2500 * np.cos(2.0) + 50 * np.sin(2.0) - 2500 * np.exp(-100.0)) / 2501 \
        + np.exp(-100.0)
    assert abs(solver.y[0] - exact) < 1e-6



def test_radau_refreshes_an_aged_jacobian():
    """A stiff problem whose Jacobian changes along the solution (y' = -k(y) (y - cos t) with
    k = 1e3 (1 + y^2 ... ) varying 5x): with the refresh rule off Radau keeps one Jacobian
    while Newton converges; with refresh_rate a Newton that contracted slowly brings a fresh
    Jacobian at the next step. Both meet the tolerance; the refreshed run takes more Jacobians
    and fewer Newton iterations."""
    from vesicle_common import integrators as I

    def f(t, y):
        k = 1e3 * (1.0 + 4.0 * np.sin(3.0 * t) ** 2)  # stiffness varying in time
        return -k * (y - np.cos(t)) - 50.0 * y ** 3

    def run(rate):
        cls = type("R", (I.Radau,), {"refresh_rate": rate})
        s = cls(f, 0.0, np.array([1.0, 0.5]), 3.0, rtol=1e-7, atol=1e-10)
        iters = 0
        while s.status == "running":
            s.step()
            iters += s.newton_iterations
        assert s.status == "finished"
        return s, iters

    ref = solve(f, (0.0, 3.0), np.array([1.0, 0.5]), method="radau", rtol=1e-11, atol=1e-13)
    old, it_old = run(None)
    new, it_new = run(0.1)
    for s in (old, new):
        assert np.abs(s.y - ref.y[:, -1]).max() < 1e-6
    assert new.njev > old.njev and it_new < it_old


@pytest.mark.parametrize("method", ["rk45", "radau"])
def test_compensated_time_passes_a_spike_narrower_than_the_spacing_at_t(method):
    """A clock c' = 1 from c = 0 at t = 46 and an integrable near-singularity
    y' = 1 / sqrt(w^2 + (c - 1/2)^2) of width w = 1e-12 (as a popping cap's W): the steps shrink
    with the distance to c = 1/2 down to a few 1e-14, below the spacing of floats at t = 46
    (7.1e-15) times 14. The former floor 10 eps |t| = 1.0e-13 failed it as a step size
    underflow; with the time kept compensated (t + t_lo) the run passes, y ends at its exact
    value 2 asinh(0.5 / w) (rk45 1.4e-7, radau 2.0e-6 relative, 435 and 2351 steps), and the
    clock ends at 1: the time advanced by every step exactly."""
    w = 1e-12

    def f(t, y):
        return np.array([1.0, 1.0 / np.sqrt(w * w + (y[0] - 0.5) ** 2)])

    res = solve(f, (46.0, 47.0), np.array([0.0, 0.0]), method=method, rtol=1e-9, atol=1e-12)
    assert res.status == 0, res.message
    assert res.t[-1] == 47.0
    assert res.nsteps < 5000
    # the global error is at most the local tolerances summed over the steps
    assert res.y[1, -1] == pytest.approx(2 * np.arcsinh(0.5 / w), rel=1e-9 * res.nsteps)
    assert res.y[0, -1] == pytest.approx(1.0, abs=1e-12)


def test_an_exactly_singular_newton_matrix_is_silent_and_non_finite():
    """The implicit methods' LU of an exactly singular matrix warns nothing (the FEM's pop printed
    scipy's LinAlgWarning) and solves to non-finite values, which fail the iteration."""
    import warnings

    from scipy.linalg import lu_solve

    from vesicle_common.integrators import lu_factor

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lu = lu_factor(np.array([[1.0, 1.0], [1.0, 1.0]]))
    assert not np.all(np.isfinite(lu_solve(lu, np.array([1.0, 2.0]))))
