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

Units. Lengths are reduced by R0 (the initial shape has area 4 pi), energies by kappa, time by
the scene's viscous time tau (:meth:`vesicle_common.scenes.Scene.viscous_time`). Energies are
reported as e = E / (8 pi kappa), times in seconds (``*_s``) and reduced (``*_reduced`` = t / tau).

The integrated state is (y, Q) with Q' = 2 W: Q is the dissipated energy, integrated by the same
method at the same tolerance, so the energy identity E(t) + Q(t) = E(0) is measured at the
integrator's accuracy. The projection runs after every accepted step.

Stopping: ``until`` seconds, or "equilibrium": the relative change of e over one output interval
falls below ``energy_tol``; a run so stopped whose shape is not stationary
(:meth:`stationarity_residual` above :data:`STALL_RATIO` of its initial value) is reported as
"stalled". ``max_steps`` and ``max_wall`` end a run as failed. Output times are hit exactly
(the step is shortened to land on them).

Outputs in ``out`` (default ``runs/<name>``):

* ``trajectory.npz``: ``times_s``, ``times_reduced``, ``e``, ``W`` (reduced, kappa / tau),
  ``dissipated`` (Q / 8 pi, reduced like e), ``area_error``, ``volume_error`` (relative, after
  projection), ``state`` (k, N) the model's state at the output times, ``r``, ``z`` (k, m) the
  meridians there (reduced), ``step_times_s``, ``step_sizes_s``, ``drift_area``,
  ``drift_volume`` (relative errors before each projection), plus the model's ``arrays()``;
* ``summary.json`` (also returned): status ("finished", "stalled", or "failed: <reason>"),
  message, final_energy, relaxation_time (s), energy_identity_error, area_error, volume_error,
  steps, rejected, nfev, njev, seconds (wall) and more, see :func:`run`;
* ``energy.png`` (e(t), W(t) log-log, log(e - e_inf) with the fitted line) and ``shapes.png``.

Relaxation time: the ENERGY decay time tau_E from a least-squares line through log(e - e_inf)
against t, e_inf the final energy or its Aitken extrapolation (:func:`asymptotic_energy`), on the
window where (e - e_inf) / (e_0 - e_inf) lies in [1e-6, 1e-2] (rule stated in the summary with
the fit's RMS residual). A shape mode's amplitude decays with tau = 2 tau_E (PHYSICS.md).
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from .integrators import METHODS
from .scenes import Scene

FIT_WINDOW = (1e-6, 1e-2)
#: intervals whose dissipated energy is below this fraction of e_0 are left out of the
#: per-interval identity error (there the energy difference is at round-off)
IDENTITY_FLOOR = 1e-8
#: a run stopped by the energy criterion whose stationarity residual is above this fraction of
#: its initial value has stalled, not relaxed (measured on the shipped scenes: <= 5.5e-4 for the
#: runs that reach a sphere or prolate, 0.56 - 0.70 for a stalled stomatocyte)
STALL_RATIO = 1e-2
#: points of the meridians stored per output time
MERIDIAN_POINTS = 201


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


def identity_errors(e, q):
    """Energy identity between output times: per interval |de + dq| / dq (intervals with
    dq > IDENTITY_FLOOR e_0) and cumulative max |e - e_0 + q| / (e_0 - e_end)."""
    e, q = np.asarray(e), np.asarray(q)
    de, dq = np.diff(e), np.diff(q)
    sel = dq > IDENTITY_FLOOR * abs(e[0])
    per = float(np.max(np.abs(de[sel] + dq[sel]) / dq[sel])) if sel.any() else None
    drop = e[0] - e[-1]
    cum = float(np.max(np.abs(e - e[0] + q)) / drop) if drop > 0 else None
    return per, cum, int(sel.sum())


# ------------------------------------------------------------------------------ run
class _Projection:
    """The integrators' projection hook on the augmented state (y, Q); records the drift."""

    def __init__(self, model):
        self.model, self.drift = model, []

    def __call__(self, t, Y):
        y, drift = self.model.project(Y[:-1])
        self.drift.append(drift)
        return np.concatenate([y, Y[-1:]])


def run(model, sc: Scene, out=None, quiet: bool = False) -> dict:
    """Integrate ``model``'s flow as the scene ``sc`` says; write and return the summary
    (module docstring). ``out=False`` writes nothing."""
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
        summary.update(status="failed: initial shape", message=model.info.get("error", ""),
                       seconds=time.perf_counter() - wall0)
        return _finish(summary, out, sc, None)

    def rhs(t, Y):
        ydot, W = model.velocity(Y[:-1])
        return np.concatenate([ydot, [2.0 * W]])

    proj = _Projection(model)
    Y0 = np.concatenate([model.y0, [0.0]])
    every = sc.output.every / tau
    until = None if itg.until == "equilibrium" else itg.until / tau
    h = None if itg.step is None else itg.step / tau
    first_out = every if until is None else min(every, until)
    solver = METHODS[itg.method](rhs, 0.0, Y0, first_out, h=h, rtol=itg.rtol, atol=itg.atol,
                                 project=proj)

    def record(Y):
        o = model.observe(Y[:-1])
        return o["e"], o["W"], o["area_error"], o["volume_error"]

    e0, W0, ea0, ev0 = record(Y0)
    T, E, Wl, AE, VE, Q, Ys = [0.0], [e0], [W0], [ea0], [ev0], [0.0], [model.y0.copy()]
    step_t, step_h = [], []
    status, message = None, ""
    last_print = 0.0
    while status is None:
        t_before = solver.t
        solver.step()
        if solver.status == "failed":
            status, message = f"failed: {solver.message}", solver.message
            break
        step_t.append(solver.t)
        step_h.append(solver.t - t_before)
        if solver.nsteps >= itg.max_steps and solver.status == "running":
            status, message = "failed: max_steps", f"max_steps = {itg.max_steps} reached"
            break
        if time.perf_counter() - wall0 > itg.max_wall:
            status = "failed: max_wall"
            message = (f"wall-clock limit {itg.max_wall:g} s reached at t = {solver.t * tau:.4e} s"
                       f" (last step {step_h[-1] * tau:.2e} s)")
            break
        if solver.status != "finished":
            continue
        # an output time
        if not np.all(np.isfinite(solver.y)):
            status, message = "failed: non-finite state", f"at t = {solver.t * tau} s"
            break
        e, W, ea, ev = record(solver.y)
        T.append(solver.t), E.append(e), Wl.append(W), AE.append(ea), VE.append(ev)
        Q.append(solver.y[-1] / (8.0 * np.pi)), Ys.append(solver.y[:-1].copy())
        if not np.isfinite(e):
            status, message = "failed: non-finite state", f"at t = {solver.t * tau} s"
            break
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
        now = time.perf_counter()
        if not quiet and now - last_print > 0.5:
            last_print = now
            print(f"\r[{sc.name}] t = {solver.t * tau:.4e} s ({solver.t:.4g} tau)  "
                  f"e = {e:.10f}  steps {solver.nsteps} (rejected {solver.nrejected})",
                  end="", file=sys.stderr, flush=True)
    if not quiet:
        print(f"\r[{sc.name}] {status}: t = {solver.t * tau:.4e} s  e = {E[-1]:.10f}  "
              f"steps {solver.nsteps}", file=sys.stderr, flush=True)

    T, E, Wl, AE, VE, Q = map(np.array, (T, E, Wl, AE, VE, Q))
    fit = relaxation_fit(T, E)
    per, cum, nint = identity_errors(E, Q)
    drift = np.array(proj.drift, dtype=float) if proj.drift else np.zeros((0, 2))
    yf = Ys[-1]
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
        "njev": solver.njev, "outputs": int(T.size),
        "energy_identity_error": per, "energy_identity_intervals": nint,
        "energy_identity_error_cumulative": cum,
        "energy_identity_kind": "per output interval |de + dq| / dq with dq = 2 ∫ W dt / 8 pi "
                                "integrated as a state component; intervals with dq > "
                                f"{IDENTITY_FLOOR:g} e_0",
        "area_error": float(np.abs(AE).max()),
        "volume_error": float(np.abs(VE).max()) if vol else None,
        "volume_change": None if vol else float(VE[-1]),
        "max_drift_area": float(np.abs(drift[:, 0]).max()) if drift.size else 0.0,
        "max_drift_volume": (float(np.nanmax(np.abs(drift[:, 1]))) if drift.size and vol
                             else None),
        "stationarity_residual": res1, "stationarity_residual_ratio": ratio,
        "final_reduced_volume": model.observe(yf).get("reduced_volume"),
        "final_branch": final_branch,
        "seconds": time.perf_counter() - wall0,
    })
    shapes = [model.meridian(y, MERIDIAN_POINTS) for y in Ys]
    arrays = dict(times_s=T * tau, times_reduced=T, e=E, W=Wl, dissipated=Q, area_error=AE,
                  volume_error=VE, state=np.array(Ys),
                  r=np.array([s[0] for s in shapes]), z=np.array([s[1] for s in shapes]),
                  step_times_s=np.array(step_t) * tau, step_sizes_s=np.array(step_h) * tau,
                  drift_area=drift[:, 0], drift_volume=drift[:, 1], **model.arrays())
    return _finish(summary, out, sc, arrays)


def _finish(summary, out, sc, arrays):
    if out is False:
        return summary
    d = Path(out) if out is not None else Path("runs") / sc.name
    d.mkdir(parents=True, exist_ok=True)
    summary["out"] = str(d)
    if arrays is not None:
        np.savez_compressed(d / "trajectory.npz", **arrays)
        summary["plots"] = plot(d, summary, arrays)
    (d / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    return summary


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
    fig.savefig(d / "energy.png", dpi=100)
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
    fig.savefig(d / "shapes.png", dpi=100)
    plt.close(fig)
    files.append(str(d / "shapes.png"))
    return files
