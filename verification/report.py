"""The package's main job (``vesicle verify``): the verification report.

``vesicle verify [--quick | --full] [--out DIR] [--strict] [--serial | --scheduler ADDRESS]``
writes into ``DIR`` (default ``verification-report``) a self-contained report:

* ``index.html``: a static page (no JavaScript, no external resources) with a header (package
  version, git revision, machine, date, wall time of each section), then one section per study:
  figures (PNG, relative links), tables, claims with PASS/FAIL and captions;
* one folder per section with its PNG figures and the data behind each (CSV or JSON);
* ``summary.md``: the claims and tables in Markdown; ``results.json``: every raw result;
* ``screenshot.png``: the page rendered by headless chromium, when chromium is installed
  (:mod:`verification.screenshot` also checks that every ``<img>`` is a valid PNG).

The first section computes the canonical cases of :mod:`verification.cases` with each installed
solver and compares e, tension and pressure with the reference solver (PASS: every solve
converged and agrees with the reference to TOLERANCE in e); the table is also printed. The
other sections are the studies of :mod:`verification.studies`, in that package's order; a study
that is not installed, or raises, becomes a section that says so (the report is still written).

Every case of every section runs through :mod:`verification.sweeps`: one Dask ``LocalCluster``
(2 worker processes x 1 thread) for the whole report by default, an existing scheduler with
``--scheduler``, or a plain loop with ``--serial``; the results do not depend on which. With a
cluster every section's cases are submitted at the start (:class:`verification.sweeps.Sweep`),
so the workers run later sections' cases while this process summarises earlier ones. A case
that raises does not fail its section: it is recorded as failed (the exception's one-line
message) and the study's summarise reports it as a FAIL claim and draws the other results.
After each section ``summary.md`` and ``results.json`` hold the sections done so far (verdict
INCOMPLETE), so an interrupted long run leaves what it did.
Every case's result is also stored as it arrives in ``DIR/cases`` (:class:`verification.sweeps.
CaseStore`). Every number written comes from this invocation, except with ``--resume``: then the
cases that an earlier invocation into the same ``DIR`` finished, with the same source code
(:func:`verification.sweeps.source_id`: the packages' files and the numerical libraries'
versions), are taken from that store and not run again; the header and each section say how many
cases were resumed and the source id. Use it to finish a ``--full`` run that was interrupted. The
exit status is 0 once the report is written, or with ``--strict`` 1 if any claim failed or a
present study raised.
"""
from __future__ import annotations

import datetime
import importlib
import importlib.util
import json
import os
import pathlib
import platform
import subprocess
import sys
import time
import traceback

import numpy as np

from verification.cases import STATIC_CASES
from vesicle_common.driver import json_default

NAME = "equilibrium"
TITLE = "Equilibrium shapes: every solver against the reference"

#: (solver name, module, keyword arguments) of the canonical comparison
SOLVERS = (
    ("reference", "verification.reference", {}),
    ("spline", "spline_ref.statics", {"elements": 64, "degree": 5}),
    ("fem", "membrane_fem.statics", {"elements": 64}),
)
#: agreement with the reference asked of the default resolutions (statics issues: 1e-8)
TOLERANCE = 1e-8
#: how the section times are measured (printed in the header of the page and the summary)
SECTION_TIMES = ("Section times: every section's cases are submitted at the start, so a "
                 "section's cases run on the workers while earlier sections are summarised; a "
                 "section's wall time is the time this process spent on it (waiting for its "
                 "cases still running, then summarising: writing its figures and tables), and the "
                 "sections' wall times add up to the total. Cases' run time: the sum of the wall "
                 "times of its cases where they ran.")
SECTION_TIMES_SERIAL = ("Section times (serial run): a section's wall time is that of running its "
                        "cases in this process and summarising them; the sections' wall times add "
                        "up to the total.")


def _git_revision() -> str:
    """Short git revision of the source: the package's own folder (editable install) or else the
    working directory (a checkout installed with ``pip install .``, where the installed copy is
    outside the repository); "unknown" if neither is a git checkout."""
    here = os.path.dirname(os.path.abspath(__file__))
    for where in (here, os.getcwd()):
        try:
            out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=where,
                                 capture_output=True, text=True, timeout=5)
            rev = out.stdout.strip()
            if out.returncode != 0 or not rev:
                continue
            dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                   cwd=where, capture_output=True, text=True, timeout=5).stdout
            origin = "" if where == here else " (of the working directory)"
            return rev + origin + (" (with uncommitted changes)" if dirty.strip() else "")
        except (OSError, subprocess.SubprocessError):
            continue
    return "unknown"


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("vesicle-relax")
    except Exception:
        return "unknown"


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


# ------------------------------------------------------------------------------ first section
# (a study in the sense of verification.studies, so that its solves run through the sweeps too)
def cases(level: str) -> list[dict]:
    """The canonical cases x installed solvers (quick: the first two, prolate and oblate at
    c0 = 0; the stomatocyte costs the FEM 10-25 s on this machine)."""
    chosen = STATIC_CASES[:2] if level == "quick" else STATIC_CASES
    out = []
    for branch, v, c0 in chosen:
        for name, modname, kwargs in SOLVERS:
            if importlib.util.find_spec(modname.split(".")[0]) is None:
                continue
            out.append({"branch": branch, "v": v, "c0": c0, "solver": name, "module": modname,
                        "kwargs": dict(kwargs)})
    return out


def run_case(case: dict) -> dict:
    """One canonical solve: the solver's result dict plus an outline (r, z at 400 values of u)."""
    module = importlib.import_module(case["module"])
    t0 = time.perf_counter()
    try:
        res = module.equilibrium(case["v"], case["c0"], case["branch"], **case["kwargs"])
    except ValueError as exc:
        return {"converged": False, "message": str(exc), "seconds": time.perf_counter() - t0}
    d = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in res.to_dict().items()}
    d = {k: v for k, v in d.items() if isinstance(v, (int, float, str, bool, type(None)))}
    d["seconds"] = time.perf_counter() - t0
    if d.get("converged"):
        try:
            r, z = res.sample(np.linspace(0.0, 1.0, 400))
            d["outline"] = {"r": [float(x) for x in r], "z": [float(x) for x in z]}
        except Exception as exc:  # an outline is a convenience: never fail the run on it
            d["outline_error"] = str(exc)
    return d


def _case_key(c):
    return f"{c['branch']} v={c['v']} c0={c['c0']}"


def summarise(results, out) -> dict:
    """Table of every canonical solve, the agreement claims and ``shapes.png``. ``results``:
    (case, result) pairs; a case whose run raised counts as not converged (with its message)."""
    from verification.sweeps import FAILED

    per = {}
    for c, d in results:
        if FAILED in d:
            d = {"converged": False, "message": f"raised {d[FAILED]}"}
        per.setdefault(_case_key(c), {})[c["solver"]] = d
    head = ["case", "solver", "e", "|e - e_ref|", "tension", "pressure", "elements", "degree",
            "seconds", "converged"]
    rows, claims = [], []
    for key, solv in per.items():
        ref = solv.get("reference", {})
        for name, d in solv.items():
            e = d.get("energy")
            diff = ""
            if name != "reference" and ref.get("converged") and d.get("converged"):
                dd = abs(e - ref["energy"])
                diff = f"{dd:.1e}"
                claims.append({"claim": f"{key}: {name} agrees with the reference in e",
                               "measured": float(f"{dd:.3e}"), "tolerance": TOLERANCE,
                               "pass": bool(dd < TOLERANCE)})
            elif name != "reference":
                claims.append({"claim": f"{key}: {name} converged",
                               "measured": str(d.get("message", "not converged")),
                               "tolerance": None, "pass": False})
            rows.append([key, name, f"{e:.12f}" if e is not None else "-", diff,
                         _fmt(d.get("tension"), ".8f"), _fmt(d.get("pressure"), ".8f"),
                         str(d.get("elements", "")), str(d.get("degree", "")),
                         f"{d.get('seconds', 0):.2f}", str(d.get("converged"))])
        if not ref.get("converged"):
            claims.append({"claim": f"{key}: the reference converged",
                           "measured": str(ref.get("message", "no")),
                           "tolerance": None, "pass": False})
    _plot(per, out / "shapes.png")
    outlines = {k: {n: d.get("outline") for n, d in s.items()} for k, s in per.items()}
    with open(out / "shapes.json", "w") as fh:
        json.dump(outlines, fh)
    return {"figures": [{"file": "shapes.png", "data": "shapes.json",
                         "caption": "Meridians of the canonical cases, every solver overlaid "
                                    "(centred at mid-height)."}],
            "tables": [{"caption": f"Canonical cases (reduced units: e = E / 8 pi kappa, tension "
                                   f"sigma R0^2/kappa, pressure p R0^3/kappa); tolerance "
                                   f"{TOLERANCE:g} in e", "columns": head, "rows": rows}],
            "claims": claims, "markdown": ""}


def _fmt(x, spec):
    return format(x, spec) if isinstance(x, (int, float)) and x is not None else "-"


def _print_table(table):
    head, rows = table["columns"], table["rows"]
    widths = [max(len(h), *(len(str(r[i])) for r in rows)) for i, h in enumerate(head)]
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths))
    print(line)
    print("-" * len(line))
    for r in rows:
        print("  ".join(str(c).ljust(w) for c, w in zip(r, widths)))


def _plot(per, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    keys = list(per)
    fig, axes = plt.subplots(1, len(keys), figsize=(3.2 * len(keys), 3.6), squeeze=False)
    styles = {"reference": ("k", "-", 2.5), "spline": ("tab:blue", "--", 1.5),
              "fem": ("tab:orange", ":", 1.5)}
    for ax, key in zip(axes[0], keys):
        for name, d in per[key].items():
            if not d.get("outline"):
                continue
            r, z = np.array(d["outline"]["r"]), np.array(d["outline"]["z"])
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


# ------------------------------------------------------------------------------ the report
def _section(name, title, level, runner, out_root, verbose):
    """Run one study; a dict with status ok / missing / failed, its summary and raw results.

    ``runner(module)`` returns the study's results in case order (a case that raised is a
    :func:`verification.sweeps.failed_result`, which the study's summarise reports as a FAIL
    claim). ``seconds``: the wall time of this call (waiting for the cases still running, then
    summarising); ``wait_seconds`` and ``summary_seconds`` split it."""
    from verification import studies
    from verification.sweeps import FAILED

    t0 = time.perf_counter()
    sec = {"name": name, "title": title, "status": "ok", "figures": [], "tables": [],
           "claims": [], "markdown": "", "message": "", "results": [], "cases": 0,
           "failed_cases": 0}
    try:
        module = sys.modules[__name__] if name == NAME else studies.load(name)
        sec["title"] = getattr(module, "TITLE", title)
        folder = out_root / name
        folder.mkdir(parents=True, exist_ok=True)
        if verbose:
            print(f"== {sec['title']}", file=sys.stderr, flush=True)
        # the cases the runner ran (a study's case list may change while a long run goes on,
        # e.g. a scene file added: the results are zipped with the cases that were submitted)
        cases = getattr(runner, "cases", None)
        cases = list(module.cases(level)) if cases is None else cases
        sec["cases"] = len(cases)
        results = runner(module)
        sec["results"] = results
        sec["failed_cases"] = sum(FAILED in r for r in results if isinstance(r, dict))
        t_sum = time.perf_counter()
        sec["wait_seconds"] = t_sum - t0
        summary = module.summarise(results if name != NAME else list(zip(cases, results)),
                                   folder)
        sec["summary_seconds"] = time.perf_counter() - t_sum
        for f in summary.get("figures", []):
            f = dict(f)
            for k in ("file", "data"):
                if f.get(k):
                    f[k] = f"{name}/{f[k]}"
            sec["figures"].append(f)
        sec["tables"] = list(summary.get("tables", []))
        sec["claims"] = [dict(c, **{"pass": bool(c.get("pass"))})
                         for c in summary.get("claims", [])]
        sec["markdown"] = summary.get("markdown", "") or ""
    except studies.StudyUnavailable as exc:
        sec.update(status="missing", message=str(exc))
    except Exception as exc:
        sec.update(status="failed", message=f"{type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc(limit=6))
        if verbose:
            print(f"   section {name} failed: {type(exc).__name__}: {exc}", file=sys.stderr)
    sec["seconds"] = time.perf_counter() - t0
    return sec


def _load() -> str:
    try:
        return "{:.1f} {:.1f} {:.1f}".format(*os.getloadavg())
    except OSError:
        return "unknown"


def header_info(level, wall=None, mode="local cluster") -> dict:
    return {"package": "vesicle-relax", "version": _version(), "git": _git_revision(),
            "python": platform.python_version(), "platform": platform.platform(),
            "machine": platform.machine(), "cpu": _cpu_model(), "cpus": os.cpu_count(),
            "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "level": level, "runner": mode, "wall_seconds": wall, "load": _load(),
            "command": "vesicle verify " + " ".join(sys.argv[2:]) if len(sys.argv) > 1 and
                       sys.argv[1] == "verify" else "verification.report.main"}


def main(quick: bool = False, full: bool = False, out: str = "verification-report",
         strict: bool = False, serial: bool = False, scheduler: str | None = None,
         quiet: bool = False, studies_only=None, screenshot: bool = True,
         resume: bool = False) -> int:
    """Write the report into ``out``; see the module docstring. ``studies_only``: names of the
    studies to run (default: all of :data:`verification.studies.STUDIES`), for tests.
    ``resume``: take the cases stored in ``out/cases`` by an earlier invocation of the same
    source instead of running them."""
    from verification import html, studies, sweeps

    level = "quick" if quick else ("full" if full else "default")
    out_root = pathlib.Path(out)
    out_root.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    load_start = _load()
    mode = "serial" if serial else (f"scheduler {scheduler}" if scheduler else
                                    f"local cluster ({sweeps.LOCAL_WORKERS} processes x 1 thread)")
    names = [NAME] + [s for s in studies.STUDIES if studies_only is None or s in studies_only]
    sections = []
    store = sweeps.CaseStore(out_root / "cases")
    if not quiet and resume:
        print(f"resuming from {out_root / 'cases'} (source id {store.source})", file=sys.stderr)
    with sweeps.dask_client(scheduler=scheduler, serial=serial) as client:
        # every section's cases are submitted before the first is waited for (with a cluster),
        # so the workers run the later sections' cases while this process summarises
        pending = {}
        for name in names:
            try:
                module = (importlib.import_module("verification.report") if name == NAME
                          else studies.load(name))
                pending[name] = sweeps.Sweep(module, level, client=client, progress=not quiet,
                                             store=store, resume=resume)
            except Exception as exc:        # reported by _section (missing or failed)
                pending[name] = exc

        def runner_for(name):
            def runner(module):
                p = pending[name]
                if isinstance(p, Exception):
                    raise p
                return p.results()
            if isinstance(pending[name], sweeps.Sweep):
                runner.cases = pending[name].cases
            return runner

        for name in names:
            sec = _section(name, name, level, runner_for(name), out_root, not quiet)
            p = pending[name]
            if isinstance(p, sweeps.Sweep):
                p.cancel()                 # a failed section's cases stop occupying the workers
                sec["case_seconds"] = float(sum(t for t in p.case_seconds if t is not None))
                sec["resumed_cases"] = int(sum(p.resumed))
            sections.append(sec)
            if name == NAME and sec["tables"]:
                _print_table(sec["tables"][0])
            if len(sections) < len(names):     # a long run leaves what it has done so far
                _write_partial(out_root, level, mode, t_start, load_start, serial, sections,
                               len(names), store, resume)
    wall = time.perf_counter() - t_start
    head = header_info(level, wall, mode)
    head["load"] = f"at start {load_start}, at end {head['load']} (1, 5, 15 min averages)"
    head["section_times"] = SECTION_TIMES_SERIAL if serial else SECTION_TIMES
    head.update(_store_info(store, resume, sections))

    shot = {"status": "skipped", "message": "screenshot not requested"}
    from verification import screenshot as shotmod

    browser = shotmod.find_chromium() if screenshot else None
    html.write_index(out_root, head, sections, screenshot="screenshot.png" if browser else None)
    if screenshot:
        if browser is None:
            shot = {"status": "skipped", "message": "screenshot skipped: chromium not found"}
        else:
            t_shot = time.perf_counter()
            shot = shotmod.check(out_root / "index.html", out_root / "screenshot.png",
                                 browser=browser)
            shot["seconds"] = time.perf_counter() - t_shot
        if not quiet or shot["status"] == "failed":
            print(shot["message"], file=sys.stderr)

    ok = all(c["pass"] for s in sections for c in s["claims"])
    ok &= all(s["status"] != "failed" for s in sections)
    ok &= shot["status"] != "failed"
    verdict = "PASS" if ok else "FAIL"
    _write_summary(out_root / "summary.md", head, sections, shot, verdict)
    with open(out_root / "results.json", "w") as fh:
        json.dump({"header": head, "verdict": verdict, "screenshot": shot,
                   "tolerance_equilibrium": TOLERANCE, "sections": sections}, fh, indent=1,
                  default=json_default)
    n_claims = sum(len(s["claims"]) for s in sections)
    n_fail = sum(not c["pass"] for s in sections for c in s["claims"])
    print(f"\n{verdict}: {n_claims - n_fail}/{n_claims} claims pass; sections: "
          + ", ".join(f"{s['name']} {s['status']} {s['seconds']:.1f} s" for s in sections))
    for s in sections:
        for c in s["claims"]:
            if not c["pass"]:
                print(f"  FAIL [{s['name']}] {c['claim']}: measured {c['measured']}")
    total = time.perf_counter() - t_start
    print(f"wall time {wall:.1f} s (sections), {total:.1f} s with the screenshot and files; "
          f"load average {_load()}; report in {out_root.resolve()}/index.html")
    return 0 if (ok or not strict) else 1





def _store_info(store, resume, sections) -> dict:
    """The header's account of the case store: source id, and how many cases were resumed."""
    n = sum(s.get("resumed_cases", 0) for s in sections)
    total = sum(s.get("cases", 0) for s in sections)
    if not resume:
        text = (f"every case ran in this invocation (source id {store.source}; results stored "
                f"in cases/ for --resume)")
    else:
        text = (f"--resume: {n} of {total} cases taken from cases/, computed by an earlier "
                f"invocation of the same source (id {store.source}); the others ran in this one")
    return {"source_id": store.source, "resumed_cases": n, "cases_note": text}


def _write_partial(out_root, level, mode, t_start, load_start, serial, sections, total,
                   store=None, resume=False):
    """summary.md and results.json of the sections done so far, verdict INCOMPLETE (the
    complete report overwrites them)."""
    head = header_info(level, time.perf_counter() - t_start, mode)
    head["load"] = f"at start {load_start}, now {head['load']} (1, 5, 15 min averages)"
    head["section_times"] = SECTION_TIMES_SERIAL if serial else SECTION_TIMES
    if store is not None:
        head.update(_store_info(store, resume, sections))
    verdict = f"INCOMPLETE ({len(sections)} of {total} sections done)"
    shot = {"status": "skipped", "message": "not yet taken (the report is incomplete)"}
    _write_summary(out_root / "summary.md", head, sections, shot, verdict)
    with open(out_root / "results.json", "w") as fh:
        json.dump({"header": head, "verdict": verdict, "screenshot": shot,
                   "tolerance_equilibrium": TOLERANCE, "sections": sections}, fh, indent=1,
                  default=json_default)


def _md_cell(x):
    return str(x).replace("|", "\\|")


def _write_summary(path, head, sections, shot, verdict):
    L = ["# Verification report", "",
         f"vesicle-relax {head['version']}, git {head['git']}; {head['platform']}, "
         f"{head['cpus']} CPUs ({head['cpu']}); python {head['python']}; {head['date']}; "
         f"level {head['level']}, {head['runner']}; wall {head['wall_seconds']:.1f} s; "
         f"load average {head['load']}.", "",
         f"**{verdict}**: {sum(c['pass'] for s in sections for c in s['claims'])} of "
         f"{sum(len(s['claims']) for s in sections)} claims pass.", "",
         head.get("section_times", ""), "", head.get("cases_note", ""), "",
         "| section | status | cases | resumed cases | failed cases | wall (s) | of which "
         "summary (s) | cases' run time (s) | claims passed |",
         "|---|---|---|---|---|---|---|---|---|"]
    for s in sections:
        L.append(f"| {s['title']} | {s['status']} | {s['cases']} | {s.get('resumed_cases', 0)} | "
                 f"{s.get('failed_cases', 0)} | "
                 f"{s['seconds']:.1f} | {_fmt(s.get('summary_seconds'), '.1f')} | "
                 f"{_fmt(s.get('case_seconds'), '.1f')} | "
                 f"{sum(c['pass'] for c in s['claims'])}/{len(s['claims'])} |")
    L += ["", f"Headless-browser check: {shot['message']}", ""]
    for s in sections:
        L += [f"## {s['title']}", "", f"Wall time {s['seconds']:.1f} s, {s['cases']} cases.", ""]
        if s["status"] != "ok":
            L += [f"**{s['status'].upper()}**: {s['message']}", ""]
            continue
        if s["claims"]:
            L += ["| claim | measured | tolerance | verdict |", "|---|---|---|---|"]
            for c in s["claims"]:
                tol = "" if c.get("tolerance") is None else f"{c['tolerance']:g}"
                L.append(f"| {_md_cell(c['claim'])} | {_md_cell(c['measured'])} | {tol} | "
                         f"{'PASS' if c['pass'] else 'FAIL'} |")
            L.append("")
        for t in s["tables"]:
            L += [f"{t['caption']}:", "", "| " + " | ".join(map(_md_cell, t["columns"])) + " |",
                  "|" + "---|" * len(t["columns"])]
            L += ["| " + " | ".join(map(_md_cell, r)) + " |" for r in t["rows"]]
            L.append("")
        for f in s["figures"]:
            L.append(f"- figure `{f['file']}` (data `{f.get('data', '')}`): {f.get('caption', '')}")
        if s["figures"]:
            L.append("")
        if s["markdown"]:
            L += [s["markdown"], ""]
    with open(path, "w") as fh:
        fh.write("\n".join(L) + "\n")


# ------------------------------------------------------------------------------ command line
def add_arguments(parser) -> None:
    """The options of ``vesicle verify`` (the CLI delegates them to this module)."""
    g = parser.add_mutually_exclusive_group()
    g.add_argument("--quick", action="store_true", help="a short run (< 2 min on 2 cores)")
    g.add_argument("--full", action="store_true", help="the long studies too")
    parser.add_argument("--out", default="verification-report", help="output directory")
    parser.add_argument("--strict", action="store_true", help="exit 1 if any claim fails")
    r = parser.add_mutually_exclusive_group()
    r.add_argument("--serial", action="store_true", help="run every case in this process")
    r.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler (e.g. tcp://127.0.0.1:8786)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    parser.add_argument("--resume", action="store_true",
                        help="take the cases an earlier (interrupted) invocation into the same "
                             "--out folder finished with the same source code, run the rest")


def main_from_args(args) -> int:
    """``vesicle verify`` with the options of :func:`add_arguments`."""
    return main(quick=args.quick, full=args.full, out=args.out, strict=args.strict,
                serial=getattr(args, "serial", False), scheduler=getattr(args, "scheduler", None),
                quiet=getattr(args, "quiet", False), resume=getattr(args, "resume", False))
