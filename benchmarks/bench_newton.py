"""Radau's full-Newton fallback against simplified Newton alone, on the FEM stomatocyte.

    python benchmarks/bench_newton.py [--elements 96] [--until 0.05]

Relaxes stomatocyte-membrane (P2+slaved+convex, material mesh, the model's Jacobian) from its
start to ``--until`` seconds twice in one run: with ``Radau.full_newton`` off (simplified
Newton with one Jacobian, halving the step when it fails) and on (the stage Jacobians where the
simplified iteration fails; vesicle_common.integrators.Radau, "Full Newton"), and prints for
each the steps, rejected attempts, f and Jacobian evaluations, the steps taken with full Newton,
the last step, e at the end and the wall time, then the wall ratio. The two ends must agree to
the integrator's tolerance (their difference is printed). Measured at 96 elements (2026-12-25,
the whole run): simplified alone 2348 steps to t = 0.16 s in 1842 s, stopped; with the fallback
the run ends at t = 0.6 s in 296 s. This benchmark's default (96 elements to 0.05 s, beside
other runs): simplified 461 steps, 35 rejected, 13408 f, 700 s; fallback 113 steps (75 with
full Newton), 8 rejected, 1506 f, 529 J, 140 s; ratio 5.0, e apart by 7.5e-15.
"""
from __future__ import annotations

import argparse
import dataclasses
import time


def run(elements: int, until: float, full: bool) -> dict:
    from membrane_fem.relaxation import FemModel
    from vesicle_common import driver
    from vesicle_common.scenes import load

    sc = load("stomatocyte-membrane")
    sc = dataclasses.replace(
        sc, discretization=dataclasses.replace(sc.discretization, mesh="material"),
        integrator=dataclasses.replace(sc.integrator, until=until, max_wall=7200.0),
        output=dataclasses.replace(sc.output, every=until / 4))
    model = FemModel(sc, elements, "P2+slaved+convex")
    model.full_newton = full
    t0 = time.perf_counter()
    with driver.options(plots=False, surfaces=False):
        s = driver.run(model, sc, False, quiet=True)
    s["wall"] = time.perf_counter() - t0
    return s


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--elements", type=int, default=96)
    p.add_argument("--until", type=float, default=0.05, help="end time [s]")
    a = p.parse_args(argv)
    rows = {}
    print(f"stomatocyte-membrane, {a.elements} elements, P2+slaved+convex, to t = {a.until} s")
    print(f"{'Newton':<12}{'steps':>7}{'rejected':>10}{'f':>8}{'J':>7}{'full':>6}"
          f"{'e(end)':>18}{'wall [s]':>10}")
    for full in (False, True):
        s = run(a.elements, a.until, full)
        rows[full] = s
        print(f"{'fallback' if full else 'simplified':<12}{s['steps']:>7}{s['rejected']:>10}"
              f"{s['nfev']:>8}{s['njev']:>7}{s.get('full_newton_steps') or 0:>6}"
              f"{s['final_energy']:>18.12f}{s['wall']:>10.1f}   {s['status']}")
    print(f"wall ratio simplified / fallback: {rows[False]['wall'] / rows[True]['wall']:.2f}; "
          f"e difference {abs(rows[False]['final_energy'] - rows[True]['final_energy']):.1e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
