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
