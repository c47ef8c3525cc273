"""Convergence tables of the spline statics against the reference solver (for issue notes).

    python benchmarks/statics_tables.py [--degrees 3,4,5] [--elements 8,16,32,64]

For the sphere (v = 1, exact e = (1 - c0/2)^2) and every canonical case of verification/cases.py:
|e - e_ref| per degree and element count, the observed orders between successive counts, and the
tension/pressure differences at the finest mesh.
"""
from __future__ import annotations

import argparse

import numpy as np
from threadpoolctl import threadpool_limits

from spline_ref.statics import equilibrium
from verification.cases import STATIC_CASES
from verification.reference import equilibrium as reference


def table(branch, v, c0, degrees, elements):
    if v >= 1.0:
        ref = {"energy": (1 - c0 / 2) ** 2, "tension": c0 * (1 - c0 / 2), "pressure": 0.0}
        title = f"sphere c0={c0}"
    else:
        ref = reference(v, c0, branch).to_dict()
        title = f"{branch} v={v} c0={c0}"
    print(f"\n{title}: e_ref = {ref['energy']:.15f}")
    print(f"{'degree':>6} " + " ".join(f"{n:>9d}" for n in elements) + "   orders")
    for p in degrees:
        errs, last = [], None
        for n in elements:
            r = equilibrium(v, c0, branch, elements=n, degree=p)
            errs.append(abs(r.energy - ref["energy"]) if r.converged else np.nan)
            last = r
        e = np.array(errs)
        with np.errstate(invalid="ignore", divide="ignore"):
            orders = np.log(e[:-1] / e[1:]) / np.log(np.array(elements[1:]) / np.array(elements[:-1]))
        print(f"{p:6d} " + " ".join(f"{x:9.2e}" for x in e) + "   "
              + " ".join(f"{o:5.2f}" for o in orders)
              + f"   (finest: dsigma {abs(last.tension - ref['tension']):.1e},"
              f" dp {abs(last.pressure - ref['pressure']):.1e})")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--degrees", default="3,4,5")
    ap.add_argument("--elements", default="8,16,32,64")
    args = ap.parse_args(argv)
    degrees = [int(p) for p in args.degrees.split(",")]
    elements = [int(n) for n in args.elements.split(",")]
    with threadpool_limits(1, "blas"):
        for c0 in (0.0, 0.7):
            table("prolate", 1.0, c0, degrees, elements)
        for case in STATIC_CASES:
            table(*case, degrees, elements)


if __name__ == "__main__":
    main()
