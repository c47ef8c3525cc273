"""Cost of every integrator to relax the pearled shape to a relative energy error of 1e-6.

    python benchmarks/bench_integrators.py [--budget SECONDS] [--methods radau,bdf2,...]

Runs the ``cost`` cases of :mod:`verification.studies.stability` one after the other (the scene
``pear-l2`` at 24 elements of degree 5; adaptive methods at rtol 1e-6, Euler and RK4 at 0.9 of
their linear stability limit) and prints wall time, steps, rejections, function and Jacobian
evaluations, and the wall-time ratio to Radau IIA measured in the same run. Methods that do not
reach the target within the budget are shown with the error they reached and a projected cost.
"""
from __future__ import annotations

import argparse

from verification.studies import stability as S


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=120.0, help="wall-clock budget per method, s")
    ap.add_argument("--methods", default=",".join(S.COST_METHODS))
    args = ap.parse_args(argv)
    rows = []
    for m in [x.strip() for x in args.methods.split(",") if x.strip()]:
        r = S.run_case({"kind": "cost", "method": m, "budget": args.budget})
        rows.append(r)
        print(f"{m:>10s}: {r['status']:<8s} error {r['relative_error']:.2e}  wall {r['seconds']:8.2f} s"
              f"  steps {r['steps']:7d}  rejected {r['rejected']:5d}  f {r['nfev']:8d}"
              f"  J {r['njev']:4d}"
              + (f"  projected {r['projected_seconds']:.3g} s, {r['projected_steps']:.3g} steps"
                 if "projected_seconds" in r else ""), flush=True)
    base = next((r for r in rows if r["method"] == "radau" and r["status"] == "reached"), None)
    if base:
        print("\nwall time / radau:")
        for r in rows:
            t = r["seconds"] if r["status"] == "reached" else r.get("projected_seconds")
            if t:
                print(f"{r['method']:>10s}: {t / base['seconds']:8.2f}"
                      + ("" if r["status"] == "reached" else " (projected)"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
