"""Statics: e error against elements and against wall time (work-precision), spline and FEM.

Cases: the reference solution (``verification.reference``, ~1e-13 accurate) of each shape, the
spline solver (``spline_ref.statics``) at degrees 3, 4, 5 and the FEM solver
(``membrane_fem.statics``) on ladders of element numbers; prolate v = 0.8, oblate v = 0.7 and
stomatocyte v = 0.55 at c0 = 0 (reduced units, e = E / (8 pi kappa)). The errors |e - e_ref| are
formed in :func:`summarise` from the reference cases of the same run. Wall times are the best of
up to three solves (repeated while the total stays under 1 s; each solve starts from the solver's
own initial guess), measured on a worker of the sweep, i.e. with the other worker busy, and
the CPU time of the same solves (one BLAS thread: the wall time of an idle core, robust to other
load on the machine); both under the key "seconds", which the identity check ignores.

Orders of convergence are least-squares slopes over the finest three converged points whose
error is above ERROR_FLOOR (the reference's accuracy times 100). The spline solver's e is a
Ritz value of the energy: with C^{p-1} splines of degree p the shape error is O(h^(p-1)) in the
H^2 norm and e converges with twice that order, 2(p-1).
"""
from __future__ import annotations

import time

NAME = "statics"
TITLE = "Statics: convergence and work-precision of the spline and FEM solvers"

SHAPES = (("prolate", 0.8, 0.0), ("oblate", 0.7, 0.0), ("stomatocyte", 0.55, 0.0))
DEGREES = (3, 4, 5)
#: errors below this are at the reference's accuracy (1e-13) and are not fitted
ERROR_FLOOR = 1e-11
#: timed solves per case (the best is kept; fewer when they take over 1 s; quick: one)
REPEAT = 3
#: a work-precision slope is fitted only when the times of a series span this factor
TIME_SPAN = 3.0
#: the fitted spline orders must reach the a-priori order 2(p-1) less this slack for the noise of
#: a three-point fit (measured on the default ladders: 4.06, 6.13, 9.38 prolate, 4.08, 6.29, 8.62
#: oblate; before the asymptotic range the observed order is higher, not lower)
ORDER_TOLERANCE = 0.25

_LADDERS = {
    "quick": {"spline": (8, 16, 24, 32, 48), "fem": (8, 16, 32), "stomatocyte": (), "fem_st": ()},
    "default": {"spline": (4, 6, 8, 12, 16, 24, 32, 48, 64), "fem": (8, 12, 16, 24, 32, 48, 64),
                "stomatocyte": (16, 24, 32, 48, 64), "fem_st": (8, 16, 32, 64)},
    "full": {"spline": (4, 6, 8, 12, 16, 24, 32, 48, 64, 96, 128),
             "fem": (8, 12, 16, 24, 32, 48, 64, 96, 128),
             "stomatocyte": (16, 24, 32, 48, 64, 96, 128), "fem_st": (8, 16, 32, 64, 128)},
}


def cases(level: str) -> list[dict]:
    lad = _LADDERS[level]
    shapes = SHAPES[:1] if level == "quick" else SHAPES
    out = []
    for branch, v, c0 in shapes:
        base = {"branch": branch, "v": v, "c0": c0}
        if level == "quick":
            base["repeat"] = 1          # one timed solve per case (default: up to REPEAT)
        out.append({"solver": "reference", **base})
        spl = lad["stomatocyte"] if branch == "stomatocyte" else lad["spline"]
        fem = lad["fem_st"] if branch == "stomatocyte" else lad["fem"]
        for p in DEGREES:
            out += [{"solver": "spline", "degree": p, "elements": n, **base} for n in spl]
        out += [{"solver": "fem", "elements": n, **base} for n in fem]
    return out


def _solver(name):
    if name == "reference":
        from verification.reference import equilibrium
    elif name == "spline":
        from spline_ref.statics import equilibrium
    else:
        from membrane_fem.statics import equilibrium
    return equilibrium


def run_case(case: dict) -> dict:
    """One solve: energy, multipliers, converged, iterations; under "seconds" the best wall
    time and the best CPU time of this process ({"wall": s, "cpu": s})."""
    solve = _solver(case["solver"])
    kwargs = {k: case[k] for k in ("elements", "degree") if k in case}
    best, best_cpu, total, res = float("inf"), float("inf"), 0.0, None
    out = dict(case)
    for _ in range(case.get("repeat", REPEAT)):
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            res = solve(case["v"], case["c0"], case["branch"], **kwargs)
        except ValueError as exc:
            out.update(converged=False, message=str(exc).splitlines()[0],
                       seconds={"wall": time.perf_counter() - t0,
                                "cpu": time.process_time() - c0})
            return out
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        best, best_cpu, total = min(best, dt), min(best_cpu, dc), total + dt
        if total + dt > 1.0 or case["solver"] == "reference":
            break
    d = res.to_dict()
    out.update(energy=float(d["energy"]), tension=float(d["tension"]),
               pressure=float(d["pressure"]), converged=bool(d["converged"]),
               iterations=int(d.get("iterations") or 0),
               solver_elements=d.get("elements"), seconds={"wall": best, "cpu": best_cpu})
    return out


# ------------------------------------------------------------------------------ summary
def _label(r):
    return f"spline p={r['degree']}" if r["solver"] == "spline" else r["solver"]


def _series(results):
    """{(branch, label): rows sorted by elements} of converged non-reference rows with errors."""
    ref = {r["branch"]: r for r in results if r["solver"] == "reference"}
    out = {}
    for r in results:
        if r["solver"] == "reference":
            continue
        e_ref = ref.get(r["branch"], {}).get("energy")
        row = dict(r)
        row["wall"], row["cpu"] = r["seconds"]["wall"], r["seconds"]["cpu"]
        row["error"] = (abs(r["energy"] - e_ref) if r.get("converged") and e_ref is not None
                        else float("nan"))
        out.setdefault((r["branch"], _label(r)), []).append(row)
    for rows in out.values():
        rows.sort(key=lambda x: x["elements"])
    return ref, out


def summarise(results, out) -> dict:
    import math

    import numpy as np

    from verification.studies import fitted_order, split_failed, write_csv

    results, failed_claims = split_failed(results)
    ref, series = _series(results)
    branches = [b for b, _, _ in SHAPES if b in ref]
    labels = [f"spline p={p}" for p in DEGREES] + ["fem"]
    fits = {}
    for key, rows in series.items():
        n = [r["elements"] for r in rows]
        err = [r["error"] for r in rows]
        s_n, k_n = fitted_order(n, err, ERROR_FLOOR)
        fits[key] = {"order": -s_n, "points": k_n}
        for kind in ("wall", "cpu"):
            t = [r[kind] if r.get("converged") else float("nan") for r in rows]
            s_t, _ = fitted_order(t, err, ERROR_FLOOR)
            tt = np.array(t, float)[np.isfinite(np.array(err, float))]
            if len(tt) < 2 or np.nanmax(tt) < TIME_SPAN * np.nanmin(tt):
                s_t = float("nan")    # times too close together for a slope
            fits[key][kind] = s_t

    # data behind both figures
    flat = []
    for (branch, label), rows in series.items():
        for r in rows:
            flat.append({"branch": branch, "solver": label, "elements": r["elements"],
                         "energy": r.get("energy", float("nan")),
                         "e_reference": ref.get(branch, {}).get("energy"),
                         "error": r["error"],
                         "wall_seconds": r["wall"], "cpu_seconds": r["cpu"],
                         "converged": r.get("converged"),
                         "iterations": r.get("iterations", "")})
    write_csv(out / "statics_convergence.csv", flat)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    colours = {"spline p=3": "tab:blue", "spline p=4": "tab:green", "spline p=5": "tab:purple",
               "fem": "tab:orange"}
    repeats = max((r.get("repeat", REPEAT) for r in results), default=REPEAT)
    figs = []
    kinds = (("elements", "elements N (number of mesh intervals)"),
             ("wall", "wall time of one solve (s)"),
             ("cpu", "CPU time of one solve (s), one BLAS thread"))
    for kind, xlabel in (kinds if branches else ()):   # no reference ran: no error to draw
        fig, axes = plt.subplots(1, len(branches), figsize=(5.2 * len(branches), 4.6),
                                 squeeze=False)
        for ax, branch in zip(axes[0], branches):
            case = ref[branch]
            for label in labels:
                rows = series.get((branch, label))
                if not rows:
                    continue
                x = np.array([r[kind] for r in rows], float)
                e = np.array([r["error"] for r in rows], float)
                ok = np.isfinite(e) & (e > 0)
                f = fits[(branch, label)]
                if kind == "elements":
                    tag = f"order {f['order']:.2f}" if math.isfinite(f["order"]) else "no fit"
                else:
                    tag = (f"error ~ t^{f[kind]:.1f}" if math.isfinite(f[kind])
                           else f"times span < {TIME_SPAN:g}x: no fit")
                ax.loglog(x[ok], e[ok], "o-", color=colours[label], ms=4,
                          label=f"{label}: {tag}")
                if (~ok).any() and kind == "elements":
                    ax.plot([], [], " ", label=f"  ({int((~ok).sum())} not converged)")
            ax.axhline(ERROR_FLOOR, color="0.6", ls=":", lw=0.8, label="fit floor")
            if kind == "elements":
                ticks = sorted({r["elements"] for lab in labels
                                for r in series.get((branch, lab), [])})
                ax.set_xticks(ticks)
                ax.set_xticklabels([str(t) for t in ticks], fontsize=8)
                ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            else:
                ax.xaxis.set_major_locator(matplotlib.ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
                ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
                ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
            ax.set_xlabel(xlabel)
            ax.set_ylabel("|e - e_ref| (e = E / 8 pi kappa, dimensionless)")
            ax.set_title(f"{branch} v = {case['v']}, c0 = {case['c0']}", fontsize=10)
            ax.grid(True, which="major", alpha=0.3)
            ax.legend(fontsize=7.5, loc="lower left" if kind == "elements" else "upper right")
        name = {"elements": "statics_error_elements", "wall": "statics_work_precision",
                "cpu": "statics_work_precision_cpu"}[kind]
        fig.suptitle({"elements": "e error", "wall": "work-precision (wall time)",
                      "cpu": "work-precision (CPU time)"}[kind] + ": spline (degree p), FEM",
                     fontsize=11)
        fig.tight_layout()
        fig.savefig(out / f"{name}.png", dpi=100)
        plt.close(fig)
        figs.append({"file": f"{name}.png", "data": "statics_convergence.csv", "caption": (
            "e error against the number of elements; the legend gives the fitted order "
            "(least squares, finest three points above the floor)." if kind == "elements" else
            f"Work-precision: e error against the best wall time of up to {repeats} solve(s) "
            "(on one "
            "sweep worker, the other busy; other load on the machine shows up here, see the "
            "load average in the header); the legend gives the fitted slope of log error "
            "against log time (finest three points; not fitted when the times span less than "
            f"{TIME_SPAN:g}x)." if kind == "wall" else
            "Work-precision against the CPU time of the solving process (best of the same "
            "solves): one BLAS thread, so this is the wall time on an idle core, and it is "
            "much less sensitive to other load than the wall time.")})

    # tables and claims
    rows_t, claims = [], []
    order = [b for b, _, _ in SHAPES]
    for (branch, label), f in sorted(fits.items(), key=lambda kv: (order.index(kv[0][0]),
                                                                   labels.index(kv[0][1]))):
        rows = [r for r in series[(branch, label)] if np.isfinite(r["error"])]
        finest = rows[-1] if rows else None
        cheapest = {}
        for tol in (1e-6, 1e-10):
            hit = [r for r in rows if r["error"] < tol]
            cheapest[tol] = min(hit, key=lambda r: r["wall"]) if hit else None
        expected = "" if label == "fem" else 2 * (int(label[-1]) - 1)
        rows_t.append([branch, label, f"{f['order']:.2f}" if math.isfinite(f["order"]) else "-",
                       expected, f["points"],
                       finest["elements"] if finest else "-",
                       f"{finest['error']:.2e}" if finest else "-",
                       f"{finest['wall']:.3f}" if finest else "-",
                       f"{finest['cpu']:.3f}" if finest else "-",
                       *(f"{c['wall']:.3f} s (N={c['elements']})" if c else "not reached"
                         for c in cheapest.values())])
        if label != "fem" and branch != "stomatocyte" and math.isfinite(f["order"]):
            p = int(label[-1])
            claims.append({
                "claim": f"{branch}: spline degree {p} converges in e at least with the a-priori "
                         f"order 2(p-1) = {2 * (p - 1)} (fitted order >= {2 * (p - 1)} - "
                         f"{ORDER_TOLERANCE})",
                "measured": round(f["order"], 3), "tolerance": ORDER_TOLERANCE,
                "pass": bool(f["order"] >= 2 * (p - 1) - ORDER_TOLERANCE)})
    fem_orders = [fits[k]["order"] for k in fits if k[1] == "fem" and k[0] != "stomatocyte"
                  and math.isfinite(fits[k]["order"])]
    if fem_orders:
        claims.append({"claim": "FEM (cubic Hermite) e converges at least with order 4 on "
                                "prolate and oblate (smallest fitted order)",
                       "measured": round(min(fem_orders), 3), "tolerance": None,
                       "pass": bool(min(fem_orders) >= 4.0)})
    for branch in branches:
        for label in ("spline p=5", "fem"):
            rows = [r for r in series.get((branch, label), []) if r.get("converged")]
            if rows and rows[-1]["elements"] >= 64:
                r = rows[-1]
                claims.append({"claim": f"{branch}: {label} at {r['elements']} elements agrees "
                                        f"with the reference to 1e-8 in e",
                               "measured": float(f"{r['error']:.3e}"), "tolerance": 1e-8,
                               "pass": bool(r["error"] < 1e-8)})
    nconv = sum(1 for rows in series.values() for r in rows if not r.get("converged"))
    unconv = sorted({f"{b} {lab} N={r['elements']}" for (b, lab), rows in series.items()
                     for r in rows if not r.get("converged")})
    md = ("Reference energies: " + ", ".join(f"{b} {ref[b]['energy']:.13f}" for b in branches)
          + f". {nconv} of {sum(len(r) for r in series.values())} solves did not converge "
          + (f"(plotted as gaps: {', '.join(unconv)})." if unconv else "."))
    for b, _, _ in SHAPES:
        if b not in ref and any(k[0] == b for k in series):
            claims.append({"claim": f"{b}: the reference solve ran (without it no error of "
                                    f"that shape is formed)", "measured": "missing",
                           "tolerance": None, "pass": False})
    claims += failed_claims
    return {"figures": figs,
            "tables": [{"caption": "Fitted orders (elements), finest converged resolution, and "
                                   "the cheapest solve (wall time) reaching |de| < 1e-6 and "
                                   "< 1e-10",
                        "columns": ["shape", "solver", "fitted order", "2(p-1)", "points",
                                    "finest N", "|de| finest", "wall s finest",
                                    "CPU s finest",
                                    "cheapest |de|<1e-6", "cheapest |de|<1e-10"],
                        "rows": rows_t}],
            "claims": claims, "markdown": md}
