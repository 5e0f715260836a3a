"""Files of a deviation result: JSON summary, per-node PLY/VTP, PNG deviation map."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..files import write_json_atomic
from ..validation import as_faces, as_points
from .deviation import DeviationResult


#: per-node fields of a deviation result (``deviation`` command and ``process``) and units
NODE_UNITS = {"delta_mm": "mm", "delta_rel": "1 (delta/L_bar)", "covered": "1 (0/1)"}


def deviation_scan(result: DeviationResult, nodes, faces=None):
    """A :class:`~wovenscan.io.scan.Scan` of the simulated nodes carrying δ per node.

    Scalars: ``delta_mm`` (δ, mm; NaN uncovered), ``delta_rel`` (δ/L̄) and ``covered``
    (1/0).
    """
    from ..io.scan import Scan

    X = as_points(nodes, "nodes")
    F = None if faces is None else as_faces(faces, len(X), "faces")
    return Scan(points=X, faces=F, scalars={"delta_mm": result.delta, "delta_rel": result.delta_rel,
                                            "covered": result.covered.astype(np.float64)})


def write_deviation_outputs(result: DeviationResult, nodes, faces, folder, *, stem: str = "deviation",
                            summary_extra: dict | None = None, picture: bool = True,
                            title: str = "deviation", view: str = "iso") -> dict:
    """Write ``<stem>.json``, ``<stem>_nodes.ply``, ``<stem>_nodes.vtp`` and ``<stem>_map.png``.

    Parameters
    ----------
    result : DeviationResult
    nodes : (n, 3) float
        The simulated nodes the result refers to (mm).
    faces : (m, 3) int or None
        Their triangles (PNG drawn as a surface; without faces, as points).
    folder : path-like
        Output folder (created). Every file is written atomically.
    summary_extra : dict, optional
        Extra keys for the JSON summary (e.g. provenance).
    picture : bool
        Render the PNG map (:func:`wovenscan.render.render_field_map`: δ in mm and δ/L̄
        on one colour bar, magenta above its top, the true max in the title).
    view : {"iso", "xy", "xz", "yz"}
        Camera of the PNG map.

    Returns
    -------
    dict of str -> Path
    """
    from ..io import write_scan

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    scan = deviation_scan(result, nodes, faces)
    out = {}
    summary = dict(result.summary())
    summary["units"] = {"lbar": "mm", "coverage_radius_mm": "mm", "max": "1 (delta/L_bar)",
                        "mean": "1 (delta/L_bar)", "rms": "1 (delta/L_bar)", "p95": "1 (delta/L_bar)",
                        "hausdorff": "1 (/L_bar)", "coverage": "1 (fraction of nodes)"}
    summary["warnings"] = list(result.warnings)
    if summary_extra:
        summary.update(summary_extra)
    out["json"] = write_json_atomic(folder / f"{stem}.json", summary)
    out["ply"] = write_scan(scan, folder / f"{stem}_nodes.ply", scalar_units=NODE_UNITS)
    out["vtp"] = write_scan(scan, folder / f"{stem}_nodes.vtp", scalar_units=NODE_UNITS)
    if picture:
        from ..render import delta_scale, render_field_map

        d = np.asarray(result.delta, dtype=np.float64)
        fin = np.isfinite(d)
        top = float(d[fin].max()) if fin.any() else float("nan")
        out["png"] = render_field_map(
            scan.points, scan.faces, d, folder / f"{stem}_map.png", camera=view,
            scale=delta_scale([d], result.lbar),
            title=f"{title}: max δ = {top:.3g} mm = {top / result.lbar:.3g} L̄, coverage "
                  f"{100 * result.coverage:.1f}% (grey: no scan data)")
    return out
