"""Off-screen pictures of per-node scalar fields (deviation, curvature) with pyvista.

pyvista/VTK is imported lazily. Rendering uses VTK's off-screen window (EGL where a GPU
or Mesa EGL is present, OSMesa otherwise); no X server is needed.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .files import atomic_path
from .validation import as_faces, as_points, as_scalar_field


def render_scalar_map(
    points,
    values,
    path,
    *,
    faces=None,
    title: str = "",
    scalar_bar_title: str = "",
    clim: tuple[float, float] | None = None,
    cmap: str = "viridis",
    highlight_above: float | None = None,
    highlight_color: str = "red",
    nan_color: str = "lightgray",
    window_size: tuple[int, int] = (1024, 768),
    view: str = "iso",
) -> Path:
    """Render ``values`` on a mesh or point cloud to a PNG file (written atomically).

    Parameters
    ----------
    points : (n, 3) float
    values : (n,) float
        Per-node scalar; NaN nodes are drawn in ``nan_color`` (e.g. no scan coverage).
    path : path-like
        Output PNG.
    faces : (m, 3) int, optional
        Triangles; without them the points are drawn as spheres.
    clim : (lo, hi), optional
        Colour range; default the min..max of the finite values (never a silent
        percentile clip).
    highlight_above : float, optional
        Nodes with value above this are drawn in ``highlight_color`` (yield maps).
    view : {"iso", "xy", "xz", "yz"}

    Returns
    -------
    path : Path
    """
    os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
    import pyvista as pv

    if not os.environ.get("DISPLAY"):
        # VTK tries X first and logs "bad X server connection" before falling back to
        # EGL/OSMesa; without a display that warning is noise.
        from vtkmodules.vtkCommonCore import vtkLogger

        vtkLogger.SetStderrVerbosity(vtkLogger.VERBOSITY_ERROR)
    pts = as_points(points, "points")
    vals = as_scalar_field(values, len(pts), "values")
    if faces is not None and len(faces):
        f = as_faces(faces, len(pts), "faces")
        mesh = pv.PolyData(pts, np.hstack([np.full((len(f), 1), 3), f]).ravel())
    else:
        mesh = pv.PolyData(pts)
    mesh.point_data["value"] = vals
    finite = vals[np.isfinite(vals)]
    if clim is None:  # the full range: clipping (and the colour it hides) must be asked for
        if finite.size:
            lo, hi = float(finite.min()), float(finite.max())
            if hi <= lo:
                hi = lo + 1e-12 if lo == 0 else lo + abs(lo) * 1e-6
            clim = (float(lo), float(hi))
        else:
            clim = (0.0, 1.0)
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
    plotter.set_background("white")
    kwargs = dict(scalars="value", cmap=cmap, clim=clim, nan_color=nan_color,
                  scalar_bar_args=dict(title=scalar_bar_title or " ", color="black",
                                       fmt="%.3g", vertical=True))
    if mesh.n_cells and faces is not None:
        plotter.add_mesh(mesh, **kwargs)
    else:
        plotter.add_mesh(mesh, render_points_as_spheres=True, point_size=4, **kwargs)
    if highlight_above is not None:
        mask = np.isfinite(vals) & (vals > highlight_above)
        if mask.any():
            plotter.add_mesh(pv.PolyData(pts[mask]), color=highlight_color,
                             render_points_as_spheres=True, point_size=6)
    if title:
        plotter.add_text(title, font_size=12, color="black")
    {"iso": plotter.view_isometric, "xy": plotter.view_xy, "xz": plotter.view_xz,
     "yz": plotter.view_yz}[view]()
    path = Path(path)
    with atomic_path(path) as tmp:
        plotter.screenshot(str(tmp))
    plotter.close()
    return path
