"""Benchmark of the bulk fluid: single-layer assembly time against elements, and the wall time of
the coupled stomatocyte relaxation to a relative energy error of 1e-6.

Assembly: best of ``--repeats`` (wall and CPU) of A + C (``SingleLayer.matrix`` and
``coupling``) and of the whole ``flow_bulk_damping`` (A, C, volume flux, deflated Cholesky solve)
on the unit sphere, with the geometry-independent tables cached as in a time step (one BLAS
thread, as in the relaxation driver). Goal: < 30 ms at 64 elements.

Relaxation: the energy error of the shipped scene (default ``stomatocyte-membrane-stokes``) is
measured against e_ref, by default (``--e-ref-kind exact``) the reference solver's equilibrium
energy of the relaxed shape (verification.reference: the scene's branch and reduced volume at its
flow's c0; for the default scene the c0 = 0 stomatocyte at v = 0.55, e = 1.98383421384), so the
error is relaxation, integration AND spatial discretisation error. A PROBE run of the scene as
shipped (to its own equilibrium stop) gives t*, its first output time with
|e(t) - e_ref| <= 1e-6 |e_ref| (if it never gets there the bench says so and prints the smallest
error). The TIMED run is the scene exactly as shipped, stopped at t* (``until = t*``): its wall
time from the scene file to the end (initial equilibrium solve included, reported separately)
is the number, and its own |e(t*) - e_ref| / |e_ref| is checked. Goal: < 60 s.
``--e-ref-kind discrete``: e_ref is the final energy of a tighter run of the same scene (rtol
``--ref-rtol``, atol 1e-3 rtol, energy_tol 1e-10), i.e. the error without the spatial part.
``--t-star`` with ``--e-ref``: reuse the values of an earlier probe or reference run.

Measured (2026-12-21, a7b6ba6, load ~1.5-2.5): assembly at 64 elements 12.5 ms (degree 4) and
15.4 ms (degree 5) for A + C, 13.3 and 16.6 ms for D_st; the probe reaches 1e-6 of the exact
energy at t* = 0.75 s (its own stop at 1.05 s, 3.2e-7 above it); the timed run 40.8 s wall,
40.7 s CPU, 195 steps, 4193 f evaluations, error 6.7e-7, energy identity 9.3e-10 (at load ~3:
54 s wall, 41 s CPU). Before the relaxations started from polished equilibria
(spline_ref.statics, polish) the scene's initial c0 = 0.2 stomatocyte was 1.2e-3 too high in
energy; it took ~20 s of simulated time to relax and stalled 1.3e-6 above the exact energy.

    python benchmarks/bench_stokes.py [--scene stomatocyte-membrane-stokes] [--skip-relax]
        [--e-ref-kind exact|discrete] [--t-star T --e-ref E (reuse an earlier run)]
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


def exact_energy(sc) -> float:
    """The reference solver's equilibrium energy of the scene's relaxed shape: its initial branch
    and reduced volume at the flow's c0 (the scenes quench c0 or release the volume; a scene
    whose volume is released relaxes elsewhere and has no such reference)."""
    from verification.reference import equilibrium

    if not sc.physics.constrain_volume:
        raise ValueError(f"{sc.name}: the volume is released, no reference equilibrium energy")
    ini = sc.initial
    return float(equilibrium(ini.reduced_volume, sc.physics.c0, ini.branch).to_dict()["energy"])


def _first_within(tr, e_ref, tol):
    err = np.abs(np.asarray(tr["e"]) - e_ref) / abs(e_ref)
    hit = np.flatnonzero(err <= tol)
    return (float(tr["times_s"][hit[0]]) if hit.size else None), float(err.min())


def relaxation_benchmark(name="stomatocyte-membrane-stokes", tol=1e-6, t_star=None, e_ref=None,
                         ref_rtol=1e-9, kind="exact"):
    """dict: e_ref, t*, the timed run's wall (and CPU) time and its energy error (module doc).
    ``t_star`` (s) and ``e_ref`` given: the probe / reference run is skipped."""
    import tempfile
    from pathlib import Path

    from spline_ref import relaxation
    from vesicle_common.scenes import load

    if kind not in ("exact", "discrete"):
        raise ValueError(f"e-ref kind must be exact or discrete, got {kind!r}")
    sc = load(name)
    tau = sc.viscous_time()
    probe = {"status": "skipped (t_star and e_ref given)", "energy_identity_error": None}
    probe_wall, smallest = None, None
    if t_star is None or e_ref is None:
        run_sc = sc
        if kind == "exact":
            e_ref = exact_energy(sc)
        else:
            run_sc = dataclasses.replace(sc, integrator=dataclasses.replace(
                sc.integrator, rtol=ref_rtol, atol=1e-3 * ref_rtol, energy_tol=1e-10,
                max_wall=3600.0))
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            probe = relaxation.run(run_sc, out=Path(d) / "probe", quiet=True)
            probe_wall = time.perf_counter() - t0
            tr = np.load(Path(d) / "probe" / "trajectory.npz")
            if kind == "discrete":
                e_ref = float(tr["e"][-1])
            t_star, smallest = _first_within(tr, e_ref, tol)
    out = {"scene": name, "e_ref_kind": kind, "e_ref": e_ref, "probe_status": probe["status"],
           "probe_wall_s": probe_wall, "probe_energy_identity": probe["energy_identity_error"],
           "probe_smallest_error": smallest, "t_star_s": t_star}
    if t_star is None:
        out["timed_status"] = f"not run: the probe never came within {tol:g} of e_ref"
        return out
    timed_sc = dataclasses.replace(sc, integrator=dataclasses.replace(sc.integrator,
                                                                      until=t_star))
    t0, c0 = time.perf_counter(), time.process_time()
    run = relaxation.run(timed_sc, out=False, quiet=True)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    eq_s = run.get("initial", {}).get("equilibrium", {}).get("seconds")
    out.update({"t_star_reduced": t_star / tau, "timed_status": run["status"],
                "timed_wall_s": wall, "timed_cpu_s": cpu, "timed_initial_equilibrium_s": eq_s,
                "timed_error": abs(run["final_energy"] - e_ref) / abs(e_ref),
                "timed_steps": run["steps"], "timed_nfev": run["nfev"],
                "timed_energy_identity": run["energy_identity_error"],
                "timed_energy_identity_body": run.get("energy_identity_error_body")})
    return out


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
    ap.add_argument("--ref-rtol", type=float, default=1e-9,
                    help="rtol of the reference run (--e-ref-kind discrete)")
    ap.add_argument("--e-ref-kind", default="exact", choices=("exact", "discrete"),
                    help="e_ref: the reference solver's equilibrium energy (exact, default) or "
                         "the final energy of a tighter run of the scene (discrete)")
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
                             ref_rtol=args.ref_rtol, kind=args.e_ref_kind)
    print(f"\ncoupled relaxation '{r['scene']}' to |e - e_ref| <= 1e-6 |e_ref|, e_ref "
          f"{r['e_ref_kind']} (goal < 60 s)")
    for k, v in r.items():
        print(f"  {k:30s} {v:.6g}" if isinstance(v, float) else f"  {k:30s} {v}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
