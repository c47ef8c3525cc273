"""Time integrators for y' = f(t, y) behind one small interface (modelled on scipy.integrate).

:class:`Integrator` holds the state (t, y, h, counters, status); each method is a subclass that
implements one attempted step, ``_attempt(t, y, h) -> (accepted, t_new, y_new, h_next, msg)``.
:func:`solve` picks the class by name, steps to the end and returns a :class:`Result`.
Failures are data: ``status`` = 0 (reached the end), -1 (failed, ``message`` says why).

Methods (``h`` = step for the fixed-step ones, required):

* ``euler`` explicit Euler, order 1, fixed step;
* ``rk4``   classical Runge-Kutta, order 4, fixed step;
* ``rk45``  Dormand-Prince 5(4), adaptive: local error of the embedded 4th-order solution
  against ``atol + rtol |y|`` in the RMS norm, step factor 0.9 err^(-1/5) in [0.2, 10];
* ``bdf2``  two-step backward differentiation (order 2, A- and L-stable), fixed step, started by
  one implicit Euler step; the implicit equations are solved by Newton's method with a
  forward-difference Jacobian, kept while Newton converges and refreshed when it does not.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

EPS = np.finfo(float).eps


@dataclass
class Result:
    """Trajectory at the accepted steps: t (k,), y (n, k); counters and the stop reason."""

    t: np.ndarray
    y: np.ndarray
    status: int
    message: str
    nfev: int
    njev: int
    nsteps: int
    nrejected: int

    @property
    def success(self) -> bool:
        return self.status == 0


class Integrator:
    """Base class: state, counters, the step loop. Subclasses implement ``_attempt``."""

    order = 0
    adaptive = False

    def __init__(self, fun, t0, y0, t_bound, h=None, rtol=1e-6, atol=1e-9, max_step=np.inf):
        self.fun = fun
        self.t = float(t0)
        self.y = np.array(y0, dtype=float)
        self.t_bound = float(t_bound)
        if not self.t_bound > self.t:
            raise ValueError(f"t_bound must exceed t0, got {t0} -> {t_bound}")
        self.rtol, self.atol, self.max_step = float(rtol), float(atol), float(max_step)
        self.nfev = self.njev = self.nsteps = self.nrejected = 0
        self.status, self.message = "running", ""
        if self.adaptive:
            self.f = self.eval(self.t, self.y)
            self.h = initial_step(self.eval, self.t, self.y, self.f, self.order, rtol, atol) \
                if h is None else float(h)
        else:
            if h is None or not h > 0:
                raise ValueError(f"method {self.name} needs a fixed step h > 0")
            self.h = float(h)
        self.h = min(self.h, self.max_step)

    @property
    def name(self):
        return type(self).__name__.lower()

    def eval(self, t, y):
        self.nfev += 1
        return np.asarray(self.fun(t, y), dtype=float)

    def step(self):
        """Advance by one accepted step (retrying rejected attempts); sets status and message."""
        if self.status != "running":
            raise RuntimeError("integrator has stopped")
        while True:
            h = min(self.h, self.t_bound - self.t, self.max_step)
            if h <= 10 * EPS * max(1.0, abs(self.t)):
                self.status, self.message = "failed", f"step size underflow at t = {self.t}"
                return
            ok, t_new, y_new, h_next, msg = self._attempt(self.t, self.y, h)
            if h_next is not None:
                self.h = h_next
            if ok:
                if not np.all(np.isfinite(y_new)):
                    self.status, self.message = "failed", f"non-finite solution at t = {t_new}"
                    return
                self.t, self.y = t_new, y_new
                self.nsteps += 1
                if self.t >= self.t_bound - 10 * EPS * max(1.0, abs(self.t_bound)):
                    self.t = self.t_bound
                    self.status, self.message = "finished", "reached t_bound"
                return
            self.nrejected += 1
            if msg:
                self.status, self.message = "failed", msg
                return

    def _attempt(self, t, y, h):  # pragma: no cover - abstract
        raise NotImplementedError


def rms_norm(x, scale):
    return float(np.sqrt(np.mean((x / scale) ** 2)))


def initial_step(fun, t0, y0, f0, order, rtol, atol):
    """Starting step from the size of y, y' and a y'' estimate (Hairer, Norsett & Wanner, II.4)."""
    scale = atol + rtol * np.abs(y0)
    d0, d1 = rms_norm(y0, scale), rms_norm(f0, scale)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    f1 = fun(t0 + h0, y0 + h0 * f0)
    d2 = rms_norm(f1 - f0, scale) / h0
    dmax = max(d1, d2)
    h1 = max(1e-6, h0 * 1e-3) if dmax <= 1e-15 else (0.01 / dmax) ** (1.0 / (order + 1))
    return min(100 * h0, h1)


# ---------------------------------------------------------------------------- explicit methods
class Euler(Integrator):
    order = 1

    def _attempt(self, t, y, h):
        return True, t + h, y + h * self.eval(t, y), None, ""


class RK4(Integrator):
    order = 4

    def _attempt(self, t, y, h):
        k1 = self.eval(t, y)
        k2 = self.eval(t + h / 2, y + h / 2 * k1)
        k3 = self.eval(t + h / 2, y + h / 2 * k2)
        k4 = self.eval(t + h, y + h * k3)
        return True, t + h, y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4), None, ""


class RK45(Integrator):
    """Dormand-Prince 5(4) with first-same-as-last; the 5th-order solution is propagated."""

    order = 5
    adaptive = True
    C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1])
    A = [np.array([]),
         np.array([1 / 5]),
         np.array([3 / 40, 9 / 40]),
         np.array([44 / 45, -56 / 15, 32 / 9]),
         np.array([19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729]),
         np.array([9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656])]
    B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
    #: 5th-order minus embedded 4th-order weights (7 stages, the last is f(t + h, y_new))
    E = np.array([35 / 384 - 5179 / 57600, 0, 500 / 1113 - 7571 / 16695, 125 / 192 - 393 / 640,
                  -2187 / 6784 + 92097 / 339200, 11 / 84 - 187 / 2100, -1 / 40])

    def _attempt(self, t, y, h):
        K = np.empty((7, y.size))
        K[0] = self.f
        for s in range(1, 6):
            K[s] = self.eval(t + self.C[s] * h, y + h * (self.A[s] @ K[:s]))
        y_new = y + h * (self.B @ K[:6])
        K[6] = self.eval(t + h, y_new)
        scale = self.atol + self.rtol * np.maximum(np.abs(y), np.abs(y_new))
        err = rms_norm(h * (self.E @ K), scale)
        if not np.isfinite(err):
            return False, t, y, h * 0.2, ""
        if err <= 1.0:
            factor = 10.0 if err == 0 else min(10.0, 0.9 * err ** -0.2)
            self.f = K[6]
            return True, t + h, y_new, h * factor, ""
        return False, t, y, h * max(0.2, 0.9 * err ** -0.2), ""


# ---------------------------------------------------------------------------- implicit method
def fd_jacobian(fun, t, y, f0):
    """(n, n) forward-difference Jacobian of fun(t, .) at y (f0 = fun(t, y))."""
    n = y.size
    J = np.empty((n, n))
    for j in range(n):
        d = np.sqrt(EPS) * max(1.0, abs(y[j]))
        yj = y.copy()
        yj[j] += d
        J[:, j] = (fun(t, yj) - f0) / d
    return J


class BDF2(Integrator):
    """Variable-step BDF2: with w = h_k / h_{k-1},
    y_{k+1} - (1+w)^2/(1+2w) y_k + w^2/(1+2w) y_{k-1} = h_k (1+w)/(1+2w) f(t_{k+1}, y_{k+1})
    (w = 1: the usual 4/3, 1/3, 2/3). The first step is implicit Euler."""

    order = 2
    newton_tol = 1e-12
    newton_maxiter = 8

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.y_prev = None
        self.h_prev = None
        self.J = None

    def _jacobian(self, t, y):
        self.njev += 1
        self.J = fd_jacobian(self.eval, t, y, self.eval(t, y))

    def _newton(self, t_new, rhs, c, y_guess):
        """Solve y - c f(t_new, y) = rhs by Newton with the stored Jacobian; (converged, y)."""
        y = y_guess.copy()
        M = np.eye(y.size) - c * self.J
        for _ in range(self.newton_maxiter):
            dy = np.linalg.solve(M, rhs + c * self.eval(t_new, y) - y)
            y = y + dy
            if not np.all(np.isfinite(y)):
                break
            if np.abs(dy).max() <= self.newton_tol * (1.0 + np.abs(y).max()):
                return True, y
        return False, y

    def _attempt(self, t, y, h):
        if self.y_prev is None:  # implicit Euler start
            rhs, c, guess = y, h, y
        else:
            w = h / self.h_prev
            d = 1 + 2 * w
            rhs = ((1 + w) ** 2 * y - w * w * self.y_prev) / d
            c = h * (1 + w) / d
            guess = y + w * (y - self.y_prev)
        if self.J is None:
            self._jacobian(t, y)
        ok, y_new = self._newton(t + h, rhs, c, guess)
        if not ok:  # once more with a fresh Jacobian at the current point
            self._jacobian(t, y)
            ok, y_new = self._newton(t + h, rhs, c, guess)
        if not ok:
            return False, t, y, None, f"Newton did not converge at t = {t + h}"
        self.y_prev, self.h_prev = y, h
        return True, t + h, y_new, None, ""


METHODS = {"euler": Euler, "rk4": RK4, "rk45": RK45, "bdf2": BDF2}


def solve(fun, t_span, y0, method: str = "rk45", h=None, rtol=1e-6, atol=1e-9,
          max_step=np.inf, max_steps: int = 100_000, callback=None) -> Result:
    """Integrate y' = fun(t, y) over t_span = (t0, t1); ``callback(t, y)`` after every step."""
    try:
        cls = METHODS[method]
    except KeyError:
        raise ValueError(f"unknown method {method!r}: choose from {', '.join(METHODS)}") from None
    t0, t1 = t_span
    solver = cls(fun, t0, y0, t1, h=h, rtol=rtol, atol=atol, max_step=max_step)
    ts, ys = [solver.t], [solver.y.copy()]
    while solver.status == "running":
        if solver.nsteps >= max_steps:
            solver.status, solver.message = "failed", f"max_steps = {max_steps} reached"
            break
        solver.step()
        if solver.status != "failed":
            ts.append(solver.t)
            ys.append(solver.y.copy())
            if callback is not None:
                callback(solver.t, solver.y)
    return Result(np.array(ts), np.array(ys).T, 0 if solver.status == "finished" else -1,
                  solver.message, solver.nfev, solver.njev, solver.nsteps, solver.nrejected)
