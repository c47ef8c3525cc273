"""The package's main job (``vesicle verify``): equilibrium shapes by every solver, side by side.

For now (the full report with convergence studies, dynamics and stability maps is the subject of a
later issue) it computes the canonical cases of :mod:`verification.cases` with each installed
solver, prints a table of e, tension and pressure with each solver's difference from the
reference solver, and writes into ``out``:

* ``summary.md``: the same table in Markdown,
* ``results.json``: every solver's full result dictionary per case,
* ``shapes.png``: the meridians of all cases, one panel each, every solver overlaid.

Every number written comes from this run. The verdict (PASS: every solve converged and agrees with
the reference to the tolerance stated) is printed and written; the exit status is 0 once the
report is written, or with ``strict`` 1 on FAIL.
"""
from __future__ import annotations

import importlib
import json
import os
import platform
import subprocess
import sys
import time

import numpy as np

from verification.cases import STATIC_CASES

#: (solver name, module, keyword arguments) run by the default job
SOLVERS = (
    ("reference", "verification.reference", {}),
    ("spline", "spline_ref.statics", {"elements": 64, "degree": 5}),
    ("fem", "membrane_fem.statics", {"elements": 64}),
)
#: agreement with the reference asked of the default resolutions (statics issues: 1e-8)
TOLERANCE = 1e-8


def _git_revision() -> str:
    try:
        here = os.path.dirname(os.path.abspath(__file__))
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here,
                             capture_output=True, text=True, timeout=5)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def _solve(module, kwargs, case):
    branch, v, c0 = case
    t0 = time.perf_counter()
    try:
        res = module.equilibrium(v, c0, branch, **kwargs)
    except ValueError as exc:
        return {"converged": False, "message": str(exc), "seconds": time.perf_counter() - t0}, None
    d = res.to_dict()
    d["seconds"] = time.perf_counter() - t0
    return d, res


def main(quick: bool = False, full: bool = False, out: str = "verification-report",
         strict: bool = False) -> int:
    os.makedirs(out, exist_ok=True)
    t_start = time.perf_counter()
    cases = STATIC_CASES[:3] if quick else STATIC_CASES
    solvers = []
    for name, modname, kwargs in SOLVERS:
        try:
            solvers.append((name, importlib.import_module(modname), kwargs))
        except ImportError as exc:
            print(f"[skip] solver {name}: {exc}", file=sys.stderr)
    results = {}
    shapes = {}
    n_total = len(cases) * len(solvers)
    k = 0
    for case in cases:
        key = f"{case[0]} v={case[1]} c0={case[2]}"
        results[key] = {}
        for name, module, kwargs in solvers:
            k += 1
            print(f"[{k}/{n_total}] {name:9s} {key}", file=sys.stderr, flush=True)
            d, res = _solve(module, kwargs, case)
            results[key][name] = d
            if res is not None and d.get("converged"):
                try:
                    u = np.linspace(0.0, 1.0, 400)
                    shapes[(key, name)] = res.sample(u)
                except Exception as exc:  # sampling is a convenience: never fail the run on it
                    print(f"  (no outline from {name}: {exc})", file=sys.stderr)

    ok = True
    head = ["case", "solver", "e", "|e - e_ref|", "tension", "pressure", "elements", "degree",
            "seconds", "converged"]
    rows = []
    for key, per in results.items():
        ref = per.get("reference", {})
        for name, d in per.items():
            e = d.get("energy")
            diff = ""
            if name != "reference" and ref.get("converged") and d.get("converged"):
                dd = abs(e - ref["energy"])
                diff = f"{dd:.1e}"
                ok &= dd < TOLERANCE
            ok &= bool(d.get("converged"))
            rows.append([key, name, f"{e:.12f}" if e is not None else "-", diff,
                         f"{d.get('tension', float('nan')):.8f}",
                         f"{d.get('pressure', float('nan')):.8f}",
                         str(d.get("elements", "")), str(d.get("degree", "")),
                         f"{d.get('seconds', 0):.2f}", str(d.get("converged"))])
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(head)]
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths))
    print(line)
    print("-" * len(line))
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)))
    wall = time.perf_counter() - t_start
    verdict = "PASS" if ok else "FAIL"
    print(f"\n{verdict}: every solve converged and agrees with the reference to {TOLERANCE:g} in e"
          if ok else f"\n{verdict}: see the table (tolerance {TOLERANCE:g} in e)")
    print(f"wall time {wall:.1f} s; report in {os.path.abspath(out)}")

    header = (f"package vesicle-relax, git {_git_revision()}, python {platform.python_version()}, "
              f"{platform.machine()} {os.cpu_count()} cores, wall {wall:.1f} s")
    with open(os.path.join(out, "summary.md"), "w") as fh:
        fh.write("# Equilibrium shapes: solvers against the reference\n\n")
        fh.write(header + "\n\n")
        fh.write("| " + " | ".join(head) + " |\n|" + "---|" * len(head) + "\n")
        for r in rows:
            fh.write("| " + " | ".join(r) + " |\n")
        fh.write(f"\n**{verdict}** (tolerance {TOLERANCE:g} in e = E / 8 pi kappa)\n")
    with open(os.path.join(out, "results.json"), "w") as fh:
        json.dump({"header": header, "tolerance": TOLERANCE, "results": results}, fh, indent=1,
                  default=float)
    _plot(shapes, list(results), [s[0] for s in solvers], os.path.join(out, "shapes.png"))
    return 0 if (ok or not strict) else 1


def _plot(shapes, keys, names, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3.6), squeeze=False)
    styles = {"reference": ("k", "-", 2.5), "spline": ("tab:blue", "--", 1.5),
              "fem": ("tab:orange", ":", 1.5)}
    for ax, key in zip(axes[0], keys):
        for name in names:
            if (key, name) not in shapes:
                continue
            r, z = shapes[(key, name)]
            zc = 0.5 * (np.max(z) + np.min(z))
            col, ls, lw = styles.get(name, ("gray", "-", 1))
            ax.plot(r, z - zc, color=col, ls=ls, lw=lw, label=name)
            ax.plot(-r, z - zc, color=col, ls=ls, lw=lw)
        ax.set_aspect("equal")
        ax.set_title(key, fontsize=9)
        ax.set_xlabel("r / R0")
        ax.set_ylabel("z / R0")
    axes[0][0].legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------ command line
def add_arguments(parser) -> None:
    """The options of ``vesicle verify`` (the CLI delegates them to this module)."""
    g = parser.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="a short run")
    g.add_argument("--full", action="store_true", help="the long studies too")
    parser.add_argument("--out", default="verification-report", help="output directory")
    parser.add_argument("--strict", action="store_true", help="exit 1 if any claim fails")


def main_from_args(args) -> int:
    """``vesicle verify`` with the options of :func:`add_arguments`."""
    return main(quick=args.quick, full=args.full, out=args.out, strict=args.strict)
