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
