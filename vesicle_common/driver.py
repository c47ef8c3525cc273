"""The relaxation driver: the time loop, stopping, analysis and output around a solver's model.

``run(model, scene, out=None, quiet=False) -> summary dict`` is what ``vesicle relax`` calls for
either solver. The solver supplies a *model* of the flow (spline: :class:`spline_ref.relaxation.
SplineModel`; FEM: ``membrane_fem.relaxation``), an object with

=============================  =================================================================
``solver``                     "spline" or "fem"
``resolution``                 dict for the summary (elements, degree, ...)
``info``                       dict: how the initial shape was made (e.g. its equilibrium solve)
``y0``                         (N,) the initial state (reduced units; area 4 pi)
``velocity(y) -> (ydot, W)``   the constrained flow and its dissipation potential W (reduced)
``project(y) -> (y, drift)``   restore area (and volume) to round-off; drift = (relative area
                               error, relative volume error or nan) before the projection
``observe(y) -> dict``         ``e`` (E / 8 pi kappa), ``W``, ``area_error``, ``volume_error``
                               (relative to 4 pi and to V0, or to the initial volume when the
                               volume is free), ``reduced_volume``
``stationarity_residual(y)``   float, zero at a constrained equilibrium
``classify(y) -> str``         branch name of the shape
``meridian(y, m) -> (r, z)``   the generating curve at m points from the south to the north pole
``arrays() -> dict``           extra arrays for trajectory.npz (e.g. knots, degree)
=============================  =================================================================

and optionally (looked up with getattr; a model without them still runs):

=============================  =================================================================
``fields(y, m) -> dict``       point fields name -> (m,) array on the samples of ``meridian(y,
                               m)`` for the VTU surfaces (the spline model: H, v_n, v_t,
                               tension, traction, :mod:`spline_ref.fields`). Without it the
                               surfaces carry H alone, from the sampled meridian
                               (:func:`vesicle_common.curves.mean_curvature`)
``get_state() / set_state(d)`` model state that changes during a run (for checkpoints; a dict
                               of arrays and numbers). Without it the model is taken to be
                               stateless: rebuilt from the scene it must give the same y0 (checked
                               bit for bit on resume)
``velocity_slip(y) -> (ydot,   for a model whose ``observe`` reports a non-None ``W_slip`` (the
W, W_slip)``                   FEM's slaved parametrisation: dE/dt = -2 W - 2 W_slip): the flow
                               with the slip's share of -dE/dt / 2. Without it the driver takes
                               W_slip from ``observe`` at every evaluation (correct, slower)
=============================  =================================================================

Units. Lengths are reduced by R0 (the initial shape has area 4 pi), energies by kappa, time by
the scene's viscous time tau (:meth:`vesicle_common.scenes.Scene.viscous_time`). Energies are
reported as e = E / (8 pi kappa), times in seconds (``*_s``) and reduced (``*_reduced`` = t / tau).

The integrated state is (y, Q) with Q' = 2 W: Q is the dissipated energy, integrated by the same
method on the same steps, so the energy identity E(t) + Q(t) = E(0) is measured at the
integrator's accuracy. Q is a pure quadrature (f does not depend on it): Radau integrates it by
its own quadrature rule on the converged stages and keeps it out of Newton and the error test
(``quadrature``, vesicle_common.integrators.Radau: in Newton, Q's stiff gradient W' stalled the
iteration and made the spline stomatocytes crawl at 48 spans); the other methods integrate it
as a state component at the same tolerance. Checkpoints written before this keep Q in. The projection runs after every accepted step. A model whose ``observe``
reports a non-None ``W_slip`` at y0 (a fast slip of the parametrisation that lowers E besides the
physical dissipation) is integrated as (y, Q, Q_slip), Q_slip' = 2 W_slip by the same rule: the
identity then reads E(t) + Q(t) + Q_slip(t) = E(0) (the one reported as
``energy_identity_error*``); the slip's dissipated energy (``slip_dissipation``) and the identity
with W alone (``energy_identity_error*_without_slip``) are reported besides, and the trajectory
carries ``W_slip`` and ``dissipated_slip``. Without W_slip the state, outputs and summary are
those of (y, Q) alone.

Stopping: ``until`` seconds, or "equilibrium": the relative change of e over one output interval
falls below ``energy_tol``; a run so stopped whose shape is not stationary
(:meth:`stationarity_residual` above :data:`STALL_RATIO` of its initial value) is reported as
"stalled"; one whose slip dissipated more than the model's ``slip_share_limit`` (if it has
one: :data:`SLIP_SHARE_LIMIT` for both solvers' slaved slips) of the energy as "failed: slip
share". ``max_steps`` and ``max_wall`` (wall time summed over resumes) end a
run as failed.
Output times are hit exactly (the step is shortened to land on them).

Outputs in ``out`` (default ``runs/<name>``):

* ``trajectory.npz``: ``times_s``, ``times_reduced``, ``e``, ``W`` (reduced, kappa / tau),
  ``dissipated`` (Q / 8 pi, reduced like e), ``area_error``, ``volume_error`` (relative, after
  projection), ``state`` (k, N) the model's state at the output times, ``r``, ``z`` (k, m) the
  meridians there (reduced), ``step_times_s``, ``step_sizes_s``, ``drift_area``,
  ``drift_volume`` (relative errors before each projection), plus the model's ``arrays()``;
* ``summary.json`` (also returned): status ("finished", "stalled", "interrupted" or
  "failed: <reason>"), message, final_energy, relaxation_time (s), energy_identity_error,
  area_error, volume_error, steps, rejected, nfev, njev (jacobian: "model" where the model's own
  Jacobian fed an implicit method, njev_differences of them taken by differences; None for the
  explicit methods), seconds (wall, summed over resumes),
  resumed (how many times), surface, checkpoint and more, see :func:`run`;
* ``energy.png`` (e(t), W(t) log-log, log(e - e_inf) with the fitted line) and ``shapes.png``;
* ``surface/surface_NNNN.vtu`` + ``surface/surface.pvd`` (times in s): the surface of revolution
  (:mod:`verification.surface`: watertight, outward oriented) at the output times (at most
  :data:`SURFACE_MAX`, every k-th then, the last always) with the point fields of the model's
  ``fields`` (module table above); ``summary["surface"]`` says which outputs and fields;
* ``checkpoint.npz`` (:mod:`vesicle_common.checkpoint`): see below.
Every file is written to a temporary name and moved into place (``os.replace``): a run killed at
any moment leaves complete files (older ones, possibly) and no half-written one.

Checkpoints. Every :data:`CHECKPOINT_STEPS` accepted steps or :data:`CHECKPOINT_SECONDS` of wall
time (whichever first; :func:`options` overrides both), at the start of a step, the driver writes
``checkpoint.npz``: the integrator's state (:meth:`Integrator.get_state`: t, y, h, the output
time it is heading for, counters, rejection flags and the method's history - BDF2's previous step
and f values, the Jacobians, Radau's previous stages), the trajectory so far (the output lists
and the per-step lists), the projection drifts, the wall time used, the scene (without
max_steps / max_wall, which may be raised before resuming) and y0. There is no random number in
a run. ``run(..., resume=True)`` (CLI ``vesicle relax SCENE --out DIR --resume``) rebuilds the
model from the scene, checks the scene and y0 against the checkpoint (ValueError if they
differ), restores the integrator without evaluating f and continues: the resumed run takes the
same steps as the uninterrupted one, so its final energy and step counts are identical (tested by
killing a ``vesicle relax`` process with SIGKILL). A finished run's checkpoint holds its final
state; resuming it rewrites the outputs. A fresh run deletes an old checkpoint in its folder.
Ctrl-C (KeyboardInterrupt) rolls back the unfinished step, writes the checkpoint and the partial
outputs (status "interrupted") and re-raises (the CLI exits 130).

Failures. Before integrating, the initial meridian is checked (:func:`curves.problem`: open,
touching or crossing the axis, crossing itself, non-finite): ValueError (bad input, exit 2).
During the run: a step-size collapse (steps below :data:`COLLAPSE_RATIO` of the largest and
:data:`COLLAPSE_STEP` viscous times, with a singular geometry, :data:`COLLAPSE_SCALE`; a fast
regular event whose curve stays smooth goes on) or a non-finite step (the integrator's
failure), an exception in the model ("failed: model error"), and at every output time a
non-finite state, energy or dissipation or a curve that crosses the axis or itself stop the run
with status "failed: ...".
The trajectory and the checkpoint then end at the last good state (the last output time that
passed the checks, or the last accepted step for a failure inside a step); the summary's message
says where and why (the CLI exits 1). max_steps / max_wall keep the current state.

Progress: a live line on stderr (simulated time in s, e, step size, steps, rejected), rewritten
in place at most once per :data:`PROGRESS_TTY_SECONDS` when stderr is a terminal, a plain line
every :data:`PROGRESS_LOG_SECONDS` otherwise; nothing with ``quiet`` (the CLI's --quiet and
--json).

Relaxation time: the ENERGY decay time tau_E from a least-squares line through log(e - e_inf)
against t, e_inf the final energy or its Aitken extrapolation (:func:`asymptotic_energy`), on the
window where (e - e_inf) / (e_0 - e_inf) lies in [1e-6, 1e-2] (rule stated in the summary with
the fit's RMS residual). A shape mode's amplitude decays with tau = 2 tau_E (PHYSICS.md).
"""
from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from . import checkpoint, curves
from .integrators import METHODS, STAGE_ERRORS
from .scenes import Scene

FIT_WINDOW = (1e-6, 1e-2)
#: intervals whose dissipated energy is below this fraction of e_0 are left out of the
#: per-interval identity error (there the energy difference is at round-off)
IDENTITY_FLOOR = 1e-8
#: the identity of the body of a run: intervals dissipating more than this fraction of e_0.
#: Below it |de + dq| / dq measures the integrator's absolute accuracy in e, not the identity
#: (pear-l2-free at rtol 1e-8: |de + dq| ~ 7e-12 while dq falls to 9e-9 in its last intervals,
#: a ratio of 1.3e-3); the tail is judged by the cumulative error instead
BODY_FLOOR = 1e-6
#: a run stopped by the energy criterion whose stationarity residual is above this fraction of
#: its initial value has stalled, not relaxed (measured on the shipped scenes: <= 5.5e-4 for the
#: runs that reach a sphere or prolate, 0.56 - 0.70 for a stalled stomatocyte)
STALL_RATIO = 1e-2
#: the limit a model whose slip is a reparametrisation declares as ``slip_share_limit`` (both
#: solvers' slaved slips): a finished run whose slip (observe's W_slip) dissipated more than
#: this share of the energy is "failed: slip share": the slip is shape preserving only to
#: the discretisation's accuracy, and a large share means it moved the shape. Measured shares:
#: stomatocyte-membrane, spline slaved, 24 / 48 / 64 / 96 spans 0.29 (e 8.9e-3 above the
#: reference) / 1.4e-4 / 5.3e-6 / 7.4e-8; the FEM's P2+slaved+convex 0.27 at 24 elements and
#: 8.7e-3 at 48 (its identity without the slip's share); the slaved membrane mode at 12 spans
#: 5.8e-9
SLIP_SHARE_LIMIT = 1e-2
#: a run whose step sizes (median of the last COLLAPSE_STEPS) fall below COLLAPSE_RATIO of the
#: largest accepted step has met a finite-time singularity (e.g. a neck or tube pinching): it
#: stops as "failed: step-size collapse" instead of crawling to max_wall (stomatocyte-l2-free: steps
#: from 6.8e-6 s down to 2e-10 s while its invagination thins to a tube of radius < 0.06 R0).
#: The singularity is the discrete flow's: stomatocyte-l2-free's is, on the evidence in its
#: scene file, not the continuum's (regraded and FEM runs retract the tube and reach the sphere)
#: Both conditions must hold: the steps are also below COLLAPSE_STEP viscous times (a fast but
#: regular transition shrinks the steps too: the ALE stomatocyte-membrane-free's snap-through at
#: t = 2.4 s takes steps of 1e-6 s = 2e-5 tau after steps of 1e-2 s; the L2 stomatocyte's
#: singularity goes below 7e-8 tau)
COLLAPSE_STEPS = 100
COLLAPSE_RATIO = 1e-4
COLLAPSE_STEP = 1e-6
#: the geometry tells a singularity from a fast regular event once the step sizes have
#: collapsed (both conditions above): a singularity has a feature below COLLAPSE_SCALE R0 (the
#: narrowest neck away from the pole caps, :func:`_neck_radius`, or the smallest meridional
#: radius of curvature, :func:`_collapse_geometry`), or one that shrank below COLLAPSE_TREND of
#: its value at the first collapsed step. Measured at the stops: stomatocyte-l2-free necks
#: 1.25e-2 R0 (24 spans) and 9.8e-3 R0 (48), stomatocyte-membrane-free (ALE) 2.3e-2 R0; the
#: oblate-membrane dimple cap popping out (FEM, 24 elements, t = 2.565e-5 s) keeps its smallest
#: radius at 0.26-0.29 R0 and its radius of curvature at 0.33 R0, and its steps recover. A run
#: whose steps stay collapsed for COLLAPSE_GRACE steps with a regular geometry stops as a
#: collapse all the same (the steps did not recover)
COLLAPSE_SCALE = 0.1
COLLAPSE_TREND = 0.5
COLLAPSE_GRACE = 2000
#: points of the meridians stored per output time (and checked for crossings)
MERIDIAN_POINTS = 201
#: checkpoint cadence: every this many accepted steps, or this many seconds of wall time,
#: whichever comes first (override with ``options(checkpoint_steps=, checkpoint_seconds=)``)
CHECKPOINT_STEPS = 200
CHECKPOINT_SECONDS = 30.0
CHECKPOINT = "checkpoint.npz"
#: surface output: meridian samples, angles, and at most this many VTU files per run
SURFACE_POINTS = 121
SURFACE_PHI = 48
SURFACE_MAX = 200
#: progress line cadence (s) on a terminal, and in a log (stderr not a terminal)
PROGRESS_TTY_SECONDS = 1.0
PROGRESS_LOG_SECONDS = 30.0


# ------------------------------------------------------------------------------ analysis
def asymptotic_energy(e) -> tuple[float, str]:
    """e_inf: Aitken's extrapolation of the last three outputs (exact for a single exponential
    tail at equal output intervals) when it lies between the final energy and one interval's
    change below it; else the final energy."""
    e = np.asarray(e)
    if e.size >= 3:
        d1, d2 = e[-1] - e[-2], e[-2] - e[-3]
        den = d1 - d2
        if d1 < 0 and d2 < 0 and den > 0:
            e_inf = e[-1] - d1 * d1 / den
            if e[-1] + d1 * (1 + 1e-12) <= e_inf <= e[-1] or abs(d1) < abs(d2):
                return float(e_inf), "Aitken extrapolation of the last three outputs"
    return float(e[-1]), "final energy"


def relaxation_fit(t, e, window=FIT_WINDOW) -> dict:
    """Energy decay time from log(e - e_inf) ~ -t / tau_E on the stated window (module doc)."""
    t, e = np.asarray(t), np.asarray(e)
    e_inf, how = asymptotic_energy(e)
    excess = e - e_inf
    base = {"e_inf": e_inf, "e_inf_rule": how}
    if excess[0] <= 0:
        return {**base, "tau": None, "reason": "energy did not decrease", "points": 0}
    rel = excess / excess[0]
    sel = (rel >= window[0]) & (rel <= window[1]) & (excess > 0)
    if sel.sum() < 3:
        return {**base, "tau": None, "points": int(sel.sum()),
                "reason": f"fewer than 3 output times with (e - e_inf)/(e_0 - e_inf) in "
                          f"[{window[0]:g}, {window[1]:g}]"}
    coef = np.polyfit(t[sel], np.log(excess[sel]), 1)
    resid = np.log(excess[sel]) - np.polyval(coef, t[sel])
    return {**base, "tau": float(-1.0 / coef[0]) if coef[0] < 0 else None,
            "points": int(sel.sum()), "residual": float(np.sqrt(np.mean(resid**2))),
            "t_window": [float(t[sel][0]), float(t[sel][-1])]}


def _neck_radius(r):
    """Narrowest neck of a sampled meridian: the smallest r at an interior local minimum of r
    (a closing neck or a thinning tube), the inner tenth of the samples at each end left out;
    inf where r has no such minimum (a pole cap, where r falls to 0 monotonically, is not a
    neck: the slaved stomatocyte-membrane-free's cup at its snap-through has r = 0.067 R0 at
    the tenth sample and no neck), None for a short record."""
    r = np.asarray(r)
    k = max(1, r.size // 10)
    if r.size <= 2 * k:
        return None
    i = np.arange(k, r.size - k)
    low = (r[i] <= r[i - 1]) & (r[i] <= r[i + 1])
    return float(r[i][low].min()) if low.any() else np.inf


def _collapse_geometry(r, z) -> tuple[float, float]:
    """(narrowest neck away from the pole caps (:func:`_neck_radius`; inf for none or a short
    record), smallest meridional radius of curvature) of a sampled meridian (k,) in R0 units; the
    curvature of each interior sample is that of the circle through it and its neighbours."""
    r, z = np.asarray(r, float), np.asarray(z, float)
    neck = _neck_radius(r)
    p = np.stack([r, z], axis=1)
    d1, d2, d3 = p[1:-1] - p[:-2], p[2:] - p[1:-1], p[2:] - p[:-2]
    cross = np.abs(d1[:, 0] * d3[:, 1] - d1[:, 1] * d3[:, 0])
    prod = np.linalg.norm(d1, axis=1) * np.linalg.norm(d2, axis=1) * np.linalg.norm(d3, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        rc = prod / (2.0 * cross)  # circumradius of each sample triple
    rc = rc[np.isfinite(rc)]
    return (np.inf if neck is None else neck), (float(rc.min()) if rc.size else np.inf)


def identity_errors(e, q, floor: float = None):
    """Energy identity between output times: per interval |de + dq| / dq (intervals with
    dq > floor e_0, default IDENTITY_FLOOR) and cumulative max |e - e_0 + q| / (e_0 - e_end)."""
    floor = IDENTITY_FLOOR if floor is None else floor
    e, q = np.asarray(e), np.asarray(q)
    de, dq = np.diff(e), np.diff(q)
    sel = dq > floor * abs(e[0])
    per = float(np.max(np.abs(de[sel] + dq[sel]) / dq[sel])) if sel.any() else None
    drop = e[0] - e[-1]
    cum = float(np.max(np.abs(e - e[0] + q)) / drop) if drop > 0 else None
    return per, cum, int(sel.sum())


# ------------------------------------------------------------------------------ options
_OPTIONS: contextvars.ContextVar = contextvars.ContextVar("vesicle_driver_options",
                                                          default=None)
OPTION_NAMES = ("resume", "checkpoint_steps", "checkpoint_seconds", "surfaces", "plots",
                "jacobian")
#: the ``jacobian`` option's values: the model's own where it has one (default), or forward
#: differences of its velocity always
JACOBIANS = ("model", "differences")


@contextlib.contextmanager
def options(**kw):
    """Run options for every :func:`run` called inside the ``with`` block (the CLI's
    ``--resume`` and checkpoint flags reach the solvers' ``run(scene, out, quiet)`` this way):
    ``resume`` (bool), ``checkpoint_steps`` (int), ``checkpoint_seconds`` (float), ``surfaces``
    (bool: write the VTU series, default True), ``plots`` (bool: the PNGs, default True),
    ``jacobian`` (:data:`JACOBIANS`: the implicit integrators' Jacobian from the model's
    ``jacobian(y)`` where it has one, the default, or by forward differences)."""
    bad = set(kw) - set(OPTION_NAMES)
    if bad:
        raise TypeError(f"unknown driver options {sorted(bad)}")
    if kw.get("jacobian", "model") not in JACOBIANS:
        raise ValueError(f"jacobian must be one of {', '.join(JACOBIANS)}, got "
                         f"{kw['jacobian']!r}")
    token = _OPTIONS.set({**(_OPTIONS.get() or {}), **kw})
    try:
        yield
    finally:
        _OPTIONS.reset(token)


def scene_fingerprint(sc: Scene) -> str:
    """The scene as a string, without the limits that only decide when a run gives up
    (max_steps, max_wall): a checkpoint continues only the scene it was written for, and a run
    stopped by a limit may be resumed with a larger one."""
    return repr(dataclasses.replace(sc, integrator=dataclasses.replace(
        sc.integrator, max_steps=0, max_wall=0.0)))


# ------------------------------------------------------------------------------ progress
class _Progress:
    """The live line on stderr: rewritten in place at most every PROGRESS_TTY_SECONDS on a
    terminal; a plain line every PROGRESS_LOG_SECONDS when stderr is a file or pipe; nothing
    when quiet."""

    def __init__(self, quiet, name):
        self.quiet, self.name = quiet, name
        self.tty = (not quiet) and sys.stderr.isatty()
        self.last = time.perf_counter()
        self.cadence = PROGRESS_TTY_SECONDS if self.tty else PROGRESS_LOG_SECONDS

    def update(self, text):
        if self.quiet:
            return
        now = time.perf_counter()
        if now - self.last < self.cadence:
            return
        self.last = now
        if self.tty:
            print(f"\r\x1b[2K[{self.name}] {text}", end="", file=sys.stderr, flush=True)
        else:
            print(f"[{self.name}] {text}", file=sys.stderr, flush=True)

    def done(self, text):
        if not self.quiet:
            print(f"{chr(13) + chr(27) + '[2K' if self.tty else ''}[{self.name}] {text}",
                  file=sys.stderr, flush=True)


# ------------------------------------------------------------------------------ run
class _Projection:
    """The integrators' projection hook on the augmented state (y, Q[, Q_slip]) (n = y.size);
    records the drift."""

    def __init__(self, model, n):
        self.model, self.n, self.drift = model, n, []

    def __call__(self, t, Y):
        y, drift = self.model.project(Y[:self.n])
        self.drift.append(tuple(drift))
        return np.concatenate([y, Y[self.n:]])


#: the per-output and per-step lists of a run (the trajectory so far)
_SERIES = ("T", "E", "W", "AE", "VE", "Q", "Y", "step_t", "step_h")
#: ... and of a run with a slip (observe reports W_slip): W_slip and Q_slip / 8 pi per output
_SLIP_SERIES = ("WS", "QS")


def run(model, sc: Scene, out=None, quiet: bool = False, resume: bool | None = None) -> dict:
    """Integrate ``model``'s flow as the scene ``sc`` says; write and return the summary
    (module docstring). ``out=False`` writes nothing (and keeps no checkpoint). ``resume``
    (default: the :func:`options` value, else False): continue from ``out/checkpoint.npz``.
    ValueError for an unusable initial shape or a checkpoint that does not fit; a
    KeyboardInterrupt writes a checkpoint and the partial outputs, then propagates."""
    opts = _OPTIONS.get() or {}
    resume = bool(opts.get("resume", False)) if resume is None else bool(resume)
    ck_steps = int(opts.get("checkpoint_steps", CHECKPOINT_STEPS))
    ck_seconds = float(opts.get("checkpoint_seconds", CHECKPOINT_SECONDS))
    want_surfaces = bool(opts.get("surfaces", True))
    want_plots = bool(opts.get("plots", True))
    outdir = None if out is False else (Path(out) if out is not None else Path("runs") / sc.name)
    ck_path = None if outdir is None else outdir / CHECKPOINT
    wall0 = time.perf_counter()
    names = tuple(sc.physics.dissipation)
    itg = sc.integrator
    tau = sc.viscous_time()
    summary = {"scene": sc.name, "solver": model.solver, "dissipation": list(names),
               "constrain_volume": sc.physics.constrain_volume, "c0": sc.physics.c0,
               "initial": {"shape": sc.initial.shape, **model.info}, "method": itg.method,
               "rtol": itg.rtol, "atol": itg.atol, **model.resolution,
               "time_unit_s": tau, "time_unit": sc.time_unit()}
    if model.y0 is None:
        if resume:
            raise ValueError(f"cannot resume {sc.name}: the initial shape could not be made "
                             f"({model.info.get('error', '')})")
        summary.update(status="failed: initial shape", message=model.info.get("error", ""),
                       seconds=time.perf_counter() - wall0)
        return _finish(summary, outdir, sc, None, model, [])
    bad = curves.problem(*model.meridian(model.y0, MERIDIAN_POINTS))
    if bad is not None:
        raise ValueError(f"scene {sc.name}: the initial shape is unusable: {bad}")
    n = model.y0.size
    o0 = model.observe(model.y0)
    slip = o0.get("W_slip") is not None  # a second quadrature Q_slip' = 2 W_slip (module doc)
    series = _SERIES + (_SLIP_SERIES if slip else ())

    if not slip:
        def rhs(t, Y):
            ydot, W = model.velocity(Y[:-1])
            return np.concatenate([ydot, [2.0 * W]])
    else:
        vslip = getattr(model, "velocity_slip", None)

        def rhs(t, Y):
            y = Y[:n]
            if vslip is not None:
                ydot, W, Ws = vslip(y)
            else:
                (ydot, W), Ws = model.velocity(y), model.observe(y)["W_slip"]
            return np.concatenate([ydot, [2.0 * W, 2.0 * Ws]])

    cls = METHODS[itg.method]
    jac = None
    if cls.uses_jacobian and opts.get("jacobian", "model") == "model" \
            and getattr(model, "has_jacobian", False):
        def jac(t, Y):
            try:
                return model.jacobian(Y[:n])
            except STAGE_ERRORS:  # the integrator takes differences at this state instead
                return None
    summary["jacobian"] = (None if not cls.uses_jacobian
                           else "model" if jac is not None else "differences")

    proj = _Projection(model, n)
    every = sc.output.every / tau
    until = None if itg.until == "equilibrium" else itg.until / tau
    fingerprint = scene_fingerprint(sc)
    if outdir is not None and outdir.is_dir():  # temporaries of a killed run's writes
        for stale in [*outdir.glob(".tmp-*"), *outdir.glob("surface/.tmp-*")]:
            stale.unlink(missing_ok=True)
    if resume:
        if ck_path is None or not ck_path.is_file():
            raise ValueError(f"cannot resume: no checkpoint {CHECKPOINT} in "
                             f"{outdir if outdir is not None else '(no output folder)'}")
        ck = checkpoint.read(ck_path)
        if ck.get("scene") != fingerprint or ck.get("solver") != model.solver:
            raise ValueError(f"cannot resume: {ck_path} was written for another scene or solver "
                             f"(resume only the scene and solver that wrote it)")
        if ck["y0"].shape != model.y0.shape or not np.array_equal(ck["y0"], model.y0):
            raise ValueError(f"cannot resume: the initial state differs from that of {ck_path}")
        if slip != all(k in ck["trajectory"] for k in _SLIP_SERIES):
            raise ValueError(f"cannot resume: {ck_path} was written "
                             f"{'without' if slip else 'with'} the slip's quadrature")
        solver = cls.from_state(rhs, ck["integrator"], project=proj, jac=jac)
        tr = {k: list(ck["trajectory"][k]) for k in series}
        proj.drift = [tuple(row) for row in ck["drift"]]
        status, message = ck["status"], ck["message"]
        wall0 -= ck["wall"]
        resumed = ck.get("resumed", 0) + 1
        if ck.get("model") is not None and hasattr(model, "set_state"):
            model.set_state(ck["model"])
    else:
        Y0 = np.concatenate([model.y0, [0.0, 0.0] if slip else [0.0]])
        h = None if itg.step is None else itg.step / tau
        first_out = every if until is None else min(every, until)
        # Q (and Q_slip) are pure quadratures: f does not depend on them, so Radau keeps them out
        # of its Newton iteration and error test (vesicle_common.integrators.Radau, quadrature)
        solver = cls(rhs, 0.0, Y0, first_out, h=h, rtol=itg.rtol, atol=itg.atol, project=proj,
                     quadrature=Y0.size - n, jac=jac)
        o = o0
        tr = {"T": [0.0], "E": [o["e"]], "W": [o["W"]], "AE": [o["area_error"]],
              "VE": [o["volume_error"]], "Q": [0.0], "Y": [model.y0.copy()],
              "step_t": [], "step_h": []}
        if slip:
            tr.update(WS=[o["W_slip"]], QS=[0.0])
        status, message, resumed = None, "", 0
        if ck_path is not None and ck_path.exists():
            ck_path.unlink()  # a fresh run: an old checkpoint must not be resumed by mistake
    if jac is not None and getattr(model, "full_newton", False) and hasattr(solver, "full_newton"):
        # Radau's Newton with the stage Jacobians where the simplified one fails (the model
        # says its stiff part varies across a step: vesicle_common.integrators.Radau)
        solver.full_newton = True

    def snapshot():
        return (solver.get_state(), {k: len(v) for k, v in tr.items()}, len(proj.drift))

    def restore(snap):
        solver.set_state(snap[0])
        for k, n in snap[1].items():
            del tr[k][n:]
        del proj.drift[snap[2]:]

    def save_checkpoint(snap=None, st=None, msg=""):
        """Write the checkpoint of the current state (or of ``snap``: the state it records with
        the lists cut to its lengths)."""
        if ck_path is None:
            return
        state, lengths, nd = snap if snap is not None else snapshot()
        ck_path.parent.mkdir(parents=True, exist_ok=True)
        checkpoint.write(ck_path, {
            "scene": fingerprint, "solver": model.solver, "y0": model.y0,
            "integrator": state, "status": st, "message": msg,
            "trajectory": {k: np.array(tr[k][:lengths[k]]) for k in series},
            "drift": np.array(proj.drift[:nd], dtype=float).reshape(-1, 2),
            "wall": time.perf_counter() - wall0, "resumed": resumed,
            "model": model.get_state() if hasattr(model, "get_state") else None})

    progress = _Progress(quiet, sc.name)
    last_ck = (solver.nsteps, time.perf_counter())
    resumed_final = status  # a checkpoint of a finished run: nothing to integrate
    good = snap = snapshot()  # the last state that passed the checks; the loop-top state
    # (step, geometry) of the first step of a step-size collapse; not in the checkpoint: a run
    # resumed inside a collapse takes its reference geometry anew
    collapsed = None
    try:
        while status is None:
            snap = snapshot()
            if solver.nsteps - last_ck[0] >= ck_steps or \
                    time.perf_counter() - last_ck[1] >= ck_seconds:
                save_checkpoint(snap)
                last_ck = (solver.nsteps, time.perf_counter())
            if solver.nsteps >= itg.max_steps:
                status, message = "failed: max_steps", f"max_steps = {itg.max_steps} reached"
                break
            if time.perf_counter() - wall0 > itg.max_wall:
                status = "failed: max_wall"
                message = (f"wall-clock limit {itg.max_wall:g} s reached at t = "
                           f"{solver.t * tau:.4e} s"
                           + (f" (last step {tr['step_h'][-1] * tau:.2e} s)" if tr["step_h"]
                              else ""))
                break
            try:
                solver.step()
            except Exception as exc:  # the model failed on a state the integrator tried
                restore(snap)
                status = "failed: model error"
                message = (f"{type(exc).__name__} in the model at t = {solver.t * tau:.6e} s: "
                           f"{str(exc).splitlines()[0] if str(exc) else ''}")
                good = snap
                break
            if solver.status == "failed":
                status, message = f"failed: {solver.message}", solver.message
                if "underflow" in solver.message:
                    status = "failed: step-size collapse"
                message = f"{solver.message} (t = {solver.t * tau:.6e} s)"
                restore(snap)  # the last accepted step
                good = snap
                break
            tr["step_t"].append(solver.t)
            # the accepted step itself (the difference of the times loses it below their spacing)
            tr["step_h"].append(solver.h_last)
            hs = tr["step_h"]
            if len(hs) > COLLAPSE_STEPS and \
                    np.median(hs[-COLLAPSE_STEPS:]) < min(COLLAPSE_RATIO * max(hs),
                                                          COLLAPSE_STEP):
                geo = _collapse_geometry(*model.meridian(solver.y[:n], MERIDIAN_POINTS))
                if collapsed is None:  # the first collapsed step: the reference geometry
                    collapsed = (solver.nsteps, geo)
                first = collapsed[1]
                singular = min(geo) < COLLAPSE_SCALE or any(
                    g < COLLAPSE_TREND * g0 for g, g0 in zip(geo, first) if np.isfinite(g0))
                stuck = solver.nsteps - collapsed[0] >= COLLAPSE_GRACE
                if singular or stuck:
                    neck = geo[0] if np.isfinite(geo[0]) else None
                    status = "failed: step-size collapse"
                    message = (f"the median of the last {COLLAPSE_STEPS} steps "
                               f"({np.median(hs[-COLLAPSE_STEPS:]) * tau:.2e} s) fell below "
                               f"{COLLAPSE_RATIO:g} of the largest step ({max(hs) * tau:.2e} s) "
                               f"and below {COLLAPSE_STEP:g} viscous times at "
                               f"t = {solver.t * tau:.6e} s: "
                               + ("a finite-time singularity of the discrete flow (the "
                                  "continuum's or the discretisation's: compare a refined run)"
                                  if singular else
                                  f"the steps did not recover in {COLLAPSE_GRACE} steps with "
                                  f"a regular geometry")
                               + (f" (narrowest neck away from the poles {neck:.3e} R0, "
                                  if neck is not None else " (")
                               + f"smallest radius of curvature {geo[1]:.3e} R0; "
                               f"{first[0]:.3e} and {first[1]:.3e} R0 at the first collapsed "
                               f"step, {solver.nsteps - collapsed[0]} steps before)")
                    good = snapshot()
                    break
            else:
                collapsed = None  # the steps recovered (or never collapsed)
            progress.update(f"t = {solver.t * tau:.4e} s  e = {tr['E'][-1]:.10f}  "
                            f"h = {tr['step_h'][-1] * tau:.2e} s  steps {solver.nsteps} "
                            f"(rejected {solver.nrejected})")
            if solver.status != "finished":
                continue
            # an output time: check the state before keeping it
            Yt = solver.y
            bad = None
            if not np.all(np.isfinite(Yt)):
                bad = "non-finite state"
            else:
                bad = curves.problem(*model.meridian(Yt[:n], MERIDIAN_POINTS))
            if bad is None:
                e, W, ea, ev, Ws = _observe(model, Yt[:n])
                if not (np.isfinite(e) and np.isfinite(W) and (not slip or np.isfinite(Ws))):
                    bad = "non-finite energy or dissipation"
            if bad is not None:
                status = ("failed: non-finite state" if "non-finite" in bad else
                          "failed: curve crosses itself" if "itself" in bad else
                          "failed: curve crosses the axis" if "axis" in bad else
                          "failed: bad curve")
                message = (f"at t = {solver.t * tau:.6e} s: {bad}; the trajectory and the "
                           f"checkpoint end at the last good output t = {tr['T'][-1] * tau:.6e} s")
                break
            for k, v in zip(("T", "E", "W", "AE", "VE", "Q", "Y"),
                            (solver.t, e, W, ea, ev, Yt[n] / (8.0 * np.pi), Yt[:n].copy())):
                tr[k].append(v)
            if slip:
                tr["WS"].append(Ws)
                tr["QS"].append(Yt[n + 1] / (8.0 * np.pi))
            E = tr["E"]
            if until is not None and solver.t >= until * (1 - 1e-12):
                status, message = "finished", f"reached until = {itg.until} s"
                break
            if until is None and abs(E[-1] - E[-2]) <= itg.energy_tol * abs(E[-1]):
                status, message = "finished", (f"equilibrium: relative energy change per output "
                                               f"interval {abs(E[-1] - E[-2]) / abs(E[-1]):.2e} "
                                               f"<= energy_tol = {itg.energy_tol:g}")
                break
            nxt = solver.t + every if until is None else min(solver.t + every, until)
            solver.extend(nxt)
            good = snapshot()
    except KeyboardInterrupt:
        restore(snap)
        save_checkpoint()
        summary["status"], summary["message"] = "interrupted", (
            f"interrupted at t = {solver.t * tau:.6e} s after {solver.nsteps} steps; continue "
            f"with --resume")
        progress.done(summary["message"])
        _analyse(summary, model, sc, tr, proj, solver, wall0, resumed)
        summary["status"] = "interrupted"
        _finish(summary, outdir, sc, _arrays(model, tr, proj, tau), model, tr["Y"],
                want_surfaces, want_plots)
        raise
    if status.startswith("failed: max_"):
        save_checkpoint()  # a limit: the current state, resumable with a larger limit
    elif status.startswith("failed"):
        restore(good)  # keep the last good state: trajectory and checkpoint end there
        save_checkpoint()
    elif resumed_final is None:
        save_checkpoint(st=status, msg=message)
    progress.done(f"{status}: t = {solver.t * tau:.4e} s  e = {tr['E'][-1]:.10f}  "
                  f"steps {solver.nsteps}")
    summary["status"], summary["message"] = status, message
    _analyse(summary, model, sc, tr, proj, solver, wall0, resumed)
    return _finish(summary, outdir, sc, _arrays(model, tr, proj, tau), model, tr["Y"],
                   want_surfaces, want_plots)


def _observe(model, y):
    o = model.observe(y)
    return o["e"], o["W"], o["area_error"], o["volume_error"], o.get("W_slip")


def _arrays(model, tr, proj, tau):
    T, E, Wl, AE, VE, Q = (np.array(tr[k], dtype=float) for k in ("T", "E", "W", "AE", "VE", "Q"))
    drift = np.array(proj.drift, dtype=float).reshape(-1, 2)
    shapes = [model.meridian(y, MERIDIAN_POINTS) for y in tr["Y"]]
    return dict(times_s=T * tau, times_reduced=T, e=E, W=Wl, dissipated=Q, area_error=AE,
                volume_error=VE, state=np.array(tr["Y"]),
                r=np.array([s[0] for s in shapes]), z=np.array([s[1] for s in shapes]),
                step_times_s=np.array(tr["step_t"]) * tau,
                step_sizes_s=np.array(tr["step_h"]) * tau,
                drift_area=drift[:, 0], drift_volume=drift[:, 1], **model.arrays(),
                **({"W_slip": np.array(tr["WS"], dtype=float),
                    "dissipated_slip": np.array(tr["QS"], dtype=float)} if "QS" in tr else {}))


def _analyse(summary, model, sc, tr, proj, solver, wall0, resumed):
    """Fill ``summary`` (status and message already in it) from the trajectory so far."""
    tau = sc.viscous_time()
    status, message = summary["status"], summary["message"]
    T, E, AE, VE, Q = (np.array(tr[k], dtype=float) for k in ("T", "E", "AE", "VE", "Q"))
    fit = relaxation_fit(T, E)
    slip = "QS" in tr
    QS = np.array(tr["QS"], dtype=float) if slip else None
    Qt = Q + QS if slip else Q  # the identity with the slip's share (module doc)
    per, cum, nint = identity_errors(E, Qt)
    body = identity_errors(E, Qt, BODY_FLOOR)[0]
    drift = np.array(proj.drift, dtype=float).reshape(-1, 2)
    yf = tr["Y"][-1]
    vol = sc.physics.constrain_volume
    res0 = model.stationarity_residual(model.y0)
    res1 = model.stationarity_residual(yf)
    ratio = res1 / res0 if res0 > 0 else None
    if status == "finished" and message.startswith("equilibrium") and ratio is not None \
            and ratio > STALL_RATIO:
        status = "stalled"
        message = (f"{message}; but the shape is not stationary: residual of E + sigma S"
                   f"{' - p V' if vol else ''} fell only to {ratio:.2e} of its initial value "
                   f"(> {STALL_RATIO:g}): the flow stalled")
    try:
        final_branch = model.classify(yf)
    except Exception as exc:  # a degenerate curve: report, do not fail the summary
        final_branch = f"unclassifiable ({exc})"
    # the slip's share of the dissipated energy (None without a slip)
    share = float(QS[-1] / (Q[-1] + QS[-1])) if slip and Q[-1] + QS[-1] > 0 else None
    limit = getattr(model, "slip_share_limit", None)
    if share is not None and limit is not None and status == "finished" and share > limit:
        status = "failed: slip share"
        message = (f"{message}; but the slaved slip dissipated {share:.2e} of the energy "
                   f"(> {limit:g}): its reparametrisations change the shape at this "
                   f"resolution, so the end state is the discretisation's, not the flow's; "
                   f"refine")
    ok = status == "finished"
    summary.update({
        "status": status, "message": message,
        "final_energy": float(E[-1]), "initial_energy": float(E[0]),
        # only a run that relaxed has a relaxation time; the fit of a stalled or failed run is
        # kept in relaxation_fit
        "relaxation_time": fit["tau"] * tau if fit["tau"] is not None and ok else None,
        "relaxation_time_reduced": fit["tau"] if ok else None,
        "relaxation_time_kind": "energy decay time tau_E of e - e_inf (amplitude tau = 2 tau_E)",
        "relaxation_fit": {**{k: v for k, v in fit.items() if k != "tau"},
                           "tau_reduced": fit["tau"],
                           "window_rule": "(e - e_inf)/(e_0 - e_inf) in [1e-6, 1e-2]",
                           "residual_kind": "RMS of log(e - e_inf) about the line"},
        "t_end_s": float(T[-1] * tau), "t_end_reduced": float(T[-1]),
        "steps": solver.nsteps, "rejected": solver.nrejected, "nfev": solver.nfev,
        "njev": solver.njev, "njev_differences": solver.njev_differences,
        "newton_model_errors": solver.nstage_errors,
        "full_newton_steps": getattr(solver, "nfull", None) if getattr(solver, "full_newton", False)
        else None,
        "outputs": int(T.size), "resumed": resumed,
        "energy_identity_error": per, "energy_identity_intervals": nint,
        "energy_identity_error_cumulative": cum,
        "energy_identity_error_body": body,
        "energy_identity_body_floor": BODY_FLOOR,
        "energy_identity_kind": "per output interval |de + dq| / dq with dq = 2 ∫ W"
                                + (" + W_slip" if slip else "") + " dt / 8 pi "
                                "integrated as a state component; intervals with dq > "
                                f"{IDENTITY_FLOOR:g} e_0",
        "area_error": float(np.abs(AE).max()),
        "volume_error": float(np.abs(VE).max()) if vol else None,
        "volume_change": None if vol else float(VE[-1]),
        "max_drift_area": float(np.abs(drift[:, 0]).max()) if drift.size else 0.0,
        "max_drift_volume": (float(np.nanmax(np.abs(drift[:, 1])))
                             if vol and drift.size and not np.all(np.isnan(drift[:, 1]))
                             else None),
        "stationarity_residual": res1, "stationarity_residual_ratio": ratio,
        "final_reduced_volume": model.observe(yf).get("reduced_volume"),
        "final_branch": final_branch,
        "seconds": time.perf_counter() - wall0,
    })
    if slip:  # the slip's share, and the identity with W alone (for information)
        per0, cum0, _ = identity_errors(E, Q)
        summary.update({
            "slip_dissipation": float(QS[-1]),
            "slip_dissipation_fraction": share,
            "slip_dissipation_max_interval_fraction": _max_share(Q, QS),
            "energy_identity_error_without_slip": per0,
            "energy_identity_error_cumulative_without_slip": cum0,
            "energy_identity_error_body_without_slip": identity_errors(E, Q, BODY_FLOOR)[0],
        })


def _max_share(Q, QS):
    """Largest share dq_slip / (dq + dq_slip) of an output interval's dissipated energy."""
    dq, ds = np.diff(Q), np.diff(QS)
    tot = dq + ds
    sel = tot > 0
    return float(np.max(np.abs(ds[sel]) / tot[sel])) if sel.any() else None


# ------------------------------------------------------------------------------ outputs
def surface_fields(model, y, m: int):
    """(r, z, fields) of the state y at m meridian samples for the VTU output: the model's
    ``fields(y, m)`` if it has one, else H from the samples (:func:`curves.mean_curvature`)."""
    r, z = model.meridian(y, m)
    fun = getattr(model, "fields", None)
    if fun is not None:
        f = {k: np.asarray(v, dtype=float) for k, v in fun(y, m).items()}
    else:
        f = {"H": curves.mean_curvature(r, z)}
    return np.asarray(r, dtype=float), np.asarray(z, dtype=float), f


def write_surfaces(d: Path, model, times_s, states) -> dict:
    """``d/surface/surface_NNNN.vtu`` + ``surface.pvd`` (times in s) for at most SURFACE_MAX
    of the output times (every k-th, the last always); stale VTUs of an earlier run removed."""
    from verification.surface import write_series

    k = len(states)
    stride = max(1, -(-k // SURFACE_MAX))
    idx = list(range(0, k, stride))
    if idx[-1] != k - 1:
        idx.append(k - 1)
    sd = d / "surface"
    mer = [surface_fields(model, states[i], SURFACE_POINTS) for i in idx]
    for r, _, _ in mer:  # the poles on the axis exactly (the checks allow round-off there)
        r[[0, -1]] = 0.0
    pvd = write_series(str(sd), [float(times_s[i]) for i in idx], mer, n_phi=SURFACE_PHI)
    keep = {f"surface_{j:04d}.vtu" for j in range(len(idx))}
    for p in sd.glob("surface_*.vtu"):
        if p.name not in keep:
            p.unlink()
    return {"pvd": pvd, "count": len(idx), "stride": stride, "output_index": idx,
            "fields": sorted(mer[0][2]), "fields_from": "model.fields" if hasattr(
                model, "fields") else "curves.mean_curvature (H only)"}


def _finish(summary, outdir, sc, arrays, model, states, want_surfaces=True, want_plots=True):
    if outdir is None:
        return summary
    d = Path(outdir)
    d.mkdir(parents=True, exist_ok=True)
    summary["out"] = str(d)
    if arrays is not None:
        checkpoint.atomic_write(d / "trajectory.npz",
                                lambda tmp: np.savez_compressed(tmp, **arrays))
        if want_plots:
            summary["plots"] = plot(d, summary, arrays)
        if want_surfaces and states:
            try:
                summary["surface"] = write_surfaces(d, model, arrays["times_s"], states)
            except Exception as exc:  # the run's numbers stand; say why the surfaces did not
                summary["surface"] = {"error": f"{type(exc).__name__}: {exc}"}
    if (d / CHECKPOINT).exists():
        summary["checkpoint"] = str(d / CHECKPOINT)
    text = json.dumps(summary, indent=1, default=json_default)
    checkpoint.atomic_write(d / "summary.json", lambda tmp: Path(tmp).write_text(text))
    return summary


def json_default(obj):
    """``json.dumps(default=...)`` for the files the package writes: numpy scalars and arrays as
    Python numbers and lists, anything else as a float if it is one, else as its string."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    try:
        return float(obj)
    except (TypeError, ValueError):
        return str(obj)



# ------------------------------------------------------------------------------ figures
def plot(d: Path, summary: dict, arrays: dict) -> list[str]:
    """The seed's three figures (PNG in ``d``): e(t); W(t) log-log; log(e - e_inf) against t
    with the fitted line on its window; plus the meridians at a few output times."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, e, W = arrays["times_s"], arrays["e"], arrays["W"]
    files = []
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    ax[0].plot(t, e, "k-", label=f"{summary['solver']}, {summary['method']}")
    ax[0].set(xlabel="t [s]", ylabel="e = E / 8 pi kappa", title=summary["scene"])
    ax[0].legend(fontsize=8)
    pos = (t > 0) & (W > 0)
    ax[1].loglog(t[pos], W[pos], "k-", label="W")
    ax[1].set(xlabel="t [s]", ylabel="W [kappa / tau]", title="dissipation")
    ax[1].legend(fontsize=8)
    fit = summary.get("relaxation_fit", {})
    e_inf = fit.get("e_inf", e[-1])
    ex = e - e_inf
    ok = ex > 0
    ax[2].semilogy(t[ok], ex[ok], "k.", ms=3, label="e - e_inf")
    tau_s = summary.get("relaxation_time")
    if tau_s and fit.get("t_window"):
        tw = np.array(fit["t_window"]) * summary["time_unit_s"]
        sel = (t >= tw[0]) & (t <= tw[1])
        c = np.polyfit(t[sel], np.log(ex[sel]), 1)
        ax[2].semilogy(tw, np.exp(np.polyval(c, tw)), "r-",
                       label=f"tau_E = {tau_s:.3e} s (fit window)")
    ax[2].legend(fontsize=8)
    ax[2].set(xlabel="t [s]", ylabel="e - e_inf", title="energy decay")
    fig.tight_layout()
    _savefig(fig, d / "energy.png")
    plt.close(fig)
    files.append(str(d / "energy.png"))
    fig, ax = plt.subplots(figsize=(4, 5))
    idx = np.unique(np.linspace(0, len(t) - 1, 6).astype(int))
    for k in idx:
        r, z = arrays["r"][k], arrays["z"][k]
        ax.plot(np.concatenate([-r[::-1], r]), np.concatenate([z[::-1], z]),
                label=f"t = {t[k]:.2e} s")
    ax.set_aspect("equal")
    ax.set(xlabel="x / R0", ylabel="z / R0")
    ax.legend(fontsize=7)
    fig.tight_layout()
    _savefig(fig, d / "shapes.png")
    plt.close(fig)
    files.append(str(d / "shapes.png"))
    return files


def _savefig(fig, path: Path):
    """Save a matplotlib figure atomically (PNG)."""
    checkpoint.atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=100, format="png"))


# ------------------------------------------------------------------------------ integrity
def read_outputs(directory, temporaries: str = "error") -> list[str]:
    """Open every file of a run folder with its reader (npz, json, vtu, png, pvd) and return
    their names; an unreadable or unexpected file raises. ``temporaries``: what to do with the
    ``.tmp-*`` names of an interrupted atomic write: "error" or "skip" (a killed process may
    leave one behind; it never carries an output's name)."""
    import os
    import xml.etree.ElementTree as ET

    import matplotlib.image as mpimg
    import meshio

    names = []
    for root, _, files in os.walk(directory):
        for f in files:
            p = os.path.join(root, f)
            if f.startswith(".tmp-"):
                if temporaries == "skip":
                    continue
                raise AssertionError(f"temporary file left behind: {p}")
            if f.endswith(".npz"):
                with np.load(p, allow_pickle=False) as z:
                    [z[k] for k in z.files]
            elif f.endswith(".json"):
                json.loads(Path(p).read_text())
            elif f.endswith(".vtu"):
                meshio.read(p)
            elif f.endswith(".png"):
                mpimg.imread(p)
            elif f.endswith(".pvd"):
                ET.parse(p)
            else:
                raise AssertionError(f"unexpected file {p}")
            names.append(f)
    return names
