"""Linearised relaxation rates of the sphere's shape modes: relative error against elements.

For each dissipation (L2 normal friction, membrane viscosity, bulk Stokes fluid, membrane
viscosity in the fluid) the rates gamma_l, l = 2..LMAX, of the unit sphere at zero tension from
``spline_ref.dynamics.modes`` (degrees 3, 4, 5) and, where ``membrane_fem.dynamics.modes`` exists,
from the FEM solver, against the analytic rates that ``modes`` returns with them (Helfrich /
Milner & Safran; see the docstring of ``spline_ref.dynamics``). The error measure is the largest
relative error over l = 2..LMAX. The rates are generalised eigenvalues of the stiffness against
the damping restricted to admissible velocities (a Rayleigh-Ritz problem), so with degree p
splines their error is expected to converge with twice the shape order, 2(p-1), like e.
"""
from __future__ import annotations

import time

NAME = "rates"
TITLE = "Linearised relaxation rates of the sphere against resolution"

DISSIPATIONS = ("l2", "membrane", "stokes", "membrane,stokes")
DEGREES = (3, 4, 5)
LMAX = 8
TENSION = 0.0
#: relative errors below this are at round-off of the eigenvalue problem and are not fitted
ERROR_FLOOR = 1e-10
#: slack of the order claim: the fitted order (finest three points) must reach 2(p-1) - this
ORDER_TOLERANCE = 0.25

_ELEMENTS = {"quick": (8, 12, 16, 24, 32), "default": (8, 12, 16, 24, 32, 48, 64),
             "full": (8, 12, 16, 24, 32, 48, 64, 96, 128)}
_FEM_ELEMENTS = {"quick": (8, 16, 32), "default": (8, 16, 32, 64), "full": (8, 16, 32, 64, 128)}


def fem_available() -> bool:
    """True if ``membrane_fem.dynamics`` provides ``modes``."""
    try:
        from membrane_fem import dynamics
    except ImportError:
        return False
    return hasattr(dynamics, "modes")


def cases(level: str) -> list[dict]:
    out = []
    for d in DISSIPATIONS:
        for p in DEGREES:
            out += [{"solver": "spline", "dissipation": d, "degree": p, "elements": n}
                    for n in _ELEMENTS[level]]
        if fem_available():
            out += [{"solver": "fem", "dissipation": d, "elements": n}
                    for n in _FEM_ELEMENTS[level]]
    return out


def run_case(case: dict) -> dict:
    """Rates, reference rates and relative errors per l (str keys); "error" = their maximum."""
    t0 = time.perf_counter()
    out = dict(case)
    kwargs = dict(dissipation=case["dissipation"].split(","), tension=TENSION, lmax=LMAX,
                  elements=case["elements"])
    if case["solver"] == "spline":
        from spline_ref.dynamics import modes

        kwargs["degree"] = case["degree"]
    else:
        from membrane_fem.dynamics import modes
    try:
        d = modes(**kwargs)
    except Exception as exc:  # e.g. a dissipation this solver does not have yet: data, not a crash
        if case["solver"] == "spline" and not isinstance(exc, ValueError):
            raise
        msg = str(exc).splitlines()[0] if str(exc) else ""
        out.update(ok=False, message=f"{type(exc).__name__}: {msg}",
                   error=float("nan"), seconds=time.perf_counter() - t0)
        return out
    rel = {str(l): float(v) for l, v in d["relative_error"].items()}
    out.update(ok=True, rates={k: float(v) for k, v in d["rates"].items()},
               reference={k: float(v) for k, v in d["reference"].items()},
               relative_error=rel, error=max(rel.values()),
               error_l2=rel.get("2", float("nan")),
               purity=min(float(v) for v in d.get("purity", {"": 1.0}).values()),
               seconds=time.perf_counter() - t0)
    return out


def _label(r):
    return f"spline p={r['degree']}" if r["solver"] == "spline" else "fem"


def summarise(results, out) -> dict:
    import math

    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    from verification.studies import fitted_order, write_csv

    series = {}
    for r in results:
        series.setdefault((r["dissipation"], _label(r)), []).append(r)
    for rows in series.values():
        rows.sort(key=lambda x: x["elements"])
    labels = [f"spline p={p}" for p in DEGREES] + ["fem"]
    fits = {}
    for key, rows in series.items():
        n = [r["elements"] for r in rows]
        s, k = fitted_order(n, [r["error"] for r in rows], ERROR_FLOOR)
        s2, _ = fitted_order(n, [r.get("error_l2", float("nan")) for r in rows], ERROR_FLOOR)
        fits[key] = {"order": -s, "points": k, "order_l2": -s2}

    flat = []
    for (d, label), rows in series.items():
        for r in rows:
            row = {"dissipation": d, "solver": label, "elements": r["elements"],
                   "max_relative_error": r["error"], "seconds": r["seconds"],
                   "message": r.get("message", "")}
            for l in range(2, LMAX + 1):
                row[f"rel_err_l{l}"] = r.get("relative_error", {}).get(str(l), float("nan"))
            flat.append(row)
    write_csv(out / "rates_convergence.csv", flat)

    colours = {"spline p=3": "tab:blue", "spline p=4": "tab:green", "spline p=5": "tab:purple",
               "fem": "tab:orange"}
    titles = {"l2": "L2 normal friction", "membrane": "membrane viscosity",
              "stokes": "bulk fluid (Stokes)", "membrane,stokes": "membrane viscosity + fluid"}
    fig, axes = plt.subplots(2, 2, figsize=(11, 8.5))
    for ax, d in zip(axes.ravel(), DISSIPATIONS):
        ticks = set()
        for label in labels:
            rows = series.get((d, label))
            if not rows:
                continue
            x = np.array([r["elements"] for r in rows], float)
            e = np.array([r["error"] for r in rows], float)
            ok = np.isfinite(e) & (e > 0)
            ticks |= set(x[ok].astype(int))
            o = fits[(d, label)]["order"]
            if not ok.any():
                ax.plot([], [], "o-", ms=4, color=colours[label],
                        label=f"{label}: no result (see table)")
                continue
            ax.loglog(x[ok], e[ok], "o-", ms=4, color=colours[label],
                      label=f"{label}: order {o:.2f}" if math.isfinite(o) else f"{label}: no fit")
        ax.axhline(ERROR_FLOOR, color="0.6", ls=":", lw=0.8, label="fit floor")
        ax.set_xticks(sorted(ticks))
        ax.set_xticklabels([str(t) for t in sorted(ticks)], fontsize=8)
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("elements N")
        ax.set_ylabel(f"max relative rate error, l = 2..{LMAX} (-)")
        ax.set_title(f"{titles[d]} (dissipation {d})", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    fig.suptitle(f"Relaxation rates of the unit sphere's modes, tension {TENSION:g} kappa/R0^2",
                 fontsize=11)
    fig.tight_layout()
    fig.savefig(out / "rates_convergence.png", dpi=100)
    plt.close(fig)

    claims, rows_t = [], []
    for (d, label), f in sorted(fits.items(), key=lambda kv: (DISSIPATIONS.index(kv[0][0]),
                                                              labels.index(kv[0][1]))):
        rows = [r for r in series[(d, label)] if r.get("ok")]
        fin = rows[-1] if rows else None
        expected = 2 * (int(label[-1]) - 1) if label != "fem" else ""
        rows_t.append([d, label, f"{f['order']:.2f}" if math.isfinite(f["order"]) else "-",
                       f"{f['order_l2']:.2f}" if math.isfinite(f["order_l2"]) else "-",
                       expected, fin["elements"] if fin else "-",
                       f"{fin['error']:.2e}" if fin else "-",
                       f"{fin['seconds']:.3f}" if fin else "-"])
        if label != "fem" and math.isfinite(f["order"]):
            p = int(label[-1])
            claims.append({"claim": f"{d}: spline degree {p} rates converge at least with order "
                                    f"2(p-1) = {2 * (p - 1)} (fitted order of the max error >= "
                                    f"{2 * (p - 1)} - {ORDER_TOLERANCE})",
                           "measured": round(f["order"], 3), "tolerance": ORDER_TOLERANCE,
                           "pass": bool(f["order"] >= 2 * (p - 1) - ORDER_TOLERANCE)})
    failed = [r for r in results if not r.get("ok")]
    md = (f"{len(results)} solves; {len(failed)} raised an error"
          + (": " + "; ".join(sorted({r['message'] for r in failed})) if failed else "")
          + (". The FEM solver has no linearised modes in this installation."
             if not fem_available() else "."))
    return {"figures": [{"file": "rates_convergence.png", "data": "rates_convergence.csv",
                         "caption": f"Largest relative error max_l |gamma_l - gamma_l,exact| / "
                                    f"gamma_l,exact over l = 2..{LMAX} (rates in kappa/(mu R0^2) "
                                    "or kappa/(mu_hat R0^4)) against the number of elements, "
                                    "per dissipation; fitted "
                                    "orders (finest three points above the floor) in the legends."}],
            "tables": [{"caption": "Fitted orders (max over l and l = 2 alone) and the finest "
                                   "resolution",
                        "columns": ["dissipation", "solver", "order (max l)", "order (l = 2)",
                                    "2(p-1)", "finest N", "max rel. error", "seconds"],
                        "rows": rows_t}],
            "claims": claims, "markdown": md}
