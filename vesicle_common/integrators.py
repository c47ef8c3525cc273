"""Time integrators for y' = f(t, y) behind one small interface (modelled on scipy.integrate).

:class:`Integrator` holds the state (t, y, h, counters, status); each method is a subclass that
implements one attempted step, ``_attempt(t, y, h) -> (accepted, t_new, y_new, h_next, msg)``.
Step-size control is one shared helper, :func:`step_factor`. :func:`solve` picks the class by
name, steps to the end and returns a :class:`Result`; :meth:`Integrator.step` and
:meth:`Integrator.extend` let a caller drive a run itself (spline_ref.relaxation does).
Failures are data: ``status`` = 0 (reached the end), -1 (failed, ``message`` says why).
Counters: nfev (f evaluations, including those of finite-difference Jacobians), njev
(Jacobians), nsteps (accepted), nrejected. ``project(t, y)`` (optional) maps every accepted
state, e.g. back onto constraints; methods that keep f(y) re-evaluate it afterwards.
``quadrature = k`` (optional, default 0; used by ``radau``, the other methods ignore it): the last
k components of y are pure quadratures, q' = g(t, y_main), which f does not depend on (as the
dissipated-energy integral Q' = 2 W of :mod:`vesicle_common.driver`). Radau then leaves them out
of the Newton iteration and of the error test and integrates them with its own quadrature rule
on the converged stages (see :class:`Radau`).
``jac(t, y)`` (optional; used by the implicit methods ``bdf2`` and ``radau``): the model's own
Jacobian of the main components' f with respect to the main components, (m, m) with
m = y.size - quadrature, or None where it has none (the method then takes forward differences
for that Jacobian). Without it every Jacobian is forward differences (m evaluations of f). A
model Jacobian changes only the Newton matrix, not the equations solved: a converged step is
the same to the Newton tolerance. The quadrature rows are zero with it (Radau uses them only
with ``quadrature_error``, and then takes differences; BDF2's Newton then updates the
quadratures one iteration behind the main components, which do not depend on them).

Checkpoints: :meth:`Integrator.get_state` returns everything the next step depends on (t, y, h,
t_bound, tolerances, counters, status, the kept f, and each method's history: BDF2's previous
step, f history and Jacobian, Radau's Jacobian, previous stages and the "fresh Jacobian" flag) as
a dict of floats, ints, bools, strings, None, arrays and tuples of arrays (copies).
:meth:`Integrator.from_state` rebuilds an integrator from it without evaluating f, so a run
continued from a state takes exactly the steps (bit for bit) the uninterrupted run takes.
The state is the instance's attribute dict minus the callables ``fun``, ``project`` and ``jac``: a
method that adds an attribute is checkpointed with no further code (tested per method).

Time is kept compensated: ``t`` plus the rounding residue ``t_lo`` of the summed steps (two-sum),
so that steps far below the spacing of floats at t still advance time exactly. A near-singular
but passable event late in a run needs them: the slaved spline's stomatocyte-membrane-free
(48 spans) pops its last dimple at t = 46 tau, where W reaches 5.8e6 and the steps 2.2e-13 tau,
which the former floor 10 eps |t| = 1.0e-13 tau turned into a "step size underflow". Steps
fail as an underflow below :data:`H_FLOOR` |t| (the step then no longer changes the time's
residue). ``h_last`` is the last accepted step.

Methods (``h`` given: fixed steps h, for every method; no ``h``: adaptive, where available):

* ``euler``     explicit Euler, order 1, fixed step only;
* ``rk4``       classical Runge-Kutta, order 4, fixed step only;
* ``rk23``      Bogacki-Shampine 3(2), FSAL;
* ``rk45``      Dormand-Prince 5(4), FSAL;
* ``cash-karp`` Cash-Karp 5(4);
* ``dop853``    Dormand-Prince 8(5,3) (coefficients read from scipy, verified by the order test);
* ``bdf2``      variable-step BDF2 (A- and L-stable) with Newton and a forward-difference
  Jacobian; adaptive with a filtered local error estimate (see :class:`BDF2`);
* ``radau``     Radau IIA, 3 stages, order 5 (A- and L-stable), simplified Newton with a
  forward-difference Jacobian, embedded 3rd-order error estimate (see :class:`Radau`).

The explicit pairs propagate the higher-order solution; their local error is the difference to
the embedded one, measured against ``atol + rtol max(|y|, |y_new|)`` in the RMS norm.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.linalg import LinAlgWarning, lu_solve
from scipy.linalg import lu_factor as _scipy_lu_factor

EPS = np.finfo(float).eps
#: the smallest step, relative to max(1, |t|): below it a step fails as an underflow. Time is
#: compensated (``t_lo``), so the floor is not the spacing of floats at t but far below it
H_FLOOR = 10.0 * EPS * EPS


def lu_factor(A):
    """scipy's LU without its warning for an exactly singular matrix: the solves with it are then
    non-finite, which the callers already treat as a failed Newton iteration or a rejected
    error estimate (the 64-element FEM stomatocyte-membrane-free printed it inside its pop)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LinAlgWarning)
        return _scipy_lu_factor(A)


def _two_sum(a: float, b: float) -> tuple[float, float]:
    """s = fl(a + b) and the exact residue a + b - s (Knuth's two-sum)."""
    s = a + b
    bb = s - a
    return s, (a - (s - bb)) + (b - bb)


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
    #: the method has an error estimate and can choose its steps
    can_adapt = False
    #: the method keeps f(t, y) of the current state (set at the start and after a projection)
    keeps_f = False
    #: the method takes Jacobians (the implicit ones; ``jac`` is used only then)
    uses_jacobian = False

    def __init__(self, fun, t0, y0, t_bound, h=None, rtol=1e-6, atol=1e-9, max_step=np.inf,
                 adaptive=None, first_step=None, project=None, quadrature=0, jac=None):
        self.fun = fun
        self.jac = jac
        self.t = float(t0)
        self.t_lo = 0.0
        self.h_last = None
        self.y = np.array(y0, dtype=float)
        self.t_bound = float(t_bound)
        if not self.t_bound > self.t:
            raise ValueError(f"t_bound must exceed t0, got {t0} -> {t_bound}")
        self.rtol, self.atol, self.max_step = float(rtol), float(atol), float(max_step)
        self.project = project
        self.quadrature = int(quadrature)
        if not 0 <= self.quadrature < self.y.size:
            raise ValueError(f"quadrature must be in [0, {self.y.size}), got {quadrature}")
        self.nfev = self.njev = self.nsteps = self.nrejected = 0
        self.status, self.message = "running", ""
        self.adaptive = (h is None) if adaptive is None else bool(adaptive)
        if self.adaptive and not self.can_adapt:
            raise ValueError(f"method {self.name} has no error estimate: give a fixed step h")
        if self.keeps_f or self.adaptive:
            self.f = self.eval(self.t, self.y)
        if self.adaptive:
            self.h = float(first_step) if first_step is not None else initial_step(
                self.eval, self.t, self.y, self.f, self.start_order, rtol, atol)
        else:
            if h is None or not h > 0:
                raise ValueError(f"method {self.name} needs a fixed step h > 0")
            self.h = float(h)
        self.h = min(self.h, self.max_step)

    @property
    def start_order(self):
        """Order of the first step (for the starting-step estimate)."""
        return self.order

    #: attributes that are not state (callables supplied by the caller)
    _NOT_STATE = ("fun", "project", "jac")
    #: compensated time and the last accepted step (class defaults: states written before they
    #: existed resume with them)
    t_lo = 0.0
    h_last = None

    def get_state(self) -> dict:
        """Everything the next steps depend on (module docstring), as copies."""
        state = {"method": self.name}
        for k, v in vars(self).items():
            if k in self._NOT_STATE:
                continue
            if isinstance(v, np.ndarray):
                v = v.copy()
            elif isinstance(v, tuple):
                v = tuple(x.copy() if isinstance(x, np.ndarray) else x for x in v)
            state[k] = v
        return state

    def set_state(self, state: dict):
        """Overwrite the state with one from :meth:`get_state` (of the same method)."""
        if state.get("method", self.name) != self.name:
            raise ValueError(f"state of method {state.get('method')!r} given to {self.name}")
        for k, v in state.items():
            if k == "method":
                continue
            if isinstance(v, np.ndarray):
                v = v.copy()
            elif isinstance(v, tuple):
                v = tuple(x.copy() if isinstance(x, np.ndarray) else x for x in v)
            setattr(self, k, v)

    @classmethod
    def from_state(cls, fun, state: dict, project=None, jac=None):
        """An integrator continuing from ``state`` (:meth:`get_state`), f not evaluated."""
        if hasattr(cls, "_load"):  # class-level tables (DOP853)
            cls._load()
        obj = cls.__new__(cls)
        obj.fun, obj.project, obj.jac = fun, project, jac
        obj.set_state(state)
        return obj

    def extend(self, t_bound):
        """Continue a finished run to a later t_bound, keeping the method's history."""
        if not t_bound > self.t:
            raise ValueError(f"t_bound must exceed t = {self.t}, got {t_bound}")
        if self.status == "failed":
            raise RuntimeError(f"integrator has failed: {self.message}")
        self.t_bound, self.status, self.message = float(t_bound), "running", ""

    @property
    def name(self):
        return type(self).__name__.lower()

    #: Newton iterates on which the model raised one of STAGE_ERRORS (treated as failed Newton)
    nstage_errors = 0
    #: trailing pure-quadrature components (module docstring; a state without it: none)
    quadrature = 0

    #: Jacobians taken by forward differences although ``jac`` was given (it returned None)
    njev_differences = 0

    def eval(self, t, y):
        self.nfev += 1
        return np.asarray(self.fun(t, y), dtype=float)

    def model_jacobian(self, t, y, rows: int, fallback: bool = True):
        """(rows, m) Jacobian from ``jac`` (zero quadrature rows), or None: none given, or it
        returned None at y (counted in ``njev_differences`` when the caller then takes
        differences, ``fallback``)."""
        if self.jac is None:
            return None
        Jm = self.jac(t, y)
        if Jm is None:
            self.njev_differences += int(fallback)
            return None
        m = y.size - self.quadrature
        J = np.zeros((rows, m))
        J[:m] = Jm
        return J

    def step(self):
        """Advance by one accepted step (retrying rejected attempts); sets status and message."""
        if self.status != "running":
            raise RuntimeError("integrator has stopped")
        while True:
            h = min(self.h, (self.t_bound - self.t) - self.t_lo, self.max_step)
            if h <= H_FLOOR * max(1.0, abs(self.t)):
                self.status, self.message = "failed", f"step size underflow at t = {self.t}"
                return
            ok, t_new, y_new, h_next, msg = self._attempt(self.t, self.y, h)
            if h_next is not None:
                self.h = h_next
            if ok:
                if not np.all(np.isfinite(y_new)):
                    self.status, self.message = "failed", f"non-finite solution at t = {t_new}"
                    return
                # t_new = fl(t + h): the time advances by h exactly, the residue kept in t_lo
                t_sum, err = _two_sum(self.t, h)
                self.t, self.t_lo = _two_sum(t_sum, self.t_lo + err)
                self.y, self.h_last = y_new, h
                self.nsteps += 1
                if self.project is not None:
                    self.y = np.asarray(self.project(self.t, y_new), dtype=float)
                    if self.keeps_f or self.adaptive:
                        self._after_projection()
                if self.t >= self.t_bound - 10 * EPS * max(1.0, abs(self.t_bound)):
                    self.t, self.t_lo = self.t_bound, 0.0
                    self.status, self.message = "finished", "reached t_bound"
                return
            self.nrejected += 1
            if msg:
                self.status, self.message = "failed", msg
                return

    def _attempt(self, t, y, h):  # pragma: no cover - abstract
        raise NotImplementedError

    def _after_projection(self):
        """The state was moved by ``project``: refresh what depends on it."""
        self.f = self.eval(self.t, self.y)


SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0


def step_factor(err, error_order, max_factor=MAX_FACTOR):
    """Shared step-size control: (accepted, factor) for a scaled error norm ``err`` of an estimate
    of order ``error_order`` (local error ~ h^(error_order + 1)). factor = 0.9 err^(-1/(q+1))
    clipped to [0.2, max_factor], and at most 1 after a rejection (err > 1); a non-finite error
    is a rejection with the smallest factor."""
    if not np.isfinite(err):
        return False, MIN_FACTOR
    q = -1.0 / (error_order + 1)
    if err <= 1.0:
        if err == 0.0:
            return True, max_factor
        return True, float(min(max_factor, max(MIN_FACTOR, SAFETY * err**q)))
    return False, float(min(1.0, max(MIN_FACTOR, SAFETY * err**q)))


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


class EmbeddedRK(Integrator):
    """Explicit embedded pair given by its tableau: stages ``K_s = f(t + C_s h, y + h A_s . K)``,
    propagated solution ``y + h B . K`` (order ``order``), error estimate ``h E . K`` (the
    difference to the embedded solution of order ``error_order``). ``fsal``: the last stage is
    f(t + h, y_new) and is appended to K for E (one evaluation saved per step).
    With ``adaptive=False`` (``h`` given to :func:`solve`) the pair takes fixed steps h and the
    estimate is ignored (used by the order tests)."""

    can_adapt = keeps_f = True
    fsal = False
    C = A = B = E = None
    error_order = 0

    def _stages(self, t, y, h):
        K = np.empty((len(self.C) + (1 if self.fsal else 0), y.size))
        K[0] = self.f
        for s in range(1, len(self.C)):
            K[s] = self.eval(t + self.C[s] * h, y + h * (self.A[s][:s] @ K[:s]))
        y_new = y + h * (self.B @ K[:len(self.B)])
        if self.fsal:
            K[-1] = self.eval(t + h, y_new)
        return K, y_new

    def _error(self, K, h, scale):
        return rms_norm(h * (self.E @ K[:len(self.E)]), scale)

    def _attempt(self, t, y, h):
        K, y_new = self._stages(t, y, h)
        f_new = K[-1] if self.fsal else None
        if not self.adaptive:
            self.f = f_new if f_new is not None else self.eval(t + h, y_new)
            return True, t + h, y_new, None, ""
        scale = self.atol + self.rtol * np.maximum(np.abs(y), np.abs(y_new))
        err = self._error(K, h, scale)
        ok, factor = step_factor(err, self.error_order)
        if ok:
            self.f = f_new if f_new is not None else self.eval(t + h, y_new)
            return True, t + h, y_new, h * factor, ""
        return False, t, y, h * factor, ""


def _rows(*rows):
    """Lower-triangular tableau rows as arrays (row s has s entries)."""
    return [np.array(r, dtype=float) for r in rows]


class RK23(EmbeddedRK):
    """Bogacki-Shampine 3(2) (Appl. Math. Lett. 2, 321 (1989)), FSAL, 3rd order propagated."""

    order, error_order, fsal = 3, 2, True
    C = np.array([0, 1 / 2, 3 / 4])
    A = _rows([], [1 / 2], [0, 3 / 4])
    B = np.array([2 / 9, 1 / 3, 4 / 9])
    #: 3rd-order minus 2nd-order weights (7/24, 1/4, 1/3, 1/8) on the 4 stages (last: FSAL)
    E = np.array([2 / 9 - 7 / 24, 1 / 3 - 1 / 4, 4 / 9 - 1 / 3, -1 / 8])


class RK45(EmbeddedRK):
    """Dormand-Prince 5(4) (J. Comput. Appl. Math. 6, 19 (1980)), FSAL, 5th order propagated."""

    order, error_order, fsal = 5, 4, True
    C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1])
    A = _rows([], [1 / 5], [3 / 40, 9 / 40], [44 / 45, -56 / 15, 32 / 9],
              [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
              [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656])
    B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
    #: 5th-order minus embedded 4th-order weights (7 stages, the last is f(t + h, y_new))
    E = np.array([35 / 384 - 5179 / 57600, 0, 500 / 1113 - 7571 / 16695, 125 / 192 - 393 / 640,
                  -2187 / 6784 + 92097 / 339200, 11 / 84 - 187 / 2100, -1 / 40])


class CashKarp(EmbeddedRK):
    """Cash-Karp 5(4) (ACM TOMS 16, 201 (1990)), six stages, no FSAL, 5th order propagated."""

    order, error_order = 5, 4
    C = np.array([0, 1 / 5, 3 / 10, 3 / 5, 1, 7 / 8])
    A = _rows([], [1 / 5], [3 / 40, 9 / 40], [3 / 10, -9 / 10, 6 / 5],
              [-11 / 54, 5 / 2, -70 / 27, 35 / 27],
              [1631 / 55296, 175 / 512, 575 / 13824, 44275 / 110592, 253 / 4096])
    B = np.array([37 / 378, 0, 250 / 621, 125 / 594, 0, 512 / 1771])
    E = B - np.array([2825 / 27648, 0, 18575 / 48384, 13525 / 55296, 277 / 14336, 1 / 4])


class DOP853(EmbeddedRK):
    """Dormand-Prince 8(5,3) (Hairer, Norsett & Wanner, Solving ODEs I, II.10), FSAL, 8th order.

    The coefficients are not typed in: they are read from scipy's table of the same method
    (``scipy.integrate._ivp.dop853_coefficients``) and verified here by the order test. Error
    estimate (HNW II.10): err = err5^2 / sqrt(err5^2 + 0.01 err3^2) in the RMS norm, which is
    O(h^8); err5 and err3 are the differences to embedded 5th- and 3rd-order solutions."""

    order, error_order, fsal = 8, 7, True

    @classmethod
    def _load(cls):
        if cls.C is None:
            from scipy.integrate._ivp import dop853_coefficients as T

            s = T.N_STAGES
            cls.C = np.array(T.C[:s])
            cls.A = [np.array(T.A[i, :i]) for i in range(s)]
            cls.B = np.array(T.B)
            cls.E5, cls.E3 = np.array(T.E5), np.array(T.E3)

    def __init__(self, *args, **kwargs):
        self._load()
        super().__init__(*args, **kwargs)

    def _error(self, K, h, scale):
        e5 = rms_norm(h * (self.E5 @ K), scale) ** 2
        e3 = rms_norm(h * (self.E3 @ K), scale) ** 2
        return 0.0 if e5 == 0 else e5 / np.sqrt(e5 + 0.01 * e3)


# ---------------------------------------------------------------------------- implicit method
#: exceptions of the model on a Newton iterate of an implicit method that make the iteration fail
#: (the step is then retried with a fresh Jacobian, then halved) instead of ending the run: an
#: iterate far from the accepted states can leave the admissible curves (r < 0 near a pole, a
#: single layer that is no longer positive definite; seen on the ALE stomatocyte under the bulk
#: fluid at t = 1.26 s). An exception at an accepted state still ends the run.
STAGE_ERRORS = (np.linalg.LinAlgError, ValueError, FloatingPointError, ZeroDivisionError)


def fd_jacobian(fun, t, y, f0):
    """(m, n) forward-difference Jacobian of fun(t, .) at y (n,) (f0 = fun(t, y), (m,))."""
    n = y.size
    J = np.empty((f0.size, n))
    for j in range(n):
        d = np.sqrt(EPS) * max(1.0, abs(y[j]))
        yj = y.copy()
        yj[j] += d
        J[:, j] = (fun(t, yj) - f0) / d
    return J


class BDF2(Integrator):
    """Variable-step BDF2: with w = h_k / h_{k-1},
    y_{k+1} - (1+w)^2/(1+2w) y_k + w^2/(1+2w) y_{k-1} = c f(t_{k+1}, y_{k+1}),
    c = h_k (1+w)/(1+2w) (w = 1: the usual 4/3, 1/3, 2/3). The first step is implicit Euler.
    A- and L-stable; the implicit equations y - c f(y) = rhs are solved by Newton's method with a
    forward-difference Jacobian, kept while Newton converges and refreshed when it does not.

    Fixed step (``h`` given): as above with steps h. Adaptive (no ``h``): local error estimate
    from the derivative of the interpolant. The quadratic q through (t_{k-1}, t_k, t_{k+1})
    satisfies q'(t_{k+1}) = f_{k+1}; inserting the exact solution, the defect of the derivative
    is y3 h_k (h_k + h_{k-1}) / 6 (y3 = third derivative), so the local error is
    LTE = c h_k (h_k + h_{k-1}) y3 / 6 (w = 1: (2/9) h^3 y3, the textbook constant), with
    y3 = 2 f[t_{k+1}, t_k, t_{k-1}] (divided difference of f; f_{k+1} = (y_{k+1} - rhs)/c from
    the converged equation, free of the Jacobian's amplification of Newton noise). Implicit
    Euler: LTE = h^2 y2 / 2 = (h/2)(f_{k+1} - f_k). Both estimates are filtered by (I - c J)^-1
    (Shampine's device for stiff problems: the stiff components of the raw estimate are damped
    as the method damps them). Step control: :func:`step_factor` with error order 2 (1 on the
    Euler start), factors capped at 2 and w <= 2 (variable-step BDF2 is zero-stable for
    w < 1 + sqrt 2). A Newton failure halves the step (adaptive) or stops the run (fixed step).
    """

    order = 2
    can_adapt = True
    uses_jacobian = True
    newton_tol = 1e-12      # fixed step: |dy|_max <= tol (1 + |y|_max)
    newton_rtol = 1e-3      # adaptive: scaled RMS norm of the Newton update <= this
    newton_maxiter = 8
    max_ratio = 2.0

    def __init__(self, *args, **kwargs):
        self.y_prev = self.h_prev = self.J = None
        self.f_cur = self.f_prev = None
        super().__init__(*args, **kwargs)
        if self.adaptive:
            self.f_cur = self.f

    @property
    def start_order(self):
        return 1

    def _jacobian(self, t, y):
        self.njev += 1
        J = self.model_jacobian(t, y, y.size)
        if J is not None:  # pad the quadrature columns (f does not depend on them)
            self.J = np.hstack([J, np.zeros((y.size, y.size - J.shape[1]))])
        else:
            self.J = fd_jacobian(self.eval, t, y, self.eval(t, y))

    def _newton(self, t_new, rhs, c, y_guess, scale):
        """Solve y - c f(t_new, y) = rhs by Newton with the stored Jacobian;
        (converged, y, LU of I - c J)."""
        y = y_guess.copy()
        lu = lu_factor(np.eye(y.size) - c * self.J)
        for _ in range(self.newton_maxiter):
            try:
                dy = lu_solve(lu, rhs + c * self.eval(t_new, y) - y)
            except STAGE_ERRORS:  # an iterate the model cannot evaluate: Newton failed
                self.nstage_errors += 1
                break
            y = y + dy
            if not np.all(np.isfinite(y)):
                break
            if self.adaptive:
                if rms_norm(dy, scale) <= self.newton_rtol:
                    return True, y, lu
            elif np.abs(dy).max() <= self.newton_tol * (1.0 + np.abs(y).max()):
                return True, y, lu
        return False, y, lu

    def _attempt(self, t, y, h):
        if self.adaptive and self.h_prev is not None:
            h = min(h, self.max_ratio * self.h_prev)
        if self.y_prev is None:  # implicit Euler start
            rhs, c, guess = y, h, y
        else:
            w = h / self.h_prev
            d = 1 + 2 * w
            rhs = ((1 + w) ** 2 * y - w * w * self.y_prev) / d
            c = h * (1 + w) / d
            guess = y + w * (y - self.y_prev)
        scale = self.atol + self.rtol * np.abs(y)
        if self.J is None:
            self._jacobian(t, y)
        ok, y_new, lu = self._newton(t + h, rhs, c, guess, scale)
        if not ok:  # once more with a fresh Jacobian at the current point
            self._jacobian(t, y)
            ok, y_new, lu = self._newton(t + h, rhs, c, guess, scale)
        if not ok:
            if self.adaptive:
                return False, t, y, 0.5 * h, ""
            return False, t, y, None, f"Newton did not converge at t = {t + h}"
        if not self.adaptive:
            self.y_prev, self.h_prev = y, h
            return True, t + h, y_new, None, ""
        f_new = (y_new - rhs) / c
        if self.y_prev is None:
            raw, q = 0.5 * h * (f_new - self.f_cur), 1
        else:
            dd = (f_new - self.f_cur) / h - (self.f_cur - self.f_prev) / self.h_prev
            raw, q = c * h / 3.0 * dd, 2
        err = rms_norm(lu_solve(lu, raw),
                       self.atol + self.rtol * np.maximum(np.abs(y), np.abs(y_new)))
        ok, factor = step_factor(err, q, max_factor=self.max_ratio)
        if not ok:
            return False, t, y, h * factor, ""
        self.y_prev, self.h_prev = y, h
        self.f_prev, self.f_cur = self.f_cur, f_new
        return True, t + h, y_new, h * factor, ""

    def _after_projection(self):
        """The error estimator's f history is kept (the projection moves y by about the local
        error); only y itself enters the next step's formula."""


S6 = np.sqrt(6.0)


class Radau(Integrator):
    """Radau IIA, three stages, order 5, stiffly accurate, A- and L-stable; adaptive.

    Stages Z_i = Y_i - y solve Z = h (A (x) I) F(y + Z) (F: f at the nodes c = ((4 - sqrt 6)/10,
    (4 + sqrt 6)/10, 1)); y_new = y + Z_3. Simplified Newton on the 3n stage equations with the
    matrix I - h A (x) J (J: forward-difference Jacobian, kept while Newton converges; the dense
    3n system is factorised directly, without the complex eigen-transformation of Hairer's
    RADAU5 - our systems are small). Error estimate (Hairer & Wanner, Solving ODEs II, IV.8):
    err = (I - h g J)^-1 [g h f(y) + g (e . Z)], e = (-13 - 7 sqrt 6, -13 + 7 sqrt 6, -1)/3,
    g = 1 / (3 + 3^(2/3) - 3^(1/3)) the real eigenvalue of A; the embedded solution is of order
    3 (local error ~ h^4, checked in the tests), step control by :func:`step_factor`.

    Quadratures (``quadrature = k``): the last k components q, q' = g(t, y_main) with f
    independent of q, are treated as SUNDIALS CVODES treats its "pure quadrature" variables:
    outside the nonlinear iteration and, by default, outside the error test (CVODES user guide,
    quadrature integration, CVodeSetQuadErrCon). Newton runs on the main components only (J
    holds the main columns, n x (n-k); its main block enters Newton) and the quadrature stages
    are Z_q = h A g(Y) from the stage values (those of the last Newton iterate), so
    q_new = q + h b . g(Y) is Radau's order-5 quadrature of g along the computed stages (its
    accuracy is that of the stages, times |dg/dy|). Why (measured 2026-12-22 on
    stomatocyte-membrane at 48 spans, Q the dissipated energy, Q' = 2 W, at t = 0.115 s): W is
    quadratic in the velocity, so its gradient carries the stiffness (|dW/dP| ~ 1e8 at
    W ~ 3e-3; W's curvature made the forward-difference Q row of J 5x too large); in Newton the P
    stages converged (|dZ_P| 1e-4 in the scaled norm) while the Q updates stalled at 0.02 - 0.2
    > newton_tol (Q is small, its tolerance rtol |Q| tiny): 686 of 720 rejected attempts were
    such Newton "failures", with a fresh Jacobian, and Q carried 98 - 99.9 % of the error norm
    of the other 34 (and of the accepted steps', whose P part was 1e-3 - 1e-2). With Q a
    quadrature the run finished (t = 0.5 s, 490 steps, 185 rejected, 200 s of loaded wall;
    before: t = 0.115 s after 420 s, 769 steps, 720 rejected), its energy identity at
    2.9e-9 per output interval; oblate-l2 and pear-membrane moved by < 1e-13 in e and
    < 2e-8 relative in tau_E.

    Second estimate (``second_estimate``, on by default). For a stiff component (h lambda -> -inf)
    the estimate above tends to minus that component's offset of y from the slow manifold,
    whatever h: one left by a long step, or by the start, is rejected again and again as h
    shrinks by the small factors of :func:`step_factor` (err hardly falls with h). Hairer's RADAU5
    therefore recomputes an estimate >= 1 on the first step and after a rejected step once with
    f(t, y + err) in place of f(t, y) (Hairer & Wanner, Solving ODEs II, IV.8; the ESTRAD
    routine of radau5.f; scipy's Radau does it after a rejection), which damps such a
    component by a further (1 - h g lambda)^-1 and leaves the O(h^4) estimate of a non-stiff
    one unchanged to leading order. One more f evaluation, only when it applies.

    Newton cap (``newton_cap_growth``). Where Newton, not the error, limits the step, the
    error estimate of a converged step proposes a longer one (up to ``max_ratio``), Newton fails
    on it twice (with the kept Jacobian, then a fresh one), the step is halved and accepted, and
    the cycle repeats at every step. After a Newton failure at h the accepted steps therefore
    propose at most a cap, h / 2 at first, multiplied by ``newton_cap_growth`` at each accepted
    step (so the cap regrows past any Newton radius, and is inactive once it exceeds the error's
    proposals); the cap is part of the state (:meth:`get_state`). Measured 2026-12-22, spline,
    48 spans, unloaded machine, growth None / 1.2 / 1.1 / 1.05: stomatocyte-l2 stopped by a
    300 s limit at t = 0.068 s (1296 steps, 2661 of 3972 attempts Newton failures) / finished
    in 199 s / 180 s / 166 s (2451 steps, 687 of 3148 attempts failed; fitted tau 0.0784316 s at
    1.1 and 1.05); stomatocyte-stokes in 500 s of wall t = 0.0127 s (391 of 602 attempts
    failed) against 0.0472 s at 1.05 (151 of 1253), still a crawl: Newton's first contraction
    has median 0.67 at the steps it allows (the adaptive mesh velocity's nonlinearity,
    spline_ref.relaxation.mesh_velocity). Hairer's RADAU5 keeps no such memory (it only
    forbids an increase right after a rejection) and halves h at once with a fresh Jacobian.

    Full Newton (``full_newton``, off by default; the driver turns it on for a model whose
    ``full_newton`` is true and whose Jacobian is its own). Simplified Newton holds one J for
    all three stages; where the stiff part of f changes across the step the iteration stalls
    or diverges at a step the error would allow, whatever J is chosen. Then, before the step is
    halved, Newton is rerun with each stage's own Jacobian J_j = J(y + Z_j), re-evaluated at
    every iterate (the 3n x 3n matrix I - h [a_ij J_j], dense LU), and the following
    ``full_newton_hold`` steps start with it (then the simplified iteration is tried again).
    Measured (FEM stomatocyte-membrane, 96 elements, P2 + slaved slip, t = 0.27 tau; t and h in
    the driver's reduced time, tau = 0.05 s; scaled corrections from Z = 0): simplified Newton
    contracts slowly at h = 4e-3 (0.5 per iteration after the third) and diverges at 8e-3, also with J at the last or middle stage, or a
    central-difference J; the run's steps stayed at 1.4e-3 - 2.8e-3, every growth past that
    ending in a Newton failure; with the stage Jacobians Newton converges quadratically in 4 - 5
    iterations at h = 4e-3 ... 5e-2. One iteration costs 3 f (0.08 s), 3 J (0.36 s) and the LU
    (0.16 s) there, against 3 f for a simplified one.
    """

    order = 5
    can_adapt = True
    keeps_f = True
    uses_jacobian = True
    C = np.array([(4 - S6) / 10, (4 + S6) / 10, 1.0])
    A = np.array([[(88 - 7 * S6) / 360, (296 - 169 * S6) / 1800, (-2 + 3 * S6) / 225],
                  [(296 + 169 * S6) / 1800, (88 + 7 * S6) / 360, (-2 - 3 * S6) / 225],
                  [(16 - S6) / 36, (16 + S6) / 36, 1 / 9]])
    G = 1.0 / (3 + 3 ** (2 / 3) - 3 ** (1 / 3))
    E = np.array([-13 - 7 * S6, -13 + 7 * S6, -1.0]) / 3
    newton_maxiter = 10
    max_ratio = 5.0
    #: start Newton from the extrapolated collocation polynomial (else from Z = 0)
    use_guess = True
    #: "simple" (default): stop at |dZ| <= 1e-3 in the scaled RMS norm; "rate": Hairer-Wanner
    #: stopping on the contraction rate. Measured on pear-l2-free: simple + guess 411 steps,
    #: 20 s; rate + guess 2529 steps, 5260 rejected, 146 s (early give-ups)
    newton_stop = "simple"
    #: the "simple" stop: |dZ| <= newton_tol in the scaled RMS norm (1 = the local error
    #: tolerance)
    newton_tol = 1e-3
    #: a converged Newton whose first contraction |dZ_2| / |dZ_1| exceeds this marks the
    #: Jacobian stale: the next step starts from a fresh one (an aged Jacobian: a fresh one
    #: contracts by ~5e-3 on the stokes stomatocyte, an old one by 0.1-0.5; the first, because
    #: later iterates reach the round-off floor of f at tight rtol, where the last ratio
    #: measured noise and refreshed the Jacobian at nearly every step at rtol 1e-10); None: off
    #: (the default). Measured on stomatocyte-membrane-stokes: to t = 0.3 s 3521 -> 3281 f
    #: evaluations with 0.1; to t = 20 s (outputs every 0.25 s) 30807 -> 38250, more Jacobians
    #: without fewer rejections (Newton failures on long steps where the ALE mesh velocity is
    #: strongly curved, which no fresh Jacobian cures: spline_ref.relaxation.mesh_velocity); so
    #: it stays off. Also tried and dropped (2026-12-21, same run to t = 20 s): a step limit from
    #: the Newton contraction (next h <= h 0.3 / rate; 17611 f evaluations in 967 steps, against
    #: 28159 in 492 without, the unpolished initial shape) and a
    #: cap after a Newton failure growing 1.5x per step (14786 in 538)
    refresh_rate = None
    #: ... and only when that Newton took more than this many iterations (near equilibrium
    #: the first correction is already at the round-off floor, and the ratio of two round-off
    #: corrections refreshed the Jacobian at nearly every step: 42535 f evaluations in 518
    #: steps on stomatocyte-membrane-stokes to t = 20 s, measured)
    refresh_min_iterations = 3
    #: quadratures in the error test (the estimate's quadrature rows, the block-triangular part
    #: of the full estimate; CVODES's errconQ); off by default, as in CVODES (class docstring)
    quadrature_error = False
    #: Hairer's second estimate on the first step and after a rejection (class docstring)
    second_estimate = True
    #: the previous attempt was rejected, or none was made (a state without it: False)
    _restart = False
    #: step cap after a Newton failure (class docstring, "Newton cap"): the failed h halved,
    #: growing by this factor per accepted step; None: off
    newton_cap_growth = 1.05
    #: the current cap (inf: none; a state without it: none)
    _newton_cap = np.inf
    #: full Newton with the stage Jacobians after a simplified failure (class docstring);
    #: needs the model's Jacobian (``jac``)
    full_newton = False
    full_newton_maxiter = 8
    #: steps that start with full Newton after it succeeded where the simplified one failed
    full_newton_hold = 20
    #: of those, the ones left (a state without it: none)
    _full_left = 0
    #: steps taken with full Newton (a state without it: none)
    nfull = 0

    def __init__(self, *args, **kwargs):
        self.J = None
        self.Z_prev = None
        self.newton_iterations = 0
        self.newton_rate = None
        self._stale = False
        self._restart = True  # the first step: Hairer's second estimate (class docstring)
        super().__init__(*args, **kwargs)

    @property
    def start_order(self):
        return 3

    def _jacobian(self, t, y):
        self.njev += 1
        m = y.size - self.quadrature
        J = None if self.quadrature_error else self.model_jacobian(t, y, y.size)
        if J is not None:
            self.J = J
        elif m == y.size:
            self.J = fd_jacobian(self.eval, t, y, self.f)
        else:  # the main columns only (f does not depend on the quadratures), all rows
            tail = y[m:]
            self.J = fd_jacobian(lambda s, x: self.eval(s, np.concatenate([x, tail])), t,
                                 y[:m], self.f)

    def _guess(self, h):
        """Starting stages: the previous step's collocation polynomial Q(s) = sum_k a_k s^k
        (Q(0) = 0, Q(c_i) = Z_i, s = time / h_old) extrapolated to the new nodes."""
        if self.Z_prev is None:
            return None
        Zp, hp = self.Z_prev
        V = self.C[:, None] ** np.arange(1, 4)[None, :]
        a = np.linalg.solve(V, Zp)  # (3, n)
        s = 1.0 + self.C * h / hp
        return (s[:, None] ** np.arange(1, 4)[None, :]) @ a - Zp[2]

    def _newton(self, t, y, h, scale):
        """Simplified Newton on the stage equations (see ``newton_stop``; with "rate" the
        estimated remaining error rate/(1 - rate) |dZ| must fall below
        max(10 eps / rtol, min(0.03, rtol^0.5)), Hairer & Wanner IV.8, with an early give-up when
        the contraction predicts no convergence); fixed-step runs iterate to
        |dZ| <= 1e-13 (1 + |y|)."""
        n = y.size
        m = n - self.quadrature  # Newton on the main components (class docstring)
        lu = lu_factor(np.eye(3 * m) - h * np.kron(self.A, self.J[:m]))
        Z = self._guess(h) if (self.adaptive and self.use_guess) else None
        Z = np.zeros((3, n)) if Z is None else Z
        scale = scale[:m]
        tol = max(10 * EPS / self.rtol, min(0.03, self.rtol ** 0.5))
        old = None
        for k in range(self.newton_maxiter if self.adaptive else 4 * self.newton_maxiter):
            try:
                Fz = np.array([self.eval(t + c * h, y + z) for c, z in zip(self.C, Z)])
            except STAGE_ERRORS:  # an iterate the model cannot evaluate: Newton failed
                self.nstage_errors += 1
                break
            if not np.all(np.isfinite(Fz)):  # (lu_solve would raise on it)
                break
            self.newton_iterations = k + 1
            res = h * (self.A @ Fz) - Z
            dZ = lu_solve(lu, res[:, :m].ravel()).reshape(3, m)
            Z = Z.copy()
            Z[:, :m] += dZ
            if m < n:  # the quadratures: Z_q = h A g(Y) at this iterate's stages
                Z[:, m:] = h * (self.A @ Fz[:, m:])
            if not np.all(np.isfinite(Z)):
                break
            if not self.adaptive:
                if np.abs(dZ).max() <= 1e-13 * (1.0 + np.abs(y[:m]).max()):
                    return True, Z
                continue
            norm = rms_norm(dZ, scale)
            if k == 1:  # the first contraction: the Jacobian's quality, before round-off
                self.newton_rate = None if old == 0.0 else norm / old
            elif k == 0:
                self.newton_rate = None
            if norm == 0.0:
                return True, Z
            if self.newton_stop == "simple":
                old = norm
                if norm <= self.newton_tol:
                    return True, Z
                continue
            rate = None if old is None else norm / old
            if rate is not None:
                if rate >= 1.0 or rate ** (self.newton_maxiter - k) / (1 - rate) * norm > tol:
                    break
                if rate / (1 - rate) * norm < tol:
                    return True, Z
            elif norm < 1e-3 * tol:
                return True, Z
            old = norm
        return False, Z

    def _newton_full(self, t, y, h, scale):
        """Newton on the stage equations with each stage's Jacobian at the current iterate
        (class docstring, "Full Newton"); the "simple" stop. (ok, Z, J at the last stage's
        last iterate or None)."""
        n = y.size
        m = n - self.quadrature
        Z = self._guess(h) if self.use_guess else None
        Z = np.zeros((3, n)) if Z is None else Z
        scale = scale[:m]
        for k in range(self.full_newton_maxiter):
            try:
                Fz = np.array([self.eval(t + c * h, y + z) for c, z in zip(self.C, Z)])
                Js = [self.model_jacobian(t + c * h, y + z, n, fallback=False)
                      for c, z in zip(self.C, Z)]
            except STAGE_ERRORS:
                self.nstage_errors += 1
                return False, Z, None
            if any(J is None for J in Js) or not np.all(np.isfinite(Fz)):
                return False, Z, None
            self.njev += 3
            M = np.eye(3 * m) - h * np.block([[a * J[:m] for a, J in zip(row, Js)]
                                              for row in self.A])
            res = h * (self.A @ Fz) - Z
            try:
                dZ = np.linalg.solve(M, res[:, :m].ravel()).reshape(3, m)
            except np.linalg.LinAlgError:
                return False, Z, None
            Z = Z.copy()
            Z[:, :m] += dZ
            if m < n:
                Z[:, m:] = h * (self.A @ Fz[:, m:])
            if not np.all(np.isfinite(Z)):
                return False, Z, None
            self.newton_iterations = k + 1
            if rms_norm(dZ, scale) <= self.newton_tol:
                return True, Z, Js[2]
        return False, Z, None

    def _estimate(self, M, h, f0, Z):
        """The embedded error estimate (class docstring) with f0 for f(t, y): the main rows
        (I - h g J)^-1 g (h f0 + e . Z) (M: LU of I - h g J), then the quadrature rows if they
        are error-controlled (block lower-triangular: f does not depend on them)."""
        m = Z.shape[1] - self.quadrature
        err = lu_solve(M, self.G * (h * f0[:m] + self.E @ Z[:, :m]))
        if m < Z.shape[1] and self.quadrature_error:
            err_q = self.G * (h * f0[m:] + self.E @ Z[:, m:]) + h * self.G * (self.J[m:] @ err)
            err = np.concatenate([err, err_q])
        return err

    def _attempt(self, t, y, h):
        scale = self.atol + self.rtol * np.abs(y)
        if self.J is None or self._stale:
            self._jacobian(t, y)
            self._stale = False
        J_next = None
        full = self.full_newton and self.adaptive and self.jac is not None
        if full and self._full_left > 0:  # the hold after a full-Newton rescue
            ok, Z, J_next = self._newton_full(t, y, h, scale)
            self._full_left = self._full_left - 1 if ok else 0
        else:
            ok, Z = self._newton(t, y, h, scale)
            fresh = False
            if not ok and self.njev and not getattr(self, "_fresh", False):
                self._jacobian(t, y)
                fresh = True
                ok, Z = self._newton(t, y, h, scale)
            self._fresh = fresh
            if not ok and full:
                ok, Z, J_next = self._newton_full(t, y, h, scale)
                if ok:
                    self._full_left = self.full_newton_hold
        if ok and J_next is not None:
            self.nfull += 1
        if not ok:
            if not self.adaptive:
                return False, t, y, None, f"Newton did not converge at t = {t + h}"
            self._restart = True
            if self.newton_cap_growth is not None:
                self._newton_cap = float(0.5 * h)  # a Python float: regrowth ends at inf, silently
            return False, t, y, 0.5 * h, ""
        y_new = y + Z[2]
        if not self.adaptive:
            self.f = self.eval(t + h, y_new)
            return True, t + h, y_new, None, ""
        m = y.size - self.quadrature
        M = lu_factor(np.eye(m) - h * self.G * self.J[:m])
        k = m + (self.quadrature if self.quadrature_error else 0)
        scale = self.atol + self.rtol * np.maximum(np.abs(y[:k]), np.abs(y_new[:k]))
        err_vec = self._estimate(M, h, self.f, Z)
        err = rms_norm(err_vec, scale)
        if err > 1.0 and self._restart and self.second_estimate:
            try:  # Hairer's second estimate, with f at y + err (class docstring)
                f1 = self.eval(t, np.concatenate([y[:m] + err_vec[:m], y[m:]]))
            except STAGE_ERRORS:
                self.nstage_errors += 1
            else:
                err = rms_norm(self._estimate(M, h, f1, Z), scale)
        ok, factor = step_factor(err, 3, max_factor=self.max_ratio)
        if not ok:
            self._restart = True
            return False, t, y, h * factor, ""
        self._restart = False
        h_next = h * factor
        if self.newton_cap_growth is not None and np.isfinite(self._newton_cap):
            self._newton_cap *= self.newton_cap_growth
            h_next = min(h_next, self._newton_cap)
        self.f = self.eval(t + h, y_new)
        self.Z_prev = (Z, h)
        if J_next is not None:  # J at the last stage's last iterate: nearly J(y_new)
            self.J = J_next
        rate = getattr(self, "newton_rate", None)
        if (self.refresh_rate is not None and rate is not None and rate > self.refresh_rate
                and self.newton_iterations > self.refresh_min_iterations):
            self._stale = True
        return True, t + h, y_new, h_next, ""


METHODS = {"euler": Euler, "rk4": RK4, "rk23": RK23, "rk45": RK45, "cash-karp": CashKarp,
           "dop853": DOP853, "bdf2": BDF2, "radau": Radau}


def solve(fun, t_span, y0, method: str = "rk45", h=None, rtol=1e-6, atol=1e-9,
          max_step=np.inf, max_steps: int = 100_000, callback=None, adaptive=None,
          first_step=None, project=None, quadrature: int = 0, jac=None) -> Result:
    """Integrate y' = fun(t, y) over t_span = (t0, t1); ``callback(t, y)`` after every step.

    ``h`` given: fixed steps h (every method); else the adaptive methods choose their steps
    (``first_step`` optional). ``project(t, y) -> y`` is applied after every accepted step;
    ``quadrature``: trailing pure-quadrature components, ``jac`` the model's Jacobian (module
    docstring)."""
    try:
        cls = METHODS[method]
    except KeyError:
        raise ValueError(f"unknown method {method!r}: choose from {', '.join(METHODS)}") from None
    t0, t1 = t_span
    solver = cls(fun, t0, y0, t1, h=h, rtol=rtol, atol=atol, max_step=max_step,
                 adaptive=adaptive, first_step=first_step, project=project,
                 quadrature=quadrature, jac=jac)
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
