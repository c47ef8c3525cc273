"""Relaxation time against vesicle size under membrane viscosity plus bulk fluid: the crossover.

The shape is the seed's pearled one (scene ``pear-membrane-stokes``: the pear v = 0.8, c0 = 3
quenched to c0 = 0 at fixed volume), which relaxes to the prolate at v = 0.8, c0 = 0. Its late
relaxation is governed by the slowest shape mode about that final equilibrium, so each case
computes the LINEARISED rate there (not a full relaxation): with the time unit mu R0^2 / kappa
the reduced damping is D = D_membrane(mu' = 1) + (R0 / l) D_stokes(mu_b' = 1), l = mu / mu_b the
Saffman-Delbrueck length, and the rates are the generalised eigenvalues of
Z^T K Z x = gamma Z^T D Z x (K: Hessian of E + sigma S - p V at the equilibrium, multipliers from
the statics solver; Z: velocities keeping pole regularity, local inextensibility and the volume,
no translation constraint - the flow of :func:`spline_ref.dynamics.flow_velocity`).

Which eigenvalue. The discrete inextensibility (pressure splines one degree lower) leaves a few
tangential velocity fields free; they barely change the shape (stiffness ~ discretisation error)
and give spurious slow rates that move with the resolution. A shape mode is an eigenvector whose
normal velocity carries a fraction ``share = ∫ v_n^2 dS / ∫ |v|^2 dS`` >= :data:`SHAPE_SHARE`
(measured: the shape modes have 0.45-0.69, the tangential ones < 0.03 at 16 elements and
< 1e-3 at 32); the rigid translation (gamma = 0) is discarded too. The relaxation time reported is
the ENERGY decay time tau_E = 1 / (2 gamma_min) (the excess energy decays twice as fast as the
amplitude; the driver's ``relaxation_time`` is the same quantity), in seconds for the seed's
material (Table 4.1: mu = 5e-9 N s/m, mu_b = 1e-3 Pa s, kappa = 1e-19 J, so l = 5 um).

Asymptotes. tau_E -> A R0^2 for R0 << l (mu R0^2 / kappa) and B R0^3 for R0 >> l
(mu_b R0^3 / kappa). The local slope d log tau / d log R0 approaches them only slowly (for the
sphere's l = 2 mode it is 2 + x / (1 + x), x = 3.44 R0 / l, i.e. 2.15 at R0 = 0.05 l), so the
asymptotic slopes are fitted on the decade at each end of an extended range 1e-3 l .. 1e3 l
(:data:`LOW_FIT`, :data:`HIGH_FIT`), and the slopes of the seed's range 0.05 l .. 50 l are
reported as well. The crossover radius R_c is where the two fitted power laws cross.

Cross-check: :func:`full_run` runs the full nonlinear relaxation of the scene at a given R0 (the
driver's tau_E); ``tests/verification/test_crossover.py`` (slow) compares it at three radii.
"""
from __future__ import annotations

import math
import time

NAME = "crossover"
TITLE = "Relaxation time against size: membrane viscosity vs bulk fluid (crossover)"

#: seed Table 4.1 (SI)
MU = 5e-9
MU_B = 1e-3
KAPPA = 1e-19
ELL = MU / MU_B  # 5e-6 m
#: the final equilibrium of the pearled shape's relaxation
REDUCED_VOLUME = 0.8
BRANCH = "prolate"
#: minimum normal share of a shape mode (module docstring)
SHAPE_SHARE = 0.1
#: R0 / l windows of the asymptotic fits, and the seed's charted range
LOW_FIT = (1e-3, 1e-2)
HIGH_FIT = (1e2, 1e3)
SEED_RANGE = (0.05, 50.0)
#: claimed tolerance on the fitted asymptotic slopes
SLOPE_TOL = 0.05

#: (elements, degree, log-spaced ratios over 1e-3..1e3) per level; quick: half a decade apart
#: (three points in each asymptotic fit window)
_RES = {"quick": (16, 4, 13), "default": (32, 5, 37), "full": (48, 5, 49)}


def cases(level: str) -> list[dict]:
    """One case per R0 / l, log-spaced over 1e-3 .. 1e3 (includes 0.05 and 50)."""
    import numpy as np

    elements, degree, count = _RES[level]
    xs = np.logspace(-3, 3, count)
    xs = np.unique(np.concatenate([xs, SEED_RANGE]))
    return [{"ratio": float(x), "elements": elements, "degree": degree} for x in xs]


def linearised_rates(ratio: float, elements: int, degree: int, count: int = 6):
    """(gamma (k,), share (k,)) of the slowest shape modes at R0 = ratio * l, reduced by
    kappa / (mu R0^2); also the equilibrium's dict. See the module docstring."""
    import numpy as np

    from spline_ref.dynamics import equilibrium_modes

    res, gam, share, _ = equilibrium_modes((REDUCED_VOLUME, 0.0, BRANCH), ("membrane", "stokes"),
                                           elements, degree, {"mu": 1.0, "mu_b": float(ratio)})
    keep = (share >= SHAPE_SHARE) & (gam > 1e-8 * np.abs(gam).max())
    return gam[keep][:count], share[keep][:count], res.to_dict()


def run_case(case: dict) -> dict:
    """tau_E (s and reduced) of the slowest shape mode at R0 = ratio * l."""
    t0 = time.perf_counter()
    gam, share, eq = linearised_rates(case["ratio"], case["elements"], case["degree"])
    R0 = case["ratio"] * ELL
    unit = MU * R0**2 / KAPPA
    tau_red = 1.0 / (2.0 * float(gam[0]))
    return {**case, "R0_m": R0, "gamma_reduced": float(gam[0]), "share": float(share[0]),
            "next_gamma_reduced": float(gam[1]) if gam.size > 1 else None,
            "tau_E_reduced": tau_red, "tau_E_s": tau_red * unit, "time_unit_s": unit,
            "equilibrium_energy": eq["energy"], "tension": eq["tension"],
            "pressure": eq["pressure"], "seconds": time.perf_counter() - t0}


#: excess-energy window of the cross-check's own fit of a full run (module docstring of
#: :func:`full_run`)
CHECK_WINDOW = (1e-4, 1e-2)


def full_run(ratio: float, elements: int = 16, degree: int = 4, rtol: float = 1e-8):
    """Summary of the full nonlinear relaxation of the pearled shape (membrane + bulk fluid) at
    R0 = ratio * l, for the cross-check: the driver's tau_E (``relaxation_time``, s; window
    (e - e_inf)/(e_0 - e_inf) in [1e-6, 1e-2]) and ``tau_E_check_s``, the same fit on
    :data:`CHECK_WINDOW`. The tail below 1e-4 is slower than the slowest shape mode at 16
    elements: the spurious tangential modes (module docstring) drift the parametrisation and so
    move e at its discretisation-error level (the run's final e lies 6e-6 above the statics
    energy of the prolate at the same resolution); measured on the shipped pear scenes the
    driver's window gives tau_E 10 % (0.2 l) and 3.6 % (bulk alone) above the linearised value,
    :data:`CHECK_WINDOW` 0.5 % and 1.5 %."""
    import tempfile
    from pathlib import Path

    import numpy as np

    from spline_ref import relaxation
    from vesicle_common.driver import relaxation_fit
    from vesicle_common.scenes import from_dict

    R0 = ratio * ELL
    unit = MU * R0**2 / KAPPA
    sc = from_dict({"name": f"crossover-{ratio:g}",
                    "initial": {"shape": "equilibrium", "branch": "pear",
                                "reduced_volume": REDUCED_VOLUME, "c0": 3.0},
                    "material": {"kappa": KAPPA, "membrane_viscosity": MU,
                                 "bulk_viscosity": MU_B, "radius": R0},
                    "physics": {"dissipation": ["membrane", "stokes"], "constrain_volume": True,
                                "c0": 0.0},
                    "discretization": {"elements": elements, "degree": degree},
                    "integrator": {"method": "radau", "rtol": rtol, "atol": rtol * 1e-3,
                                   "until": "equilibrium", "energy_tol": 1e-9, "max_wall": 1800},
                    "output": {"every": 0.02 * unit * (1 + ratio)}})
    with tempfile.TemporaryDirectory() as d:
        summary = relaxation.run(sc, out=Path(d), quiet=True)
        tr = np.load(Path(d) / "trajectory.npz")
        fit = relaxation_fit(tr["times_s"], tr["e"], CHECK_WINDOW)
    summary["tau_E_check_s"] = fit["tau"]
    return summary


def _slope(x, y, lo, hi):
    import numpy as np

    x, y = np.asarray(x), np.asarray(y)
    sel = (x >= lo * (1 - 1e-9)) & (x <= hi * (1 + 1e-9))
    if sel.sum() < 2:
        return math.nan, math.nan, int(sel.sum())
    c = np.polyfit(np.log(x[sel]), np.log(y[sel]), 1)
    return float(c[0]), float(c[1]), int(sel.sum())


def summarise(results, out) -> dict:
    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from verification.studies import split_failed, write_csv

    results, failed_claims = split_failed(results)
    if not results:
        return {"figures": [], "tables": [], "claims": failed_claims,
                "markdown": "No case of this study ran."}
    x = np.array([r["ratio"] for r in results])
    R0 = np.array([r["R0_m"] for r in results])
    tau = np.array([r["tau_E_s"] for r in results])
    write_csv(out / "crossover.csv", [{k: r[k] for k in ("ratio", "R0_m", "tau_E_s",
                                                        "tau_E_reduced", "gamma_reduced",
                                                        "share", "elements", "degree")}
                                      for r in results])
    s_lo, c_lo, _ = _slope(R0, tau, LOW_FIT[0] * ELL, LOW_FIT[1] * ELL)
    s_hi, c_hi, _ = _slope(R0, tau, HIGH_FIT[0] * ELL, HIGH_FIT[1] * ELL)
    # the seed's range: slopes of its lowest and highest decade
    s_slo, _, _ = _slope(R0, tau, SEED_RANGE[0] * ELL, 10 * SEED_RANGE[0] * ELL)
    s_shi, _, _ = _slope(R0, tau, SEED_RANGE[1] / 10 * ELL, SEED_RANGE[1] * ELL)
    # crossover: exp(c_lo) R^s_lo = exp(c_hi) R^s_hi
    Rc = float(np.exp((c_lo - c_hi) / (s_hi - s_lo))) if s_hi != s_lo else math.nan
    # the same with the exact exponents 2 and 3 fitted by their prefactors alone
    lo_sel = (x >= LOW_FIT[0] * (1 - 1e-9)) & (x <= LOW_FIT[1] * (1 + 1e-9))
    hi_sel = (x >= HIGH_FIT[0] * (1 - 1e-9)) & (x <= HIGH_FIT[1] * (1 + 1e-9))
    A = float(np.exp(np.mean(np.log(tau / R0**2)[lo_sel]))) if lo_sel.any() else math.nan
    B = float(np.exp(np.mean(np.log(tau / R0**3)[hi_sel]))) if hi_sel.any() else math.nan
    Rc23 = A / B
    res = f"{results[0]['elements']} elements, degree {results[0]['degree']}"

    fig, ax = plt.subplots(figsize=(7, 5))
    ax.loglog(R0 * 1e6, tau, "ko", ms=4, label=f"tau_E = 1/(2 gamma_min), linearised ({res})")
    ok = math.isfinite(Rc) and Rc > 0
    Rl = np.array([R0.min(), Rc * 3]) if ok else R0[[0, -1]]
    Rh = np.array([Rc / 3, R0.max()]) if ok else R0[[0, -1]]
    ax.loglog(Rl * 1e6, np.exp(c_lo) * Rl**s_lo, "r--",
              label=f"fit R0 in [{LOW_FIT[0]:g}, {LOW_FIT[1]:g}] l: slope {s_lo:.4f}")
    ax.loglog(Rh * 1e6, np.exp(c_hi) * Rh**s_hi, "b--",
              label=f"fit R0 in [{HIGH_FIT[0]:g}, {HIGH_FIT[1]:g}] l: slope {s_hi:.4f}")
    ax.axvline(ELL * 1e6, color="0.5", ls=":", label=f"l = mu / mu_b = {ELL * 1e6:g} um")
    ax.axvline(Rc * 1e6, color="g", ls="-.", label=f"crossover R_c = {Rc * 1e6:.3g} um "
                                                   f"= {Rc / ELL:.3g} l")
    ax.axvspan(SEED_RANGE[0] * ELL * 1e6, SEED_RANGE[1] * ELL * 1e6, color="0.9", zorder=0,
               label=f"seed's range {SEED_RANGE[0]:g}-{SEED_RANGE[1]:g} l (slopes at its ends "
                     f"{s_slo:.3f}, {s_shi:.3f})")
    ax.set(xlabel="R0 [um]", ylabel="energy decay time tau_E [s]",
           title="Pearled shape (v = 0.8, c0 3 -> 0): membrane viscosity + bulk fluid")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "crossover.png", dpi=100)
    plt.close(fig)

    claims = [
        {"claim": f"slope of log tau_E against log R0 for R0 in [{LOW_FIT[0]:g}, {LOW_FIT[1]:g}] l "
                  f"(membrane viscosity dominates) is 2 within {SLOPE_TOL}",
         "measured": round(s_lo, 5), "tolerance": SLOPE_TOL, "pass": abs(s_lo - 2) <= SLOPE_TOL},
        {"claim": f"slope for R0 in [{HIGH_FIT[0]:g}, {HIGH_FIT[1]:g}] l (bulk fluid dominates) "
                  f"is 3 within {SLOPE_TOL}",
         "measured": round(s_hi, 5), "tolerance": SLOPE_TOL, "pass": abs(s_hi - 3) <= SLOPE_TOL},
        {"claim": "crossover radius R_c (the fitted asymptotes cross), in units of l",
         "measured": round(Rc / ELL, 5) if math.isfinite(Rc) else "not fitted",
         "tolerance": None, "pass": bool(math.isfinite(Rc))},
    ]
    claims += failed_claims
    rows = [[f"{r['ratio']:.4g}", f"{r['R0_m'] * 1e6:.4g}", f"{r['tau_E_s']:.5e}",
             f"{r['gamma_reduced']:.6g}", f"{r['share']:.3f}"] for r in results]
    md = (f"Asymptotic slopes {s_lo:.4f} (R0 << l) and {s_hi:.4f} (R0 >> l); over the seed's "
          f"range the local slopes only reach {s_slo:.3f} at 0.05 l and {s_shi:.3f} at 50 l. "
          f"Crossover radius R_c = {Rc / ELL:.4g} l = {Rc * 1e6:.4g} um (fitted exponents), "
          f"{Rc23 / ELL:.4g} l with the exponents fixed at 2 and 3. Prefactors: tau_E ~ "
          f"{A * KAPPA / MU:.4g} mu R0^2/kappa and {B * KAPPA / MU_B:.4g} mu_b R0^3/kappa. "
          f"Linearised about the final prolate (module docstring of "
          f"verification.studies.crossover).")
    return {"figures": [{"file": "crossover.png", "data": "crossover.csv",
                         "caption": "Energy decay time of the pearled shape's relaxation "
                                    "(slowest linearised shape mode about the final prolate) "
                                    "against R0, log-log, with the two asymptotic power-law fits "
                                    "and the crossover radius."}],
            "tables": [{"caption": "Relaxation time against R0 (tau_E in s; gamma in "
                                   "kappa / (mu R0^2); share = normal fraction of the mode)",
                        "columns": ["R0 / l", "R0 [um]", "tau_E [s]", "gamma", "share"],
                        "rows": rows}],
            "claims": claims, "markdown": md}
