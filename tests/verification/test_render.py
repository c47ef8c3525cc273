"""``vesicle relax`` writes a VTU series that pyvista reads back as a time series with the
spline fields; ``vesicle render`` draws non-blank frames off screen and the matplotlib plots."""
import json

import numpy as np
import pytest

from spline_ref import relaxation as R
from verification.cli import main
from vesicle_common import scenes as Sc

SCENE = """
name = "render-test"
[initial]
shape = "mode"
l = 3
amplitude = 0.15
[physics]
dissipation = ["l2"]
[discretization]
elements = 12
degree = 4
[integrator]
method = "radau"
rtol = 1e-7
until = 2e-3
[output]
every = 5e-4
"""
FIELDS = {"H", "v_n", "v_t", "tension", "traction"}


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    s = R.run(Sc.loads(SCENE), out=d, quiet=True)
    assert s["status"] == "finished"
    return d, s


def test_series_reads_back_with_the_fields(run_dir):
    pv = pytest.importorskip("pyvista")
    d, s = run_dir
    reader = pv.PVDReader(str(d / "surface" / "surface.pvd"))
    traj = np.load(d / "trajectory.npz")
    assert np.allclose(reader.time_values, traj["times_s"], rtol=1e-15, atol=0)
    reader.set_active_time_value(reader.time_values[0])
    mesh = reader.read()[0]
    assert FIELDS <= set(mesh.point_data.keys())
    assert mesh.n_points == 2 + (121 - 2) * 48
    # the first surface: the area is 4 pi (R0 = 1) to the triangulation's error, and the
    # flow has begun: v_n is not zero, H ranges around the sphere's 2
    assert abs(mesh.area / (4 * np.pi) - 1) < 2e-3
    assert np.abs(mesh.point_data["v_n"]).max() > 1e-3
    H = mesh.point_data["H"]
    assert H.min() < 2 < H.max()
    # the tension of an L2 flow is one number per time
    assert np.ptp(mesh.point_data["tension"]) == 0.0
    assert s["surface"]["count"] == len(reader.time_values) == s["outputs"]


def test_render_command_draws_frames_and_plots(run_dir, tmp_path, capsys):
    import matplotlib.image as mpimg

    d, s = run_dir
    code = main(["render", str(d), "--field", "v_n", "--out", str(tmp_path), "--frames", "2",
                 "--times", "0,1e-3,2e-3", "--json"])
    assert code == 0
    made = json.loads(capsys.readouterr().out)
    assert len(made["frames"]) == 2 and len(made["plots"]) == 2
    for png in made["frames"]:
        img = mpimg.imread(png)[..., :3]
        background = np.all(img > 0.98, axis=-1)
        assert 0.05 < 1 - background.mean() < 0.95  # the vesicle covers part of the frame
        assert img.std() > 0.05  # not a flat frame
    if made["movie"] is None:
        assert "imageio-ffmpeg" in made["movie_note"]
    code = main(["render", str(d), "--times", "1.0"])  # outside the run: one-line error
    assert code == 2 and "outside the run" in capsys.readouterr().err
