"""The shipped scenes relaxed by the spline solver: energy identity, constraint drift, status.

Every scene in ``vesicle_common/scene_files`` is run as shipped (``spline_ref.relaxation.run``,
nothing written) at ``default`` and ``full``; ``quick`` runs the two cheapest (the oblate under
L2 and under membrane viscosity). For each run the study reports the status, the energy identity
``dE/dt = -2 W`` (per output interval, relative; the dissipated energy is integrated as a state
component), the area and volume errors after projection, the largest drift before projection,
steps, rejections, the energy decay time, the wall time, and the roughness of the dissipation
(:func:`roughness`: the evidence that no remeshing or mesh motion puts spikes into W(t)). The claims are those of the spline
dynamics issue: identity <= 1e-6 and constraint errors <= 1e-10 on every finished run.
"""
from __future__ import annotations

NAME = "scenes"
TITLE = "Shipped relaxations (spline solver): energy identity and constraints"

IDENTITY_TOLERANCE = 1e-6
CONSTRAINT_TOLERANCE = 1e-10
QUICK = ("oblate-l2", "oblate-membrane")
#: kept out of the default run for its cost (run at full)
SLOW = ()


def _names():
    from vesicle_common.scenes import shipped

    return list(shipped())


def cases(level: str) -> list[dict]:
    names = _names()
    if level == "quick":
        names = [n for n in names if n in QUICK]
    elif level == "default":
        names = [n for n in names if n not in SLOW]
    return [{"scene": n} for n in names]


KEYS = ("status", "message", "final_energy", "initial_energy", "relaxation_time",
        "energy_identity_error", "energy_identity_error_cumulative", "area_error",
        "volume_error", "max_drift_area", "max_drift_volume", "steps", "rejected", "nfev",
        "njev", "t_end_s", "final_branch", "final_reduced_volume", "method", "elements",
        "degree", "dissipation", "mesh")


def roughness(W) -> float | None:
    """Largest |second difference of log W| over the output times (equally spaced): 0 for an
    exponential, (dt / tau)^2-small for any smooth decay, O(1) at a spike of the dissipation
    (the seed's reparametrisations gave such spikes)."""
    import numpy as np

    W = np.asarray(W, dtype=float)[1:]  # the first output is the initial state
    W = W[W > 0]
    if W.size < 3:
        return None
    return float(np.abs(np.diff(np.log(W), 2)).max())


def run_case(case: dict) -> dict:
    import tempfile
    from pathlib import Path

    import numpy as np

    from spline_ref.relaxation import run

    with tempfile.TemporaryDirectory() as tmp:
        s = run(case["scene"], out=Path(tmp), quiet=True)
        traj = Path(tmp) / "trajectory.npz"
        W = np.load(traj)["W"] if traj.exists() else []
    out = {k: s.get(k) for k in KEYS}
    out["scene"] = case["scene"]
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
             _fmt(r["relaxation_time"], ".4e"), _fmt(r["energy_identity_error"]),
             _fmt(r["area_error"]), _fmt(r["volume_error"]), _fmt(r["max_drift_area"]),
             _fmt(r.get("dissipation_roughness")), r["steps"], r["rejected"],
             _fmt(r["seconds"], ".1f")] for r in results]
    claims = []
    for r in results:
        fin = r["status"] == "finished"
        claims.append({"claim": f"{r['scene']} runs to equilibrium", "measured": r["status"],
                       "tolerance": None, "pass": fin})
        if r["energy_identity_error"] is not None:
            claims.append({"claim": f"{r['scene']}: energy identity dE/dt = -2W per output "
                                    f"interval", "measured": r["energy_identity_error"],
                           "tolerance": IDENTITY_TOLERANCE,
                           "pass": bool(r["energy_identity_error"] <= IDENTITY_TOLERANCE)})
        errs = [x for x in (r["area_error"], r["volume_error"]) if x is not None]
        if errs:
            claims.append({"claim": f"{r['scene']}: area and volume errors after projection",
                           "measured": max(errs), "tolerance": CONSTRAINT_TOLERANCE,
                           "pass": bool(max(errs) <= CONSTRAINT_TOLERANCE)})
    return {"figures": [],
            "tables": [{"caption": "Shipped scenes, spline solver (data: scenes.csv)",
                        "columns": ["scene", "dissipation", "method", "elements", "degree",
                                    "status", "final e", "tau_E [s]", "identity", "area err",
                                    "volume err", "area drift", "roughness of log W",
                                    "steps", "rejected", "wall [s]"],
                        "rows": rows}],
            "claims": claims,
            "markdown": "Roughness of log W: the largest second difference of log W(t) over "
                        "the output times (a spike of the dissipation would make it O(1)). "
                        "Each run's plots (energy, dissipation, log(e - e_inf), meridians) are "
                        "written by `vesicle relax NAME --out DIR`."}
