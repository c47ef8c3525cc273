"""Work-precision benchmark of the spline statics on the prolate at v = 0.8, c0 = 0.

Prints, for each degree, the e error against the reference solver and the wall time of a full
solve (median of repeats, spheroid guess to converged Newton) against the number of elements,
then the cheapest run reaching |de| < 1e-6 and < 1e-10 (goals: 0.3 s and 2 s on 2 cores).

    python benchmarks/bench_statics.py [--branch prolate --v 0.8 --c0 0] [--repeats 3]
"""
from __future__ import annotations

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from spline_ref.statics import equilibrium
from verification.reference import equilibrium as reference


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--branch", default="prolate")
    ap.add_argument("--v", type=float, default=0.8)
    ap.add_argument("--c0", type=float, default=0.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--degrees", default="3,4,5,6")
    ap.add_argument("--elements", default="4,6,8,12,16,24,32,48,64,96")
    args = ap.parse_args(argv)
    ref = reference(args.v, args.c0, args.branch).to_dict()
    print(f"reference e = {ref['energy']:.15f}  ({args.branch}, v = {args.v}, c0 = {args.c0})")
    best = {}
    print(f"{'degree':>6} {'elements':>8} {'|de|':>10} {'seconds':>9} {'newton its':>10}")
    with threadpool_limits(1, "blas"):
        for p in map(int, args.degrees.split(",")):
            for n in map(int, args.elements.split(",")):
                times = []
                for _ in range(args.repeats):
                    t0 = time.perf_counter()
                    r = equilibrium(args.v, args.c0, args.branch, elements=n, degree=p)
                    times.append(time.perf_counter() - t0)
                t = float(np.median(times))
                err = abs(r.energy - ref["energy"])
                flag = "" if r.converged else "  NOT CONVERGED"
                print(f"{p:6d} {n:8d} {err:10.2e} {t:9.4f} {r.iterations:10d}{flag}")
                for tol in (1e-6, 1e-10):
                    if r.converged and err < tol and (tol not in best or t < best[tol][0]):
                        best[tol] = (t, p, n, err)
    # baseline in the same run: the seed's augmented-Lagrangian path at the same resolution
    if args.branch in ("prolate", "oblate") and 1e-10 in best:
        _, p, n, _ = best[1e-10]
        with threadpool_limits(1, "blas"):
            tn, ta = [], []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                equilibrium(args.v, args.c0, args.branch, elements=n, degree=p)
                tn.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                ra = equilibrium(args.v, args.c0, args.branch, elements=n, degree=p,
                                 method="augmented-lagrangian")
                ta.append(time.perf_counter() - t0)
        print(f"baseline (seed's augmented Lagrangian, degree {p}, {n} elements): "
              f"{np.median(ta):.3f} s, |de| = {abs(ra.energy - ref['energy']):.1e}; "
              f"KKT Newton {np.median(tn):.3f} s: {np.median(ta) / np.median(tn):.1f}x faster")
    for tol, goal in ((1e-6, 0.3), (1e-10, 2.0)):
        if tol in best:
            t, p, n, err = best[tol]
            print(f"|de| < {tol:g}: {t:.4f} s (degree {p}, {n} elements, |de| = {err:.1e}); "
                  f"goal {goal} s: {'met' if t < goal else 'NOT met'}")
        else:
            print(f"|de| < {tol:g}: not reached")


if __name__ == "__main__":
    main()
