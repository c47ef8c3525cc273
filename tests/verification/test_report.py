"""vesicle verify: the report's files, its sections' fallbacks, and the headless-browser check."""
import json
import types

import pytest

from verification import report, screenshot, studies
from verification.cli import build_parser


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory):
    """A quick report with one canonical case and one cheap study (rates on short ladders),
    serial, without the screenshot (the cases are chosen in this process)."""
    from verification.studies import rates

    out = tmp_path_factory.mktemp("report")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(report, "STATIC_CASES", report.STATIC_CASES[:1])
        mp.setitem(rates._ELEMENTS, "quick", (8, 16, 24))
        mp.setitem(rates._FEM_ELEMENTS, "quick", (8, 16))
        status = report.main(quick=True, out=str(out), serial=True, quiet=True,
                             studies_only=("rates",), screenshot=False)
    return out, status


def test_report_files_and_figures(quick_report):
    out, status = quick_report
    assert status == 0
    for name in ("index.html", "summary.md", "results.json"):
        assert (out / name).stat().st_size > 0
    srcs = screenshot.image_sources(out / "index.html")
    assert "rates/rates_convergence.png" in srcs
    for src in srcs:                      # every figure is a valid PNG next to the page
        assert screenshot.png_size(out / src) is not None, src
    data = json.loads((out / "results.json").read_text())
    names = [s["name"] for s in data["sections"]]
    assert names == ["equilibrium", "rates"]          # the canonical table stays first
    for s in data["sections"]:
        assert s["status"] == "ok"
        for f in s["figures"]:
            assert (out / f["data"]).stat().st_size > 0
    # every claim of the page is in the summary with the same verdict
    md = (out / "summary.md").read_text()
    for s in data["sections"]:
        for c in s["claims"]:
            assert c["claim"].replace("|", "\\|") in md
    page = (out / "index.html").read_text()
    assert "<script" not in page and "http://" not in page and "https://" not in page
    assert data["header"]["version"] in page and data["header"]["git"] in page


def test_missing_and_failing_studies_become_sections(tmp_path, monkeypatch):
    with pytest.raises(studies.StudyUnavailable):
        studies.load("no_such_study")
    sec = report._section("no_such_study", "x", "quick", None, tmp_path, False)
    assert sec["status"] == "missing" and "not in this installation" in sec["message"]

    def boom(level):
        raise ZeroDivisionError("broken study")

    broken = types.SimpleNamespace(NAME="broken", TITLE="Broken", cases=boom, run_case=None,
                                   summarise=None)
    monkeypatch.setattr(studies, "load", lambda name: broken)
    sec = report._section("broken", "x", "quick", lambda m: m.cases("quick"), tmp_path, False)
    assert sec["status"] == "failed" and "ZeroDivisionError: broken study" in sec["message"]


def test_every_study_is_registered():
    assert studies.STUDIES == ("statics", "phase", "rates", "scenes", "crossover", "crosscode",
                               "stability")
    for name in ("statics", "phase", "rates"):
        m = studies.load(name)
        assert m.NAME == name
        for level in studies.LEVELS:
            assert m.cases(level)
            json.dumps(m.cases(level))


def test_cli_options():
    p = build_parser()
    a = p.parse_args(["verify", "--quick", "--serial", "--out", "x"])
    assert a.quick and a.serial and a.scheduler is None and a.out == "x"
    a = p.parse_args(["verify", "--scheduler", "tcp://127.0.0.1:8786"])
    assert a.scheduler == "tcp://127.0.0.1:8786" and not a.serial
    with pytest.raises(SystemExit):
        p.parse_args(["verify", "--serial", "--scheduler", "tcp://127.0.0.1:8786"])


@pytest.mark.skipif(screenshot.find_chromium() is None,
                    reason="chromium not installed (apt-get install -y chromium)")
def test_headless_chromium_renders_every_figure(quick_report):
    out, _ = quick_report
    res = screenshot.check(out / "index.html", out / "screenshot.png")
    assert res["status"] == "ok", res["message"]
    assert len(res["images"]) == len(screenshot.image_sources(out / "index.html")) >= 2
    assert screenshot.png_size(out / "screenshot.png") == screenshot.WINDOW


def test_screenshot_detects_a_missing_figure_and_a_blank_page(tmp_path):
    page = tmp_path / "index.html"
    page.write_text('<html><body><img src="missing.png"></body></html>')
    if screenshot.find_chromium() is None:
        assert screenshot.check(page, tmp_path / "s.png")["status"] == "skipped"
        return
    res = screenshot.check(page, tmp_path / "s.png")
    assert res["status"] == "failed"
    assert "missing.png missing or not a valid PNG" in res["message"]
    assert "blank" in res["message"]                  # nothing but a broken-image icon


@pytest.mark.parametrize("serial", [True, False], ids=["serial", "local-cluster"])
def test_a_failing_case_does_not_fail_its_section(tmp_path, monkeypatch, serial):
    """One rates case raises (no degree): the section still runs and draws the others, and the
    failed case is a FAIL claim with the exception's message; the report says FAIL. Serially
    and on the report's real LocalCluster (every section submitted at once)."""
    from verification import sweeps
    from verification.studies import rates

    good = [{"solver": "spline", "dissipation": "l2", "degree": 3, "elements": n}
            for n in (8, 16, 24)]
    monkeypatch.setattr(rates, "cases", lambda level: good + [
        {"solver": "spline", "dissipation": "l2", "elements": 8}])
    monkeypatch.setattr(report, "STATIC_CASES", report.STATIC_CASES[:1])
    status = report.main(quick=True, out=str(tmp_path), serial=serial, quiet=True,
                         studies_only=("rates",), screenshot=False, strict=True)
    assert status == 1
    data = json.loads((tmp_path / "results.json").read_text())
    sec = data["sections"][1]
    assert sec["name"] == "rates" and sec["status"] == "ok" and sec["failed_cases"] == 1
    assert sweeps.FAILED in sec["results"][3]
    fails = [c for c in sec["claims"] if not c["pass"]]
    assert [c["measured"] for c in fails] == ["KeyError: 'degree'"]
    assert "elements=8" in fails[0]["claim"] and "solver=spline" in fails[0]["claim"]
    assert (tmp_path / "rates" / "rates_convergence.png").stat().st_size > 10_000
    assert data["verdict"] == "FAIL"
    md = (tmp_path / "summary.md").read_text()
    assert fails[0]["claim"] in md and "KeyError: 'degree'" in md
    assert data["header"]["runner"].startswith("serial" if serial else "local cluster")
    assert all(s["case_seconds"] > 0 for s in data["sections"])


def test_partial_outputs_after_each_section(quick_report, tmp_path):
    """What a long run leaves after each section: summary.md and results.json, INCOMPLETE."""
    out, _ = quick_report
    sections = json.loads((out / "results.json").read_text())["sections"][:1]
    report._write_partial(tmp_path, "full", "serial", 0.0, "0 0 0", True, sections, 8)
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["verdict"] == "INCOMPLETE (1 of 8 sections done)"
    assert [s["name"] for s in data["sections"]] == ["equilibrium"]
    md = (tmp_path / "summary.md").read_text()
    assert "**INCOMPLETE (1 of 8 sections done)**" in md and "Equilibrium shapes" in md


def test_section_uses_the_cases_that_were_submitted(tmp_path):
    """A study whose case list changes after submission (a scene file added during a long run):
    the section counts and zips the submitted cases, it does not call cases() again."""
    calls = []

    def cases(level):
        calls.append(level)
        raise ValueError("scene file changed")

    mod = types.SimpleNamespace(NAME="x", TITLE="X", cases=cases,
                                summarise=lambda results, out: {"claims": [
                                    {"claim": f"{len(results)} results", "measured": 1,
                                     "tolerance": None, "pass": True}]})

    def runner(module):
        return [{"a": 1}, {"a": 2}]

    runner.cases = [{"a": 1}, {"a": 2}]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(studies, "load", lambda name: mod)
        sec = report._section("x", "x", "full", runner, tmp_path, False)
    assert sec["status"] == "ok" and sec["cases"] == 2 and not calls
    assert sec["claims"][0]["claim"] == "2 results"
