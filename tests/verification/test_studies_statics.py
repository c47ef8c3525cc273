"""Statics study: its claims on a cheap ladder (prolate v = 0.8), through run_case and summarise."""
import pytest

from verification.studies import fitted_order, statics


@pytest.fixture(scope="module")
def prolate(tmp_path_factory):
    base = {"branch": "prolate", "v": 0.8, "c0": 0.0}
    cases = [{"solver": "reference", **base}]
    cases += [{"solver": "spline", "degree": 3, "elements": n, **base} for n in (16, 24, 32)]
    cases += [{"solver": "spline", "degree": 5, "elements": 64, **base}]
    cases += [{"solver": "fem", "elements": n, **base} for n in (16, 24, 32)]
    results = [statics.run_case(c) for c in cases]
    out = tmp_path_factory.mktemp("statics")
    return results, statics.summarise(results, out), out


def test_cases_json_and_levels():
    q, d = statics.cases("quick"), statics.cases("default")
    assert {c["branch"] for c in q} == {"prolate"}
    assert {c["branch"] for c in d} == {"prolate", "oblate", "stomatocyte"}
    assert sum(c["solver"] == "reference" for c in d) == 3
    assert {c.get("degree") for c in d if c["solver"] == "spline"} == {3, 4, 5}


def test_spline_order_claim(prolate):
    """Measured: order 4.2 from 16-24-32 elements at degree 3 (a priori 2(p-1) = 4)."""
    results, summary, _ = prolate
    (claim,) = [c for c in summary["claims"] if "spline degree 3" in c["claim"]]
    assert claim["pass"] and claim["measured"] >= 4 - statics.ORDER_TOLERANCE
    e_ref = results[0]["energy"]
    rows = [r for r in results if r["solver"] == "spline" and r["degree"] == 3]
    s, k = fitted_order([r["elements"] for r in rows], [r["energy"] - e_ref for r in rows])
    assert k == 3 and abs(-s - claim["measured"]) < 1e-3


def test_fem_order_and_agreement_claims(prolate):
    """Measured: FEM order 5.22 (16-24-32); spline p=5 at 64 elements |de| = 4.3e-14."""
    _, summary, _ = prolate
    by = {c["claim"]: c for c in summary["claims"]}
    fem = [c for k, c in by.items() if k.startswith("FEM")]
    assert fem and fem[0]["pass"] and fem[0]["measured"] >= 4.0
    agree = [c for k, c in by.items() if "spline p=5 at 64 elements" in k]
    assert agree and agree[0]["pass"] and agree[0]["measured"] < 1e-8
    assert all(c["pass"] for c in summary["claims"])


def test_figures_and_data_written(prolate):
    _, summary, out = prolate
    assert len(summary["figures"]) == 3
    for f in summary["figures"]:
        assert (out / f["file"]).stat().st_size > 10_000
        assert (out / f["data"]).read_text().startswith("branch,solver,elements")
    assert all(len(r) == len(summary["tables"][0]["columns"]) for r in summary["tables"][0]["rows"])


def test_a_failed_case_is_a_fail_claim(prolate, tmp_path):
    results, _, _ = prolate
    failed = {"solver": "spline", "degree": 4, "elements": 16, "branch": "prolate", "v": 0.8,
              "c0": 0.0, "case_failed": "MemoryError"}
    s = statics.summarise(results + [failed], tmp_path)
    bad = [c for c in s["claims"] if not c["pass"]]
    assert len(bad) == 1 and "degree=4" in bad[0]["claim"] and bad[0]["measured"] == "MemoryError"
    assert len(s["figures"]) == 3
    # without the reference no error is formed: a FAIL claim says so (and no figure is drawn)
    (tmp_path / "none").mkdir()
    s = statics.summarise(results[1:], tmp_path / "none")
    assert any("reference solve ran" in c["claim"] and not c["pass"] for c in s["claims"])
