"""Run a study's independent cases through Dask (or serially) for the verification report.

A study (see :mod:`verification.studies`) gives ``cases(level) -> list[dict]`` and a pure
``run_case(case) -> dict``. :func:`run_sweep` evaluates ``run_case`` on every case

* on a local process cluster (``distributed.LocalCluster``, 2 workers x 1 thread) by default,
* on an existing Dask scheduler with ``scheduler="tcp://host:port"``,
* in a plain loop in this process with ``serial=True``,

and returns the results in the order of the cases. Every evaluation runs under
``threadpool_limits(1, "blas")``: the solvers' dense systems are small, and multithreaded BLAS is
10-70x slower on them with two processes on two cores (and a BLAS with another thread count
sums in another order: the limit must cover numpy's and scipy's OpenBLAS alike). Results are the same whichever way they
ran (:func:`same_results` compares two result lists, ignoring every key named ``seconds``, which
is where studies put wall times): every case starts from the same solver state
(:func:`reset_solver_state`), whatever ran before it in that process.

One cluster serves a whole report: open it with :func:`dask_client` (a context manager that also
closes it on error or Ctrl-C) and pass the client to :func:`run_sweep`.
"""
from __future__ import annotations

import contextlib
import importlib
import math
import sys
import time

#: workers and threads of the default local cluster (this machine has two cores)
LOCAL_WORKERS = 2


def reset_solver_state() -> None:
    """Forget the warm starts a solver keeps between calls in this process.

    The reference solver continues each new solve from the nearest point of a cached coarse path
    (``verification.reference.statics``), so its last digits depend on what this process solved
    before; a case's result would then depend on which cases ran before it on the same worker.
    Clearing that state before each case makes every case start from the same state whichever
    way it runs. (The other solvers' caches hold tables that depend on their key alone.)
    """
    ref = sys.modules.get("verification.reference.statics")
    if ref is not None:
        ref._solve.cache_clear()
        ref._PATHS.clear()


def evaluate(module_name: str, case: dict) -> dict:
    """``run_case(case)`` of the study module ``module_name`` with one BLAS thread, from a
    fresh solver state (:func:`reset_solver_state`); a dict."""
    import scipy.linalg  # noqa: F401  (loads scipy's own OpenBLAS, so that the limit covers it)
    from threadpoolctl import threadpool_limits

    module = importlib.import_module(module_name)
    reset_solver_state()
    with threadpool_limits(limits=1, user_api="blas"):
        return module.run_case(case)


@contextlib.contextmanager
def dask_client(scheduler: str | None = None, serial: bool = False, workers: int = LOCAL_WORKERS):
    """A ``distributed.Client`` for the sweeps (None with ``serial``); closed on exit.

    ``scheduler``: address of an existing scheduler (its workers must be able to import this
    package); otherwise a process-based ``LocalCluster`` with ``workers`` x 1 thread (its HTTP server on a free port).
    """
    if serial:
        yield None
        return
    import logging

    from distributed import Client, LocalCluster

    logging.getLogger("distributed").setLevel(logging.CRITICAL)  # failures are raised here
    cluster = None
    client = None
    try:
        if scheduler:
            client = Client(scheduler, timeout=30)
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   dashboard_address=":0", host="127.0.0.1",
                                   silence_logs=logging.CRITICAL)
            client = Client(cluster)
        yield client
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


class Progress:
    """A live ``done / total, elapsed`` line on stderr; silent when stderr is not a TTY."""

    def __init__(self, label: str, total: int, enabled: bool = True):
        self.label, self.total, self.done = label, total, 0
        self.enabled = enabled and sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self.show()

    def show(self):
        if self.enabled:
            dt = time.perf_counter() - self.t0
            sys.stderr.write(f"\r  {self.label}: {self.done}/{self.total} cases, {dt:5.1f} s")
            sys.stderr.flush()

    def step(self):
        self.done += 1
        self.show()

    def close(self):
        if self.enabled:
            sys.stderr.write("\n")
            sys.stderr.flush()


def run_sweep(study, level: str, scheduler: str | None = None, serial: bool = False,
              progress: bool = True, client=None) -> list[dict]:
    """``study.run_case`` over ``study.cases(level)``, results in case order (list of dicts).

    ``study``: a study module (or its name under ``verification.studies``). ``client``: an open
    ``distributed.Client`` to use (e.g. from :func:`dask_client`); without it a cluster is opened
    for this sweep alone (or ``scheduler`` is connected to, or with ``serial`` none is used).
    An exception raised by a case is raised here (with the case in the message).
    """
    if isinstance(study, str):
        study = importlib.import_module(f"verification.studies.{study}")
    module_name = study.__name__
    cases = list(study.cases(level))
    bar = Progress(getattr(study, "NAME", module_name), len(cases), enabled=progress)
    try:
        if serial and client is None:
            results = []
            for case in cases:
                results.append(_checked(evaluate, module_name, case))
                bar.step()
            return results
        if client is None:
            with dask_client(scheduler=scheduler) as own:
                return _run_on(own, module_name, cases, bar)
        return _run_on(client, module_name, cases, bar)
    finally:
        bar.close()


def _checked(fun, module_name, case):
    try:
        return fun(module_name, case)
    except Exception as exc:
        raise RuntimeError(f"{module_name}.run_case({case!r}) failed: "
                           f"{type(exc).__name__}: {exc}") from exc


def _run_on(client, module_name, cases, bar):
    from distributed import as_completed

    # pure=False: a case is evaluated once per sweep even when an identical one ran before
    futures = [client.submit(_checked, evaluate, module_name, case, pure=False) for case in cases]
    index = {f.key: i for i, f in enumerate(futures)}
    results = [None] * len(cases)
    try:
        for fut in as_completed(futures):
            results[index[fut.key]] = fut.result()
            bar.step()
    finally:
        for fut in futures:
            fut.cancel()
    return results


# ------------------------------------------------------------------------------ identity check
def same_results(a, b, ignore: tuple[str, ...] = ("seconds",)) -> bool:
    """True if ``a`` and ``b`` (nested lists / dicts / numbers) are equal ignoring ``ignore`` keys.

    Floats are compared exactly (NaN equals NaN): the runs must be bitwise reproducible.
    """
    return not differences(a, b, ignore)


def differences(a, b, ignore=("seconds",), path="") -> list[str]:
    """Paths at which ``a`` and ``b`` differ (empty list if identical); see :func:`same_results`."""
    if isinstance(a, dict) and isinstance(b, dict):
        keys = (set(a) | set(b)) - set(ignore)
        out = []
        for k in sorted(keys, key=str):
            if k not in a or k not in b:
                out.append(f"{path}/{k}: missing on one side")
            else:
                out += differences(a[k], b[k], ignore, f"{path}/{k}")
        return out
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{path}: lengths {len(a)} != {len(b)}"]
        out = []
        for i, (x, y) in enumerate(zip(a, b)):
            out += differences(x, y, ignore, f"{path}[{i}]")
        return out
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return []
    try:
        equal = bool(a == b)
    except Exception:  # e.g. arrays
        import numpy as np

        equal = bool(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True))
    return [] if equal else [f"{path}: {a!r} != {b!r}"]
