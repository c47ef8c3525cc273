"""Phase diagram at c0 = 0: crossings, fold, stability change, and the command's outputs."""
import json
import os

import pytest

from verification import phase_diagram as pd
from verification.reference import equilibrium


def test_prolate_oblate_crossing_resolved():
    """The crossing is a transversal root of e_prolate - e_oblate and does not move (1e-9) when
    both branches get 16 more modes."""
    v = pd.crossing("prolate", "oblate", 0.6, 0.7)
    w = pd.crossing("prolate", "oblate", 0.6, 0.7, modes={"prolate": 64, "oblate": 64})
    assert abs(v - w) < 1e-9
    p, o = equilibrium(v, 0.0, "prolate"), equilibrium(v, 0.0, "oblate")
    assert abs(p.energy - o.energy) < 1e-12
    assert abs(p.pressure - o.pressure) / 6 > 0.1          # slopes de/dv differ: transversal


@pytest.mark.slow
def test_oblate_stomatocyte_crossing_resolved():
    v = pd.crossing("oblate", "stomatocyte", 0.56, 0.63)
    w = pd.crossing("oblate", "stomatocyte", 0.56, 0.63, modes={"oblate": 64, "stomatocyte": 256})
    assert abs(v - w) < 1e-8


@pytest.mark.slow
def test_phase_diagram_main(tmp_path):
    out = tmp_path / "pd"
    assert pd.main(out=str(out), as_json=True) == 0
    for name in ("phase_diagram.png", "phase_diagram.json", "branch_prolate.csv",
                 "branch_oblate.csv", "branch_stomatocyte.csv"):
        assert os.path.getsize(out / name) > 0
    data = json.loads((out / "phase_diagram.json").read_text())
    s = data["summary"]
    fold = s["fold"]["v"]
    # the fold bounds the stable stomatocyte branch: solvable just below, not just above
    assert equilibrium(fold - 2e-3, 0.0, "stomatocyte").converged
    with pytest.raises(ValueError):
        equilibrium(fold + 2e-3, 0.0, "stomatocyte")
    # the oblate loses stability where its lowest reduced-Hessian eigenvalue changes sign
    (change,) = s["stability_changes"]["oblate"]
    vs = change["v"]
    assert pd.lowest_eigenvalue("oblate", vs + 1e-4) > 0 > pd.lowest_eigenvalue("oblate", vs - 1e-4)
    assert s["oblate_poles_touch"] < vs
    # the asymmetric (stomatocyte) branch leaves the oblate where the oblate loses stability
    assert abs(s["stomatocyte_joins_oblate"] - vs) < 1e-4
    # crossings ordered as on the traced branches
    c = s["crossings"]
    assert s["oblate_poles_touch"] < c["oblate/stomatocyte"]["v"] < c["prolate/oblate"]["v"] < fold
