"""Cost of one evaluation of the FEM's slaved flow (the flow's velocity plus the slaved slip).

    python benchmarks/bench_slip.py [--elements 48,64] [--repeat 10]

The slaved stomatocytes spent most of their time in this evaluation while Radau's Jacobian was
forward differences, one per free DOF (at 64 elements, 226 Jacobians of 257 columns made 58000 of
the 88181 evaluations of stomatocyte-membrane, 2026-12-24); since then the model gives its exact
Jacobian on a material mesh (bench_jacobian.py), and this evaluation is the Newton iterations'.
For stomatocyte-membrane's start ("P2/2+slaved+convex") it prints the milliseconds of the
flow's velocity, of the slip and of both, with the slip's spacing functional assembled from the
curve's tables (the solver's path) and, as the baseline in the same run, by scikit-fem's forms
(the best of five batches each, the two alternating); then their ratio and the largest
difference of the two velocities; and the slip with its Hessian along straight lines
(``SlavedSlip.curvature = False``, the slip before 2026-12-25) beside the default's Hessian
along the constrained reparametrisations, which adds the constraints' Hessians and the
reparametrisations' second-order term.
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np


def _ms(f, repeat, batches=5):
    """Milliseconds per call: the best of ``batches`` batches of ``repeat`` calls (the machine's
    noise only adds time)."""
    f()
    best = np.inf
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(repeat):
            f()
        best = min(best, (time.perf_counter() - t0) / repeat)
    return 1e3 * best


def main(argv=None) -> int:
    from threadpoolctl import threadpool_limits

    from membrane_fem import functionals as fn
    from membrane_fem import relaxation as FR
    from vesicle_common.scenes import load

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--elements", default="48,64")
    ap.add_argument("--repeat", type=int, default=10)
    args = ap.parse_args(argv)
    sc = load("stomatocyte-membrane")
    sc = dataclasses.replace(sc, discretization=dataclasses.replace(sc.discretization,
                                                                    mesh="material"))
    tabulated = fn.spacing_penalty

    def forms(c, xx, scale=0.0, tab=None):  # the solver's former path
        P, g, Hs, gL = tabulated(c, xx, scale)
        return P, g, Hs.toarray(), gL

    def patched(obj, attr, value, f):  # f() with obj.attr = value, then restored
        old = getattr(obj, attr)
        setattr(obj, attr, value)
        try:
            return f()
        finally:
            setattr(obj, attr, old)

    def timed(sp, f):
        return patched(fn, "spacing_penalty", sp, f)

    def straight(slip, f):
        return patched(slip, "curvature", False, f)

    with threadpool_limits(limits=1, user_api="blas"):
        for el in [int(e) for e in args.elements.split(",") if e.strip()]:
            m = FR.FemModel(sc, el, "P2/2+slaved+convex")
            y = m.y0
            x = m.x(y)
            flow = _ms(lambda: m.op.velocity(x), args.repeat)
            # the two paths alternate batch by batch, so that a slow spell hits both
            best = {k: np.inf for k in ("st", "sf", "bt", "bf", "ss")}
            for _ in range(5):
                for key, sp, f in (("st", tabulated, lambda: m.slip(x)),
                                   ("sf", forms, lambda: m.slip(x)),
                                   ("bt", tabulated, lambda: m.velocity_slip(y)),
                                   ("bf", forms, lambda: m.velocity_slip(y)),
                                   ("ss", tabulated,
                                    lambda: straight(m.slip, lambda: m.slip(x)))):
                    best[key] = min(best[key], timed(sp, lambda: _ms(f, args.repeat, 1)))
            st, sf, bt, bf = best["st"], best["sf"], best["bt"], best["bf"]
            vt = m.velocity_slip(y)[0]
            vf = timed(forms, lambda: m.velocity_slip(y)[0])
            print(f"{el:3d} elements, {y.size} free DOFs: flow {flow:6.2f} ms | slip {st:6.2f} ms "
                  f"(forms {sf:6.2f}) | both {bt:6.2f} ms (forms {bf:6.2f}) | forms / tables "
                  f"{bf / bt:4.2f} | max |difference| / max |velocity| "
                  f"{np.abs(vt - vf).max() / np.abs(vf).max():.1e} | slip along straight "
                  f"lines {best['ss']:6.2f} ms (curved / straight {st / best['ss']:4.2f})",
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
