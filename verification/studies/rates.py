"""Linearised relaxation rates of the sphere's shape modes: relative error against elements.

For each dissipation (L2 normal friction, membrane viscosity, bulk Stokes fluid, membrane
viscosity in the fluid) the rates gamma_l, l = 2..LMAX, of the unit sphere at zero tension from
``spline_ref.dynamics.modes`` (degrees 3, 4, 5) and, where ``membrane_fem.dynamics.modes`` exists,
from the FEM solver, against the analytic rates that ``modes`` returns with them (Helfrich /
Milner & Safran; see the docstring of ``spline_ref.dynamics``). The error measure is the largest
relative error over l = 2..LMAX. The rates are generalised eigenvalues of the stiffness against
the damping restricted to admissible velocities (a Rayleigh-Ritz problem), so with degree p
splines their error is expected to converge with twice the shape order, 2(p-1), like e.

The order claim is fitted where the error decreases regularly (:func:`regular_fit`): on the
finest three points of the finest run of steps whose local order reaches 2(p-1) - STEP_SLACK,
above ERROR_FLOOR. A fit over the finest points alone is not sound for the bulk fluid: its rate
errors change sign within the asymptotic range (degree 5, l = 8: +1.08e-8 at 48 elements,
-4.84e-9 at 64, +2.10e-11 at 96; -3.90e-9 at 64 with the pole radial tractions dropped from the
single layer), so |error| stalls on one step (local order 2.8 to 3.5 from 48 to 64) and drops on
the next (13 to 14 from 64 to 96). Measured with a finer single-layer quadrature
(nouter = degree + 6, half the tanh-sinh step) the errors are the same to three digits, so this
is the discretisation's, not the quadrature's. The irregular steps beyond the fitted range and
the sign changes are printed in the table and the section's text.
"""
from __future__ import annotations

import time

NAME = "rates"
TITLE = "Linearised relaxation rates of the sphere against resolution"

DISSIPATIONS = ("l2", "membrane", "stokes", "membrane,stokes")
DEGREES = (3, 4, 5)
LMAX = 8
TENSION = 0.0
#: relative errors below this are not fitted: the round-off of the eigenvalue problem shows at
#: 1e-10 to 2e-10 (the l2 and membrane errors of degree 5 rise again from 96 to 128 elements)
ERROR_FLOOR = 1e-9
#: slack of the order claim: the fitted order must reach 2(p-1) - this
ORDER_TOLERANCE = 0.25
#: a step between consecutive ladder points is regular when its local order
#: log(err_a / err_b) / log(N_b / N_a) is at least 2(p-1) - this; the order is fitted on the
#: finest run of regular steps (see :func:`regular_fit`)
STEP_SLACK = 1.0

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


def regular_fit(elements, errors, floor=ERROR_FLOOR, min_local=None, last=3):
    """Order of convergence fitted where the error decreases regularly.

    The points with a finite error above ``floor`` are taken in order of N; the local order of
    each step between consecutive points is q = log(e_a / e_b) / log(N_b / N_a). With
    ``min_local`` (spline series: 2(p-1) - STEP_SLACK) a step with q < min_local is irregular,
    and the order is the least-squares slope over the finest ``last`` points of the finest run of
    regular steps with at least three points (else two); without it, over the finest ``last``
    points (:func:`verification.studies.fitted_order`). Returns a dict: ``order`` (NaN if no
    fit), ``range`` (N of the first and last fitted point), ``points``, ``steps`` (every step:
    N_a, N_b, e_b, q) and ``irregular_beyond`` (the irregular steps finer than the fitted run).
    """
    import numpy as np

    x = np.asarray(elements, float)
    e = np.abs(np.asarray(errors, float))
    keep = np.isfinite(e) & (e > floor)
    order = np.argsort(x[keep])
    xs, es = x[keep][order], e[keep][order]
    steps = [(int(xs[i]), int(xs[i + 1]), float(es[i + 1]),
              float(np.log(es[i] / es[i + 1]) / np.log(xs[i + 1] / xs[i])))
             for i in range(len(xs) - 1)]
    nan = {"order": float("nan"), "range": None, "points": 0, "steps": steps,
           "irregular_beyond": []}
    if len(xs) < 2:
        return nan
    if min_local is None:
        lo, hi = max(0, len(xs) - last), len(xs) - 1
    else:
        runs, start = [], 0            # runs of regular steps: (first index, last index)
        for i, (_, _, _, q) in enumerate(steps):
            if q < min_local:
                runs.append((start, i))
                start = i + 1
        runs.append((start, len(xs) - 1))
        good = [r for r in runs if r[1] - r[0] >= 2] or [r for r in runs if r[1] - r[0] >= 1]
        if not good:
            return nan
        lo, hi = good[-1]
        lo = max(lo, hi - last + 1)
    xf, ef = xs[lo:hi + 1], es[lo:hi + 1]
    slope = np.polyfit(np.log(xf), np.log(ef), 1)[0]
    beyond = [s for s in steps[hi:] if min_local is not None and s[3] < min_local]
    return {"order": float(-slope), "range": (int(xf[0]), int(xf[-1])), "points": int(len(xf)),
            "steps": steps, "irregular_beyond": beyond}


def signed_errors(r) -> dict:
    """{l: (gamma_l - gamma_l,exact) / gamma_l,exact} of a result that ran (str keys)."""
    return {k: (r["rates"][k] - r["reference"][k]) / r["reference"][k] for k in r["rates"]}


def _expected(label):
    return 2 * (int(label[-1]) - 1) if label != "fem" else None


def _steps_text(steps):
    return "; ".join(f"{a}->{b}: {q:.2f} (error {e:.1e})" for a, b, e, q in steps)


def summarise(results, out) -> dict:
    import math

    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    from verification.studies import split_failed, write_csv

    results, failed_claims = split_failed(results)
    series = {}
    for r in results:
        series.setdefault((r["dissipation"], _label(r)), []).append(r)
    for rows in series.values():
        rows.sort(key=lambda x: x["elements"])
    labels = [f"spline p={p}" for p in DEGREES] + ["fem"]
    fits = {}
    for key, rows in series.items():
        n = [r["elements"] for r in rows]
        p_exp = _expected(key[1])
        floor_local = None if p_exp is None else p_exp - STEP_SLACK
        fits[key] = regular_fit(n, [r["error"] for r in rows], ERROR_FLOOR, floor_local)
        fits[key]["order_l2"] = regular_fit(n, [r.get("error_l2", float("nan")) for r in rows],
                                            ERROR_FLOOR, floor_local)["order"]
    # sign changes of the signed errors along each ladder (l with |error| > floor), from the
    # first fitted resolution on (coarser, before the asymptotic range, every series has some)
    sign_changes = {}
    for key, rows in series.items():
        start = fits[key]["range"][0] if fits[key]["range"] else float("inf")
        ran = [r for r in rows if r.get("ok") and r["elements"] >= start]
        changes = []
        for a, b in zip(ran[:-1], ran[1:]):
            sa, sb = signed_errors(a), signed_errors(b)
            changes += [(b["elements"], l) for l in sb
                        if min(abs(sa[l]), abs(sb[l])) > ERROR_FLOOR and sa[l] * sb[l] < 0]
        sign_changes[key] = changes

    flat = []
    for (d, label), rows in series.items():
        for r in rows:
            row = {"dissipation": d, "solver": label, "elements": r["elements"],
                   "max_relative_error": r["error"], "seconds": r["seconds"],
                   "message": r.get("message", "")}
            signed = signed_errors(r) if r.get("ok") else {}
            for l in range(2, LMAX + 1):
                row[f"rel_err_l{l}"] = r.get("relative_error", {}).get(str(l), float("nan"))
            for l in range(2, LMAX + 1):
                row[f"signed_err_l{l}"] = signed.get(str(l), float("nan"))
            rng = fits[(d, label)]["range"]
            row["in_fit"] = bool(rng and rng[0] <= r["elements"] <= rng[1])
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
            f = fits[(d, label)]
            o, rng = f["order"], f["range"]
            if not ok.any():
                ax.plot([], [], "o-", ms=4, color=colours[label],
                        label=f"{label}: no result (see table)")
                continue
            tag = (f"order {o:.2f} (N {rng[0]}-{rng[1]})" if math.isfinite(o) else "no fit")
            if f["irregular_beyond"]:
                tag += ", irregular beyond"
            ax.loglog(x[ok], e[ok], "o-", ms=4, color=colours[label], mfc="white",
                      label=f"{label}: {tag}")
            if rng:
                sel = ok & (x >= rng[0]) & (x <= rng[1])
                ax.loglog(x[sel], e[sel], "o", ms=5, color=colours[label])
        ax.axhline(ERROR_FLOOR, color="0.6", ls=":", lw=0.8, label="fit floor")
        ax.plot([], [], "o", color="0.3", ms=5, label="filled: fitted points")
        ax.set_xticks(sorted(ticks))
        ax.set_xticklabels([str(t) for t in sorted(ticks)], fontsize=8)
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        ax.set_xlabel("elements N")
        ax.set_ylabel(f"max relative rate error, l = 2..{LMAX} (-)")
        ax.set_title(f"{titles[d]} (dissipation {d})", fontsize=10)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7.5, loc="lower left")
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
        expected = _expected(label)
        rng = f["range"]
        rows_t.append([d, label, f"{f['order']:.2f}" if math.isfinite(f["order"]) else "-",
                       f"{f['order_l2']:.2f}" if math.isfinite(f["order_l2"]) else "-",
                       "" if expected is None else expected,
                       f"{rng[0]}-{rng[1]}" if rng else "-",
                       _steps_text(f["irregular_beyond"]) or "-",
                       len(sign_changes[(d, label)]),
                       fin["elements"] if fin else "-",
                       f"{fin['error']:.2e}" if fin else "-",
                       f"{fin['seconds']:.3f}" if fin else "-"])
        if expected is not None and math.isfinite(f["order"]):
            claims.append({"claim": f"{d}: spline degree {label[-1]} rates converge at least "
                                    f"with order 2(p-1) = {expected} (order fitted over the "
                                    f"regular range N = {rng[0]}-{rng[1]} >= {expected} - "
                                    f"{ORDER_TOLERANCE})",
                           "measured": round(f["order"], 3), "tolerance": ORDER_TOLERANCE,
                           "pass": bool(f["order"] >= expected - ORDER_TOLERANCE)})
        elif expected is not None and rows:
            claims.append({"claim": f"{d}: spline degree {label[-1]}: an order of convergence "
                                    f"could be fitted (two or more regular points above "
                                    f"{ERROR_FLOOR:g})", "measured": "no fit",
                           "tolerance": None, "pass": False})
    claims += failed_claims
    failed = [r for r in results if not r.get("ok")]
    irregular = [f"{d}, {label}: {_steps_text(f['irregular_beyond'])}"
                 for (d, label), f in fits.items() if f["irregular_beyond"]]
    signs = [f"{d}, {label}: " + ", ".join(f"l={l} at N={n}" for n, l in ch)
             for (d, label), ch in sign_changes.items() if ch]
    md = (f"{len(results)} solves; {len(failed)} returned an error"
          + (": " + "; ".join(sorted({r['message'] for r in failed})) if failed else "")
          + (". The FEM solver has no linearised modes in this installation"
             if not fem_available() else "") + ". "
          + ("Irregular steps finer than the fitted range (local order, error at the finer "
             "point): " + " | ".join(irregular) + ". " if irregular else
             "No irregular step finer than any fitted range. ")
          + ("Signed errors that change sign between consecutive resolutions from the first "
             f"fitted one on (both above {ERROR_FLOOR:g}): " + " | ".join(signs) + "." if signs
             else "No signed error changes sign within or beyond a fitted range."))
    caption = (f"Largest relative error max_l |gamma_l - gamma_l,exact| / gamma_l,exact over "
               f"l = 2..{LMAX} (rates in kappa/(mu R0^2), kappa/(mu_b R0^3) or "
               f"kappa/(mu_hat R0^4)) against the number of elements, per dissipation. The "
               f"order in each legend is a least-squares fit over the finest three points (filled "
               f"markers) of the finest run of regular steps above {ERROR_FLOOR:g}: a step is "
               f"regular when its local order reaches 2(p-1) - {STEP_SLACK:g}. The fit is "
               f"restricted so because a rate error that changes sign between resolutions "
               f"(table: sign changes from the first fitted N on; signed errors per l in the "
               f"CSV) can dip or stall in magnitude, and a fit across such a step does not "
               f"measure the order; the bulk-fluid (Stokes) errors do so within the asymptotic "
               f"range. The steps beyond the fitted range are listed below the table, not "
               f"hidden.")
    return {"figures": [{"file": "rates_convergence.png", "data": "rates_convergence.csv",
                         "caption": caption}],
            "tables": [{"caption": "Fitted orders (max over l and l = 2 alone) over the regular "
                                   "range, the irregular steps beyond it (local order), sign "
                                   "changes of the signed errors, and the finest resolution",
                        "columns": ["dissipation", "solver", "order (max l)", "order (l = 2)",
                                    "2(p-1)", "fitted N", "irregular steps beyond",
                                    "sign changes (N >= first fitted)", "finest N",
                                    "max rel. error", "seconds"],
                        "rows": rows_t}],
            "claims": claims, "markdown": md}
