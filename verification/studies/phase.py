"""Phase diagram at c0 = 0 (reference solver), through :mod:`verification.phase_diagram`.

Five independent cases: the traces of the prolate, oblate and stomatocyte branches (each with
the features located on it: the oblate's stability change and poles' contact, the stomatocyte's
fold and junction with the oblate) and the two equal-energy crossings. :func:`summarise` draws
the diagram with ``phase_diagram.figure`` and checks identities of the traced data:

* de/dv = p/6 at fixed area along each branch (reduced units): between consecutive traced points
  the change of e against the trapezoid rule for the integral of p/6 dv. The residual is
  O(ds^3) in the continuation step ds (<= 0.04 in (v, e)), and the step is not the same across
  a fold, so the check is per step and absolute;
* p = 2 sigma / v at c0 = 0 at every traced point;
* equal e of the two branches at each crossing; the stomatocyte branch leaves the oblate where
  the oblate loses stability.
"""
from __future__ import annotations

NAME = "phase"
TITLE = "Phase diagram at c0 = 0 (reference solver)"

#: largest per-step |de - (p_mean / 6) dv|: the trapezoid rule's O(ds^3), ds <= 0.04, with a
#: third derivative of order one gives ~6e-5 (measured 6e-6)
SLOPE_TOLERANCE = 1e-4
#: |p - 2 sigma / v| at every traced point (Newton converged to ~1e-12; measured ~1e-11)
PRESSURE_TOLERANCE = 1e-8
#: the stomatocyte branch joins the oblate at its stability change (tested: 1e-4)
JUNCTION_TOLERANCE = 1e-4
V_STOP = 0.45


#: quick: the traces stop at this v (every special point lies above 0.50; the oblate's poles
#: touch at v = 0.5027)
V_STOP_QUICK = 0.5


def cases(level: str) -> list[dict]:
    """The same cases at every level (the whole diagram takes ~15 s of one core, 60 s at load
    14), but quick stops the traces at V_STOP_QUICK instead of V_STOP."""
    v_stop = V_STOP_QUICK if level == "quick" else V_STOP
    return ([{"part": "trace", "branch": b, "v_stop": v_stop}
             for b in ("prolate", "oblate", "stomatocyte")]
            + [{"part": "crossing", "pair": "prolate/oblate", "bracket": [0.6, 0.7]},
               {"part": "crossing", "pair": "oblate/stomatocyte", "bracket": [0.56, 0.63]}])


def _jsonable_rows(rows):
    out = []
    for r in rows:
        d = {k: (float(v) if isinstance(v, float) else v) for k, v in r.items()
             if k not in ("x", "modes")}
        d["x"] = [float(t) for t in r["x"]]
        d["modes"] = [int(m) for m in r["modes"]]
        out.append(d)
    return out


def run_case(case: dict) -> dict:
    import time

    from verification import phase_diagram as pd
    from verification.reference import equilibrium

    t0 = time.perf_counter()
    out = dict(case)
    if case["part"] == "crossing":
        b1, b2 = case["pair"].split("/")
        v = pd.crossing(b1, b2, *case["bracket"])
        out.update(v=float(v), energy=float(pd._e(b1, v)), energy_other=float(pd._e(b2, v)),
                   sbl91=pd.SBL91[case["pair"]])
    else:
        branch = case["branch"]
        rows, reason = pd.trace(branch, v_stop=case.get("v_stop", V_STOP))
        extra = {}
        if branch == "oblate":
            touch = pd.oblate_poles_touch(rows)
            rows = [r for r in rows if r["z_north"] > 0]
            if touch is not None:   # close the branch to the contact, as phase_diagram.compute
                v_last = min(r["v"] for r in rows)
                import numpy as np

                for v in np.linspace(v_last, touch + 1e-6, 6)[1:]:
                    rows.append(pd._result_row(equilibrium(v, 0.0, "oblate")))
            changes = []
            for lo, hi, _ in pd.sign_changes(rows):
                lo = max(lo, touch + 1e-9) if touch is not None else lo
                changes.append(float(pd.stability_change("oblate", lo, hi)))
            extra = dict(poles_touch=None if touch is None else float(touch),
                         stability_changes=changes)
        elif branch == "stomatocyte":
            fold = pd.stomatocyte_fold(rows)
            extra = dict(fold={k: float(v) for k, v in fold.items()},
                         junction=float(pd.junction(rows)))
        else:
            extra = dict(stability_changes=[float(0.5 * (a + b)) for a, b, _ in
                                            pd.sign_changes(rows)])
        out.update(rows=_jsonable_rows(rows), end=reason, **extra)
    out["seconds"] = time.perf_counter() - t0
    return out


def _claim(text, measured, tol, ok):
    return {"claim": text, "measured": measured, "tolerance": tol, "pass": bool(ok)}


def summarise(results, out) -> dict:
    import json

    import numpy as np

    from verification import phase_diagram as pd
    from verification.studies import split_failed, write_csv

    results, failed_claims = split_failed(results)
    traces = {r["branch"]: r for r in results if r["part"] == "trace"}
    cross = {r["pair"]: r for r in results if r["part"] == "crossing"}
    branches = {}
    for name, r in traces.items():
        rows = []
        for row in r["rows"]:
            d = dict(row)
            d["x"] = np.asarray(d["x"])
            d["modes"] = tuple(d["modes"])
            rows.append(d)
        branches[name] = rows
    ob, st = traces.get("oblate", {}), traces.get("stomatocyte", {})
    summary = {"crossings": {k: {"v": c["v"]} for k, c in cross.items()}}
    pd.figure(branches, summary, out / "phase_diagram.png")
    data = {"crossings": cross, "fold": st.get("fold"), "junction": st.get("junction"),
            "oblate_poles_touch": ob.get("poles_touch"),
            "oblate_stability_changes": ob.get("stability_changes"),
            "branches": {k: pd._clean(v) for k, v in branches.items()}}
    with open(out / "phase_diagram.json", "w") as fh:
        json.dump(data, fh, indent=1, default=float)
    flat = [dict(branch=k, **row) for k, rows in data["branches"].items() for row in rows]
    write_csv(out / "phase_branches.csv", flat)

    claims = []
    # de/dv = p / 6 by secants; p = 2 sigma / v
    worst_slope, worst_p = 0.0, 0.0
    for name, rows in branches.items():
        v = np.array([r["v"] for r in rows])
        e = np.array([r["energy"] for r in rows])
        p = np.array([r["pressure"] for r in rows])
        s = np.array([r["tension"] for r in rows])
        inner = v < 1.0            # the sphere's row reports p = 0 by convention
        worst_p = max(worst_p, float(np.max(np.abs(p - 2 * s / v)[inner])))
        ok = inner[:-1] & inner[1:]
        res = np.abs(np.diff(e) - 0.5 * (p[:-1] + p[1:]) / 6.0 * np.diff(v))[ok]
        worst_slope = max(worst_slope, float(res.max()))
    claims.append(_claim("de/dv = p/6 along every traced branch (largest per-step "
                         "|de - (p_mean/6) dv| over consecutive traced points)",
                         float(f"{worst_slope:.3e}"), SLOPE_TOLERANCE,
                         worst_slope < SLOPE_TOLERANCE))
    claims.append(_claim("p = 2 sigma / v at c0 = 0 at every traced point (largest |p - 2 sigma/v|)",
                         float(f"{worst_p:.3e}"), PRESSURE_TOLERANCE, worst_p < PRESSURE_TOLERANCE))
    for key, c in cross.items():
        de = abs(c["energy"] - c["energy_other"])
        claims.append(_claim(f"{key} crossing at v = {c['v']:.6f}: equal e on both branches",
                             float(f"{de:.3e}"), 1e-10, de < 1e-10))
    ch = ob.get("stability_changes") or []
    if ch and st.get("junction") is not None:
        d = abs(st["junction"] - ch[0])
        claims.append(_claim("the stomatocyte branch joins the oblate where the oblate loses "
                             f"stability (v = {ch[0]:.6f})", float(f"{d:.3e}"),
                             JUNCTION_TOLERANCE, d < JUNCTION_TOLERANCE))
    if all(k in cross for k in pd.SBL91) and st.get("fold") and ob.get("poles_touch"):
        seq = [ob["poles_touch"], cross["oblate/stomatocyte"]["v"], cross["prolate/oblate"]["v"],
               st["fold"]["v"]]
        claims.append(_claim("order of the special points: poles touch < oblate/stomatocyte "
                             "< prolate/oblate < stomatocyte fold",
                             " < ".join(f"{x:.4f}" for x in seq), None,
                             all(a < b for a, b in zip(seq[:-1], seq[1:]))))
    rows = [[k, f"{c['v']:.9f}", f"{c['energy']:.10f}", c["sbl91"], f"{c['v'] - c['sbl91']:+.4f}"]
            for k, c in cross.items()]
    points = []
    if st.get("fold"):
        points.append(["stomatocyte fold (max v)", f"{st['fold']['v']:.9f}",
                       f"{st['fold']['energy']:.10f}", "", ""])
    if st.get("junction") is not None:
        points.append(["stomatocyte joins oblate", f"{st['junction']:.6f}", "", "", ""])
    for v in ch:
        points.append(["oblate stability change", f"{v:.9f}", "", "", ""])
    if ob.get("poles_touch"):
        points.append(["oblate poles touch", f"{ob['poles_touch']:.9f}", "", "", ""])
    claims += failed_claims
    ends = "; ".join(f"{k}: {t['end']} ({len(t['rows'])} points)" for k, t in traces.items())
    return {"figures": [{"file": "phase_diagram.png", "data": "phase_diagram.json",
                         "caption": "Reduced bending energy e against reduced volume v for the "
                                    "three axisymmetric branches at c0 = 0 (solid: stable, dashed: "
                                    "unstable; dotted verticals: equal-energy crossings), with "
                                    "outlines along each branch. Points also in "
                                    "phase_branches.csv."}],
            "tables": [{"caption": "Located points (reference solver, default resolution); "
                                   "literature: Seifert, Berndl & Lipowsky, Phys. Rev. A 44, 1182 "
                                   "(1991), read to three digits",
                        "columns": ["point", "v", "e", "SBL91", "v - SBL91"],
                        "rows": rows + points}],
            "claims": claims, "markdown": f"Branch ends: {ends}."}
