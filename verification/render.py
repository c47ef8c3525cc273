"""Off-screen pictures of surface series with pyvista (VTK's EGL window: no display needed).

:func:`render_series` reads a ``.pvd`` written by :func:`verification.surface.write_series` and
draws one PNG per time, coloured by a point field, with a fixed camera and colour range across the
series so that frames compare. Files are written atomically.

:func:`render_run` is ``vesicle render RUN_DIR``: the frames of ``RUN_DIR/surface/surface.pvd``
(at most ``frames`` of them, evenly spread), a movie ``movie.mp4`` from them when the optional
package imageio-ffmpeg is installed (it is not a dependency), and matplotlib plots from
``RUN_DIR/trajectory.npz``: ``energy.png`` (e(t) and W(t)) and ``meridians.png`` (the meridian at
the chosen times, nearest output each). Headless: ``PYVISTA_OFF_SCREEN`` and ``pyvista.OFF_SCREEN``
are set before pyvista draws, and the VTK wheel renders through EGL (or OSMesa) without a display.
"""
from __future__ import annotations

import os

import numpy as np

#: default number of frames drawn by :func:`render_run`
FRAMES = 60

from verification.surface import _atomic_write


def _headless():
    """Off-screen rendering without a display: pyvista's flag, and VTK's EGL window class
    (honoured by VTK >= 9.4 when set before vtk is imported; without it VTK tries X first)."""
    os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
    if not os.environ.get("DISPLAY"):
        os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def render_series(pvd: str, out_dir: str, field: str | None = "H", window=(800, 600),
                  every: int = 1, cutaway: bool = True) -> list[str]:
    """Render every ``every``-th time of the series in ``pvd`` to ``out_dir/frame_NNNN.png``.

    With ``cutaway`` the half y > 0 is removed so that invaginations (stomatocytes) show.
    """
    _headless()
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
        kw = dict(scalars=field, clim=clim, cmap="viridis", smooth_shading=True, ambient=0.3,
                  scalar_bar_args={"title": field, "color": "black"}) if field else {
                      "color": "tan", "ambient": 0.3}
        if cutaway:
            mesh = mesh.clip(normal=(0.0, 1.0, 0.0), origin=(0.0, 0.0, 0.0))
        plotter.add_mesh(mesh, **kw)
        plotter.add_text(f"t = {t:.4g} s", color="black", font_size=12)
        plotter.camera_position = [(1.2 * span, 3.4 * span, 0.9 * span), (0, 0, 0.5 * (
            bounds[:, 4].min() + bounds[:, 5].max())), (0, 0, 1)]
        path = os.path.join(out_dir, f"frame_{k:04d}.png")
        _atomic_write(path, lambda tmp, p=plotter: p.screenshot(tmp))
        plotter.close()
        paths.append(path)
    return paths


def render_run(run_dir, field: str | None = "H", out=None, times=None, frames: int | None = None,
               movie: bool = True, window=(800, 600)) -> dict:
    """Pictures of one ``vesicle relax`` output folder (module docstring); returns
    {"out", "frames": [png...], "movie": path or None, "movie_note", "plots": [png...]}.
    ``field`` None or "none": plain surfaces. ``times`` (s): meridians to plot (default six
    spread over the run). FileNotFoundError / ValueError for a folder that is not a run."""
    _headless()
    run_dir = os.fspath(run_dir)
    traj = os.path.join(run_dir, "trajectory.npz")
    pvd = os.path.join(run_dir, "surface", "surface.pvd")
    if not os.path.isfile(traj):
        raise FileNotFoundError(f"{run_dir} is not a run folder of vesicle relax "
                                f"(no trajectory.npz)")
    out = os.fspath(out) if out is not None else os.path.join(run_dir, "render")
    os.makedirs(out, exist_ok=True)
    if field is not None and field.lower() == "none":
        field = None
    made = {"out": out, "frames": [], "movie": None, "movie_note": "", "plots": []}
    if os.path.isfile(pvd):
        import pyvista as pv

        n = len(pv.PVDReader(pvd).time_values)
        frames = FRAMES if frames is None else frames
        every = max(1, -(-n // frames))
        made["frames"] = render_series(pvd, os.path.join(out, "frames"), field=field,
                                       window=window, every=every)
        if movie:
            made["movie"], made["movie_note"] = _movie(made["frames"], os.path.join(out,
                                                                                    "movie.mp4"))
    else:
        made["movie_note"] = f"no surface series ({pvd}): frames skipped"
    made["plots"] = plot_run(traj, out, times)
    return made


def _movie(pngs, path, fps: int = 12):
    """(path, note): an MP4 of the frames through imageio-ffmpeg, or (None, why not)."""
    try:
        import imageio_ffmpeg
    except ImportError:
        return None, "no movie: the optional package imageio-ffmpeg is not installed"
    import matplotlib.image as mpimg

    imgs = [(np.clip(mpimg.imread(p)[..., :3], 0, 1) * 255).astype(np.uint8) for p in pngs]
    h, w = imgs[0].shape[:2]
    h2, w2 = h - h % 2, w - w % 2  # yuv420p wants even sizes

    def write(tmp):
        gen = imageio_ffmpeg.write_frames(tmp, (w2, h2), fps=fps, macro_block_size=1)
        gen.send(None)
        for im in imgs:
            gen.send(np.ascontiguousarray(im[:h2, :w2]))
        gen.close()

    _atomic_write(path, write)
    return path, ""


def plot_run(traj_path, out, times=None) -> list[str]:
    """``energy.png`` (e(t) and W(t), log-log for W) and ``meridians.png`` (meridians at the
    output times nearest ``times`` (s); default six spread over the run) from a trajectory.npz."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with np.load(traj_path) as d:
        t, e, W, r, z = (np.array(d[k]) for k in ("times_s", "e", "W", "r", "z"))
    paths = []
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.8))
    ax[0].plot(t, e, "k-")
    ax[0].set(xlabel="t [s]", ylabel="e = E / 8 pi kappa", title="energy")
    pos = (t > 0) & (W > 0)
    ax[1].loglog(t[pos], W[pos], "k-")
    ax[1].set(xlabel="t [s]", ylabel="W [kappa / tau]", title="dissipation")
    fig.tight_layout()
    paths.append(os.path.join(out, "energy.png"))
    _atomic_write(paths[-1], lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    plt.close(fig)
    if times is None:
        idx = np.unique(np.linspace(0, len(t) - 1, 6).astype(int))
    else:
        bad = [x for x in times if not (t[0] - 1e-300 <= x <= t[-1] * (1 + 1e-12))]
        if bad:
            raise ValueError(f"--times {bad} outside the run's [{t[0]:g}, {t[-1]:g}] s")
        idx = np.unique([int(np.argmin(np.abs(t - x))) for x in times])
    fig, ax = plt.subplots(figsize=(4.5, 5.5))
    for k in idx:
        ax.plot(np.concatenate([-r[k][::-1], r[k]]), np.concatenate([z[k][::-1], z[k]]),
                label=f"t = {t[k]:.3e} s")
    ax.set_aspect("equal")
    ax.set(xlabel="x / R0", ylabel="z / R0", title="meridians")
    ax.legend(fontsize=7)
    fig.tight_layout()
    paths.append(os.path.join(out, "meridians.png"))
    _atomic_write(paths[-1], lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    plt.close(fig)
    return paths
