"""Phase study: identities along the traced prolate branch and the prolate/oblate crossing."""
import pytest

from verification.studies import phase


@pytest.fixture(scope="module")
def part(tmp_path_factory):
    c = phase.cases("quick")
    results = [phase.run_case(x) for x in c if x.get("branch") == "prolate"
               or x.get("pair") == "prolate/oblate"]
    out = tmp_path_factory.mktemp("phase")
    return results, phase.summarise(results, out), out


def test_identity_and_crossing_claims(part):
    """Measured: per-step |de - p dv/6| 6e-6, |p - 2 sigma/v| 8e-13, equal e at the crossing 4e-15."""
    _, summary, out = part
    by = {c["claim"].split(" (")[0].split(":")[0]: c for c in summary["claims"]}
    slope = by["de/dv = p/6 along every traced branch"]
    assert slope["pass"] and slope["measured"] < phase.SLOPE_TOLERANCE
    p = by["p = 2 sigma / v at c0 = 0 at every traced point"]
    assert p["pass"] and p["measured"] < phase.PRESSURE_TOLERANCE
    cross = [c for c in summary["claims"] if "prolate/oblate crossing" in c["claim"]]
    assert cross and cross[0]["pass"]
    assert (out / "phase_diagram.png").stat().st_size > 10_000


def test_crossing_near_literature(part):
    results, _, _ = part
    (c,) = [r for r in results if r["part"] == "crossing"]
    assert 0.6 < c["v"] < 0.7 and abs(c["v"] - c["sbl91"]) < 1e-3   # one unit of the quoted 0.652


@pytest.mark.slow
def test_whole_phase_study(tmp_path):
    results = [phase.run_case(c) for c in phase.cases("default")]
    summary = phase.summarise(results, tmp_path)
    assert all(c["pass"] for c in summary["claims"]), summary["claims"]
    assert len(summary["claims"]) == 6


def test_a_failed_case_is_a_fail_claim(part, tmp_path):
    results, summary, _ = part
    failed = {"part": "trace", "branch": "oblate", "v_stop": 0.5,
              "case_failed": "FloatingPointError: overflow"}
    s = phase.summarise(results + [failed], tmp_path)
    bad = [c for c in s["claims"] if not c["pass"]]
    assert len(bad) == 1 and "branch=oblate" in bad[0]["claim"]
    assert len(s["claims"]) == len(summary["claims"]) + 1
    assert (tmp_path / "phase_diagram.png").stat().st_size > 10_000
