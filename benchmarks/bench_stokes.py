"""Benchmark of the bulk fluid: single-layer assembly time against elements, and the wall time of
the coupled stomatocyte relaxation to a relative energy error of 1e-6.

Assembly: best of ``--repeats`` (wall and CPU) of A + C (``SingleLayer.matrix`` and
``coupling``) and of the whole ``flow_bulk_damping`` (A, C, volume flux, deflated Cholesky solve)
on the unit sphere, with the geometry-independent tables cached as in a time step (one BLAS
thread, as in the relaxation driver). Goal: < 30 ms at 64 elements.

Relaxation: the shipped scene (default ``stomatocyte-membrane-stokes``) is run once as a
REFERENCE with tighter settings (rtol 1e-9 (``--ref-rtol``), atol 1e-12, energy_tol 1e-10) at
the same resolution (at rtol 1e-10 the Newton iterates reach the round-off floor of the
velocity: 1484 of 3247 attempts rejected and > 40 min for 25 s of the relaxation, measured); e_ref is its final energy (so the error measured is relaxation plus integration
error, not the spatial discretisation error). t* is the first output time of the reference at
which |e(t) - e_ref| <= 1e-6 |e_ref|. The TIMED run is the scene exactly as shipped, stopped at
t* (``until = t*``): its wall time from the scene file to the end (initial equilibrium solve
included, reported separately) is the number, and its own |e(t*) - e_ref| / |e_ref| is checked.
Goal: < 60 s.

    python benchmarks/bench_stokes.py [--scene stomatocyte-membrane-stokes] [--skip-relax]
        [--t-star 1.55 --e-ref 1.9864556246 (reuse a reference run)]
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
from threadpoolctl import threadpool_limits


def assembly_table(elements=(8, 16, 32, 64), degrees=(4, 5), repeats=7):
    """Rows (degree, elements, A+C wall ms, A+C cpu ms, D wall ms, D cpu ms)."""
    from spline_ref.basis import SplineBasis
    from spline_ref.dynamics import unit_sphere
    from spline_ref.stokes import flow_bulk_damping, single_layer

    def best(f):
        w = c = np.inf
        for _ in range(repeats):
            t0, c0 = time.perf_counter(), time.process_time()
            f()
            w, c = min(w, time.perf_counter() - t0), min(c, time.process_time() - c0)
        return 1e3 * w, 1e3 * c

    rows = []
    with threadpool_limits(1, "blas"):
        for p in degrees:
            for n in elements:
                b = SplineBasis(n, p)
                sl = single_layer(b)
                P = unit_sphere(b)
                flow_bulk_damping(b, P)  # build the cached tables
                ac = best(lambda: (sl.matrix(P), sl.coupling(P)))
                d = best(lambda: flow_bulk_damping(b, P))
                rows.append((p, n, *ac, *d))
    return rows


def relaxation_benchmark(name="stomatocyte-membrane-stokes", tol=1e-6, t_star=None, e_ref=None,
                         ref_rtol=1e-9):
    """dict: reference final energy, t*, timed run's wall (and CPU) time and its energy error.
    ``t_star`` (s) and ``e_ref`` given: the reference run is skipped (values of an earlier
    reference run)."""
    from spline_ref import relaxation
    from vesicle_common.scenes import load

    sc = load(name)
    tau = sc.viscous_time()
    ref_sc = dataclasses.replace(sc, integrator=dataclasses.replace(
        sc.integrator, rtol=ref_rtol, atol=1e-3 * ref_rtol, energy_tol=1e-10, max_wall=3600.0))
    import tempfile
    from pathlib import Path

    ref = {"status": "skipped (t_star and e_ref given)", "energy_identity_error": None}
    ref_wall = None
    if t_star is None or e_ref is None:
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            ref = relaxation.run(ref_sc, out=Path(d) / "ref", quiet=True)
            ref_wall = time.perf_counter() - t0
            tr = np.load(Path(d) / "ref" / "trajectory.npz")
            e_ref = float(tr["e"][-1])
            err = np.abs(tr["e"] - e_ref) / abs(e_ref)
            k = int(np.argmax(err <= tol))
            t_star = float(tr["times_s"][k])
    timed_sc = dataclasses.replace(sc, integrator=dataclasses.replace(sc.integrator,
                                                                      until=t_star))
    t0, c0 = time.perf_counter(), time.process_time()
    run = relaxation.run(timed_sc, out=False, quiet=True)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    eq_s = run.get("initial", {}).get("equilibrium", {}).get("seconds")
    return {"scene": name, "reference_status": ref["status"], "reference_wall_s": ref_wall,
            "reference_energy_identity": ref["energy_identity_error"], "e_ref": e_ref,
            "t_star_s": t_star, "t_star_reduced": t_star / tau, "timed_status": run["status"],
            "timed_wall_s": wall, "timed_cpu_s": cpu, "timed_initial_equilibrium_s": eq_s,
            "timed_error": abs(run["final_energy"] - e_ref) / abs(e_ref),
            "timed_steps": run["steps"], "timed_nfev": run["nfev"],
            "timed_energy_identity": run["energy_identity_error"]}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="stomatocyte-membrane-stokes")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--elements", default="8,16,32,64")
    ap.add_argument("--degrees", default="4,5")
    ap.add_argument("--skip-relax", action="store_true")
    ap.add_argument("--t-star", type=float, default=None,
                    help="t* in s from an earlier reference run (skips the reference)")
    ap.add_argument("--e-ref", type=float, default=None, help="e_ref of that reference run")
    ap.add_argument("--ref-rtol", type=float, default=1e-9, help="rtol of the reference run")
    args = ap.parse_args(argv)
    rows = assembly_table(tuple(map(int, args.elements.split(","))),
                          tuple(map(int, args.degrees.split(","))), args.repeats)
    print("single-layer assembly (unit sphere, tables cached, 1 BLAS thread, best of "
          f"{args.repeats}); goal < 30 ms at 64 elements")
    print(f"{'degree':>6} {'elements':>8} {'A+C wall':>10} {'A+C cpu':>9} {'D_st wall':>10} "
          f"{'D_st cpu':>9}   [ms]")
    for p, n, aw, ac, dw, dc in rows:
        print(f"{p:6d} {n:8d} {aw:10.2f} {ac:9.2f} {dw:10.2f} {dc:9.2f}")
    if args.skip_relax:
        return 0
    r = relaxation_benchmark(args.scene, t_star=args.t_star, e_ref=args.e_ref,
                             ref_rtol=args.ref_rtol)
    print(f"\ncoupled relaxation '{r['scene']}' to |e - e_ref| <= 1e-6 |e_ref| (goal < 60 s)")
    for k, v in r.items():
        print(f"  {k:30s} {v:.6g}" if isinstance(v, float) else f"  {k:30s} {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
