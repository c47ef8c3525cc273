"""Crossover study: the asymptotic slopes on cheap cases, the figure, and (slow) the linearised
relaxation time against full nonlinear relaxations of the pearled shape."""
import math

import numpy as np
import pytest

from verification.studies import crossover as C

RATIOS = [1e-3, 10**-2.5, 1e-2, 1e2, 10**2.5, 1e3]


@pytest.fixture(scope="module")
def cheap(tmp_path_factory):
    results = [C.run_case({"ratio": x, "elements": 16, "degree": 4}) for x in RATIOS]
    out = tmp_path_factory.mktemp("crossover")
    return results, C.summarise(results, out), out


def test_asymptotic_slopes(cheap):
    """Measured on these six cases (16 elements, degree 4): 2.0084 (1e-3..1e-2 l) and 2.9982
    (1e2..1e3 l), R_c = 0.480 l (the quick level has the same points in its fit windows)."""
    _, summary, _ = cheap
    lo, hi, rc = summary["claims"]
    assert lo["pass"] and abs(lo["measured"] - 2) < C.SLOPE_TOL
    assert hi["pass"] and abs(hi["measured"] - 3) < C.SLOPE_TOL
    assert 0.1 < rc["measured"] < 10  # measured 0.48 l


def test_cases_cover_the_seed_range():
    xs = [c["ratio"] for c in C.cases("quick")]
    assert min(xs) <= 1e-3 and max(xs) >= 1e3
    assert any(math.isclose(x, 0.05) for x in xs) and any(math.isclose(x, 50.0) for x in xs)


def test_selected_mode_is_a_shape_mode(cheap):
    results, _, _ = cheap
    for r in results:
        assert r["share"] >= C.SHAPE_SHARE and r["gamma_reduced"] > 0
        assert math.isclose(r["tau_E_s"], r["tau_E_reduced"] * r["time_unit_s"], rel_tol=1e-12)


def test_figure_and_data_written(cheap):
    _, summary, out = cheap
    (fig,) = summary["figures"]
    assert (out / fig["file"]).stat().st_size > 10_000
    assert "tau_E_s" in (out / fig["data"]).read_text().splitlines()[0]


@pytest.mark.slow
@pytest.mark.parametrize("ratio", [0.1, 1.0, 10.0])
def test_linearised_time_matches_full_relaxation(ratio):
    """Full nonlinear relaxation of the pear (16 elements, degree 4, radau rtol 1e-8) against
    the linearised tau_E at the same resolution, fitted on CHECK_WINDOW (see C.full_run; the
    shipped pear-membrane-stokes scene, R0 = 0.2 l: 0.5 %, pear-stokes: 1.5 %)."""
    lin = C.run_case({"ratio": ratio, "elements": 16, "degree": 4})
    full = C.full_run(ratio)
    assert full["status"] == "finished", full["message"]
    rel = abs(full["tau_E_check_s"] / lin["tau_E_s"] - 1)
    print(f"R0 = {ratio:g} l: full tau_E = {full['tau_E_check_s']:.6e} s (driver's window "
          f"{full['relaxation_time']:.6e} s), linearised {lin['tau_E_s']:.6e} s, relative "
          f"difference {rel:.3e}")
    assert rel < 0.03
    assert np.isfinite(full["energy_identity_error"])


def test_a_failed_case_is_a_fail_claim(cheap, tmp_path):
    results, _, _ = cheap
    failed = {"ratio": 1.0, "elements": 16, "degree": 4, "case_failed": "RuntimeError: x"}
    s = C.summarise(results[:3] + [failed] + results[3:], tmp_path)
    bad = [c for c in s["claims"] if not c["pass"]]
    assert len(bad) == 1 and "ratio=1.0" in bad[0]["claim"]
    assert (tmp_path / "crossover.png").stat().st_size > 10_000
