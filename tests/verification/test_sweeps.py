"""The sweep runner: a real LocalCluster and a scheduler on loopback give the serial results."""
import types

import pytest

from verification import sweeps


def _cheap_study():
    """The rates study restricted to a few cheap cases (cases() runs here, run_case on workers)."""
    from verification.studies import rates

    picked = [{"solver": "spline", "dissipation": d, "degree": p, "elements": n}
              for d in ("l2", "membrane", "stokes") for p in (3, 5) for n in (8, 16)]
    return types.SimpleNamespace(__name__=rates.__name__, NAME="rates-cheap",
                                 cases=lambda level: picked)


def test_same_results_ignores_seconds_only():
    a = [{"x": 1.0, "seconds": 1.0, "d": {"y": [1, 2], "seconds": 3}, "n": float("nan")}]
    b = [{"x": 1.0, "seconds": 2.0, "d": {"y": [1, 2], "seconds": 4}, "n": float("nan")}]
    assert sweeps.same_results(a, b)
    c = [{"x": 1.0 + 1e-15, "seconds": 1.0, "d": {"y": [1, 2]}, "n": float("nan")}]
    assert not sweeps.same_results(a, c)
    diff = sweeps.differences(a, c)
    assert len(diff) == 1 and diff[0].startswith("[0]/x:")
    assert not sweeps.same_results([{"x": 1}], [{"x": 1}, {"x": 1}])


def test_serial_results_in_case_order():
    study = _cheap_study()
    res = sweeps.run_sweep(study, "quick", serial=True, progress=False)
    assert [(r["dissipation"], r["degree"], r["elements"]) for r in res] == \
        [(c["dissipation"], c["degree"], c["elements"]) for c in study.cases("quick")]
    assert all(r["ok"] for r in res)


def test_local_cluster_equals_serial():
    study = _cheap_study()
    serial = sweeps.run_sweep(study, "quick", serial=True, progress=False)
    with sweeps.dask_client() as client:
        assert len(client.scheduler_info()["workers"]) == sweeps.LOCAL_WORKERS
        parallel = sweeps.run_sweep(study, "quick", client=client, progress=False)
        pids = client.run(lambda: __import__("os").getpid())
    assert len(set(pids.values())) == sweeps.LOCAL_WORKERS      # separate processes
    assert client.status == "closed"
    assert sweeps.same_results(serial, parallel), sweeps.differences(serial, parallel)


def test_scheduler_on_loopback_equals_serial():
    from distributed import LocalCluster

    study = _cheap_study()
    serial = sweeps.run_sweep(study, "quick", serial=True, progress=False)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, scheduler_port=0,
                      host="127.0.0.1", dashboard_address=":0") as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tcp://127.0.0.1:")
        remote = sweeps.run_sweep(study, "quick", scheduler=address, progress=False)
    assert sweeps.same_results(serial, remote), sweeps.differences(serial, remote)


def _study_with_a_failing_case():
    """Rates cases, the third of which raises in run_case (no degree: KeyError)."""
    from verification.studies import rates

    picked = [{"solver": "spline", "dissipation": "l2", "degree": 3, "elements": n}
              for n in (8, 12)]
    picked.insert(2, {"solver": "spline", "dissipation": "l2", "elements": 8})
    picked.append({"solver": "spline", "dissipation": "l2", "degree": 3, "elements": 16})
    return types.SimpleNamespace(__name__=rates.__name__, NAME="rates-one-fails",
                                 cases=lambda level: picked)


def _check_one_failed(res, study):
    assert len(res) == len(study.cases("quick")) == 4
    assert [sweeps.is_failed(r) for r in res] == [False, False, True, False]
    bad = res[2]
    assert bad[sweeps.FAILED] == "KeyError: 'degree'"          # the one-line message
    assert bad["elements"] == 8 and "degree" not in bad        # the case's own keys
    assert all(r["ok"] for i, r in enumerate(res) if i != 2)   # the others ran


def test_failing_case_is_recorded_serial():
    study = _study_with_a_failing_case()
    res = sweeps.run_sweep(study, "quick", serial=True, progress=False)
    _check_one_failed(res, study)
    # an impossible input is data of the study (ValueError -> ok False), not a failed case
    study2 = types.SimpleNamespace(__name__=study.__name__, NAME="bad", cases=lambda level: [
        {"solver": "spline", "dissipation": "l2", "degree": 3, "elements": 2}])
    (r,) = sweeps.run_sweep(study2, "quick", serial=True, progress=False)
    assert not sweeps.is_failed(r) and r["ok"] is False and "elements" in r["message"]
    with pytest.raises(RuntimeError, match=r"run_case\(.*KeyError: 'degree'"):
        sweeps.run_sweep(study, "quick", serial=True, progress=False, raise_errors=True)


def test_failing_case_is_recorded_on_local_cluster(tmp_path):
    """The same on a real LocalCluster (2 processes), through a Sweep (submitted when made,
    collected later, as the report does): identical results, and the study's summarise reports
    the failed case as a FAIL claim and draws the others."""
    from verification.studies import rates

    study = _study_with_a_failing_case()
    serial = sweeps.run_sweep(study, "quick", serial=True, progress=False)
    with sweeps.dask_client() as client:
        sweep = sweeps.Sweep(study, "quick", client=client, progress=False)
        assert len(sweep.futures) == 4
        parallel = sweep.results()
        assert all(t is not None and t > 0 for t in sweep.case_seconds)
        with pytest.raises(RuntimeError, match="KeyError"):
            sweeps.run_sweep(study, "quick", client=client, progress=False, raise_errors=True)
    _check_one_failed(parallel, study)
    assert sweeps.same_results(serial, parallel), sweeps.differences(serial, parallel)
    summary = rates.summarise(parallel, tmp_path)
    fails = [c for c in summary["claims"] if not c["pass"]]
    assert len(fails) == 1 and "elements=8" in fails[0]["claim"]
    assert fails[0]["measured"] == "KeyError: 'degree'"
    assert (tmp_path / "rates_convergence.png").stat().st_size > 10_000


def test_cluster_closed_on_interrupt():
    with pytest.raises(KeyboardInterrupt):
        with sweeps.dask_client(workers=1) as client:
            raise KeyboardInterrupt
    assert client.status == "closed"
    assert client.cluster.status.name == "closed"          # the LocalCluster is shut down too


@pytest.mark.slow
@pytest.mark.parametrize("name", ["statics", "phase", "rates"])
def test_my_studies_identical_on_cluster_and_serial(name):
    """Each of these studies at level quick: LocalCluster results equal the serial ones."""
    serial = sweeps.run_sweep(name, "quick", serial=True, progress=False)
    parallel = sweeps.run_sweep(name, "quick", progress=False)
    assert sweeps.same_results(serial, parallel), sweeps.differences(serial, parallel)[:5]


def test_a_case_cancelled_by_dask_is_submitted_again():
    """A future Dask cancels (as on a lost scheduler connection, which turned every case of a
    report run on a starved machine into a failure at 0 s) is submitted again, and the results
    are those of the serial run."""
    study = _cheap_study()
    serial = sweeps.run_sweep(study, "quick", serial=True, progress=False)
    with sweeps.dask_client() as client:
        sweep = sweeps.Sweep(study, "quick", client=client, progress=False)
        # the last three wait behind nine others on the two workers: still queued
        client.cancel(sweep.futures[-3:])
        cancelled = sum(f.status == "cancelled" for f in sweep.futures[-3:])
        parallel = sweep.results()
        assert cancelled > 0 and sweep.resubmitted == cancelled
    assert not any(sweeps.is_failed(r) for r in parallel)
    assert sweeps.same_results(serial, parallel), sweeps.differences(serial, parallel)
