"""Relaxation of a scene: the constrained gradient flow integrated in time, with output.

``run(scene, out=None, quiet=False) -> summary dict`` (the CLI's ``vesicle relax``).

Units. Lengths are reduced by R0 (the initial shape has area 4 pi), energies by kappa, time by
the scene's viscous time tau (:meth:`spline_ref.scenes.Scene.viscous_time`: mu R0^2 / kappa with
membrane viscosity, else mu_hat R0^4 / kappa). The reduced viscosities are then
mu' = mu R0^2 / (kappa tau) and mu_hat' = mu_hat R0^4 / (kappa tau). Energies are reported as
e = E / (8 pi kappa), times in seconds (``*_s``) and reduced (``*_reduced`` = t / tau).

The flow (:func:`spline_ref.dynamics.flow_velocity`): D(P) Pdot + L(P) lambda = -dE/dP,
L(P)^T Pdot = 0 with the scene's dissipations, the volume constraint if declared, and the
quenched spontaneous curvature ``[physics] c0``. The integrated state is y = (P, Q) with
Q' = 2 W: Q is the dissipated energy, integrated by the same method at the same tolerance, so the
energy identity E(t) + Q(t) = E(0) is measured at the integrator's accuracy.

Constraints. After every accepted step the area (and the volume if constrained) is restored by a
projection: Newton on c(P) = (S - 4 pi, V - V0) along the constraint gradients restricted to
pole-regular velocities (P += G alpha, G = T T^+ grad c, T = pole map), to round-off. The drift
before the projection is recorded per step. Under membrane viscosity the local inextensibility is
enforced on the velocity only (its distribution is not projected).

Mesh motion: ``[discretization] mesh = "material"`` (default) integrates the physical control
point velocity; ``"normal"`` is an arbitrary Lagrangian-Eulerian option (:func:`mesh_velocity`):
the control points move with the normal part of the physical velocity only. The membrane fluid
is incompressible and uniform, so the shape alone is the state and the mesh may slide; the
energy identity then holds to the discretisation's reparametrisation error, not to round-off.

Stopping: ``until`` seconds, or "equilibrium": the relative change of e over one output interval
falls below ``energy_tol``; a run so stopped whose shape is not stationary
(:func:`stationarity_residual` above :data:`STALL_RATIO` of its initial value) is reported as
"stalled". ``max_steps`` and ``max_wall`` end a run as failed. Output times are hit exactly
(the step is shortened to land on them).

Outputs in ``out`` (default ``runs/<name>``):

* ``trajectory.npz``: ``times_s``, ``times_reduced``, ``e``, ``W`` (reduced, kappa / tau),
  ``dissipated`` (Q / 8 pi, reduced like e), ``area_error``, ``volume_error`` (relative, after
  projection), ``P`` (k, 2n) control points at the output times ([r_0..r_{n-1}, z_0..z_{n-1}],
  reduced), ``step_times_s``, ``step_sizes_s``, ``drift_area``, ``drift_volume`` (relative
  errors before each projection), ``knots``, ``degree``;
* ``summary.json`` (also returned): status ("finished", "stalled" when the energy criterion
  stopped a run whose shape is not stationary (:data:`STALL_RATIO`), or the failure), message,
  final_energy,
  relaxation_time (s), energy_identity_error, area_error, volume_error, steps, rejected, nfev,
  njev, seconds (wall) and more, see :func:`run`.

Relaxation time: the ENERGY decay time tau_E from a least-squares line through log(e - e_inf)
against t, e_inf the final energy or its Aitken extrapolation
(:func:`asymptotic_energy`), on the window where (e - e_inf) / (e_0 - e_inf) lies in
[1e-6, 1e-2] (rule stated in the summary with the fit's RMS residual). A shape mode's amplitude
decays with tau = 2 tau_E (PHYSICS.md, "Relaxation times").
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from . import dynamics as Dy
from . import functionals as F
from .basis import SplineBasis
from .constraints import pole_map, pole_rows
from .geometry import Geometry
from .integrators import METHODS
from .scenes import Scene, load
from .shapes import classify, spheroid

S0 = 4.0 * np.pi
EIGHT_PI = 8.0 * np.pi
FIT_WINDOW = (1e-6, 1e-2)
#: intervals whose dissipated energy is below this fraction of e_0 are left out of the
#: per-interval identity error (there the energy difference is at round-off)
IDENTITY_FLOOR = 1e-8


# ------------------------------------------------------------------------------ initial shape
def initial_curve(scene: Scene):
    """(basis, P (2n,), info) of the scene's initial shape, area 4 pi, centred between poles."""
    ini, dis = scene.initial, scene.discretization
    if ini.shape == "equilibrium":
        from .statics import equilibrium

        res = equilibrium(ini.reduced_volume, ini.c0, ini.branch, dis.elements, dis.degree)
        info = {"equilibrium": res.to_dict()}
        if not res.converged:
            return res.basis, None, {**info, "error": f"initial equilibrium ({ini.branch}, "
                                     f"v = {ini.reduced_volume}, c0 = {ini.c0}) did not "
                                     f"converge: {res.message}"}
        P = np.array(res.P, dtype=float)
        basis = res.basis
    else:
        basis = SplineBasis(dis.elements, dis.degree)
        if ini.shape == "sphere":
            P = Dy.unit_sphere(basis)
        elif ini.shape == "ellipsoid":
            P = spheroid(basis, pole_map(basis.n), ini.aspect)
        else:
            P = Dy.perturbed_sphere(basis, ini.l, ini.amplitude)
        info = {}
    n = basis.n
    P = P * np.sqrt(S0 / Geometry(basis, P).area)
    P[n:] -= 0.5 * (P[n] + P[-1])
    return basis, P, info


# ------------------------------------------------------------------------------ projection
class Projection:
    """Restore area 4 pi (and volume V0) along pole-regular constraint gradients."""

    def __init__(self, basis: SplineBasis, V0: float | None, tol: float = 2e-16, maxiter: int = 6):
        self.basis, self.V0, self.tol, self.maxiter = basis, V0, tol, maxiter
        T = pole_map(basis.n, fix_translation=False)
        self.Pi = T @ np.linalg.pinv(T)  # orthogonal projector onto pole-regular vectors
        self.drift = []  # (relative area error, relative volume error) before each projection

    def errors(self, P):
        g = Geometry(self.basis, P)
        ea = g.area / S0 - 1.0
        ev = (g.volume / self.V0 - 1.0) if self.V0 is not None else np.nan
        return ea, ev, g

    def __call__(self, t, y):
        P = y[:-1].copy()
        ea, ev, g = self.errors(P)
        self.drift.append((ea, ev))
        for _ in range(self.maxiter):
            c = [g.area - S0]
            grads = [F.area().gradient(g)]
            if self.V0 is not None:
                c.append(g.volume - self.V0)
                grads.append(F.volume().gradient(g))
            c = np.array(c)
            scale = np.array([S0] + ([abs(self.V0)] if self.V0 is not None else []))
            if np.all(np.abs(c) <= self.tol * scale):
                break
            Gr = np.array(grads).T  # (2n, m)
            G = self.Pi @ Gr
            P = P - G @ np.linalg.solve(Gr.T @ G, c)
            g = Geometry(self.basis, P)
        out = y.copy()
        out[:-1] = P
        return out


# ------------------------------------------------------------------------------ mesh motion
#: weight of the tangential mesh velocity against the normal mismatch (mesh = "normal")
MESH_TANGENTIAL_WEIGHT = 1e-2


def mesh_velocity(basis: SplineBasis, P, V, weight: float = MESH_TANGENTIAL_WEIGHT):
    """Arbitrary Lagrangian-Eulerian mesh velocity U (2n,) for the physical velocity V (2n,):
    the pole-regular spline velocity minimising
    (1/2) ∫ ((U - V) . n)^2 dS + (weight / 2) ∫ (U . t)^2 dS,
    i.e. the shape moves with V's normal velocity (to the spline space's accuracy) while the
    control points do not follow the material tangentially. Solves
    [[Dn + weight Dt, C^T], [C, 0]] [U, mu] = [Dn V, 0] with C the pole rows."""
    from .dissipation import l2_normal, l2_tangential

    geom = Geometry(basis, P)
    Dn = l2_normal(geom)
    A = Dn + weight * l2_tangential(geom)
    C = pole_rows(basis.n)
    m = C.shape[0]
    K = np.block([[A, C.T], [C, np.zeros((m, m))]])
    sol = np.linalg.solve(K, np.concatenate([Dn @ V, np.zeros(m)]))
    return sol[: V.size]


# ------------------------------------------------------------------------------ analysis
#: a run stopped by the energy criterion whose stationarity residual (below) is above this
#: fraction of its initial value has stalled, not relaxed (measured on the shipped scenes:
#: <= 5.5e-4 for the runs that reach a sphere or prolate, 0.56 - 0.70 for the stalled
#: stomatocyte under membrane viscosity)
STALL_RATIO = 1e-2


def stationarity_residual(basis: SplineBasis, P, C0: float, volume: bool) -> float:
    """|T^T (dE/dP + sigma dS/dP (- p dV/dP))| minimised over the constant multipliers
    (T: pole-regular directions): zero at a stationary shape of E at fixed area (and volume)."""
    g = Geometry(basis, P)
    T = pole_map(basis.n, fix_translation=False)
    gE = T.T @ F.energy(C0=C0).gradient(g)
    G = [T.T @ F.area().gradient(g)] + ([T.T @ F.volume().gradient(g)] if volume else [])
    G = np.array(G).T
    lam = np.linalg.lstsq(G, -gE, rcond=None)[0]
    return float(np.linalg.norm(gE + G @ lam))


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
def run(scene, out=None, quiet=False) -> dict:
    """Relax ``scene`` (a Scene, a TOML path or a shipped scene name); write the trajectory and
    the summary to ``out`` (default runs/<name>; ``out=False``: write nothing); return the
    summary dict. ValueError for an invalid scene."""
    sc = load(scene)
    with threadpool_limits(limits=1, user_api="blas"):
        return _run(sc, out, quiet)


def _run(sc: Scene, out, quiet) -> dict:
    wall0 = time.perf_counter()
    names = tuple(sc.physics.dissipation)
    mat, itg = sc.material, sc.integrator
    tau = sc.viscous_time()
    mu_red = mat.membrane_viscosity * mat.radius**2 / (mat.kappa * tau)
    mu_hat_red = mat.l2_friction * mat.radius**4 / (mat.kappa * tau)
    c0 = sc.physics.c0
    basis, P0, info = initial_curve(sc)
    summary = {"scene": sc.name, "solver": "spline", "dissipation": list(names),
               "constrain_volume": sc.physics.constrain_volume, "c0": c0,
               "initial": {"shape": sc.initial.shape, **info}, "method": itg.method,
               "rtol": itg.rtol, "atol": itg.atol, "elements": basis.elements,
               "mesh": sc.discretization.mesh,
               "degree": basis.degree, "time_unit_s": tau,
               "time_unit": ("mu R0^2 / kappa" if "membrane" in names else
                             "mu_hat R0^4 / kappa")}
    if P0 is None:
        summary.update(status="failed: initial shape", message=info["error"],
                       seconds=time.perf_counter() - wall0)
        return _finish(summary, out, sc, None, quiet)
    geom0 = Geometry(basis, P0)
    V0 = geom0.volume if sc.physics.constrain_volume else None
    energy = F.energy(C0=c0)
    kw = dict(dissipation=names, C0=c0, volume=sc.physics.constrain_volume, mu_hat=mu_hat_red,
              mu=mu_red)

    ale = sc.discretization.mesh == "normal"

    def rhs(t, y):
        Pdot, _, W = Dy.flow_velocity(basis, y[:-1], **kw)
        if ale:
            Pdot = mesh_velocity(basis, y[:-1], Pdot)
        return np.concatenate([Pdot, [2.0 * W]])

    proj = Projection(basis, V0)
    y0 = np.concatenate([P0, [0.0]])
    every = sc.output.every / tau
    until = None if itg.until == "equilibrium" else itg.until / tau
    h = None if itg.step is None else itg.step / tau
    cls = METHODS[itg.method]
    first_out = every if until is None else min(every, until)
    solver = cls(rhs, 0.0, y0, first_out, h=h, rtol=itg.rtol, atol=itg.atol, project=proj)

    def record(y):
        P = y[:-1]
        g = Geometry(basis, P)
        W = Dy.flow_velocity(basis, P, **kw)[2]
        ea = g.area / S0 - 1.0
        ev = g.volume / V0 - 1.0 if V0 is not None else g.volume / geom0.volume - 1.0
        return energy.value(g) / EIGHT_PI, W, ea, ev

    e0, W0, ea0, ev0 = record(y0)
    T, E, Wl, AE, VE, Q, Ps = [0.0], [e0], [W0], [ea0], [ev0], [0.0], [P0.copy()]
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
        e, W, ea, ev = record(solver.y)
        T.append(solver.t), E.append(e), Wl.append(W), AE.append(ea), VE.append(ev)
        Q.append(solver.y[-1] / EIGHT_PI), Ps.append(solver.y[:-1].copy())
        if not np.isfinite(e) or not np.all(np.isfinite(solver.y)):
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
    drift = np.array(proj.drift) if proj.drift else np.zeros((0, 2))
    Pf = Ps[-1]
    vol = sc.physics.constrain_volume
    res0 = stationarity_residual(basis, P0, c0, vol)
    res1 = stationarity_residual(basis, Pf, c0, vol)
    ratio = res1 / res0 if res0 > 0 else None
    if status == "finished" and message.startswith("equilibrium") and ratio is not None \
            and ratio > STALL_RATIO:
        status = "stalled"
        message = (f"{message}; but the shape is not stationary: residual of E + sigma S"
                   f"{' - p V' if vol else ''} fell only to {ratio:.2e} of its initial value "
                   f"(> {STALL_RATIO:g}): the flow stalled")
    try:
        final_branch = classify(basis, Pf, c0)
    except Exception as exc:  # a degenerate curve: report, do not fail the summary
        final_branch = f"unclassifiable ({exc})"
    summary.update({
        "status": status, "message": message,
        "final_energy": float(E[-1]), "initial_energy": float(E[0]),
        # only a run that relaxed has a relaxation time; the fit of a stalled or failed run is
        # kept in relaxation_fit
        "relaxation_time": (fit["tau"] * tau if fit["tau"] is not None and status == "finished"
                            else None),
        "relaxation_time_reduced": fit["tau"] if status == "finished" else None,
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
        "volume_error": float(np.abs(VE).max()) if V0 is not None else None,
        "volume_change": None if V0 is not None else float(VE[-1]),
        "max_drift_area": float(np.abs(drift[:, 0]).max()) if drift.size else 0.0,
        "max_drift_volume": (float(np.nanmax(np.abs(drift[:, 1]))) if drift.size and V0 is not
                             None else None),
        "stationarity_residual": res1, "stationarity_residual_ratio": ratio,
        "final_reduced_volume": float(Geometry(basis, Pf).volume / (4 * np.pi / 3)),
        "final_branch": final_branch,
        "seconds": time.perf_counter() - wall0,
    })
    arrays = dict(times_s=T * tau, times_reduced=T, e=E, W=Wl, dissipated=Q, area_error=AE,
                  volume_error=VE, P=np.array(Ps), step_times_s=np.array(step_t) * tau,
                  step_sizes_s=np.array(step_h) * tau, drift_area=drift[:, 0],
                  drift_volume=drift[:, 1], knots=basis.knots, degree=basis.degree)
    return _finish(summary, out, sc, arrays, quiet)


def _finish(summary, out, sc, arrays, quiet):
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


def plot(d: Path, summary: dict, arrays: dict) -> list[str]:
    """The seed's three figures (PNG in ``d``): e(t); W(t) log-log; log(e - e_inf) against t
    with the fitted line on its window; plus the meridians at a few output times."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .geometry import sample

    t, e, W = arrays["times_s"], arrays["e"], arrays["W"]
    files = []
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    ax[0].plot(t, e, "k-")
    ax[0].set(xlabel="t [s]", ylabel="e = E / 8 pi kappa", title=summary["scene"])
    pos = (t > 0) & (W > 0)
    ax[1].loglog(t[pos], W[pos], "k-")
    ax[1].set(xlabel="t [s]", ylabel="W [kappa / tau]", title="dissipation")
    fit = summary.get("relaxation_fit", {})
    e_inf = fit.get("e_inf", e[-1])
    ex = e - e_inf
    ok = ex > 0
    ax[2].semilogy(t[ok], ex[ok], "k.", ms=3)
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
    basis = SplineBasis(len(arrays["knots"]) - 2 * int(arrays["degree"]) - 1, int(arrays["degree"]))
    fig, ax = plt.subplots(figsize=(4, 5))
    u = np.linspace(0.0, 1.0, 400)
    idx = np.unique(np.linspace(0, len(t) - 1, 6).astype(int))
    for k in idx:
        r, z = sample(basis, arrays["P"][k], u)
        ax.plot(np.concatenate([-r[::-1], r]), np.concatenate([z[::-1], z]),
                label=f"t = {t[k]:.2e} s")
    ax.set_aspect("equal")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(d / "shapes.png", dpi=100)
    plt.close(fig)
    files.append(str(d / "shapes.png"))
    return files
