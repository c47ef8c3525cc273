"""Convergence studies of the FEM statics (the slow tests and the report use these functions).

Run ``python -m membrane_fem.convergence`` to print every table. Errors are against the
independent reference solver ``verification.reference`` at its default resolution (its own
convergence is tested in tests/verification); wall times are the best of ``repeats`` solves.
"""
from __future__ import annotations

import time

import numpy as np

from membrane_fem.statics import equilibrium
from verification.cases import STATIC_CASES


def reference_energy(branch: str, v: float, c0: float) -> float:
    from verification.reference import equilibrium as ref_equilibrium

    d = ref_equilibrium(v, c0, branch).to_dict()
    if not d["converged"]:
        raise RuntimeError(f"reference solver did not converge for {branch} v={v} c0={c0}")
    return d["energy"]


def orders(elements, errors) -> np.ndarray:
    """Observed orders log(e_i/e_{i+1}) / log(N_{i+1}/N_i), shape (len - 1,)."""
    n, e = np.asarray(elements, float), np.abs(np.asarray(errors, float))
    return np.log(e[:-1] / e[1:]) / np.log(n[1:] / n[:-1])


def error_table(branch, v, c0, elements, repeats=1, **kwargs) -> list[dict]:
    """e error and wall time against elements for one case (rows: N, e, error, seconds, ...)."""
    e_ref = reference_energy(branch, v, c0)
    rows = []
    for n in elements:
        best, res = np.inf, None
        for _ in range(repeats):
            t0 = time.perf_counter()
            res = equilibrium(v, c0, branch, elements=n, **kwargs)
            best = min(best, time.perf_counter() - t0)
        rows.append({"elements": n, "energy": res.energy, "error": res.energy - e_ref,
                     "seconds": best, "converged": res.converged, "iterations": res.iterations,
                     "tension": res.tension, "pressure": res.pressure})
    return rows


def parametrisation_study(branch="prolate", v=0.8, c0=0.0, elements=(16, 32, 64, 128)):
    """e error for the node-spacing functional (weights 1, 0.01) and the seed's A (weights
    1e-1, 1e-2, 1e-3): the effect of the parametrisation term on e."""
    e_ref = reference_energy(branch, v, c0)
    variants = [("spacing", 1.0), ("spacing", 1e-2), ("seed", 1e-1), ("seed", 1e-2), ("seed", 1e-3)]
    table = {}
    for kind, w in variants:
        errs = []
        for n in elements:
            r = equilibrium(v, c0, branch, elements=n, parametrisation=kind, penalty=w)
            errs.append(r.energy - e_ref if r.converged else np.nan)
        table[(kind, w)] = errs
    return list(elements), table


def grading_study(cases=STATIC_CASES, elements=(32, 64), gradings=(-0.3, 0.0, 0.3)):
    """e error against mesh grading (> 0 refines toward the poles, < 0 toward the equator),
    without the a posteriori adaptation (which would replace the graded mesh)."""
    out = {}
    for branch, v, c0 in cases:
        e_ref = reference_energy(branch, v, c0)
        for g in gradings:
            errs = []
            for n in elements:
                r = equilibrium(v, c0, branch, elements=n, grading=g, adapt=0)
                errs.append(r.energy - e_ref if r.converged else np.nan)
            out[(branch, v, c0, g)] = errs
    return list(elements), out


def adaptation_study(elements=(16, 24, 32, 48, 64, 96, 128)):
    """Stomatocyte v = 0.55: e error and wall time with the default curvature-jump adaptation
    and on the uniform mesh (adapt=0). Returns (rows adapted, rows uniform)."""
    case = ("stomatocyte", 0.55, 0.0)
    return error_table(*case, elements), error_table(*case, elements, adapt=0)


NECK_MONITOR_PATH = ((0.2, 0.1), (0.3, 0.05), (0.5, 0.05))


def neck_monitor_study(elements=(32, 48, 64)):
    """The spline solver's a priori grading toward small r on the FEM stomatocyte (v = 0.55).

    From the converged uniform solution, one remesh-and-solve per stage (ell, delta) of
    NECK_MONITOR_PATH with the density sqrt(1 + ell^2 / (r^2 + delta^2)) (statics.radius_density).
    Returns {N: [uniform error, error after each stage (nan if a stage failed)]}.
    """
    from membrane_fem import constraints as cons
    from membrane_fem import functionals as fn
    from membrane_fem import statics as st

    v = 0.55
    e_ref = reference_energy("stomatocyte", v, 0.0)
    cl = [cons.area(st.S0), cons.volume(v * 4.0 * np.pi / 3.0), cons.translation()]
    out = {}
    for n in elements:
        r = equilibrium(v, 0.0, "stomatocyte", elements=n, adapt=0)
        curve, x, mult = r.curve, r.x, np.array([r.tension, r.pressure, 0.0])
        errs = [r.energy - e_ref]
        for ell, delta in NECK_MONITOR_PATH:
            dens = lambda c, y, ell=ell, delta=delta: st.radius_density(c, y, ell, delta)
            curve, sol, done, _ = st.refine(curve, x, 0.0, st.Penalty(spacing=1.0), cl, mult,
                                            "stomatocyte", n, dens, 1, 1e-10)
            if not done:
                errs.append(np.nan)
                break
            x, mult = sol.x, sol.multipliers
            errs.append(fn.energy(curve, x) / (8.0 * np.pi) - e_ref)
        out[n] = errs
    return out


def _print_rows(title, rows):
    print(title)
    print(f"{'N':>5} {'e':>18} {'e - e_ref':>11} {'order':>6} {'seconds':>8} {'its':>4} conv")
    prev = None
    for r in rows:
        o = ""
        if prev is not None and prev["error"] != 0 and r["error"] != 0:
            o = f"{orders([prev['elements'], r['elements']], [prev['error'], r['error']])[0]:.2f}"
        print(f"{r['elements']:5d} {r['energy']:18.13f} {r['error']:11.3e} {o:>6} "
              f"{r['seconds']:8.3f} {r['iterations']:4d} {r['converged']}")
        prev = r


def main():
    _print_rows("prolate v=0.8 c0=0 (best of 3 wall times)",
                error_table("prolate", 0.8, 0.0, (8, 12, 16, 24, 32, 48, 64, 96, 128), repeats=3))
    for case in STATIC_CASES[1:]:
        _print_rows(f"{case[0]} v={case[1]} c0={case[2]}", error_table(*case, (16, 32, 64, 128)))
    adapted, uniform = adaptation_study()
    _print_rows("stomatocyte v=0.55: default (2 passes of curvature-jump adaptation)", adapted)
    _print_rows("stomatocyte v=0.55: uniform mesh (adapt=0)", uniform)
    _print_rows("pear v=0.8 c0=3 (unstable; no adaptation)",
                error_table("pear", 0.8, 3.0, (16, 24, 32, 48, 64, 96, 128)))
    print("neck monitor sqrt(1 + ell^2/(r^2 + delta^2)) remeshing, stomatocyte v=0.55: "
          "e - e_ref uniform, then after (ell, delta) =", NECK_MONITOR_PATH)
    for n, errs in neck_monitor_study().items():
        print(f"  N={n:3d} " + " ".join(f"{e:11.3e}" for e in errs))
    n, tab = parametrisation_study()
    print("parametrisation functional, prolate v=0.8: e - e_ref at N =", n)
    for (kind, w), errs in tab.items():
        print(f"  {kind:8s} {w:7.0e} " + " ".join(f"{e:11.3e}" for e in errs))
    n, tab = grading_study()
    print("mesh grading: e - e_ref at N =", n)
    for (b, v, c0, g), errs in tab.items():
        print(f"  {b:12s} v={v} c0={c0:+.1f} grading={g:+.1f} " + " ".join(f"{e:11.3e}" for e in errs))


if __name__ == "__main__":  # pragma: no cover
    main()
