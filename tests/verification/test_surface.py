"""Surfaces of revolution: watertight, outward oriented, right area and volume, readable series."""
import os

import numpy as np
import pytest

from verification.surface import revolve, write_series


def circle(m=101):
    th = np.linspace(0.0, np.pi, m)
    r = np.sin(th)
    r[0] = r[-1] = 0.0
    return r, -np.cos(th)


def edges_of(tri):
    e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    return e


def test_watertight_oriented_manifold():
    r, z = circle(41)
    pts, tri, _ = revolve(r, z, n_phi=24)
    directed = edges_of(tri)
    # consistent orientation: every directed edge once, and its reverse once
    keys = directed[:, 0] * len(pts) + directed[:, 1]
    assert np.unique(keys).size == keys.size
    rev = directed[:, 1] * len(pts) + directed[:, 0]
    assert set(rev.tolist()) == set(keys.tolist())
    und = np.unique(np.sort(directed, 1), axis=0)
    assert len(pts) - len(und) + len(tri) == 2  # Euler characteristic of a sphere
    assert len(np.unique(tri)) == len(pts)      # no unused vertex


def test_volume_area_and_outward_normals():
    r, z = circle(801)
    pts, tri, _ = revolve(r, z, n_phi=400)
    p0, p1, p2 = pts[tri[:, 0]], pts[tri[:, 1]], pts[tri[:, 2]]
    vol = np.einsum("ij,ij->i", p0, np.cross(p1, p2)).sum() / 6.0
    area = 0.5 * np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1).sum()
    assert vol > 0  # outward orientation
    assert abs(vol / (4 * np.pi / 3) - 1) < 1e-4
    assert abs(area / (4 * np.pi) - 1) < 1e-4


def test_fields_follow_rings_and_bad_input():
    r, z = circle(11)
    H = np.linspace(1, 2, 11)
    vt = np.stack([np.zeros(11), np.ones(11)], 1)
    pts, tri, f = revolve(r, z, n_phi=8, fields={"H": H, "vt": vt})
    assert f["H"].shape == (len(pts),) and f["vt"].shape == (len(pts), 2)
    assert f["H"][0] == 1 and f["H"][-1] == 2 and np.all(f["H"][1:9] == H[1])
    with pytest.raises(ValueError):
        revolve(r + 0.1, z)  # open curve: does not reach the axis
    r2 = r.copy()
    r2[5] = -0.1
    with pytest.raises(ValueError):
        revolve(r2, z)  # crosses the axis
    with pytest.raises(ValueError):
        revolve(r, z, fields={"H": H[:-1]})


def test_series_reads_back_in_pyvista(tmp_path):
    pv = pytest.importorskip("pyvista")
    r, z = circle(31)
    times = [0.0, 0.5, 1.25]
    mer = [(r * (1 + 0.1 * k), z, {"H": np.full(31, 2.0 + k)}) for k in range(3)]
    pvd = write_series(str(tmp_path), times, mer, n_phi=16)
    reader = pv.PVDReader(pvd)
    assert np.allclose(reader.time_values, times)
    reader.set_active_time_value(1.25)
    mesh = reader.read()[0]
    assert mesh.n_points == 2 + 29 * 16
    assert np.allclose(mesh.point_data["H"], 4.0)
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".tmp-")]


def test_render_is_not_blank(tmp_path):
    pytest.importorskip("pyvista")
    from verification.render import render_series
    from spline_ref.statics import equilibrium

    res = equilibrium(0.8, 0.0, "prolate", elements=16, degree=5)
    u = np.linspace(0, 1, 121)
    r, z = res.sample(u)
    r[0] = r[-1] = 0.0
    pvd = write_series(str(tmp_path / "vtu"), [0.0], [(r, z, {"z": z})], n_phi=48)
    (png,) = render_series(pvd, str(tmp_path / "png"), field="z", window=(320, 240))
    import matplotlib.image as mpimg

    img = mpimg.imread(png)[..., :3]
    background = np.all(img > 0.98, axis=-1)
    assert 0.05 < 1 - background.mean() < 0.95  # the vesicle covers part of the frame
    assert img.std() > 0.05  # colour variation, not a flat frame
