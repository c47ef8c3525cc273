"""Stability of the time integrators: the explicit-Euler step limit against elements, and the
cost of every integrator to relax the pearled shape.

Two kinds of case:

* ``euler``: for L2 and membrane flow on degree-4 splines, the largest stable explicit-Euler step
  at the unit sphere. Predicted from the linearisation: the flow near the sphere is
  Pdot = -Z (Z^T D Z)^-1 Z^T K (P - P_s), whose rates are the generalised eigenvalues gamma of
  (Z^T K Z, Z^T D Z) (as in :func:`spline_ref.dynamics.modes`), so Euler is stable for
  h < 2 / gamma_max. Measured: two trajectories of the nonlinear flow (the same KKT solve as
  every relaxation, area projected after each step), from the discrete sphere and from the
  sphere plus a random admissible separation (1e-10), 300 steps at h = f * 2 / gamma_max; stable when their separation has shrunk
  (:func:`_euler_stable` says why not the energy). The run checks f = 0.98 (must be stable) and
  f = 1.02 (must be unstable) and bisects only where that fails. The fitted power s of
  h_max ~ N^-s (N elements) over the finest three resolutions is printed; a fourth-order
  operator gives s = 4.
* ``cost``: the shipped scene ``pear-l2`` (pear v = 0.8, c0 = 3 quenched to c0 = 0 at fixed
  volume, L2 flow) at 24 elements of degree 5, integrated by each method until the relative
  energy error (e - e_ref) / e_ref falls below 1e-6, e_ref the reference solver's prolate
  v = 0.8 (discretisation error of e at this resolution: ~1e-10). Adaptive methods run at
  rtol = 1e-6; Euler and RK4 at 0.9 of their linear stability limit at the sphere of the same
  discretisation. A run that does not reach the target within its wall-clock budget reports how
  far it got and the projected cost (simulated time still needed over the mean step).
"""
from __future__ import annotations

import time
from functools import partial

import numpy as np

NAME = "stability"
TITLE = "Integrator stability and cost"

EULER_DISSIPATIONS = ("l2", "membrane")
EULER_DEGREE = 4
EULER_STEPS = 300
#: initial separation of the two trajectories of :func:`_euler_stable` (max norm, R0 units):
#: small enough that 300 steps at 1.02 of the limit (growth 1.04^300 ~ 1e5) stay linear
SEPARATION = 1e-10
#: the measured limit is bracketed to this relative width around the linear prediction
BRACKET = 0.02
#: the linear stability interval on the negative real axis: Euler 2, classical RK4 2.785
STABILITY_INTERVAL = {"euler": 2.0, "rk4": 2.785293563405282}
_EULER_ELEMENTS = {"quick": (6, 8, 12), "default": (6, 8, 12, 16, 24),
                   "full": (6, 8, 12, 16, 24, 32, 48)}
COST_METHODS = ("euler", "rk4", "rk23", "rk45", "cash-karp", "dop853", "bdf2", "radau")
COST_TARGET = 1e-6
_COST_BUDGET = {"quick": 10.0, "default": 30.0, "full": 150.0}
#: the methods of the cost table per level (every method at full: the explicit ones take their
#: whole budget, benchmarks/bench_integrators.py prints the full table). None at quick: the
#: pear's initial statics alone takes 34 s at load 14 (11 s CPU)
_COST_METHODS = {"quick": (), "default": ("rk45", "bdf2", "radau"), "full": None}
#: the fitted power must lie within this of 4 (fourth-order operator)
POWER_TOLERANCE = 0.3


def cases(level: str) -> list[dict]:
    out = [{"kind": "euler", "dissipation": d, "elements": n, "degree": EULER_DEGREE}
           for d in EULER_DISSIPATIONS for n in _EULER_ELEMENTS[level]]
    methods = COST_METHODS if _COST_METHODS[level] is None else _COST_METHODS[level]
    out += [{"kind": "cost", "method": m, "budget": _COST_BUDGET[level]} for m in methods]
    return out


def run_case(case: dict) -> dict:
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        if case["kind"] == "euler":
            return euler_limit(case["dissipation"], case["elements"], case["degree"])
        return integrator_cost(case["method"], case["budget"])


# ------------------------------------------------------------------------------ Euler limit
def linear_rates(dissipation: str, elements: int, degree: int):
    """Generalised eigenvalues of the linearised flow at the unit sphere (ascending)."""
    from scipy.linalg import eigh

    from spline_ref import dynamics as Dy
    from spline_ref import functionals as F
    from spline_ref.basis import SplineBasis
    from spline_ref.dissipation import damping
    from spline_ref.geometry import Geometry

    basis = SplineBasis(elements, degree)
    P = Dy.unit_sphere(basis)
    geom = Geometry(basis, P)
    K = F.energy().hessian(geom)
    D = damping(geom, [dissipation])
    Z = Dy.admissible_velocities(Dy.constraint_matrix(geom, [dissipation]))
    Kz, Dz = Z.T @ K @ Z, Z.T @ D @ Z
    return eigh(0.5 * (Kz + Kz.T), 0.5 * (Dz + Dz.T), eigvals_only=True), basis, P, Z


def _euler_stable(basis, P0, dissipation, h, dP, steps=EULER_STEPS) -> bool:
    """Explicit Euler (area projected) at step h is stable: the separation of two trajectories,
    from P0 (the discrete sphere) and from P0 + dP (dP tiny, admissible), has shrunk after
    ``steps`` steps.

    Both trajectories stay within about 1e-6 of the sphere, where the separation obeys the
    linearisation, so this tests the linear step limit. A finite perturbation does not: above
    the limit Euler's flip instability of the top mode saturates in a period-2 oscillation
    (supercritical) of amplitude about 5e-5 (membrane, 32 quartic elements, h = 1.02 x 2/gamma_max)
    and about 1e-3 (48 elements, 1.2 x), about which the flow is stable. From a 1e-4
    perturbation of the sphere the energy therefore still fell, and trajectories about the
    oscillation still converged: the earlier energy test reported 'stable' up to 1.03 and 1.17
    of the limit at 32 and 48 elements, the separation from a perturbed sphere up to 1.55 at 48
    (measured)."""
    from spline_ref import dynamics as Dy
    from spline_ref.relaxation import Projection

    proj = Projection(basis, None)
    A, B = P0.copy(), P0 + dP
    d0 = np.abs(B - A).max()
    for _ in range(steps):
        A = proj(A + h * Dy.flow_velocity(basis, A, [dissipation])[0])[0]
        B = proj(B + h * Dy.flow_velocity(basis, B, [dissipation])[0])[0]
        d = np.abs(B - A).max()
        if not np.isfinite(d) or d > 1e6 * d0:
            return False
    return bool(d < d0)


def euler_limit(dissipation: str, elements: int, degree: int) -> dict:
    t0 = time.perf_counter()
    gam, basis, Ps, Z = linear_rates(dissipation, elements, degree)
    g_max = float(gam[-1])
    h_lin = 2.0 / g_max
    rng = np.random.default_rng(elements)
    dP = Z @ rng.standard_normal(Z.shape[1])
    dP *= SEPARATION / np.abs(dP).max()
    stable = partial(_euler_stable, basis, Ps, dissipation, dP=dP)
    # the linear prediction is checked from both sides; bisection only where it fails
    lo, hi = 1.0 - BRACKET, 1.0 + BRACKET
    stable_lo = stable(lo * h_lin)
    unstable_hi = not stable(hi * h_lin)
    if not stable_lo:
        lo, hi = 0.05, lo
    elif not unstable_hi:
        lo, hi = hi, 4.0
    while not (stable_lo and unstable_hi) and hi - lo > BRACKET:
        mid = 0.5 * (lo + hi)
        if stable(mid * h_lin):
            lo = mid
        else:
            hi = mid
    return {"kind": "euler", "dissipation": dissipation, "elements": elements,
            "degree": degree, "gamma_max": g_max, "gamma_2": float(gam[gam > 1e-8][0]),
            "h_linear": h_lin, "h_rk4_linear": STABILITY_INTERVAL["rk4"] / g_max,
            "h_stable": lo * h_lin, "h_unstable": hi * h_lin, "ratio": lo,
            "time_unit": "mu_hat R0^4 / kappa" if dissipation == "l2" else "mu R0^2 / kappa",
            "seconds": time.perf_counter() - t0}


# ------------------------------------------------------------------------------ costs
COST_SCENE = "pear-l2"
COST_ELEMENTS, COST_DEGREE = 24, 5


def integrator_cost(method: str, budget: float) -> dict:
    """Wall time, steps and evaluations of ``method`` to bring the pear of ``pear-l2`` to a
    relative energy error of COST_TARGET (module docstring)."""
    from dataclasses import replace

    from spline_ref import functionals as F
    from spline_ref.geometry import Geometry
    from spline_ref.relaxation import SplineModel
    from verification.reference import equilibrium as reference
    from vesicle_common.integrators import METHODS
    from vesicle_common.scenes import load

    sc = load(COST_SCENE)
    sc = replace(sc, discretization=replace(sc.discretization, elements=COST_ELEMENTS,
                                            degree=COST_DEGREE))
    e_ref = float(reference(0.8, 0.0, "prolate").energy)
    model = SplineModel(sc)
    basis = model.basis
    energy = F.energy(C0=model.c0)

    def rel_error(P):
        return (energy.value(Geometry(basis, P)) / (8 * np.pi) - e_ref) / e_ref

    def rhs(t, y):
        return model.velocity(y)[0]

    def project(t, y):
        return model.project(y)[0]

    kw = dict(rtol=1e-6, atol=1e-9)
    h = None
    if method in STABILITY_INTERVAL:
        # the linear limit of the same discretisation at the sphere, in the scene's time unit
        gam = linear_rates("l2", COST_ELEMENTS, COST_DEGREE)[0]
        h = 0.9 * STABILITY_INTERVAL[method] / (float(gam[-1]) / model.kw["mu_hat"])
    t0 = time.perf_counter()
    solver = METHODS[method](rhs, 0.0, model.y0.copy(), 1e30, h=h, project=project, **kw)
    err0 = rel_error(model.y0)
    err, status = err0, "running"
    while True:
        solver.step()
        if solver.status == "failed":
            status = f"failed: {solver.message}"
            break
        err = rel_error(solver.y)
        if not np.isfinite(err):
            status = "failed: non-finite energy"
            break
        if err <= COST_TARGET:
            status = "reached"
            break
        if time.perf_counter() - t0 > budget:
            status = "budget"
            break
    wall = time.perf_counter() - t0
    out = {"kind": "cost", "method": method, "status": status, "relative_error": float(err),
           "initial_error": float(err0), "t_reduced": float(solver.t), "steps": solver.nsteps,
           "rejected": solver.nrejected, "nfev": solver.nfev, "njev": solver.njev,
           "step": h, "elements": COST_ELEMENTS, "degree": COST_DEGREE,
           "budget": budget, "seconds": wall}
    if status == "budget" and solver.nsteps and 0 < err < err0:
        # assume the error decays exponentially from the start: the simulated time and steps
        # still needed at the mean step so far, and the wall time at the same cost per step
        t_need = solver.t * np.log(err0 / COST_TARGET) / np.log(err0 / err)
        steps_need = t_need / (solver.t / solver.nsteps)
        out.update(projected_t_reduced=float(t_need), projected_steps=float(steps_need),
                   projected_seconds=float(wall * steps_need / solver.nsteps))
    return out


# ------------------------------------------------------------------------------ summary
def summarise(results, out) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    from verification.studies import fitted_order, split_failed, write_csv

    results, failed_claims = split_failed(results)
    eul = [r for r in results if r["kind"] == "euler"]
    cost = [r for r in results if r["kind"] == "cost"]
    figures, tables, claims = [], [], []
    if eul:
        fig, ax = plt.subplots(figsize=(6, 4.5))
        rows = []
        for d in EULER_DISSIPATIONS:
            rs = sorted((r for r in eul if r["dissipation"] == d), key=lambda r: r["elements"])
            if not rs:
                continue
            n = np.array([r["elements"] for r in rs], float)
            hs = np.array([r["h_stable"] for r in rs])
            hl = np.array([r["h_linear"] for r in rs])
            s, used = fitted_order(n, hs)
            ax.loglog(n, hs, "o-", label=f"{d}: measured, h_max ~ N^{s:.2f}")
            ax.loglog(n, hl, "k:", lw=0.8)
            claims.append({"claim": f"explicit Euler step limit under {d} flow falls like "
                                    f"N^-4 (fitted power over the finest {used} resolutions)",
                           "measured": -s, "tolerance": POWER_TOLERANCE,
                           "pass": bool(abs(-s - 4) <= POWER_TOLERANCE)})
            ratio = max(abs(r["ratio"] - 1.0) for r in rs)
            claims.append({"claim": f"{d}: the nonlinear flow is stable at 0.98 and unstable "
                                    f"at 1.02 times the linear prediction 2 / gamma_max",
                           "measured": ratio, "tolerance": BRACKET,
                           "pass": bool(ratio <= BRACKET + 1e-12)})
            rows += [[d, r["elements"], r["degree"], f"{r['gamma_max']:.4e}",
                      f"{r['h_linear']:.4e}", f"{r['h_stable']:.4e}", f"{r['h_unstable']:.4e}",
                      r["time_unit"]] for r in rs]
        ax.plot([], [], "k:", label="2 / gamma_max (linear)")
        ns = sorted({r["elements"] for r in eul})
        ax.set_xticks(ns)
        ax.set_xticklabels([str(n) for n in ns])
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set(xlabel="elements N",
               ylabel="largest stable Euler step h\n(l2: mu_hat R0^4/kappa, membrane: "
                      "mu R0^2/kappa)",
               title="explicit Euler at the sphere (degree 4)")
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "euler_limit.png", dpi=110)
        plt.close(fig)
        write_csv(out / "euler_limit.csv", eul)
        figures.append({"file": "euler_limit.png", "data": "euler_limit.csv",
                        "caption": "Largest stable explicit-Euler step against elements "
                                   "(measured by bisection on the nonlinear flow; dotted: the "
                                   "linear limit 2/gamma_max). Time units: mu_hat R0^4/kappa "
                                   "(L2), mu R0^2/kappa (membrane)."})
        tables.append({"caption": "Explicit-Euler stability limit at the sphere",
                       "columns": ["dissipation", "elements", "degree", "gamma_max",
                                   "2/gamma_max", "stable h", "unstable h", "time unit"],
                       "rows": rows})
    if cost:
        tables.append({"caption": f"Cost to relax {COST_SCENE} ({COST_ELEMENTS} elements, "
                                  f"degree {COST_DEGREE}) to a relative energy error of "
                                  f"{COST_TARGET:g}",
                       "columns": ["method", "status", "rel. error reached", "wall [s]",
                                   "steps", "rejected", "f evals", "Jacobians",
                                   "projected wall [s]", "projected steps"],
                       "rows": [[r["method"], r["status"], f"{r['relative_error']:.2e}",
                                 f"{r['seconds']:.2f}", r["steps"], r["rejected"], r["nfev"],
                                 r["njev"], f"{r['projected_seconds']:.3g}"
                                 if "projected_seconds" in r else "",
                                 f"{r['projected_steps']:.3g}" if "projected_steps" in r else ""]
                                for r in cost]})
        write_csv(out / "integrator_cost.csv", cost)
        ok = [r for r in cost if r["method"] in ("bdf2", "radau")]
        claims.append({"claim": "the implicit methods (bdf2, radau) relax the pear to 1e-6",
                       "measured": ", ".join(f"{r['method']}: {r['status']}" for r in ok),
                       "tolerance": None, "pass": all(r["status"] == "reached" for r in ok)})
    return {"figures": figures, "tables": tables, "claims": claims + failed_claims}
