"""The case store: an interrupted sweep or report resumes with the cases it finished, and a
resumed run returns exactly what a fresh one does (serially, on a real LocalCluster, and through
``vesicle verify --resume``)."""
import json
import pickle
import types

import pytest

from verification import report, sweeps


def _study(n=(8, 12, 16)):
    from verification.studies import rates

    picked = [{"solver": "spline", "dissipation": "l2", "degree": 3, "elements": k} for k in n]
    return types.SimpleNamespace(__name__=rates.__name__, NAME="rates-store",
                                 cases=lambda level: picked)


def _no_evaluation(monkeypatch, allowed=()):
    """Make sweeps.evaluate raise for every case not in ``allowed`` (elements values); returns
    the list of cases that were evaluated."""
    real, ran = sweeps.evaluate, []

    def evaluate(module_name, case):
        if case["elements"] not in allowed:
            raise AssertionError(f"case {case} was run again")
        ran.append(case["elements"])
        return real(module_name, case)
    monkeypatch.setattr(sweeps, "evaluate", evaluate)
    return ran


def test_resumed_serial_sweep_is_identical_and_runs_only_the_missing_cases(tmp_path, monkeypatch):
    study = _study()
    store = sweeps.CaseStore(tmp_path / "cases")
    fresh = sweeps.run_sweep(study, "quick", serial=True, progress=False, store=store)
    assert store.written == 3 and len(list((tmp_path / "cases").glob("*.pkl"))) == 3
    assert not list((tmp_path / "cases").glob("*.tmp*"))          # atomic writes
    # an interruption after two cases: the third's file is missing
    store.path(study.__name__, study.cases("quick")[2]).unlink()
    ran = _no_evaluation(monkeypatch, allowed=(16,))
    again = sweeps.CaseStore(tmp_path / "cases")
    sweep = sweeps.Sweep(study, "quick", progress=False, store=again, resume=True)
    assert sweep.resumed == [True, True, False] and sweep.to_run == [2]
    resumed = sweep.results()
    assert ran == [16] and again.taken == 2 and again.written == 1
    assert sweeps.same_results(fresh, resumed), sweeps.differences(fresh, resumed)
    # bitwise, seconds included, for the cases taken from the store
    assert resumed[:2] == fresh[:2]
    # without resume nothing is taken from the store: every case runs
    sweep = sweeps.Sweep(study, "quick", progress=False, store=again)
    assert sweep.to_run == [0, 1, 2] and not any(sweep.resumed)


def test_store_refuses_another_source_a_changed_case_and_failures(tmp_path):
    study = _study((8,))
    (case,) = study.cases("quick")
    store = sweeps.CaseStore(tmp_path, source="aaaa")
    store.put(study.__name__, case, {"ok": True, "x": 1.0}, 0.5)
    assert store.get(study.__name__, case)[0] == {"ok": True, "x": 1.0}
    assert sweeps.CaseStore(tmp_path, source="bbbb").get(study.__name__, case) is None
    assert store.get(study.__name__, dict(case, elements=9)) is None
    assert store.get("another.module", case) is None
    failed = sweeps.failed_result(case, RuntimeError("wall limit"), 1.0)
    store.put(study.__name__, case, failed, 1.0)
    assert store.get(study.__name__, case) is None                # a failure runs again
    with open(store.path(study.__name__, case), "rb") as fh:
        assert pickle.load(fh)["result"] == failed                 # but it is on record
    store.path(study.__name__, case).write_bytes(b"truncated")
    assert store.get(study.__name__, case) is None                # unreadable: runs again


def test_source_id_follows_the_source(monkeypatch):
    a = sweeps.source_id()
    assert len(a) == 16 and a == sweeps.source_id()
    monkeypatch.setattr(sweeps, "SOURCE_LIBRARIES", sweeps.SOURCE_LIBRARIES + ("dask",))
    assert sweeps.source_id() != a


def test_resumed_sweep_on_a_local_cluster_is_identical(tmp_path):
    study = _study()
    serial = sweeps.run_sweep(study, "quick", serial=True, progress=False)
    store = sweeps.CaseStore(tmp_path)
    with sweeps.dask_client() as client:
        first = sweeps.run_sweep(study, "quick", client=client, progress=False, store=store)
        store.path(study.__name__, study.cases("quick")[0]).unlink()
        sweep = sweeps.Sweep(study, "quick", client=client, progress=False,
                             store=sweeps.CaseStore(tmp_path), resume=True)
        assert len(sweep.futures) == 1 and sweep.to_run == [0]
        second = sweep.results()
    for res in (first, second):
        assert sweeps.same_results(serial, res), sweeps.differences(serial, res)


def test_report_resume_takes_the_stored_cases_and_says_so(tmp_path, monkeypatch):
    """``vesicle verify --resume`` into the folder of an earlier run: no case runs again, the
    claims are the same, and the header and the section table count the resumed cases."""
    from verification.studies import rates

    monkeypatch.setattr(report, "STATIC_CASES", report.STATIC_CASES[:1])
    monkeypatch.setitem(rates._ELEMENTS, "quick", (8, 16))
    monkeypatch.setitem(rates._FEM_ELEMENTS, "quick", (8,))
    kw = dict(quick=True, out=str(tmp_path), serial=True, quiet=True, studies_only=("rates",),
              screenshot=False)
    assert report.main(**kw) == 0
    first = json.loads((tmp_path / "results.json").read_text())
    assert first["header"]["resumed_cases"] == 0
    n = sum(s["cases"] for s in first["sections"])

    def refuse(module_name, case):
        raise AssertionError("a stored case was run again")
    monkeypatch.setattr(sweeps, "evaluate", refuse)
    assert report.main(resume=True, **kw) == 0
    second = json.loads((tmp_path / "results.json").read_text())
    assert second["header"]["resumed_cases"] == n > 0
    assert [s["resumed_cases"] for s in second["sections"]] == \
        [s["cases"] for s in second["sections"]]
    assert [c for s in first["sections"] for c in s["claims"]] == \
        [c for s in second["sections"] for c in s["claims"]]
    assert second["header"]["source_id"] == first["header"]["source_id"]
    md = (tmp_path / "summary.md").read_text()
    assert f"--resume: {n} of {n} cases taken from cases/" in md
    assert "resumed cases" in (tmp_path / "index.html").read_text()


def test_cli_has_resume():
    from verification.cli import build_parser

    args = build_parser().parse_args(["verify", "--full", "--resume", "--out", "x"])
    assert args.resume and args.full


@pytest.mark.parametrize("bad", [b"", b"\x80\x04garbage"])
def test_corrupt_store_files_are_ignored(tmp_path, bad):
    study = _study((8,))
    (case,) = study.cases("quick")
    store = sweeps.CaseStore(tmp_path)
    store.path(study.__name__, case).parent.mkdir(parents=True, exist_ok=True)
    store.path(study.__name__, case).write_bytes(bad)
    assert store.get(study.__name__, case) is None
