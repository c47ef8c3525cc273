"""The cross-code study (verification/studies/crosscode.py): rate agreement of the two solvers,
the curve distance, and (slow) one shipped scene run by both."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

_PATH = Path(__file__).resolve().parents[2] / "verification" / "studies" / "crosscode.py"


def _study():
    spec = importlib.util.spec_from_file_location("crosscode_study", _PATH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


cc = _study()


def test_curve_distance_of_concentric_semicircles():
    t = np.linspace(0.0, np.pi, 3001)
    a = np.array([np.sin(t), -np.cos(t)]).T
    b = (1.0 + 1e-5) * np.array([np.sin(t[::3]), -np.cos(t[::3])]).T
    assert cc.curve_distance(a, b) == pytest.approx(1e-5, rel=1e-3)


@pytest.mark.parametrize("dissipation", [["l2"], pytest.param(["membrane"], marks=pytest.mark.slow)])
def test_fem_and_spline_rates_agree(dissipation):
    """Measured max relative difference l = 2..8 at sigma = 0: l2 7e-7, membrane 6e-7 (the FEM's
    own discretisation error; the spline's is ~1e-10)."""
    r = cc.run_case({"kind": "rates", "dissipation": dissipation, "tension": 0.0})
    assert r["difference"] < 1e-6


def test_cases_and_summary(tmp_path):
    assert any(c["kind"] == "scene" for c in cc.cases("default"))
    # a rate case the FEM does not run: reported as "not built", no claim
    r = {"kind": "rates", "dissipation": ["stokes"], "tension": 0.0, "fem": None,
         "difference": None, "spline": {"rates": {"2": 1.0}, "elements": 48, "degree": 5,
                                        "error_vs_reference": 1e-8}}
    out = cc.summarise([r], tmp_path)
    # no scene pair, no distances: no figure (an empty axis is not a figure)
    assert not (tmp_path / "crosscode_distance.png").exists() and not out["figures"]
    assert out["tables"] and out["tables"][0]["rows"][0][-1] == "not built"
    assert not out["claims"]


def test_the_distance_figure_has_the_pairs_data(tmp_path):
    """A scene pair with distances at matched times: the figure and its JSON hold them."""
    import json

    summ = {"status": "finished", "relaxation_time": 1e-2, "final_energy": 1.2,
            "energy_identity_error_body": 1e-9, "elements": 24, "degree": 5, "mesh": "material"}
    r = {"kind": "scene", "scene": "pear-membrane", "spline": cc._summary_keys(summ),
         "fem": cc._summary_keys({**summ, "degree": 3, "mesh": "normal",
                                  "pressure_space": "P2/2"}),
         "seconds": {"spline": 1.0, "fem": 2.0}, "times_s": [0.0, 0.01, 0.02],
         "distance": [1e-6, 3e-6, 2e-6], "max_distance": 3e-6, "max_distance_aligned": 3e-6,
         "tau_difference": 0.0, "energy_difference": 0.0}
    out = cc.summarise([r], tmp_path)
    assert [f["file"] for f in out["figures"]] == ["crosscode_distance.png"]
    data = json.loads((tmp_path / "crosscode_distance.json").read_text())
    (key, d), = data.items()
    assert key.startswith("pear-membrane@24/24") and d["distance"] == [1e-6, 3e-6, 2e-6]


def test_a_skipped_pair_is_a_failed_claim_not_a_crash(tmp_path):
    """A pair the FEM cannot run (e.g. stokes before membrane_fem had the bulk fluid) is
    reported: a table row and a failing claim with the reason."""
    skipped = {"kind": "scene", "scene": "pear-stokes", "fem_elements": None,
               "spline_elements": None, "skipped": "not run: no bulk fluid",
               "spline": cc._summary_keys({"status": "not run (FEM skipped)"}),
               "fem": cc._summary_keys({"status": "not run: no bulk fluid"}),
               "seconds": {"spline": 0.0, "fem": 0.0}, "tau_difference": None,
               "energy_difference": None, "max_distance": None}
    out = cc.summarise([skipped], tmp_path)
    claims = [c for c in out["claims"] if "pear-stokes" in c["claim"]]
    assert len(claims) == 1 and not claims[0]["pass"] and "bulk" in claims[0]["measured"]
    assert out["tables"][-1]["rows"][0][0] == "pear-stokes"


def test_a_run_stopped_by_its_wall_limit_cannot_pass_a_comparison(tmp_path):
    """A pair where one solver stopped early (--full's wall limit on a crawling scene): the row
    shows the status with the time reached, and the tau / e / distance claims fail even where
    the numbers happen to be close (they compare a stopped state, not the relaxation)."""
    done = {"status": "finished", "relaxation_time": 1e-2, "final_energy": 1.2,
            "energy_identity_error_body": 1e-9, "elements": 24, "degree": 5, "t_end_s": 3.0}
    stopped = {**done, "status": "failed: max_wall", "t_end_s": 1.92345}
    r = {"kind": "scene", "scene": "stomatocyte-membrane-free", "spline": cc._summary_keys(done),
         "fem": cc._summary_keys({**stopped, "degree": 3}), "seconds": {"spline": 1.0, "fem": 2.0},
         "times_s": [0.0], "distance": [1e-6], "max_distance": 1e-6, "max_distance_aligned": 1e-6,
         "tau_difference": 0.0, "energy_difference": 0.0}
    out = cc.summarise([r], tmp_path)
    row = out["tables"][-1]["rows"][0]
    assert row[3] == "finished" and row[4] == "failed: max_wall at t = 1.923 s"
    comparisons = [c for c in out["claims"] if c["claim"].endswith("agrees")]
    assert len(comparisons) == 3
    assert all(not c["pass"] and "not a result: fem failed: max_wall" in c["measured"]
               for c in comparisons)
    # the identity along the part that ran is still a claim of its own
    assert all(c["pass"] for c in out["claims"] if "energy identity" in c["claim"])


def test_a_snap_through_is_timed_in_both_runs_and_tabled(tmp_path):
    """_snap: the time of each run's smallest step where it falls below the driver's
    COLLAPSE_STEP viscous times (tau = 0.05 s here: 5e-8 s; a dimple popping) and their
    relative difference; nothing for runs without one. summarise tables it."""
    def traj(t_star, h_min):
        t = np.linspace(0.0, 3.0, 301)
        h = np.full_like(t, 1e-2)
        h[np.argmin(abs(t - t_star))] = h_min
        return {"step_times_s": t, "step_sizes_s": h, "times_s": np.array([0.0, 3.0]),
                "times_reduced": np.array([0.0, 60.0])}

    snap = cc._snap(traj(2.30, 1e-13), traj(2.31, 1e-12))
    assert snap["snap_times_s"] == pytest.approx({"spline": 2.30, "fem": 2.31}, rel=1e-15)
    assert snap["snap_difference"] == pytest.approx(0.01 / 2.30, rel=1e-12)
    assert cc._snap(traj(2.30, 1e-6), traj(2.31, 1e-6)) == {}
    assert "snap_difference" not in cc._snap(traj(2.30, 1e-13), traj(2.31, 1e-6))
    done = {"status": "finished", "relaxation_time": 1e-2, "final_energy": 1.0,
            "energy_identity_error_body": 1e-9, "elements": 48, "degree": 5, "t_end_s": 3.0}
    r = {"kind": "scene", "scene": "stomatocyte-membrane-free", "spline": cc._summary_keys(done),
         "fem": cc._summary_keys({**done, "degree": 3}), "seconds": {"spline": 1.0, "fem": 2.0},
         "times_s": [0.0], "distance": [1e-6], "max_distance": 1e-6, "max_distance_aligned": 1e-6,
         "tau_difference": 0.0, "energy_difference": 0.0, **snap}
    out = cc.summarise([r], tmp_path)
    table = next(t for t in out["tables"] if t["caption"].startswith("Fast events"))
    assert table["rows"] == [[cc._label(r), "2.3000000", "2.3100000", "4.348e-03"]]


def test_membrane_scenes_use_the_slaved_parametrisation_stomatocytes_the_convex_one():
    full = cc.cases("full")
    for c in full:
        if c["kind"] == "scene" and "membrane" in c["scene"]:
            if c["scene"].startswith("stomatocyte"):
                assert c["fem_mesh"] == "material"
                assert c["fem_pressure"] == "P2+slaved+convex" + (
                    "+fastpoles" if c["scene"] in cc.FEM_FAST_POLES_SCENES else "")
            else:
                assert c["fem_mesh"] == "material" and c["fem_pressure"] == "P2+slaved"
    assert any(c.get("spline_elements") == 48 for c in full)
    # the default's pairs stay within its budget: at most 32 elements (oblate-l2 at 32/32)
    assert all((c.get("fem_elements") or 24) <= 32 for c in cc.cases("default"))


@pytest.mark.slow
def test_oblate_l2_both_solvers():
    """The default report's pair, oblate-l2 at 32/32 (spline degree 5), meets the targets;
    measured: tau_E differs by 1.4e-6, e by 1.3e-9, the shapes by 8.9e-7 R0 (24/24: 1.1e-4,
    1.9e-8, 2.2e-6 R0)."""
    r = cc.run_case(cc._scene("oblate-l2", 32, 32))
    assert r["spline"]["status"] == r["fem"]["status"] == "finished"
    assert r["tau_difference"] < 1e-5 and r["energy_difference"] < 5e-9
    assert r["max_distance"] < 5e-6


@pytest.mark.slow
def test_pear_l2_both_solvers_at_48_elements_meet_the_issue_targets():
    """Measured (48 spline spans of degree 5, 48 Hermite elements): tau_E differs by 2.4e-6,
    e by 1.2e-9, shape distance at most 7.7e-7 R0 (issue 7 targets: 1e-4, 1e-8, 1e-4 R0); at the
    scene's 24 / 24 the differences are 4.5e-3, 4.3e-8, 1.5e-4 (each solver's discretisation
    error: the spline's 24-span pear is 1.5e-4 R0 from the FEM pears at 24 and 48 elements,
    which agree to 8e-6)."""
    r = cc.run_case({"kind": "scene", "scene": "pear-l2", "fem_elements": 48,
                     "spline_elements": 48, "max_wall": cc.FULL_MAX_WALL})
    assert r["spline"]["status"] == r["fem"]["status"] == "finished"
    assert r["tau_difference"] < 1e-5
    assert r["energy_difference"] < 5e-9
    assert r["max_distance"] < 5e-6


def test_summarise_reports_a_failed_case_and_keeps_the_rest(tmp_path):
    """A case whose run_case raised (marked by the runner) becomes a FAIL claim naming it; the
    other results are summarised as usual."""
    from verification.sweeps import failed_result

    bad = failed_result({"kind": "scene", "scene": "pear-l2"}, ValueError("boom"))
    s = cc.summarise([bad], tmp_path)
    assert any(not c["pass"] and "boom" in str(c["measured"]) for c in s["claims"])


@pytest.mark.slow
def test_oblate_membrane_goes_through_the_cap_pop_out_in_both_solvers():
    """oblate-membrane at 24/24 (the FEM with the scene's material mesh and the P2 tension):
    the dimple cap pops out within 3e-5 s, where the FEM's steps fall to ~5e-12 s; the driver's
    geometric collapse rule lets it through. Measured: tau_E differs by 5e-6, shapes by at most
    9.5e-6 R0; the final e by 4.9e-6 (the P2 tension locks the FEM's node distribution: a FAIL
    of the 1e-8 target, recorded here as measured)."""
    r = cc.run_case({"kind": "scene", "scene": "oblate-membrane", "fem_elements": None,
                     "spline_elements": None, "fem_mesh": None, "fem_pressure": None})
    assert r["spline"]["status"] == r["fem"]["status"] == "finished", r["fem"]["message"]
    assert r["tau_difference"] < 1e-4
    assert r["max_distance"] < 2e-5
    assert 1e-6 < r["energy_difference"] < 1e-5


def test_the_free_stomatocyte_pairs_the_fems_slaved_l2_flow_with_the_splines_own_mesh():
    """stomatocyte-l2-free: the FEM's material mesh collapses at a pole after the retraction and
    the spline's slaved flow does not pass it at 48 spans (FEM_SLAVED_L2_SCENES), so the FEM
    runs slaved and the spline on its own mesh, in the full study at 48 spans / 24 elements."""
    assert cc.fem_settings("stomatocyte-l2-free") == {"fem_mesh": "material",
                                                      "fem_pressure": "+slaved+convex+straight"}
    assert cc.spline_settings("stomatocyte-l2-free") == {"spline_slip": False}
    assert ("stomatocyte-l2-free", 48, 24) in cc.FULL_PAIRS
    # the pairs that meet every target (measured, FULL_PAIRS' record)
    for name in ("stomatocyte-l2", "stomatocyte-membrane", "stomatocyte-stokes",
                 "stomatocyte-membrane-stokes"):
        assert (name, 128, 96) in cc.FULL_PAIRS
    # every shipped scene has a pair above its own resolution; stomatocyte-membrane-free's
    # (the spline slaved, the FEM's slip with the small pole stiffness) with more wall
    paired = {p[0] for p in cc.FULL_PAIRS}
    assert set(cc._shipped()) - paired == set()
    assert cc.spline_settings("stomatocyte-membrane-free") == {"spline_slip": True}
    assert cc.fem_settings("stomatocyte-membrane-free") == {
        "fem_mesh": "material", "fem_pressure": "P2+slaved+convex+fastpoles"}
    walls = {(c["scene"], c["spline_elements"], c["fem_elements"]): c["max_wall"]
             for c in cc.cases("full") if c["kind"] == "scene"}
    assert walls[("stomatocyte-membrane-free", 128, 64)] == 5400.0
    assert walls[("stomatocyte-membrane", 128, 96)] == cc.FULL_MAX_WALL
    # the slaved stomatocyte-l2 keeps only the small pole stiffness in the FEM's flow, and the
    # slip's straight-line Hessian it was measured with (FEM_STRAIGHT_SCENES)
    assert cc.fem_settings("stomatocyte-l2") == {
        "fem_mesh": "material", "fem_pressure": "+slaved+convex+fastpoles+straight"}
    # the other free L2 scene keeps both solvers' own meshes
    assert cc.fem_settings("pear-l2-free") == {"fem_mesh": None, "fem_pressure": None}


def test_end_states_of_the_shipped_scenes():
    """A constant-volume quench ends at the equilibrium of its reduced volume and quenched c0
    (the pear on the prolate branch); a free-volume scene has no end-state case (it ends at the
    sphere, compared by the rate cases)."""
    assert cc.end_state("pear-membrane-stokes") == (0.8, 0.0, "prolate")
    assert cc.end_state("stomatocyte-l2") == (0.55, 0.0, "stomatocyte")
    assert cc.end_state("pear-l2-free") is None and cc.end_state("oblate-l2") is None
    linear = [c for c in cc.cases("default") if c["kind"] == "linear"]
    assert {c["scene"] for c in linear} == {n for n in cc._shipped() if cc.end_state(n)}
    assert not [c for c in cc.cases("quick") if c["kind"] == "linear"]


@pytest.mark.parametrize("scene,elements", [("pear-membrane-stokes", 64), ("stomatocyte-l2", 64),
                                            ("stomatocyte-membrane", 112)])
def test_end_state_rates_of_the_two_solvers_agree(scene, elements):
    """The slowest shape modes of the linearised flow at the end state, both solvers at the same
    number of elements: measured differences in gamma_1 4.6e-6 (prolate, membrane + stokes, 64),
    6.8e-5 (stomatocyte, l2, 64; 8.6e-7 at 96) and 3.3e-5 (stomatocyte, membrane, 112, the FEM
    with the P2 tension on element pairs); the claim's tolerance is the issue's 1e-4. The second
    mode agrees as well, and tau_E is tau / (2 gamma_1)."""
    r = cc.run_case({"kind": "linear", "scene": scene, "elements": elements})
    assert r["difference"] < 1e-4 and r["difference_second"] < 1e-4
    sp = r["spline"]
    assert sp["tau_E_s"] == pytest.approx(0.5 * r["time_unit_s"] / sp["rates"][0], rel=1e-12)
    assert all(s >= cc.LINEAR_SHARE for s in sp["shares"] + r["fem"]["shares"])
    local = scene != "stomatocyte-l2"
    assert r["fem"]["pressure_space"] == ("P2/2" if local else None)
    if local:
        assert all(s < cc.LINEAR_STRETCH for s in sp["stretches"] + r["fem"]["stretches"])
        # the stretching modes slower than the shape mode (measured at the stomatocyte, 112:
        # spline 22 from 9.6e-3 / tau, FEM 7 from 9.2e-3): counted, all below gamma_1
        for side in (sp, r["fem"]):
            k, slowest = side["slow_stretching"], side["slowest_stretching"]
            assert (k == 0 and slowest is None) or 0 < slowest < side["rates"][0]


@pytest.mark.slow
def test_fem_stomatocyte_rate_with_the_p2_tension_locks():
    """Under local inextensibility at the stomatocyte the FEM's rate with the P2 tension on every
    element (the tension of its runs) lies above the spline's and approaches it slowly
    (measured gamma_1 at 48 / 64 elements: FEM 1.0950 / 1.0575, spline 1.0320 / 1.0250, the
    difference falling like h^2.3; 128: 1.0310 / 1.02457), the P2 tension on element pairs does
    not (1.02470 at 64). (At 32 elements the shape and stretching modes mix: LINEAR_STRETCH.)"""
    coarse = cc.run_case({"kind": "linear", "scene": "stomatocyte-membrane", "elements": 48,
                          "fem_pressure": "P2"})
    fine = cc.run_case({"kind": "linear", "scene": "stomatocyte-membrane", "elements": 64,
                        "fem_pressure": "P2"})
    pairs = cc.run_case({"kind": "linear", "scene": "stomatocyte-membrane", "elements": 64})
    assert fine["fem"]["rates"][0] > fine["spline"]["rates"][0]
    assert fine["difference"] < 0.6 * coarse["difference"]
    assert fine["difference"] > 0.02 and pairs["difference"] < 5e-4
    assert abs(fine["spline"]["rates"][0] / coarse["spline"]["rates"][0] - 1) < 0.1


def test_summary_of_end_state_cases_claims_the_finest_resolution(tmp_path):
    """The end-state table has a row per case; the claim per scene is the finest one's."""
    def case(n, diff):
        g = 1.0 + diff
        return {"kind": "linear", "scene": "stomatocyte-membrane", "elements": n,
                "end_state": {"reduced_volume": 0.55, "c0": 0.0, "branch": "stomatocyte"},
                "dissipation": ["membrane"], "time_unit_s": 0.05,
                "spline": {"rates": [1.0, 11.7], "shares": [0.41, 0.6], "tau_E_s": 0.025},
                "fem": {"rates": [g, 11.7], "shares": [0.41, 0.6], "tau_E_s": 0.025 / g},
                "difference": diff, "difference_second": 0.0,
                "seconds": {"spline": 1.0, "fem": 2.0}}
    fine, coarse = case(96, 5e-5), case(48, 7e-2)
    coarse["spline"] = {**coarse["spline"], "tau_E_s": 0.03}
    summ = {"status": "finished", "relaxation_time": 0.3, "final_energy": 1.98,
            "energy_identity_error_body": 1e-9, "elements": 24, "degree": 5}
    run = {"kind": "scene", "scene": "stomatocyte-membrane", "spline": cc._summary_keys(summ),
           "fem": cc._summary_keys({**summ, "degree": 3}), "seconds": {"spline": 1.0, "fem": 2.0},
           "times_s": [0.0], "distance": [1e-6], "max_distance": 1e-6,
           "max_distance_aligned": 1e-6, "tau_difference": 0.0, "energy_difference": 0.0}
    out = cc.summarise([fine, run, coarse], tmp_path)
    table = next(t for t in out["tables"] if t["caption"].startswith("Asymptotic"))
    assert [row[3] for row in table["rows"]] == [48, 96]
    claims = [c for c in out["claims"] if "end state" in c["claim"]]
    assert len(claims) == 1 and claims[0]["pass"] and "96 elements" in claims[0]["claim"]
    # the scene table shows the finest end-state tau_E beside the runs' fitted ones
    scenes = out["tables"][-1]
    col = scenes["columns"].index("end-state tau_E")
    assert scenes["rows"][0][0] == "stomatocyte-membrane" and scenes["rows"][0][col] == "2.500e-02"
