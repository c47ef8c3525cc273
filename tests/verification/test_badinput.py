"""The bad-input catalogue of ``vesicle relax`` (and its siblings): every wrong scene or flag
exits with status 2 and ONE line on stderr naming the problem, without a traceback, before any
integration."""
import numpy as np
import pytest

from verification.cli import main

GOOD = {
    "initial": 'shape = "mode"\nl = 2\namplitude = 0.05',
    "material": "kappa = 1e-19\nmembrane_viscosity = 5e-9\nbulk_viscosity = 1e-3\n"
                "l2_friction = 1e3\nradius = 1e-6",
    "physics": 'dissipation = ["l2"]\nconstrain_volume = true',
    "discretization": "elements = 8\ndegree = 4",
    "integrator": 'method = "bdf2"\nuntil = 1e-4',
    "output": "every = 1e-4",
}


def scene_text(**changes):
    """The small good scene with tables replaced (a string) or dropped (None)."""
    tables = {**GOOD, **changes}
    return "\n".join(f"[{k}]\n{v}" for k, v in tables.items() if v is not None) + "\n"


CASES = [
    # missing or unknown keys and tables
    ("missing amplitude", dict(initial='shape = "mode"\nl = 2'), "[initial] amplitude is required"),
    ("missing branch", dict(initial='shape = "equilibrium"\nreduced_volume = 0.8'),
     "[initial] branch is required"),
    ("unknown key", dict(material="kapa = 1e-19"), "[material] kapa is unknown"),
    ("unknown table", dict(solver="x = 1"), "scene key solver is unknown"),
    ("key of another shape", dict(initial='shape = "sphere"\naspect = 2.0'),
     "[initial] aspect is not used"),
    # wrong types
    ("elements as string", dict(discretization='elements = "12"'),
     "[discretization] elements must be an integer"),
    ("degree as float", dict(discretization="degree = 4.0"),
     "[discretization] degree must be an integer"),
    ("rtol as bool", dict(integrator="rtol = true"), "[integrator] rtol must be a positive"),
    ("dissipation as number", dict(physics="dissipation = 3"), "[physics] dissipation must be"),
    ("unknown dissipation", dict(physics='dissipation = ["honey"]'),
     "[physics] dissipation entries must be one of"),
    ("table as value", dict(output=None, integrator='method = "bdf2"\nuntil = 1e-4'), None),
    ("unknown method", dict(integrator='method = "rk99"'), "[integrator] method must be one of"),
    ("until word", dict(integrator='until = "forever"'), "[integrator] until must be"),
    ("fixed step without step", dict(integrator='method = "euler"'), "step (seconds) is required"),
    # zero or negative material constants
    ("zero membrane viscosity", dict(material="membrane_viscosity = 0"),
     "[material] membrane_viscosity must be a positive number, got 0"),
    ("negative bulk viscosity", dict(material="bulk_viscosity = -1e-3"),
     "[material] bulk_viscosity must be a positive number"),
    ("zero l2 friction", dict(material="l2_friction = 0.0"), "[material] l2_friction must be"),
    ("zero rigidity", dict(material="kappa = 0"), "[material] kappa must be a positive number"),
    ("negative rigidity", dict(material="kappa = -1e-19"), "[material] kappa must be a positive"),
    ("zero radius", dict(material="radius = 0"), "[material] radius must be a positive"),
    ("negative output interval", dict(output="every = -1"), "[output] every must be a positive"),
    # reduced volume outside (0, 1]
    ("v zero", dict(initial='shape = "equilibrium"\nbranch = "prolate"\nreduced_volume = 0'),
     "[initial] reduced_volume must lie in (0, 1]"),
    ("v above one", dict(initial='shape = "equilibrium"\nbranch = "prolate"\n'
                                 'reduced_volume = 1.2'), "reduced_volume must lie in (0, 1]"),
    ("v negative", dict(initial='shape = "equilibrium"\nbranch = "oblate"\n'
                                'reduced_volume = -0.5'), "reduced_volume must lie in (0, 1]"),
    ("branch absent at v", dict(initial='shape = "equilibrium"\nbranch = "stomatocyte"\n'
                                        'reduced_volume = 1.0'), "does not exist"),
    # unusable initial curves (found by vesicle_common.curves in the driver)
    ("mode through the axis", dict(initial='shape = "mode"\nl = 3\namplitude = 1.5'),
     "initial shape is unusable: the curve touches or crosses the axis"),
    ("mode through the axis, l = 2", dict(initial='shape = "mode"\nl = 2\namplitude = -2.0'),
     "initial shape is unusable"),
    # discretisation
    ("degree too low", dict(discretization="degree = 2"),
     "[discretization] degree must be an integer >= 3, got 2"),
    ("too few elements", dict(discretization="elements = 3"),
     "[discretization] elements must be an integer >= 4"),
    ("too few elements for the mode", dict(initial='shape = "mode"\nl = 6\namplitude = 0.1'),
     "elements must be >= 2 l = 12"),
    ("contradiction", dict(physics='dissipation = ["stokes"]\nconstrain_volume = false'),
     "contradicts the stokes dissipation"),
]


def run_cli(argv, capsys):
    code = main(argv)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    return code, lines, err


def assert_one_line(code, lines, err, needle):
    assert code == 2, (code, err)
    assert len(lines) == 1, err
    assert "Traceback" not in err and lines[0].startswith("vesicle: error: ")
    if needle is not None:
        assert needle in lines[0], lines[0]


@pytest.mark.parametrize("name,changes,needle", CASES, ids=[c[0] for c in CASES])
def test_bad_scene_exits_2_with_one_line(name, changes, needle, tmp_path, capsys):
    if name == "table as value":  # a key given where a table is expected
        text = 'output = 3\n' + scene_text(output=None)
        needle = "scene key output must be a table"
    else:
        text = scene_text(**changes)
    path = tmp_path / "bad.toml"
    path.write_text(text)
    code, lines, err = run_cli(["relax", str(path), "--out", str(tmp_path / "out"), "--quiet"],
                               capsys)
    assert_one_line(code, lines, err, needle)
    assert not (tmp_path / "out" / "trajectory.npz").exists()  # nothing was integrated


def test_self_crossing_initial_curve(tmp_path, capsys, monkeypatch):
    """A model whose initial meridian crosses itself (r > 0 everywhere) is refused: the spline
    scenes cannot make one, so the model's meridian is replaced by a looping curve."""
    from spline_ref.relaxation import SplineModel

    def loop(self, P, m):
        s = np.linspace(0, 1, m)
        r = np.sin(np.pi * s)
        r[[0, -1]] = 0.0
        return r, 0.5 * np.sin(3 * np.pi * s)

    monkeypatch.setattr(SplineModel, "meridian", loop)
    path = tmp_path / "s.toml"
    path.write_text(scene_text())
    code, lines, err = run_cli(["relax", str(path), "--out", str(tmp_path / "o")], capsys)
    assert_one_line(code, lines, err, "initial shape is unusable: the curve crosses itself")


@pytest.mark.parametrize("case", ["unknown name", "unreadable", "folder", "not toml",
                                  "resume without checkpoint", "resume without out",
                                  "checkpoint steps", "unknown solver", "render no run"])
def test_bad_files_and_flags(case, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)  # the default output folder runs/NAME is relative
    good = tmp_path / "good.toml"
    good.write_text(scene_text())
    argv, needle = {
        "unknown name": (["relax", "no-such-scene"], "neither a TOML file nor a shipped scene"),
        "unreadable": (["relax", str(tmp_path / "bin.toml")], "cannot be read"),
        "folder": (["relax", str(tmp_path)], "is a folder"),
        "not toml": (["relax", str(tmp_path / "x.toml")], "not valid TOML"),
        "resume without checkpoint": (["relax", str(good), "--out", str(tmp_path / "n"),
                                       "--resume"], "no checkpoint"),
        "resume without out": (["relax", str(good), "--resume"], "no checkpoint checkpoint.npz"
                                                                  " in runs/good"),
        "checkpoint steps": (["relax", str(good), "--checkpoint-steps", "0"],
                             "--checkpoint-steps must be positive"),
        "unknown solver": (["relax", str(good), "--solver", "magic"], "--solver must be"),
        "render no run": (["render", str(tmp_path)], "not a run folder"),
    }[case]
    (tmp_path / "bin.toml").write_bytes(b"name = \"\xff\xfe\"\n")  # not UTF-8
    (tmp_path / "x.toml").write_text("[initial\nshape = sphere\n")
    code, lines, err = run_cli(argv, capsys)
    assert_one_line(code, lines, err, needle)
