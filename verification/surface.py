"""Surfaces of revolution as watertight triangulations, and time series for ParaView / pyvista.

A meridian sampled at m points (r_0 = r_{m-1} = 0 at the poles) is rotated through ``n_phi``
equal angles. The interior samples give rings of ``n_phi`` vertices; each pole is ONE vertex,
closed by a fan of triangles; ring k's last vertex connects back to its first, so there is no
seam. The result is a closed orientable 2-manifold (every edge in exactly two triangles, Euler
characteristic 2) with triangles oriented so that their normals point OUT of the vesicle (the
convention of VTK and ParaView; PHYSICS.md's n points inward and is the negative of it).

Point fields sampled along the meridian (H, v_n, v_t, tension, traction, ...) are copied onto
every vertex of the ring they belong to.

:func:`write_series` writes one VTU per output time and a ``.pvd`` index that ParaView and
``pyvista.PVDReader`` open as a time series. Every file is written to a temporary name and moved
into place, so an interrupted run never leaves a half-written file.
"""
from __future__ import annotations

import os
from xml.sax.saxutils import quoteattr

import numpy as np


def revolve(r, z, n_phi: int = 64, fields: dict | None = None):
    """Triangulate the surface of revolution of the meridian (r, z).

    r, z: (m,) samples from the south pole (r[0] = 0) to the north pole (r[-1] = 0), m >= 3.
    Returns (points (N, 3), triangles (T, 3) int, point_fields dict of (N,) or (N, k) arrays).
    """
    r = np.asarray(r, dtype=float)
    z = np.asarray(z, dtype=float)
    if r.ndim != 1 or r.shape != z.shape or r.size < 3:
        raise ValueError("r and z must be 1-D arrays of the same length >= 3")
    if n_phi < 3:
        raise ValueError(f"n_phi must be >= 3, got {n_phi}")
    if abs(r[0]) > 1e-12 * max(1.0, np.abs(r).max()) or abs(r[-1]) > 1e-12 * max(1.0, np.abs(r).max()):
        raise ValueError("the meridian must start and end on the axis (r = 0 at both poles)")
    if np.any(r[1:-1] <= 0):
        raise ValueError("the meridian touches or crosses the axis between the poles")
    m = r.size
    rings = m - 2
    phi = 2.0 * np.pi * np.arange(n_phi) / n_phi
    ring_pts = np.stack([
        (r[1:-1, None] * np.cos(phi)[None, :]),
        (r[1:-1, None] * np.sin(phi)[None, :]),
        np.broadcast_to(z[1:-1, None], (rings, n_phi)),
    ], axis=-1).reshape(-1, 3)
    south = np.array([[0.0, 0.0, z[0]]])
    north = np.array([[0.0, 0.0, z[-1]]])
    points = np.concatenate([south, ring_pts, north])

    def vid(k, j):  # vertex of ring k (0-based), angle j (periodic)
        return 1 + k * n_phi + (j % n_phi)

    j = np.arange(n_phi)
    tris = []
    # south fan: going up the meridian from the south pole, with phi increasing, the outward
    # normal of (pole, ring0[j+1], ring0[j]) points down and out
    tris.append(np.stack([np.zeros(n_phi, int), vid(0, j + 1), vid(0, j)], 1))
    for k in range(rings - 1):
        a, b = vid(k, j), vid(k, j + 1)
        c, d = vid(k + 1, j), vid(k + 1, j + 1)
        tris.append(np.stack([a, b, d], 1))
        tris.append(np.stack([a, d, c], 1))
    top = points.shape[0] - 1
    tris.append(np.stack([vid(rings - 1, j), vid(rings - 1, j + 1), np.full(n_phi, top)], 1))
    triangles = np.concatenate(tris).astype(np.int64)

    out_fields = {}
    for name, values in (fields or {}).items():
        values = np.asarray(values, dtype=float)
        if values.shape[0] != m:
            raise ValueError(f"field {name!r} has {values.shape[0]} samples, the meridian {m}")
        inner = np.repeat(values[1:-1], n_phi, axis=0)
        out_fields[name] = np.concatenate([values[:1], inner, values[-1:]])
    return points, triangles, out_fields


def _atomic_write(path: str, write):
    """Call write(tmp_path), flush it to disk, then move tmp_path onto path (same directory:
    atomic on POSIX; :func:`vesicle_common.checkpoint.atomic_write`)."""
    from vesicle_common.checkpoint import atomic_write

    atomic_write(path, write)


def write_vtu(path: str, points, triangles, point_fields=None):
    """One triangulated surface with point data, as VTU (meshio), written atomically."""
    import meshio

    mesh = meshio.Mesh(points, [("triangle", triangles)], point_data=dict(point_fields or {}))
    _atomic_write(path, lambda tmp: meshio.write(tmp, mesh, file_format="vtu"))


def write_series(directory: str, times, meridians, n_phi: int = 64, basename: str = "surface"):
    """Write ``basename_NNNN.vtu`` per time and ``basename.pvd`` indexing them by time.

    meridians: iterable of (r, z, fields) per time (fields a dict of per-sample arrays).
    Returns the path of the .pvd file.
    """
    os.makedirs(directory, exist_ok=True)
    entries = []
    for k, (t, (r, z, fields)) in enumerate(zip(times, meridians)):
        name = f"{basename}_{k:04d}.vtu"
        pts, tri, pf = revolve(r, z, n_phi=n_phi, fields=fields)
        write_vtu(os.path.join(directory, name), pts, tri, pf)
        entries.append((float(t), name))
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">',
             "  <Collection>"]
    for t, name in entries:
        lines.append(f'    <DataSet timestep="{t:.17g}" group="" part="0" file={quoteattr(name)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    pvd = os.path.join(directory, f"{basename}.pvd")

    def write(tmp):
        with open(tmp, "w") as fh:
            fh.write("\n".join(lines))

    _atomic_write(pvd, write)
    return pvd
