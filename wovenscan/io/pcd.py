"""Point Cloud Library PCD files (``DATA ascii`` and ``DATA binary``).

Fields ``x y z`` give points, ``normal_x normal_y normal_z`` normals, ``rgb``/``rgba``
(packed in a float or uint32) colours; other single-count fields become scalars.
``binary_compressed`` is refused with a clear error (convert it with ``pcl_convert_pcd_ascii_binary``).
"""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np

from ..errors import FormatError, ScanIOError
from .ply import ascii_floats
from .registry import FORMATS, RawScan, strip_bom

_HEADER_KEYS = ("VERSION", "FIELDS", "SIZE", "TYPE", "COUNT", "WIDTH", "HEIGHT", "VIEWPOINT", "POINTS", "DATA")
_DATA_RE = re.compile(rb"^DATA[ \t]+(\w+)[ \t]*\r?\n", re.MULTILINE)


def _parse_header(data: bytes, path):
    m = _DATA_RE.search(data, 0, 1 << 16)
    if m is None:
        raise FormatError(f"{path}: not a PCD file (no 'DATA ascii|binary' header line)")
    try:
        head = data[:m.start()].decode("ascii")
    except UnicodeDecodeError:
        raise FormatError(f"{path}: PCD header contains non-ASCII bytes") from None
    h = {"DATA": m.group(1).decode("ascii", "replace")}
    for raw in head.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        key, *vals = line.split()
        if key not in _HEADER_KEYS:
            raise FormatError(f"{path}: unknown PCD header key {key!r}")
        h[key] = vals
    for key in ("FIELDS", "SIZE", "TYPE"):
        if key not in h:
            raise FormatError(f"{path}: PCD header has no {key} line")
    fields = h["FIELDS"]
    k = len(fields)
    counts = h.get("COUNT", ["1"] * k)
    if not (len(h["SIZE"]) == len(h["TYPE"]) == len(counts) == k) or k == 0:
        raise FormatError(f"{path}: PCD header FIELDS/SIZE/TYPE/COUNT lengths differ")
    try:
        sizes = [int(x) for x in h["SIZE"]]
        counts = [int(x) for x in counts]
        if "POINTS" in h:
            npts = int(h["POINTS"][0])
        else:
            npts = int(h["WIDTH"][0]) * int(h.get("HEIGHT", ["1"])[0])
    except (ValueError, IndexError, KeyError):
        raise FormatError(f"{path}: PCD header SIZE/COUNT/POINTS must be integers") from None
    if npts < 0 or min(counts) < 1:
        raise FormatError(f"{path}: PCD header POINTS/COUNT out of range")
    dtypes = []
    for f, s, t, c in zip(fields, sizes, h["TYPE"], counts):
        kind = {"F": "f", "I": "i", "U": "u"}.get(t)
        if kind is None or s not in (1, 2, 4, 8) or (kind == "f" and s not in (4, 8)):
            raise FormatError(f"{path}: PCD field {f!r} has unsupported TYPE {t!r} SIZE {s}")
        dtypes.append((f, f"<{kind}{s}", c))
    return h["DATA"], dtypes, npts, m.end()


def _unpack_rgb(vals: np.ndarray, dtype: str) -> np.ndarray:
    raw = np.ascontiguousarray(vals.astype(dtype))
    u = raw.view(np.uint32) if raw.dtype.itemsize == 4 else raw.astype(np.uint32)
    r = (u >> 16) & 0xFF
    g = (u >> 8) & 0xFF
    b = u & 0xFF
    return np.stack([r, g, b], 1).astype(np.float64) / 255.0


def read_pcd(path, **_options) -> RawScan:
    path = Path(path)
    data = strip_bom(path.read_bytes())  # the header is text: a BOM is not part of it
    enc, dtypes, npts, off = _parse_header(data, path)
    names = [d[0] for d in dtypes]
    for c in "xyz":
        if c not in names:
            raise FormatError(f"{path}: PCD file has no field {c!r}")
    width = sum(c for _, _, c in dtypes)
    if enc == "binary":
        dt = np.dtype([(f, t) if c == 1 else (f, t, (c,)) for f, t, c in dtypes])
        need = npts * dt.itemsize
        if len(data) - off < need:
            raise ScanIOError(f"{path}: truncated PCD file: {npts} points need {need} bytes, "
                              f"{len(data) - off} present")
        arr = np.frombuffer(data, dt, npts, off)
        cols = {f: arr[f] for f in names}
    elif enc == "ascii":
        body = data[off:]
        vals = ascii_floats(body, path, "PCD ascii data")
        if vals.size < npts * width:
            raise ScanIOError(f"{path}: truncated PCD file: {npts} points of {width} values declared, "
                              f"{vals.size} values present")
        block = vals[: npts * width].reshape(npts, width)
        cols, j = {}, 0
        for f, t, c in dtypes:
            cols[f] = block[:, j] if c == 1 else block[:, j:j + c]
            j += c
        # packed rgb written as a float in ascii: reinterpret its bits
        for f, t, c in dtypes:
            if f in ("rgb", "rgba") and t.startswith("<f"):
                cols[f] = cols[f].astype(np.float32)
    elif enc == "binary_compressed":
        raise FormatError(f"{path}: PCD 'DATA binary_compressed' is not supported; save it as "
                          f"ascii or binary (pcl_convert_pcd_ascii_binary)")
    else:
        raise FormatError(f"{path}: unknown PCD DATA encoding {enc!r}")
    tdict = {f: t for f, t, _ in dtypes}
    pts = np.stack([np.asarray(cols[c], np.float64) for c in "xyz"], 1)
    normals = None
    if all(c in cols for c in ("normal_x", "normal_y", "normal_z")):
        normals = np.stack([np.asarray(cols[c], np.float64) for c in ("normal_x", "normal_y", "normal_z")], 1)
    colors = None
    used = {"x", "y", "z", "normal_x", "normal_y", "normal_z"}
    for f in ("rgb", "rgba"):
        if f in cols and np.ndim(cols[f]) == 1:
            colors = _unpack_rgb(np.asarray(cols[f]), tdict[f] if enc == "binary" else
                                 ("<f4" if tdict[f].startswith("<f") else "<u4"))
            used.add(f)
            break
    scalars = {f: np.asarray(cols[f], np.float64) for f in names if f not in used and np.ndim(cols[f]) == 1}
    # PCD marks missing points with NaN (organized clouds): drop them, with a warning
    warns = []
    keep = np.isfinite(pts).all(1)
    if not keep.all() and keep.any():
        warns.append(f"{path}: {int((~keep).sum())} NaN points (missing in an organized PCD) dropped")
        pts = pts[keep]
        normals = None if normals is None else normals[keep]
        colors = None if colors is None else colors[keep]
        scalars = {k: v[keep] for k, v in scalars.items()}
    return RawScan(points=pts, normals=normals, colors=colors, scalars=scalars, warnings=warns)


def probe_pcd(path) -> dict:
    path = Path(path)
    with open(path, "rb") as fh:
        head = strip_bom(fh.read(1 << 16))
    enc, _, npts, _ = _parse_header(head, path)
    return {"n_points": npts, "n_faces": None, "encoding": enc}


def write_pcd(scan, path, *, binary: bool = True, file_unit: str = "mm") -> None:
    cols = [("x", scan.points[:, 0]), ("y", scan.points[:, 1]), ("z", scan.points[:, 2])]
    if scan.normals is not None:
        cols += [(f"normal_{c}", scan.normals[:, j]) for j, c in enumerate("xyz")]
    for k, v in scan.scalars.items():
        nm = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in k) or "scalar"
        cols.append((nm, v))
    rgb = None
    if scan.colors is not None:
        c8 = np.clip(np.round(scan.colors * 255), 0, 255).astype(np.uint32)
        rgb = (c8[:, 0] << 16) | (c8[:, 1] << 8) | c8[:, 2]
    n = scan.n_points
    fields = [c[0] for c in cols] + (["rgb"] if rgb is not None else [])
    sizes = ["8"] * len(cols) + (["4"] if rgb is not None else [])
    types = ["F"] * len(cols) + (["U"] if rgb is not None else [])
    head = (f"# .PCD v0.7 - written by wovenscan, unit {file_unit}\nVERSION 0.7\n"
            f"FIELDS {' '.join(fields)}\nSIZE {' '.join(sizes)}\nTYPE {' '.join(types)}\n"
            f"COUNT {' '.join(['1'] * len(fields))}\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\n"
            f"POINTS {n}\nDATA {'binary' if binary else 'ascii'}\n")
    with open(path, "wb") as fh:
        fh.write(head.encode("ascii"))
        if binary:
            dt = np.dtype([(c[0], "<f8") for c in cols] + ([("rgb", "<u4")] if rgb is not None else []))
            arr = np.empty(n, dt)
            for name, v in cols:
                arr[name] = v
            if rgb is not None:
                arr["rgb"] = rgb
            fh.write(arr.tobytes())
        else:
            buf = io.StringIO()
            table = np.column_stack([v for _, v in cols])
            fmts = ["%.17g"] * len(cols)
            if rgb is not None:
                table = np.column_stack([table, rgb.astype(np.float64)])
                fmts.append("%d")
            np.savetxt(buf, table, fmt=fmts)
            fh.write(buf.getvalue().encode("ascii"))


FORMATS.register("pcd", [".pcd"], reader=read_pcd, writer=write_pcd, probe=probe_pcd,
                 description="Point Cloud Library PCD (ascii / binary)")
