"""VTK PolyData ``.vtp`` via pyvista: points, triangles, point-data arrays as scalars
(``Normals`` and ``RGB`` arrays map to normals and colours); field data ``unit``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FormatError, ScanIOError
from .registry import FORMATS, RawScan


def write_vtp(scan, path, *, binary: bool = True, file_unit: str = "mm",
              scalar_units: dict | None = None) -> None:
    """VTK XML PolyData; field data ``unit`` (coordinates) and ``units`` (``name=unit``
    per point-data array named in ``scalar_units``)."""
    import pyvista as pv

    if scan.faces is not None:
        cells = np.column_stack([np.full(len(scan.faces), 3, np.int64), scan.faces]).ravel()
        poly = pv.PolyData(scan.points.copy(), cells)
    else:
        n = scan.n_points
        verts = np.column_stack([np.ones(n, np.int64), np.arange(n)]).ravel()
        poly = pv.PolyData(scan.points.copy(), verts)
    for k, v in scan.scalars.items():
        poly.point_data[k] = np.asarray(v, np.float64)
    if scan.normals is not None:
        poly.point_data["Normals"] = scan.normals
    if scan.colors is not None:
        poly.point_data["RGB"] = np.clip(np.round(scan.colors * 255), 0, 255).astype(np.uint8)
    poly.field_data["unit"] = np.array([file_unit])
    if scalar_units:
        poly.field_data["units"] = np.array([f"{k}={u}" for k, u in scalar_units.items()
                                             if k in scan.scalars])
    poly.save(str(path), binary=binary)


def read_vtp(path, **_options) -> RawScan:
    import pyvista as pv

    path = Path(path)
    head = path.read_bytes()[:512]
    if b"<VTKFile" not in head and b"<?xml" not in head:
        raise FormatError(f"{path}: not a VTK XML PolyData file")
    try:
        poly = pv.read(str(path))
    except Exception as exc:  # noqa: BLE001 - VTK raises many types
        raise ScanIOError(f"{path}: VTK cannot read the file ({exc})") from None
    if not isinstance(poly, pv.PolyData):
        raise FormatError(f"{path}: expected PolyData, got {type(poly).__name__}")
    pts = np.asarray(poly.points, dtype=np.float64)
    if pts.shape[0] == 0:
        raise ScanIOError(f"{path}: zero points (VTK read an empty data set: truncated or malformed)")
    faces = None
    if np.asarray(poly.faces).size:
        if not poly.is_all_triangles:
            poly = poly.triangulate()
        raw = np.asarray(poly.faces)
        faces = raw.reshape(-1, 4)[:, 1:].astype(np.int64)
    out = RawScan(points=pts, faces=faces)
    for k in poly.point_data.keys():
        a = np.asarray(poly.point_data[k])
        if k == "Normals" and a.shape == (len(pts), 3):
            out.normals = a.astype(np.float64)
        elif k == "RGB" and a.shape[1:] in ((3,), (4,)):
            out.colors = a[:, :3].astype(np.float64) / (255.0 if a.dtype == np.uint8 else 1.0)
        elif a.ndim == 1:
            out.scalars[k] = a.astype(np.float64)
    if "unit" in poly.field_data.keys():
        out.unit = str(np.asarray(poly.field_data["unit"]).ravel()[0])
    return out


FORMATS.register("vtp", [".vtp"], reader=read_vtp, writer=write_vtp,
                 description="VTK XML PolyData via pyvista (point-data arrays as scalars)")
