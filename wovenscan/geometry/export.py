"""Export a :class:`SheetMesh` with its patch / region ids.

- ``.ply`` (and any other format of :func:`wovenscan.io.write_scan`): per-vertex scalars
  ``patch`` (owner patch), ``region`` (highest weave region of the incident faces),
  ``pin`` (1 at pins), ``ribbon_line`` (1 on ribbon-line edges), written by the I/O
  module's writers;
- ``.vtp`` / ``.vtk``: the same per-vertex arrays plus per-face (cell) arrays
  ``patch``, ``region``, ``top_ribbon``, ``unit`` (assemblies), written via pyvista;
- ``.obj``: faces grouped ``g patch<P>_<region>`` (per-face ids in plain OBJ), vertices
  coloured by region.
All writes are atomic.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FormatError
from ..files import atomic_path, write_text_atomic
from .sheet import REGION_GAP, REGION_OVERLAP, REGION_SINGLE, SheetMesh

REGION_NAMES = {REGION_GAP: "gap", REGION_SINGLE: "single", REGION_OVERLAP: "overlap"}
_REGION_RGB = {REGION_GAP: (0.85, 0.85, 0.85), REGION_SINGLE: (0.95, 0.6, 0.2),
               REGION_OVERLAP: (0.2, 0.4, 0.8)}


def vertex_scalars(sheet: SheetMesh) -> dict:
    """Per-vertex ``patch``, ``region``, ``pin``, ``ribbon_line`` (float arrays, ``(n,)``)."""
    nv = sheet.n_vertices
    f = sheet.faces
    patch = np.full(nv, -1, dtype=np.int64)
    # owner patch: the lowest patch id among the incident faces (deterministic)
    order = np.argsort(-sheet.face_patch, kind="stable")
    patch[f[order].ravel()] = np.repeat(sheet.face_patch[order], 3)
    region = np.full(nv, -1, dtype=np.int64)
    np.maximum.at(region, f.ravel(), np.repeat(sheet.face_region, 3))
    pin = np.zeros(nv)
    pin[sheet.pins] = 1.0
    line = np.zeros(nv)
    line[sheet.ribbon_line_edges.ravel()] = 1.0
    out = {"patch": patch.astype(np.float64), "region": region.astype(np.float64),
           "pin": pin, "ribbon_line": line}
    if "vertex_unit" in sheet.meta:
        out["unit"] = np.asarray(sheet.meta["vertex_unit"], dtype=np.float64)
    return out


def face_scalars(sheet: SheetMesh) -> dict:
    """Per-face ``patch``, ``region``, ``top_ribbon`` (-1: none) and ``unit`` if known."""
    out = {"patch": sheet.face_patch.astype(np.float64),
           "region": sheet.face_region.astype(np.float64)}
    top = (sheet.face_ribbons[:, 0] if sheet.face_ribbons is not None
           else np.full(sheet.n_faces, -1))
    out["top_ribbon"] = np.asarray(top, dtype=np.float64)
    if "face_unit" in sheet.meta:
        out["unit"] = np.asarray(sheet.meta["face_unit"], dtype=np.float64)
    return out


def to_scan(sheet: SheetMesh):
    """The sheet as a :class:`wovenscan.io.Scan` (mesh + per-vertex scalars)."""
    from ..io.scan import Scan

    return Scan(points=sheet.vertices, faces=sheet.faces, scalars=vertex_scalars(sheet))


def export_sheet(sheet: SheetMesh, path, *, fmt: str | None = None) -> Path:
    """Write ``sheet`` to ``path`` (format from ``fmt`` or the extension).

    Returns the path written. Raises :class:`FormatError` for an unknown format.
    """
    path = Path(path)
    kind = (fmt or path.suffix.lstrip(".")).lower()
    if kind in ("vtp", "vtk"):
        return _write_vtk(sheet, path, legacy=(kind == "vtk"))
    if kind == "obj":
        return _write_obj(sheet, path)
    from ..io import write_scan

    return write_scan(to_scan(sheet), path, fmt=fmt)


def _polydata(sheet: SheetMesh):
    import pyvista as pv

    cells = np.column_stack([np.full(sheet.n_faces, 3, np.int64), sheet.faces]).ravel()
    poly = pv.PolyData(sheet.vertices.copy(), cells)
    for k, v in vertex_scalars(sheet).items():
        poly.point_data[k] = v
    for k, v in face_scalars(sheet).items():
        poly.cell_data[k] = v
    return poly


def _write_vtk(sheet: SheetMesh, path: Path, legacy: bool) -> Path:
    poly = _polydata(sheet)
    with atomic_path(path) as tmp:
        poly.save(str(tmp), binary=True)
    return path


def _write_obj(sheet: SheetMesh, path: Path) -> Path:
    import io

    buf = io.StringIO()
    buf.write("# written by wovenscan.geometry (unit mm); groups: patch<P>_<region>\n")
    vs = vertex_scalars(sheet)
    rgb = np.array([_REGION_RGB.get(int(r), (0.5, 0.5, 0.5)) for r in (0, 1, 2)])
    col = rgb[np.clip(vs["region"].astype(np.int64), 0, 2)]
    np.savetxt(buf, np.column_stack([sheet.vertices, col]), fmt=["v %.17g"] + ["%.17g"] * 5)
    key = sheet.face_patch * 3 + sheet.face_region
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    ends = np.r_[starts[1:], len(ks)]
    for a, b in zip(starts, ends):  # one block per (patch, region) group, not per face
        p, r = divmod(int(ks[a]), 3)
        buf.write(f"g patch{p}_{REGION_NAMES.get(r, r)}\n")
        np.savetxt(buf, sheet.faces[order[a:b]] + 1, fmt="f %d %d %d")
    if not path.suffix:
        raise FormatError(f"{path}: no file extension")
    write_text_atomic(path, buf.getvalue())
    return path
