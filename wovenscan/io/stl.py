"""STL (ascii and binary). Corners shared by facets are merged (exact coordinate match) so
that the mesh is indexed and its topology (watertightness) can be checked."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import FormatError, ScanIOError
from ..primitives import face_normals_areas
from .registry import FORMATS, RawScan, strip_bom

_BIN_DT = np.dtype([("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("attr", "<u2")])
_FLOAT = rb"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:nan|inf)(?:inity)?)"
_VERTEX_RE = re.compile(rb"vertex\s+" + _FLOAT + rb"\s+" + _FLOAT + rb"\s+" + _FLOAT, re.IGNORECASE)


def _is_binary(data: bytes) -> bool:
    if len(data) < 84:
        return False
    n = int(np.frombuffer(data, "<u4", 1, 80)[0])
    if 84 + 50 * n == len(data):
        return True
    head = data[:1024].lstrip().lower()
    return not (head.startswith(b"solid") and b"facet" in data[:4096].lower())


def _index(tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m, 3, 3) corner coordinates -> unique points (n, 3), faces (m, 3)."""
    flat = np.ascontiguousarray(tri.reshape(-1, 3)) + 0.0  # + 0.0: -0.0 and 0.0 are one corner
    if flat.shape[0] == 0:
        return flat, np.zeros((0, 3), np.int64)
    order = np.lexsort((flat[:, 2], flat[:, 1], flat[:, 0]))
    srt = flat[order]
    new = np.ones(len(srt), bool)
    new[1:] = np.any(srt[1:] != srt[:-1], axis=1)
    ids = np.cumsum(new) - 1
    inv = np.empty(len(flat), np.int64)
    inv[order] = ids
    return srt[new], inv.reshape(-1, 3)


def read_stl(path, **_options) -> RawScan:
    path = Path(path)
    data = strip_bom(path.read_bytes(), b"solid")  # an ascii STL saved by an editor
    if _is_binary(data):
        if len(data) < 84:
            raise ScanIOError(f"{path}: truncated binary STL (only {len(data)} bytes, header needs 84)")
        n = int(np.frombuffer(data, "<u4", 1, 80)[0])
        need = 84 + 50 * n
        if len(data) < need:
            raise ScanIOError(f"{path}: truncated binary STL: header declares {n} triangles "
                              f"({need} bytes) but the file has {len(data)} bytes")
        warns = []
        if len(data) > need:
            warns.append(f"{path}: {len(data) - need} bytes after the last STL triangle ignored")
        tri = np.frombuffer(data, _BIN_DT, n, 84)["v"].astype(np.float64)
    else:
        warns = []
        vals = _VERTEX_RE.findall(data)
        if not vals:
            raise FormatError(f"{path}: ascii STL without any 'vertex x y z' line")
        if len(vals) % 3:
            raise ScanIOError(f"{path}: truncated ascii STL: {len(vals)} vertices is not a multiple of 3")
        n_facet = len(re.findall(rb"\bendloop\b", data, re.IGNORECASE))
        if n_facet * 3 != len(vals):
            raise ScanIOError(f"{path}: malformed ascii STL: {len(vals)} vertices in {n_facet} "
                              f"complete facets (truncated, or a facet without 3 vertices)")
        tri = np.array(vals, dtype=np.float64).reshape(-1, 3, 3)
    if not np.isfinite(tri).all():
        bad = int(np.flatnonzero(~np.isfinite(tri).all(axis=(1, 2)))[0])
        raise ScanIOError(f"{path}: STL triangle {bad} has NaN/inf coordinates")
    pts, faces = _index(tri)
    return RawScan(points=pts, faces=faces, warnings=warns)


def probe_stl(path) -> dict:
    path = Path(path)
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(4096)
    if size >= 84:
        n = int(np.frombuffer(head, "<u4", 1, 80)[0])
        if 84 + 50 * n == size:
            return {"n_points": None, "n_faces": n, "encoding": "binary"}
    s = read_stl(path)
    return {"n_points": len(s.points), "n_faces": len(s.faces), "encoding": "ascii"}


def write_stl(scan, path, *, binary: bool = True, file_unit: str = "mm") -> None:
    if scan.faces is None:
        raise FormatError(f"{path}: STL stores triangles only; this scan is a point cloud")
    tri = scan.points[scan.faces]
    nrm, _ = face_normals_areas(scan.points, scan.faces)
    if binary:
        arr = np.zeros(len(tri), _BIN_DT)
        arr["n"], arr["v"] = nrm, tri
        header = f"wovenscan binary STL, unit {file_unit}".encode("ascii")[:80].ljust(80, b" ")
        with open(path, "wb") as fh:
            fh.write(header)
            fh.write(np.uint32(len(tri)).tobytes())
            fh.write(arr.tobytes())
        return
    lines = ["solid wovenscan"]
    for n_, t in zip(nrm, tri):
        lines.append(f"facet normal {n_[0]:.9g} {n_[1]:.9g} {n_[2]:.9g}")
        lines.append("outer loop")
        lines += [f"vertex {p[0]!r} {p[1]!r} {p[2]!r}" for p in t.tolist()]
        lines += ["endloop", "endfacet"]
    lines.append("endsolid wovenscan")
    with open(path, "w", encoding="ascii") as fh:
        fh.write("\n".join(lines) + "\n")


FORMATS.register("stl", [".stl"], reader=read_stl, writer=write_stl, probe=probe_stl,
                 description="STL triangles (ascii / binary); shared corners merged")
