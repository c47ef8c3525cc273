"""The shipped scenes relaxed by the spline solver: energy identity, constraint drift, status.

Every scene in ``vesicle_common/scene_files`` is run as shipped (``spline_ref.relaxation.run``)
at ``full``; ``default`` runs the four that take under a minute each (:data:`DEFAULT`) and
``quick`` the cheapest (:data:`QUICK`). The others take 5 to 30 minutes on this 2-core machine
(the bulk-fluid scenes, the stomatocytes, pear-l2-free) and are run by ``--full`` and by the slow
tests. For each run the study reports the status, the energy identity
``dE/dt = -2 W`` (per output interval, relative; the dissipated energy is integrated as a state
component), the area and volume errors after projection, the largest drift before projection,
steps, rejections, the energy decay time, the wall time, and the largest rise of the
dissipation between outputs (:func:`roughness`: the evidence that no remeshing or mesh motion
puts spikes into W(t); the spline runs never remesh, the ALE mesh moves continuously). The claims are those of the spline
dynamics issue: identity <= 1e-6 and constraint errors <= 1e-10 on every finished run.
"""
from __future__ import annotations

from vesicle_common.driver import BODY_FLOOR  # the body of a run for the per-interval identity

NAME = "scenes"
TITLE = "Shipped relaxations (spline solver): energy identity and constraints"

IDENTITY_TOLERANCE = 1e-6
CONSTRAINT_TOLERANCE = 1e-10
QUICK = ("pear-membrane",)
DEFAULT = ("oblate-l2", "oblate-membrane", "pear-l2", "pear-membrane")


def _names():
    from vesicle_common.scenes import shipped

    return list(shipped())


def cases(level: str) -> list[dict]:
    names = _names()
    if level == "quick":
        names = [n for n in names if n in QUICK]
    elif level == "default":
        names = [n for n in names if n in DEFAULT]
    return [{"scene": n} for n in names]


KEYS = ("status", "message", "final_energy", "initial_energy", "relaxation_time",
        "energy_identity_error", "energy_identity_error_cumulative", "area_error",
        "volume_error", "max_drift_area", "max_drift_volume", "steps", "rejected", "nfev",
        "njev", "t_end_s", "final_branch", "final_reduced_volume", "method", "elements",
        "degree", "dissipation", "mesh")


def roughness(W) -> float | None:
    """Largest relative increase of the dissipation between consecutive output times,
    max (W_k+1 - W_k) / W_k (0 when W decays monotonically). A remeshing or reparametrisation
    spike of the seed's kind shows as a jump up; a physical acceleration (a snap-through) also
    does, and is told apart by the plot of W(t). None for fewer than two outputs."""
    import numpy as np

    W = np.asarray(W, dtype=float)
    if W.size < 2:
        return None
    rise = np.diff(W) / np.where(W[:-1] > 0, W[:-1], np.inf)
    return float(max(rise.max(), 0.0))


def run_case(case: dict) -> dict:
    import tempfile
    from pathlib import Path

    import numpy as np

    from spline_ref.relaxation import run
    from vesicle_common import driver

    with tempfile.TemporaryDirectory() as tmp:
        s = run(case["scene"], out=Path(tmp), quiet=True)
        traj = Path(tmp) / "trajectory.npz"
        d = dict(np.load(traj)) if traj.exists() else {}
    W = d.get("W", [])
    out = {k: s.get(k) for k in KEYS}
    out["scene"] = case["scene"]
    if "e" in d:
        out["identity_body"], out["identity_cumulative"], _ = driver.identity_errors(
            d["e"], d["dissipated"], driver.BODY_FLOOR)
    out["dissipation_roughness"] = roughness(W)
    out["seconds"] = s.get("seconds")
    return out


def _fmt(x, spec=".2e"):
    return "" if x is None else format(x, spec) if isinstance(x, float) else str(x)


def summarise(results, out) -> dict:
    import json

    from verification.studies import write_csv

    (out / "scenes.json").write_text(json.dumps(results, indent=1, default=str))
    write_csv(out / "scenes.csv", results)
    rows = [[r["scene"], ",".join(r["dissipation"] or []), r["method"], r["elements"],
             r["degree"], r["status"], _fmt(r["final_energy"], ".10f"),
             _fmt(r["relaxation_time"], ".4e"), _fmt(r.get("identity_body")),
             _fmt(r.get("identity_cumulative")), _fmt(r["energy_identity_error"]),
             _fmt(r["area_error"]), _fmt(r["volume_error"]), _fmt(r["max_drift_area"]),
             _fmt(r.get("dissipation_roughness")), r["steps"], r["rejected"],
             _fmt(r["seconds"], ".1f")] for r in results]
    claims = []
    for r in results:
        fin = r["status"] == "finished"
        claims.append({"claim": f"{r['scene']} runs to equilibrium", "measured": r["status"],
                       "tolerance": None, "pass": fin})
        ids = [x for x in (r.get("identity_body"), r.get("identity_cumulative"))
               if x is not None]
        if ids:
            claims.append({"claim": f"{r['scene']}: energy identity dE/dt = -2W (per output "
                                    f"interval dissipating > {BODY_FLOOR:g} e_0, and "
                                    f"cumulative)", "measured": max(ids),
                           "tolerance": IDENTITY_TOLERANCE,
                           "pass": bool(max(ids) <= IDENTITY_TOLERANCE)})
        errs = [x for x in (r["area_error"], r["volume_error"]) if x is not None]
        if errs:
            claims.append({"claim": f"{r['scene']}: area and volume errors after projection",
                           "measured": max(errs), "tolerance": CONSTRAINT_TOLERANCE,
                           "pass": bool(max(errs) <= CONSTRAINT_TOLERANCE)})
    return {"figures": [],
            "tables": [{"caption": "Shipped scenes, spline solver (data: scenes.csv)",
                        "columns": ["scene", "dissipation", "method", "elements", "degree",
                                    "status", "final e", "tau_E [s]", "identity (body)",
                                    "identity (cumulative)", "identity (all intervals)",
                                    "area err",
                                    "volume err", "area drift", "W rise",
                                    "steps", "rejected", "wall [s]"],
                        "rows": rows}],
            "claims": claims,
            "markdown": "W rise: the largest relative increase of the dissipation between "
                        "output times (0: W decays monotonically, no spike). "
                        "Each run's plots (energy, dissipation, log(e - e_inf), meridians) are "
                        "written by `vesicle relax NAME --out DIR`."}
