"""Cost of one Jacobian of the flow: the model's against forward differences, per solver.

    python benchmarks/bench_jacobian.py [--solver fem|spline|both] [--elements 48,64]
                                        [--scenes stomatocyte-l2,...]

Radau and BDF2 take a Jacobian of the flow at the start and whenever Newton fails. Forward
differences cost one velocity evaluation per DOF (the FEM's 4N free ones, the spline's 2n
control-point coordinates). The FEM's (:meth:`membrane_fem.relaxation.FemModel.jacobian`) is
the flow's and the slaved slip's exact linearisation; the spline's
(:meth:`spline_ref.relaxation.SplineModel.jacobian`, the slaved flows only) leaves out the
flow's terms of first order in its velocity and the slip's in its amplitude, and takes the
slip frame's derivative by differences of the frame alone. For each scene's start (material
mesh, the cross-code study's settings) it prints the seconds of each (the best of
``--repeat``), their ratio, and the relative difference of the two matrices (Frobenius; for
the FEM the differences' own noise is of this order).
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

#: scene -> the FEM's pressure setting (verification/studies/crosscode.py's fem_settings)
SETTINGS = {"stomatocyte-l2": "+slaved+convex+fastpoles",
            "stomatocyte-membrane": "P2/2+slaved+convex",
            "stomatocyte-stokes": "P2+slaved+convex"}


def _best(f, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = f()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> int:
    from threadpoolctl import threadpool_limits

    from membrane_fem import relaxation as FR
    from vesicle_common.integrators import fd_jacobian
    from vesicle_common.scenes import load

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--elements", default="48,64")
    ap.add_argument("--scenes", default=",".join(SETTINGS))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--solver", default="both", choices=("fem", "spline", "both"))
    args = ap.parse_args(argv)
    from spline_ref import relaxation as SR

    print(f"{'solver':<7} {'scene':<22} {'N':>4} {'DOFs':>5} {'model [s]':>10} "
          f"{'differences [s]':>16} {'ratio':>7} {'|J_m - J_d| / |J_d|':>20}")
    solvers = ("fem", "spline") if args.solver == "both" else (args.solver,)
    with threadpool_limits(limits=1, user_api="blas"):
        for name in args.scenes.split(","):
            if name not in SETTINGS:
                ap.error(f"unknown scene {name!r}: choose from {', '.join(SETTINGS)}")
            sc = load(name)
            sc = dataclasses.replace(sc, discretization=dataclasses.replace(
                sc.discretization, mesh="material"))
            for solver, el in ((s_, int(e)) for s_ in solvers for e in args.elements.split(",")):
                if solver == "fem":
                    m = FR.FemModel(sc, el, SETTINGS[name])
                else:
                    m = SR.SplineModel(dataclasses.replace(sc, discretization=dataclasses.replace(
                        sc.discretization, elements=el)), slip=True)
                y = m.y0

                def f(t, z):
                    return m.velocity(z)[0]

                tm, Jm = _best(lambda: m.jacobian(y), args.repeat)
                td, Jd = _best(lambda: fd_jacobian(f, 0.0, y, f(0.0, y)), 1)
                if Jm is None:
                    print(f"{solver:<7} {name:<22} {el:>4} {y.size:>5}  (the slip's Hessian "
                          f"is floored here: the model takes differences)")
                    continue
                err = np.linalg.norm(Jm - Jd) / np.linalg.norm(Jd)
                print(f"{solver:<7} {name:<22} {el:>4} {y.size:>5} {tm:>10.4f} {td:>16.3f} "
                      f"{td / tm:>7.0f} {err:>20.1e}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
