"""Tables of the reference solver's verification (run: python -m verification.reference.tables).

convergence: e against the number of modes; bvp: spectral against the shape equations;
identities: de/dv - p/6 and p - 2 sigma / v; timings: first (uncached) solve of each case.
"""
from __future__ import annotations

import sys
import time

from verification.cases import STATIC_CASES
from verification.reference import equilibrium, statics
from verification.reference.shape_equations import solve

CONVERGENCE = {
    ("prolate", 0.8, 0.0): [8, 10, 12, 14, 16, 20, 24, 32, 48],
    ("oblate", 0.7, 0.0): [8, 10, 12, 14, 16, 20, 24, 32, 48],
    ("stomatocyte", 0.55, 0.0): [32, 64, 96, 128, 160, 192, 224, 256],
    ("pear", 0.8, 3.0): [16, 24, 32, 40, 48, 64, 96],
}
BVP_CASES = [("prolate", 0.8, 0.0), ("oblate", 0.7, 0.0), ("stomatocyte", 0.55, 0.0),
             ("prolate", 0.8, 1.0), ("oblate", 0.8, -1.0), ("prolate", 0.65, 0.0),
             ("stomatocyte", 0.6, 0.0), ("pear", 0.8, 3.0)]
PEAR = ("pear", 0.8, 3.0)


def convergence():
    print("## e against the number of modes N; reference = largest N + 32")
    for (branch, v, c0), ns in CONVERGENCE.items():
        ref = equilibrium(v, c0, branch, elements=ns[-1] + 32).energy
        print(f"{branch} v={v} c0={c0}: e_ref = {ref:.15f}")
        print("| N | e | abs(e - e_ref) | coefficient tail |")
        for n in ns:
            r = equilibrium(v, c0, branch, elements=n)
            print(f"| {n} | {r.energy:.15f} | {abs(r.energy - ref):.2e} | {r.tail:.1e} |")


def bvp():
    print("## spectral against the shape-equation BVP (eps = 1e-3, tol = 1e-8)")
    print("| branch | v | c0 | e spectral | e BVP - e spectral | sigma diff | p diff | nodes | s |")
    for b, v, c0 in BVP_CASES:
        r = equilibrium(v, c0, b)
        s = solve(r, eps=1e-3, tol=1e-8)
        print(f"| {b} | {v} | {c0} | {r.energy:.14f} | {s.energy - r.energy:.1e} | "
              f"{s.tension - r.tension:.1e} | {s.pressure - r.pressure:.1e} | {s.nodes} | "
              f"{s.seconds:.1f} | {'ok' if s.converged else s.message}")


def _dedv(branch, v, c0, h=5e-4):
    e = [equilibrium(v + k * h, c0, branch).energy for k in (-2, -1, 1, 2)]
    return (e[0] - 8 * e[1] + 8 * e[2] - e[3]) / (12 * h)


def identities():
    print("## identities (4th-order differences in v, h = 5e-4)")
    print("| branch | v | c0 | e | sigma | p | de/dv - p/6 | p - 2 sigma/v |")
    for b, v, c0 in STATIC_CASES + (PEAR,):
        r = equilibrium(v, c0, b)
        d = _dedv(b, v, c0) - r.pressure / 6
        q = r.pressure - 2 * r.tension / v if c0 == 0 else float("nan")
        print(f"| {b} | {v} | {c0} | {r.energy:.13f} | {r.tension:.10f} | {r.pressure:.10f} | "
              f"{d:.1e} | {q:.1e} |")


def timings():
    print("## first solve (empty caches) and repeated solve, default modes")
    print("| branch | v | c0 | N | first s | repeat s | z extent | max r | neck | unstable |")
    for b, v, c0 in STATIC_CASES + (PEAR,):
        statics._solve.cache_clear()
        statics._PATHS.clear()
        t0 = time.perf_counter()
        r = equilibrium(v, c0, b)
        t1 = time.perf_counter()
        equilibrium(v, c0, b)
        t2 = time.perf_counter()
        neck = "-" if r.neck_radius is None else f"{r.neck_radius:.6f}"
        print(f"| {b} | {v} | {c0} | {r.elements} | {t1 - t0:.2f} | {t2 - t1:.1e} | "
              f"{r.z_extent:.6f} | {r.max_r:.6f} | {neck} | {r.unstable_modes} "
              f"(lowest {r.stability_eigenvalues[0]:.4f}) |")


def main(argv=None):
    which = (argv or sys.argv[1:]) or ["timings", "convergence", "identities", "bvp"]
    for w in which:
        globals()[w]()
        print()
        sys.stdout.flush()
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
