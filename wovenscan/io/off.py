"""OFF / COFF / NOFF (ascii): ``OFF`` header, ``nv nf ne``, vertices, polygon faces."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..errors import FormatError, ScanIOError
from .ply import _triangulate, ascii_floats
from .registry import FORMATS, RawScan


def _tokens(text: str):
    lines = []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if line:
            lines.append(line)
    return lines


def _numbers(lines, path) -> np.ndarray:
    return ascii_floats(" ".join(lines), path, "OFF data")


def _header(lines, path):
    if not lines:
        raise FormatError(f"{path}: OFF file has no content")
    first = lines[0].split()
    kw = first[0].upper()
    if not kw.endswith("OFF") or kw.lstrip("STCN4") != "OFF":
        raise FormatError(f"{path}: not an OFF file (the first word is not OFF/COFF/NOFF/...)")
    rest = first[1:]
    i = 1
    if not rest:
        if len(lines) < 2:
            raise ScanIOError(f"{path}: truncated OFF file: no 'vertices faces edges' count line")
        rest = lines[1].split()
        i = 2
    try:
        counts = [int(x) for x in rest[:3]]
    except ValueError:
        raise FormatError(f"{path}: OFF count line ('vertices faces edges') is not integers") from None
    if len(counts) < 2 or min(counts) < 0:
        raise FormatError(f"{path}: OFF count line needs 'vertices faces [edges]' >= 0")
    return kw, counts[0], counts[1], i


def read_off(path, **_options) -> RawScan:
    path = Path(path)
    lines = _tokens(path.read_bytes().decode("utf-8-sig", errors="replace"))  # BOM: not data
    kw, nv, nf, i = _header(lines, path)
    if len(lines) - i < nv:
        raise ScanIOError(f"{path}: truncated OFF file: {nv} vertices declared, {len(lines) - i} lines remain")
    vlines = lines[i:i + nv]
    widths = {len(x.split()) for x in vlines} if nv else {3}
    w = min(widths)
    if w < 3:
        raise FormatError(f"{path}: OFF vertex lines need 3 coordinates")
    if len(widths) == 1:
        V = _numbers(vlines, path).reshape(nv, w)
    else:
        V = np.array([_numbers([x], path)[:w] for x in vlines]).reshape(nv, w)
    pts = V[:, :3]
    normals = V[:, 3:6] if ("N" in kw and w >= 6) else None
    colors = None
    cstart = 6 if normals is not None else 3
    if "C" in kw and w >= cstart + 3:
        colors = V[:, cstart:cstart + 3]
        if colors.max(initial=0) > 1.0:
            colors = colors / 255.0
    flines = lines[i + nv:i + nv + nf]
    if len(flines) < nf:
        raise ScanIOError(f"{path}: truncated OFF file: {nf} faces declared, {len(flines)} found")
    faces = None
    extra = len(lines) - (i + nv + nf)
    if extra > 0:
        raise ScanIOError(f"{path}: OFF header declares {nv} vertices and {nf} faces, but "
                          f"{extra} more data line(s) follow")
    if nf:
        vals = _numbers(flines, path)
        if not np.all(np.isfinite(vals)) or not np.array_equal(vals, np.round(vals)):
            raise FormatError(f"{path}: OFF face lines must hold integer vertex indices")
        k = int(vals[0]) if (np.isfinite(vals[0]) and vals[0] == int(vals[0]) and 0 <= vals[0] < 1e6) else -1
        if k >= 0 and vals.size == nf * (k + 1) and np.all(vals[:: k + 1] == k):
            block = vals.reshape(nf, k + 1)
            lists = block[:, 1:]
        else:
            lists = []
            for ln in flines:
                a = _numbers([ln], path)
                m = int(a[0])
                if a.size < m + 1:
                    raise ScanIOError(f"{path}: an OFF face line lists fewer than {m} indices")
                lists.append(a[1:m + 1])
        faces, _ = _triangulate(lists, path)
    return RawScan(points=pts, faces=faces, normals=normals, colors=colors)


def probe_off(path) -> dict:
    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(4096).decode("utf-8-sig", errors="replace")
    lines = _tokens(head)[:3]
    _, nv, nf, _ = _header(lines, path)
    return {"n_points": nv, "n_faces": nf}


def write_off(scan, path, *, digits: int = 17, file_unit: str = "mm") -> None:
    f = f"%.{int(digits)}g"
    buf = io.StringIO()
    faces = scan.faces if scan.faces is not None else np.zeros((0, 3), np.int64)
    buf.write(f"OFF\n# written by wovenscan, unit {file_unit}\n{scan.n_points} {len(faces)} 0\n")
    np.savetxt(buf, scan.points, fmt=f)
    if len(faces):
        np.savetxt(buf, np.column_stack([np.full(len(faces), 3), faces]), fmt="%d")
    with open(path, "w", encoding="ascii") as fh:
        fh.write(buf.getvalue())


FORMATS.register("off", [".off"], reader=read_off, writer=write_off, probe=probe_off,
                 description="Object File Format (OFF/COFF/NOFF, ascii)")
