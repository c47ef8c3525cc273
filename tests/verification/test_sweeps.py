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


def test_failing_case_names_the_case():
    study = types.SimpleNamespace(__name__="verification.studies.rates", NAME="bad",
                                  cases=lambda level: [{"solver": "spline", "dissipation": "l2",
                                                        "degree": 3, "elements": 2}])
    res = sweeps.run_sweep(study, "quick", serial=True, progress=False)
    assert res[0]["ok"] is False and "elements" in res[0]["message"]   # ValueError is data
    study.cases = lambda level: [{"solver": "spline", "dissipation": "l2"}]  # no degree: KeyError
    with pytest.raises(RuntimeError, match="run_case"):
        sweeps.run_sweep(study, "quick", serial=True, progress=False)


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
