"""Off-screen pictures of surface series with pyvista (VTK's EGL window: no display needed).

:func:`render_series` reads a ``.pvd`` written by :func:`verification.surface.write_series` and
draws one PNG per time, coloured by a point field, with a fixed camera and colour range across the
series so that frames compare. Files are written atomically.
"""
from __future__ import annotations

import os

import numpy as np

from verification.surface import _atomic_write


def render_series(pvd: str, out_dir: str, field: str | None = "H", window=(800, 600),
                  every: int = 1, cutaway: bool = True) -> list[str]:
    """Render every ``every``-th time of the series in ``pvd`` to ``out_dir/frame_NNNN.png``.

    With ``cutaway`` the half y > 0 is removed so that invaginations (stomatocytes) show.
    """
    import pyvista as pv

    pv.OFF_SCREEN = True
    reader = pv.PVDReader(pvd)
    times = list(reader.time_values)[::every]
    meshes = []
    for t in times:
        reader.set_active_time_value(t)
        meshes.append(reader.read()[0])
    if field is not None and not all(field in m.point_data for m in meshes):
        raise ValueError(f"field {field!r} is not in every surface of {pvd}")
    clim = None
    if field is not None:
        lo = min(float(np.min(m.point_data[field])) for m in meshes)
        hi = max(float(np.max(m.point_data[field])) for m in meshes)
        clim = (lo, hi if hi > lo else lo + 1.0)
    bounds = np.array([m.bounds for m in meshes])
    span = max(bounds[:, 1].max() - bounds[:, 0].min(), bounds[:, 5].max() - bounds[:, 4].min())
    os.makedirs(out_dir, exist_ok=True)
    paths = []
    for k, (t, mesh) in enumerate(zip(times, meshes)):
        plotter = pv.Plotter(off_screen=True, window_size=window)
        plotter.set_background("white")
        kw = dict(scalars=field, clim=clim, cmap="viridis", smooth_shading=True,
                  scalar_bar_args={"title": field, "color": "black"}) if field else {"color": "tan"}
        if cutaway:
            mesh = mesh.clip(normal=(0.0, 1.0, 0.0), origin=(0.0, 0.0, 0.0))
        plotter.add_mesh(mesh, **kw)
        plotter.add_text(f"t = {t:.4g}", color="black", font_size=12)
        plotter.camera_position = [(1.2 * span, 3.4 * span, 0.9 * span), (0, 0, 0.5 * (
            bounds[:, 4].min() + bounds[:, 5].max())), (0, 0, 1)]
        path = os.path.join(out_dir, f"frame_{k:04d}.png")
        _atomic_write(path, lambda tmp: plotter.screenshot(tmp))
        plotter.close()
        paths.append(path)
    return paths
