"""The command line: JSON output, exit codes, one-line errors."""
import json

import pytest

from verification.cli import main

REQUIRED = {"solver", "branch", "reduced_volume", "c0", "energy", "area", "volume", "tension",
            "pressure", "elements", "degree", "seconds", "converged"}


def test_equilibrium_json(capsys):
    code = main(["equilibrium", "--solver", "spline", "--branch", "prolate",
                 "--reduced-volume", "0.8", "--elements", "24", "--degree", "5", "--json"])
    out = capsys.readouterr().out
    d = json.loads(out)
    assert code == 0
    assert REQUIRED <= set(d)
    assert d["converged"] is True and d["solver"] == "spline" and d["branch"] == "prolate"
    assert abs(d["reduced_volume"] - 0.8) < 1e-15 and d["elements"] == 24 and d["degree"] == 5


def test_equilibrium_table(capsys):
    assert main(["equilibrium", "--reduced-volume", "1.0", "--elements", "8"]) == 0
    assert "energy" in capsys.readouterr().out


@pytest.mark.parametrize("argv,needle", [
    (["--reduced-volume", "0"], "reduced-volume"),
    (["--reduced-volume", "1.5"], "reduced-volume"),
    (["--reduced-volume", "nan"], "reduced-volume"),
    (["--reduced-volume", "0.8", "--branch", "banana"], "unknown branch"),
    (["--reduced-volume", "0.8", "--degree", "2"], "degree"),
    (["--reduced-volume", "0.8", "--elements", "2"], "elements"),
    (["--reduced-volume", "1.0", "--branch", "stomatocyte"], "does not exist"),
    (["--reduced-volume", "0.8", "--solver", "nope"], "unknown solver"),
])
def test_impossible_input_exits_2_with_one_line(argv, needle, capsys):
    code = main(["equilibrium", *argv])
    err = capsys.readouterr().err
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in err


def test_non_convergence_is_reported(capsys):
    """Too coarse a mesh for a stomatocyte: the branch is not reached; exit 1, converged false."""
    code = main(["equilibrium", "--branch", "stomatocyte", "--reduced-volume", "0.55",
                 "--elements", "4", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert code == 1 and d["converged"] is False


def test_scenes_lists_every_shipped_file_with_its_description(capsys):
    from vesicle_common import scenes

    assert main(["scenes", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["name"] for r in rows] == scenes.shipped() and len(rows) >= 8
    for r in rows:
        assert r["description"] == scenes.load(r["name"]).description != ""
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == len(rows) and all(ln.split()[0] == r["name"] for ln, r in zip(out, rows))


def test_scenes_picks_up_whatever_is_in_the_folder(tmp_path, monkeypatch, capsys):
    from vesicle_common import scenes

    (tmp_path / "zz-new.toml").write_text('description = "a new one"\n')
    (tmp_path / "broken.toml").write_text("[initial\n")
    monkeypatch.setattr(scenes, "_scene_dir", lambda: tmp_path)
    assert main(["scenes", "--json"]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)}
    assert set(rows) == {"zz-new", "broken"}
    assert rows["zz-new"]["description"] == "a new one"
    assert rows["broken"]["description"].startswith("(invalid scene")


def test_relax_by_name_reaches_the_shipped_scene(monkeypatch, capsys):
    """``vesicle relax NAME`` loads the shipped file (the run itself is replaced: shipped scenes
    take minutes)."""
    from spline_ref import relaxation

    seen = {}

    def fake_run(scene, out=None, quiet=False):
        from vesicle_common import scenes

        seen["scene"] = scenes.load(scene)
        return {"status": "finished"}

    monkeypatch.setattr(relaxation, "run", fake_run)
    assert main(["relax", "oblate-l2", "--json"]) == 0
    assert seen["scene"].name == "oblate-l2" and seen["scene"].initial.branch == "oblate"


def test_relax_slip_reaches_the_spline_model_and_is_refused_for_the_fem(monkeypatch, capsys):
    from spline_ref import relaxation

    seen = {}

    def fake_run(scene, out=None, quiet=False, slip=False):
        seen["slip"] = slip
        return {"status": "finished"}

    monkeypatch.setattr(relaxation, "run", fake_run)
    assert main(["relax", "oblate-membrane", "--slip", "--quiet"]) == 0
    assert seen["slip"] is True
    assert main(["relax", "oblate-membrane", "--quiet"]) == 0
    assert seen["slip"] is False
    assert main(["relax", "oblate-membrane", "--slip", "--solver", "fem", "--quiet"]) == 2
    assert "--slip is a spline option" in capsys.readouterr().err


def test_interrupted_relax_exits_130(monkeypatch, capsys):
    """The driver writes the checkpoint and re-raises KeyboardInterrupt (tests/vesicle_common/
    test_driver.py); the command turns it into exit status 130 and one line."""
    from spline_ref import relaxation

    def interrupted(scene, out=None, quiet=False):
        raise KeyboardInterrupt

    monkeypatch.setattr(relaxation, "run", interrupted)
    assert main(["relax", "oblate-l2", "--quiet"]) == 130
    assert capsys.readouterr().err.strip() == "vesicle: interrupted"
