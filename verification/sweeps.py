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

A case that raises does not stop its sweep: its result is recorded as failed
(:func:`failed_result`: the case's keys and :data:`FAILED` = the exception's one-line message),
the other cases still run, and the study's ``summarise`` gets every result in case order.

One cluster serves a whole report: open it with :func:`dask_client` (a context manager that also
closes it on error or Ctrl-C) and pass the client to :func:`run_sweep`, or make a :class:`Sweep`
per study (which submits its cases at once) and collect them later, as the report does.

Nothing is lost when a long sweep is interrupted: with a :class:`CaseStore` every result is
written to disk as soon as it arrives, and a later sweep with ``resume=True`` takes the stored
results of the same cases computed by the same source code (:func:`source_id`) instead of running
them again; only the cases that did not finish, or failed, run. A stored result is the pickled
result itself, so a resumed sweep returns exactly what a fresh one would (the cases are
independent of each other and of their order, :func:`reset_solver_state`).
"""
from __future__ import annotations

import contextlib
import datetime
import hashlib
import importlib
import importlib.util
import json
import math
import os
import pickle
import sys
import time
from pathlib import Path

#: workers and threads of the default local cluster (this machine has two cores)
LOCAL_WORKERS = 2
#: Dask's comm timeouts for the sweeps (its defaults are 30 s). On a starved machine (a report
#: run under ``nice`` beside four busy processes on two cores, 2026-12-22) the scheduler's event
#: loop missed the 30 s limits: the client lost its scheduler connection and Dask cancelled every
#: submitted case ("scheduler-connection-lost"), so each became a failed case at 0 s
COMM_TIMEOUTS = {"distributed.comm.timeouts.connect": "300s",
                 "distributed.comm.timeouts.tcp": "600s"}
#: how often a case whose future Dask cancelled (not this module: a lost connection, a restarted
#: worker) is submitted again before it is recorded as failed; the cases are pure and their
#: results do not depend on where or how often they ran
RESUBMISSIONS = 2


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

    import dask

    logging.getLogger("distributed").setLevel(logging.CRITICAL)  # failures are raised here
    cluster = None
    client = None
    timeouts = dask.config.set(COMM_TIMEOUTS)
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
        timeouts.__exit__(None, None, None)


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


# ------------------------------------------------------------------------------ failed cases
#: the key that marks a case whose ``run_case`` raised (its value: the one-line message)
FAILED = "case_failed"


def one_line(exc: BaseException) -> str:
    """``"TypeName: first line of the message"``."""
    text = str(exc).strip()
    return f"{type(exc).__name__}: {text.splitlines()[0]}" if text else type(exc).__name__


def failed_result(case: dict, exc: BaseException, seconds: float | None = None) -> dict:
    """The result recorded for a case that raised: the case's keys, ``FAILED``: the exception's
    one-line message, and ``seconds``. Deterministic (the identity check ignores ``seconds``)."""
    return {**case, FAILED: one_line(exc), "seconds": seconds}


def is_failed(result) -> bool:
    """True for a result recorded by :func:`failed_result`."""
    return isinstance(result, dict) and FAILED in result


def _timed(module_name: str, case: dict, raise_errors: bool = False):
    """(result, wall seconds) of :func:`evaluate`; a case that raises gives its
    :func:`failed_result` (or, with ``raise_errors``, a RuntimeError naming the case)."""
    t0 = time.perf_counter()
    try:
        res = evaluate(module_name, case)
    except Exception as exc:
        if raise_errors:
            raise RuntimeError(f"{module_name}.run_case({case!r}) failed: {one_line(exc)}") \
                from exc
        res = failed_result(case, exc, time.perf_counter() - t0)
    return res, time.perf_counter() - t0


# ------------------------------------------------------------------------------ stored cases
#: the packages whose source makes a result (their .py and .toml files are hashed by source_id)
SOURCE_PACKAGES = ("spline_ref", "membrane_fem", "vesicle_common", "verification")
#: libraries whose version is part of the source id (another version may change the last bits)
SOURCE_LIBRARIES = ("numpy", "scipy", "scikit-fem")


def source_id() -> str:
    """A hash of everything a case's result depends on: the source files (``*.py``, ``*.toml``)
    of :data:`SOURCE_PACKAGES` as imported, the Python version and the versions of
    :data:`SOURCE_LIBRARIES`. Two runs with the same id compute the same results."""
    from importlib.metadata import PackageNotFoundError, version

    h = hashlib.sha256()
    h.update(f"python {sys.version}\n".encode())
    for lib in SOURCE_LIBRARIES:
        try:
            v = version(lib)
        except PackageNotFoundError:
            v = "absent"
        h.update(f"{lib} {v}\n".encode())
    for name in SOURCE_PACKAGES:
        spec = importlib.util.find_spec(name)
        if spec is None or not spec.submodule_search_locations:
            h.update(f"{name} absent\n".encode())
            continue
        root = Path(list(spec.submodule_search_locations)[0])
        files = sorted(p for ext in ("*.py", "*.toml") for p in root.rglob(ext)
                       if "__pycache__" not in p.parts)
        for p in files:
            h.update(f"{name}/{p.relative_to(root).as_posix()}\n".encode())
            h.update(hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()[:16]


def case_key(module_name: str, case: dict) -> str:
    """The file name of a case in a :class:`CaseStore`: a hash of its study module and case."""
    text = json.dumps({"module": module_name, "case": case}, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:24]


class CaseStore:
    """The results of finished cases on disk, one pickle per case (``folder/<key>.pkl``).

    Each file holds the study module, the case, the :func:`source_id` it was computed with, the
    result, its wall time and when it finished; it is written atomically (a temporary file, then
    renamed), so an interrupted run never leaves a half-written one. :meth:`get` returns a stored
    result only for the same module, case and source id; failed results are stored (for the
    record) but never returned: a failure may come from the machine (a wall limit, a killed
    worker), so a resumed sweep runs the case again.
    """

    def __init__(self, folder, source: str | None = None):
        self.folder = Path(folder)
        self.source = source_id() if source is None else source
        #: results written and taken by this store in this process
        self.written = 0
        self.taken = 0

    def path(self, module_name: str, case: dict) -> Path:
        return self.folder / f"{case_key(module_name, case)}.pkl"

    def get(self, module_name: str, case: dict):
        """(result, seconds) of a stored successful case of this source, or None."""
        p = self.path(module_name, case)
        try:
            with open(p, "rb") as fh:
                rec = pickle.load(fh)
        except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError):
            return None
        if (not isinstance(rec, dict) or rec.get("module") != module_name
                or rec.get("case") != case or rec.get("source") != self.source
                or is_failed(rec.get("result"))):
            return None
        self.taken += 1
        return rec["result"], rec.get("seconds")

    def put(self, module_name: str, case: dict, result, seconds) -> None:
        """Store one finished case (atomically); a result that cannot be pickled is skipped."""
        self.folder.mkdir(parents=True, exist_ok=True)
        rec = {"module": module_name, "case": case, "source": self.source, "result": result,
               "seconds": seconds,
               "finished": datetime.datetime.now(datetime.timezone.utc).isoformat(
                   timespec="seconds")}
        p = self.path(module_name, case)
        tmp = p.with_name(p.name + f".tmp{os.getpid()}")
        try:
            with open(tmp, "wb") as fh:
                pickle.dump(rec, fh, protocol=pickle.HIGHEST_PROTOCOL)
            os.replace(tmp, p)
            self.written += 1
        except (pickle.PicklingError, TypeError, AttributeError):
            tmp.unlink(missing_ok=True)


# ------------------------------------------------------------------------------ sweeps
class Sweep:
    """The cases of one study at one level, submitted at once and collected later.

    With a ``client`` the cases are submitted to the cluster when the Sweep is made (so that a
    report can submit every section's cases before it waits for the first: the workers never
    idle between sections); without one (serial) they run when :meth:`results` is called.
    ``raise_errors``: a case that raises makes :meth:`results` raise (with the case in the
    message) instead of recording it with :func:`failed_result`.

    ``store``: a :class:`CaseStore` that receives every result as it arrives; with ``resume``
    the cases it already holds (same case, same source, not failed) are taken from it and not
    run (:attr:`resumed` marks them; their :attr:`case_seconds` are those of the run that
    computed them).
    """

    def __init__(self, study, level: str, client=None, progress: bool = True,
                 raise_errors: bool = False, store: CaseStore | None = None,
                 resume: bool = False):
        if isinstance(study, str):
            study = importlib.import_module(f"verification.studies.{study}")
        self.module_name = study.__name__
        self.label = getattr(study, "NAME", self.module_name)
        self.cases = list(study.cases(level))
        self.client, self.progress, self.raise_errors = client, progress, raise_errors
        self.store = store
        #: wall time of each case where it ran (s), filled by :meth:`results`
        self.case_seconds: list[float | None] = [None] * len(self.cases)
        #: the results taken from the store (case index -> result)
        self._stored: dict[int, dict] = {}
        if store is not None and resume:
            for i, c in enumerate(self.cases):
                hit = store.get(self.module_name, c)
                if hit is not None:
                    self._stored[i], self.case_seconds[i] = hit
        #: cases submitted again after Dask cancelled them (:data:`RESUBMISSIONS`)
        self.resubmitted = 0
        #: the indices of the cases that run
        self.to_run = [i for i in range(len(self.cases)) if i not in self._stored]
        self.futures = None
        if client is not None:
            # pure=False: a case is evaluated once per sweep even if an identical one ran before
            self.futures = [client.submit(_timed, self.module_name, self.cases[i], raise_errors,
                                          pure=False) for i in self.to_run]

    @property
    def resumed(self) -> list[bool]:
        """For each case: True if its result was taken from the store."""
        return [i in self._stored for i in range(len(self.cases))]

    def _keep(self, i, res, seconds):
        if self.store is not None:
            self.store.put(self.module_name, self.cases[i], res, seconds)

    def results(self) -> list[dict]:
        """The results in case order (waits for them); see the class docstring."""
        bar = Progress(self.label, len(self.cases), enabled=self.progress)
        bar.done = len(self._stored)
        try:
            if self.futures is None:
                out = [self._stored.get(i) for i in range(len(self.cases))]
                for i in self.to_run:
                    out[i], self.case_seconds[i] = _timed(self.module_name, self.cases[i],
                                                          self.raise_errors)
                    self._keep(i, out[i], self.case_seconds[i])
                    bar.step()
                return out
            return self._collect(bar)
        finally:
            bar.close()

    def cancel(self) -> None:
        """Cancel the cases still queued or running on the cluster (no-op when serial)."""
        for fut in self.futures or ():
            fut.cancel()

    def _collect(self, bar):
        from distributed import as_completed

        index = {f.key: i for i, f in zip(self.to_run, self.futures)}
        out = [self._stored.get(i) for i in range(len(self.cases))]
        again = dict.fromkeys(self.to_run, 0)
        done = as_completed(self.futures)
        try:
            for fut in done:
                i = index[fut.key]
                if fut.status == "cancelled" and again[i] < RESUBMISSIONS:
                    # Dask cancelled it (lost connection, restarted worker): run it again
                    again[i] += 1
                    self.resubmitted += 1
                    new = self.client.submit(_timed, self.module_name, self.cases[i],
                                             self.raise_errors, pure=False)
                    index[new.key] = i
                    self.futures.append(new)
                    done.add(new)
                    continue
                try:
                    out[i], self.case_seconds[i] = fut.result()
                    self._keep(i, out[i], self.case_seconds[i])
                except Exception as exc:   # the worker died (KilledWorker), or raise_errors
                    if self.raise_errors:
                        raise
                    out[i] = failed_result(self.cases[i], exc)
                bar.step()
        finally:
            for fut in self.futures:
                fut.cancel()
        return out


def run_sweep(study, level: str, scheduler: str | None = None, serial: bool = False,
              progress: bool = True, client=None, raise_errors: bool = False,
              store: CaseStore | None = None, resume: bool = False) -> list[dict]:
    """``study.run_case`` over ``study.cases(level)``, results in case order (list of dicts).

    ``study``: a study module (or its name under ``verification.studies``). ``client``: an open
    ``distributed.Client`` to use (e.g. from :func:`dask_client`); without it a cluster is opened
    for this sweep alone (or ``scheduler`` is connected to, or with ``serial`` none is used).
    A case that raises is recorded as :func:`failed_result` (its key :data:`FAILED` holds the
    exception's one-line message) and the others still run; with ``raise_errors`` it is raised
    here instead (a RuntimeError naming the case). ``store``, ``resume``: see :class:`Sweep`.
    """
    kw = {"progress": progress, "raise_errors": raise_errors, "store": store, "resume": resume}
    if client is not None or serial:
        return Sweep(study, level, client=client, **kw).results()
    with dask_client(scheduler=scheduler) as own:
        return Sweep(study, level, client=own, **kw).results()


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
