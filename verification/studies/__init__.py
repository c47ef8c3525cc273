"""The studies of the verification report, in report order (imported lazily).

A study is a module of this package with

    NAME: str, TITLE: str
    cases(level) -> list[dict]           level in {"quick", "default", "full"}; JSON-able dicts
    run_case(case) -> dict               pure, deterministic, JSON-able; wall times under "seconds"
    summarise(results, out) -> dict      figures (PNG + data) into out; returns
        {"figures": [{"file", "data", "caption"}], "tables": [{"caption", "columns", "rows"}],
         "claims": [{"claim", "measured", "tolerance", "pass"}], "markdown": str}

(the protocol: /work/briefs/studies.md; the runner: :mod:`verification.sweeps`). A study that is
not installed yet, or fails to import, becomes a section of the report that says so.
"""
from __future__ import annotations

import importlib

#: every study, in report order: statics, dynamics, cross-code, stability
STUDIES = ("statics", "phase", "rates", "scenes", "crossover", "crosscode", "stability")

LEVELS = ("quick", "default", "full")

#: the functions and names a study module must provide
PROTOCOL = ("NAME", "TITLE", "cases", "run_case", "summarise")


class StudyUnavailable(Exception):
    """The study module does not exist (yet) in this installation."""


def load(name: str):
    """The study module ``verification.studies.<name>``.

    Raises StudyUnavailable if it does not exist, and the import's own exception (or
    AttributeError for a missing protocol name) if it exists but is broken.
    """
    modname = f"{__name__}.{name}"
    try:
        module = importlib.import_module(modname)
    except ModuleNotFoundError as exc:
        if exc.name == modname:
            raise StudyUnavailable(f"study {name!r} is not in this installation") from None
        raise
    missing = [k for k in PROTOCOL if not hasattr(module, k)]
    if missing:
        raise AttributeError(f"study {name!r} lacks {', '.join(missing)}")
    return module


# ------------------------------------------------------------------------------ shared helpers
def fitted_order(x, errors, floor: float = 0.0, last: int = 3):
    """Least-squares slope s of log|error| against log x over the finest ``last`` points whose
    |error| is finite and above ``floor`` (the accuracy of the reference): error ~ x^s.

    Returns (s, n_used); s is NaN when fewer than two points qualify. For a ladder of element
    numbers the order of convergence is -s.
    """
    import numpy as np

    x = np.asarray(x, float)
    e = np.abs(np.asarray(errors, float))
    ok = np.isfinite(e) & (e > floor) & np.isfinite(x) & (x > 0)
    xs, es = x[ok], e[ok]
    order = np.argsort(xs)
    xs, es = xs[order][-last:], es[order][-last:]
    if len(xs) < 2:
        return float("nan"), int(len(xs))
    s = np.polyfit(np.log(xs), np.log(es), 1)[0]
    return float(s), int(len(xs))


def write_csv(path, rows: list[dict], columns=None) -> None:
    """rows (list of flat dicts) as CSV with a header; ``columns`` default: keys of the first row."""
    import csv

    columns = list(columns or (rows[0] if rows else []))
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)


# ------------------------------------------------------------------------------ failed cases
def case_label(case: dict) -> str:
    """A short ``key=value`` description of a case (without bulky or internal keys)."""
    from verification.sweeps import FAILED

    skip = {FAILED, "seconds", "kwargs", "module"}
    return ", ".join(f"{k}={v}" for k, v in case.items() if k not in skip
                     and isinstance(v, (str, int, float, bool, type(None))))


def split_failed(results):
    """(results that ran, FAIL claims naming each case whose run_case raised).

    A failed case is a result marked by :func:`verification.sweeps.failed_result`; each gets
    the claim "case ... ran" with the exception's one-line message as measured, so that a study
    summarises the other results and the report still shows the failure."""
    from verification.sweeps import FAILED

    ran, claims = [], []
    for r in results:
        if isinstance(r, dict) and FAILED in r:
            claims.append({"claim": f"case {case_label(r)} ran", "measured": r[FAILED],
                           "tolerance": None, "pass": False})
        else:
            ran.append(r)
    return ran, claims
