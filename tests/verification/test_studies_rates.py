"""Rates study: the order claims on cheap ladders of the spline solver."""
import math

import pytest

from verification.studies import rates


@pytest.fixture(scope="module")
def cheap(tmp_path_factory):
    cases = [{"solver": "spline", "dissipation": d, "degree": p, "elements": n}
             for d in ("l2", "membrane") for p in (3, 4) for n in (16, 24, 32)]
    results = [rates.run_case(c) for c in cases]
    out = tmp_path_factory.mktemp("rates")
    return results, rates.summarise(results, out), out


def test_rates_against_reference(cheap):
    results, _, _ = cheap
    for r in results:
        assert r["ok"] and set(r["relative_error"]) == {str(l) for l in range(2, rates.LMAX + 1)}
        for l, g in r["rates"].items():
            assert math.isclose(abs(g - r["reference"][l]) / r["reference"][l],
                                r["relative_error"][l], rel_tol=1e-9, abs_tol=1e-15)


def test_order_claims(cheap):
    """Measured on 16-24-32 (pre-asymptotic, above 2(p-1)): l2 4.82 and 7.33, membrane 8.36 and
    9.14 (degrees 3 and 4)."""
    _, summary, _ = cheap
    claims = summary["claims"]
    assert len(claims) == 4
    for c in claims:
        assert c["pass"], c


def test_figure_written(cheap):
    _, summary, out = cheap
    (fig,) = summary["figures"]
    assert (out / fig["file"]).stat().st_size > 10_000
    assert "max_relative_error" in (out / fig["data"]).read_text().splitlines()[0]


def test_impossible_resolution_is_data():
    r = rates.run_case({"solver": "spline", "dissipation": "l2", "degree": 3, "elements": 4})
    assert r["ok"] is False and "elements" in r["message"] and math.isnan(r["error"])


def test_regular_fit_stops_at_an_irregular_step():
    """Synthetic: err = N^-8 with a dip at N = 64 (the local order 48 -> 64 falls to 2)."""
    n = [16, 24, 32, 48, 64]
    e = [x**-8.0 for x in n[:4]] + [48.0**-8 * (48 / 64) ** 2]
    f = rates.regular_fit(n, e, floor=0.0, min_local=7.0)
    assert f["range"] == (24, 48) and abs(f["order"] - 8.0) < 1e-9
    assert [(a, b) for a, b, _, _ in f["irregular_beyond"]] == [(48, 64)]
    assert abs(f["irregular_beyond"][0][3] - 2.0) < 1e-9
    g = rates.regular_fit(n, e, floor=0.0)            # FEM: the finest three, no regularity test
    assert g["range"] == (32, 64) and not g["irregular_beyond"]


def test_stokes_degree5_irregular_step_is_shown(tmp_path):
    """Bulk fluid, degree 5: measured max errors 1.13e-5, 4.57e-7, 1.08e-8 at 24, 32, 48
    elements (order 9.98) and at 64 elements -4.84e-9 in l = 8 (-3.90e-9 with the pole radial
    tractions dropped from the single layer): the l = 8 error changes sign between 48 and 64, so
    the step 48 -> 64 is irregular (local order 2.8, 3.5) and the order is fitted on 24-48."""
    cases = [{"solver": "spline", "dissipation": "stokes", "degree": 5, "elements": n}
             for n in (24, 32, 48, 64)]
    results = [rates.run_case(c) for c in cases]
    s = rates.summarise(results, tmp_path)
    (claim,) = s["claims"]
    assert claim["pass"] and "N = 24-48" in claim["claim"]
    assert abs(claim["measured"] - 9.98) < 0.05
    (row,) = s["tables"][0]["rows"]
    assert row[5] == "24-48" and row[6].startswith("48->64: ") and row[7] >= 1
    (step,) = rates.regular_fit([r["elements"] for r in results], [r["error"] for r in results],
                                rates.ERROR_FLOOR, 8 - rates.STEP_SLACK)["irregular_beyond"]
    assert step[:2] == (48, 64) and step[3] < 8 - rates.STEP_SLACK
    assert "48->64" in s["markdown"] and "l=8 at N=64" in s["markdown"]
