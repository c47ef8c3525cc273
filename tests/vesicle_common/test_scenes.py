"""Scene files: defaults, the issue's example, and the error catalogue (each error names its
key)."""
import dataclasses

import pytest

from vesicle_common import scenes as Sc

EXAMPLE = """
name = "stomatocyte-membrane"
[initial]
shape = "equilibrium"
branch = "stomatocyte"
reduced_volume = 0.59
c0 = 0.0
[material]
kappa = 1e-19
membrane_viscosity = 5e-9
bulk_viscosity = 1e-3
l2_friction = 1e3
radius = 1e-6
[physics]
dissipation = ["membrane"]
constrain_volume = true
c0 = 0.0
[discretization]
elements = 48
degree = 4
[integrator]
method = "radau"
rtol = 1e-6
until = "equilibrium"
energy_tol = 1e-8
[output]
every = 0.01
"""


def test_issue_example_parses_and_is_frozen():
    s = Sc.loads(EXAMPLE)
    assert s.name == "stomatocyte-membrane"
    assert s.initial == Sc.Initial("equilibrium", branch="stomatocyte", reduced_volume=0.59, c0=0.0)
    assert s.material.kappa == 1e-19 and s.material.radius == 1e-6
    assert s.physics.dissipation == ("membrane",) and s.physics.constrain_volume
    assert s.discretization == Sc.Discretization(48, 4)
    assert s.integrator.until == "equilibrium" and s.integrator.energy_tol == 1e-8
    assert s.output.every == 0.01
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "x"
    # time unit: mu R0^2 / kappa = 5e-9 * 1e-12 / 1e-19 = 0.05 s
    assert abs(s.viscous_time() - 0.05) < 1e-15


def test_defaults_and_l2_time_unit():
    s = Sc.loads('[physics]\ndissipation = ["l2"]\n', default_name="x")
    assert s.name == "x" and s.initial.shape == "sphere"
    assert s.discretization == Sc.Discretization() and s.integrator.method == "bdf2"
    # mu_hat R0^4 / kappa = 1e3 * 1e-24 / 1e-19
    assert abs(s.viscous_time() - 1e-2) < 1e-16
    s = Sc.loads('[initial]\nshape = "mode"\nl = 3\namplitude = 0.01\n'
                 '[integrator]\nuntil = 2\nmethod = "rk4"\nstep = 1e-6\n')
    assert s.initial.l == 3 and s.integrator.until == 2.0 and s.integrator.step == 1e-6


@pytest.mark.parametrize("text,match", [
    ("[material]\nkapa = 1e-19", r"scene key \[material\] kapa is unknown"),
    ("[material]\nkappa = -1", r"\[material\] kappa must be a positive number, got -1"),
    ("[material]\nmembrane_viscosity = 0", r"\[material\] membrane_viscosity must be a positive"),
    ("[material]\nradius = \"1um\"", r"\[material\] radius must be a positive number"),
    ("[material]\nl2_friction = true", r"\[material\] l2_friction must be a positive number"),
    ("colour = 1", r"scene key colour is unknown"),
    ("material = 3", r"scene key material must be a table"),
    ("name = 3", r"scene key name"),
    ("[initial]\nshape = \"cube\"", r"\[initial\] shape must be one of"),
    ("[initial]\nshape = \"ellipsoid\"", r"\[initial\] aspect is required"),
    ("[initial]\nshape = \"sphere\"\naspect = 2", r"\[initial\] aspect is not used"),
    ("[initial]\nshape = \"mode\"\nl = 1\namplitude = 0.1", r"\[initial\] l must be an integer"),
    ("[initial]\nshape = \"mode\"\nl = 2.0\namplitude = 0.1", r"\[initial\] l must be an integer"),
    ("[initial]\nshape = \"equilibrium\"\nbranch = \"oblate\"\nreduced_volume = 1.2",
     r"\[initial\] reduced_volume must lie in \(0, 1\]"),
    ("[initial]\nshape = \"equilibrium\"\nbranch = \"oblate\"\nreduced_volume = 0",
     r"\[initial\] reduced_volume must lie in \(0, 1\]"),
    ("[initial]\nshape = \"equilibrium\"\nbranch = \"disc\"\nreduced_volume = 0.6",
     r"\[initial\] branch must be one of"),
    ("[physics]\ndissipation = [\"stokes\"]\nconstrain_volume = false",
     r"constrain_volume = false contradicts the stokes dissipation"),
    ("[physics]\ndissipation = [\"friction\"]", r"\[physics\] dissipation entries must be one of"),
    ("[physics]\ndissipation = []", r"\[physics\] dissipation must be a non-empty list"),
    ("[physics]\nconstrain_volume = 1", r"\[physics\] constrain_volume must be true or false"),
    ("[physics]\nc0 = \"zero\"", r"\[physics\] c0 must be a finite number"),
    ("[physics]\nc0 = nan", r"\[physics\] c0 must be a finite number"),
    ("[discretization]\ndegree = 2", r"\[discretization\] degree must be an integer >= 3"),
    ("[discretization]\nelements = 2", r"\[discretization\] elements must be an integer >= 4"),
    ("[discretization]\nelemnts = 20", r"scene key \[discretization\] elemnts is unknown"),
    ("[integrator]\nmethod = \"lsoda\"", r"\[integrator\] method must be one of"),
    ("[integrator]\nmethod = \"euler\"", r"\[integrator\] step .* required"),
    ("[integrator]\nrtol = 0", r"\[integrator\] rtol must be a positive number"),
    ("[integrator]\nrtol = 2", r"\[integrator\] rtol must be < 1"),
    ("[integrator]\nuntil = \"forever\"", r"\[integrator\] until must be"),
    ("[integrator]\nuntil = -1", r"\[integrator\] until must be"),
    ("[integrator]\nenergy_tol = -1e-8", r"\[integrator\] energy_tol must be a positive"),
    ("[output]\nevery = 0", r"\[output\] every must be a positive number"),
    ("[output]\nevry = 1", r"scene key \[output\] evry is unknown"),
    ("[output\nevery = 1", r"not valid TOML"),
])
def test_error_catalogue(text, match):
    with pytest.raises(ValueError, match=match):
        Sc.loads(text)


def test_load_from_file(tmp_path):
    p = tmp_path / "my-run.toml"
    p.write_text('[physics]\ndissipation = ["l2"]\n')
    assert Sc.load(str(p)).name == "my-run"
    with pytest.raises(ValueError, match="neither a TOML file nor a shipped scene"):
        Sc.load("no-such-scene")


def test_scene_methods_are_integrators():
    from vesicle_common.integrators import METHODS

    assert set(Sc.METHODS) == set(METHODS)


def test_shipped_scenes_load():
    """One scene per case of the seed's results chapter (the bulk-fluid ones are added by their
    own helper: whatever is in the folder must load, with a description for vesicle scenes)."""
    names = Sc.shipped()
    assert {"oblate-l2", "oblate-membrane", "pear-l2", "pear-membrane", "pear-l2-free",
            "pear-membrane-free", "stomatocyte-l2", "stomatocyte-membrane",
            "stomatocyte-l2-free", "stomatocyte-membrane-free"} <= set(names)
    for name in names:
        s = Sc.load(name)
        assert s.name == name and Sc.load(name + ".toml") == s
        assert s.initial.shape == "equilibrium" and s.description
