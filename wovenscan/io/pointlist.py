"""Text point lists: ``.xyz``, ``.pts``, ``.txt``, ``.csv``.

One point per line; separators: comma, semicolon, tab or spaces; ``#`` comments. A
first line of names (a header; always the case for CSV written by wovenscan) maps columns:
``x y z``, ``nx ny nz`` (or ``normal_x`` ...), ``r g b`` / ``red green blue``; every other
column becomes a named scalar. Without a header the columns are read by position:

- 3: ``x y z``
- 4: ``x y z s`` (``s`` an intensity scalar; Leica PTS)
- 6: ``x y z`` + colours when all three extra columns are integers in 0..255 (or in
  [0, 1] with some non-unit row norm), else normals
- 7: ``x y z intensity r g b`` (PTS)
- 9: ``x y z nx ny nz r g b``

A PTS file may start with a line holding the point count. A comment line ``# unit mm``
states the unit. CloudCompare's ASCII export (``.asc``, ``-ADD_HEADER``) states its
columns on a first line ``//X Y Z Nx Ny Nz R G B <scalar fields>``: read as the header.
"""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np

from ..errors import FormatError, ScanIOError
from ..tolerances import TOL
from .registry import FORMATS, RawScan

_NORMALS = (("nx", "ny", "nz"), ("normal_x", "normal_y", "normal_z"))
_COLORS = (("red", "green", "blue"), ("r", "g", "b"))
_NUM_RE = re.compile(r"^[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^[-+]?(nan|inf|infinity)$", re.IGNORECASE)


def _split(line: str, sep: str | None):
    return [t.strip() for t in line.split(sep)] if sep else line.split()


def _detect_sep(lines) -> str | None:
    sample = lines[:20]
    for sep in (",", ";", "\t"):
        if all(sep in ln for ln in sample):
            return sep
    return None


def read_text_table(path, *, comment: str = "#"):
    """Return ``(names or None, values (n, k) float64, unit or None, warnings)``."""
    path = Path(path)
    text = path.read_bytes().decode("utf-8-sig", errors="replace")  # a BOM is not data
    unit = None
    lines = []
    for raw in text.splitlines():
        s = raw.strip()
        if s.startswith("//"):  # CloudCompare ASCII: "//X Y Z ..." names the columns
            if not lines and s[2:].strip():
                lines.append(s[2:].strip())
            continue
        if s.startswith(comment):
            m = re.match(r"#\s*units?\s*[:=]?\s*(\w+)\s*$", s)
            if m:
                unit = m.group(1)
            continue
        s = s.split(comment, 1)[0].strip()
        if s:
            lines.append(s)
    if not lines:
        raise ScanIOError(f"{path}: no data lines (only blanks or comments)")
    sep = _detect_sep(lines)
    first = _split(lines[0], sep)
    names = None
    warns = []
    if not all(_NUM_RE.match(t) for t in first):
        names = [t.strip().strip('"').strip("'") for t in first]
        lines = lines[1:]
    elif len(first) == 1 and len(lines) > 1:
        # PTS: a count line
        count = float(first[0])
        lines = lines[1:]
        if count == int(count) and int(count) != len(lines):
            raise ScanIOError(f"{path}: first line declares {int(count)} points but "
                              f"{len(lines)} point lines follow (truncated or not a PTS file)")
    if not lines:
        raise ScanIOError(f"{path}: zero points (a header but no data lines)")
    body = "\n".join(lines)
    try:
        vals = np.loadtxt(io.StringIO(body), delimiter=sep, ndmin=2, dtype=np.float64)
    except ValueError as exc:
        # find the offending line for a precise message
        width = len(_split(lines[0], sep))
        for i, ln in enumerate(lines):
            toks = _split(ln, sep)
            if len(toks) != width:
                raise FormatError(f"{path}: data line {i + 1} has {len(toks)} columns, expected "
                                  f"{width}") from None
            bad = [t for t in toks if not _NUM_RE.match(t)]
            if bad:
                raise FormatError(f"{path}: data line {i + 1}: column {toks.index(bad[0]) + 1} is "
                                  f"not a number") from None
        raise FormatError(f"{path}: cannot parse numbers ({exc})") from None
    if names is not None and len(names) != vals.shape[1]:
        raise FormatError(f"{path}: header has {len(names)} names but the rows have {vals.shape[1]} columns")
    return names, vals, unit, warns


def _by_name(names, vals, path) -> RawScan:
    low = [n.lower() for n in names]
    idx = {n: i for i, n in enumerate(low)}
    for c in "xyz":
        if c not in idx:
            raise FormatError(f"{path}: header has no column {c!r} (columns: {', '.join(names)})")
    used = {"x", "y", "z"}
    pts = vals[:, [idx[c] for c in "xyz"]]
    normals = colors = None
    for trip in _NORMALS:
        if all(c in idx for c in trip):
            normals = vals[:, [idx[c] for c in trip]]
            used |= set(trip)
            break
    for trip in _COLORS:
        if all(c in idx for c in trip):
            colors = vals[:, [idx[c] for c in trip]]
            if np.nanmax(colors, initial=0) > 1.0:
                colors = colors / 255.0
            used |= set(trip)
            break
    scalars = {}
    for n, low_n in zip(names, low):
        if low_n not in used:
            scalars[n] = vals[:, idx[low_n]]
    return RawScan(points=pts, normals=normals, colors=colors, scalars=scalars)


def _is_color(a: np.ndarray) -> bool:
    if a.size == 0:
        return False
    if np.all(a == np.round(a)) and a.min() >= 0 and a.max() <= 255 and a.max() > 1:
        return True
    if a.min() >= 0 and a.max() <= 1:
        return not np.allclose(np.linalg.norm(a, axis=1), 1.0, atol=TOL.unit_normal_atol)
    return False


def _by_position(vals, path) -> RawScan:
    k = vals.shape[1]
    pts = vals[:, :3]
    if k < 3:
        raise FormatError(f"{path}: point lines need 3 numbers (x y z), got {k}")
    out = RawScan(points=pts)
    if k == 3:
        pass
    elif k == 4:
        out.scalars["intensity"] = vals[:, 3]
    elif k == 6:
        extra = vals[:, 3:6]
        if _is_color(extra):
            out.colors = extra / 255.0 if extra.max() > 1 else extra
        else:
            out.normals = extra
    elif k == 7:
        out.scalars["intensity"] = vals[:, 3]
        c = vals[:, 4:7]
        out.colors = c / 255.0 if c.max() > 1 else c
    elif k == 9:
        out.normals = vals[:, 3:6]
        c = vals[:, 6:9]
        out.colors = c / 255.0 if c.max() > 1 else c
    else:
        for j in range(3, k):
            out.scalars[f"col{j}"] = vals[:, j]
        out.warnings.append(f"{path}: {k} columns without a header: columns 4..{k} read as scalars col3..")
    return out


def read_pointlist(path, **_options) -> RawScan:
    path = Path(path)
    names, vals, unit, warns = read_text_table(path)
    raw = _by_name(names, vals, path) if names is not None else _by_position(vals, path)
    raw.unit = unit
    raw.warnings = warns + raw.warnings
    return raw


def write_csv(scan, path, *, delimiter: str = ",", digits: int = 17, header: bool = True,
              file_unit: str = "mm") -> None:
    cols = [("x", scan.points[:, 0]), ("y", scan.points[:, 1]), ("z", scan.points[:, 2])]
    if scan.normals is not None:
        cols += [(c, scan.normals[:, j]) for j, c in enumerate(("nx", "ny", "nz"))]
    if scan.colors is not None:
        cols += [(c, scan.colors[:, j]) for j, c in enumerate(("r", "g", "b"))]
    taken = {c[0] for c in cols}
    for k, v in scan.scalars.items():
        nm = "".join(ch if (ch.isalnum() or ch in "_-.") else "_" for ch in k) or "scalar"
        while nm in taken:
            nm += "_"
        taken.add(nm)
        cols.append((nm, v))
    buf = io.StringIO()
    buf.write(f"# unit {file_unit}\n")
    if header:
        buf.write(delimiter.join(c[0] for c in cols) + "\n")
    np.savetxt(buf, np.column_stack([c[1] for c in cols]), fmt=f"%.{int(digits)}g", delimiter=delimiter)
    with open(path, "w", encoding="ascii") as fh:
        fh.write(buf.getvalue())


def write_xyz(scan, path, *, digits: int = 17, file_unit: str = "mm") -> None:
    write_csv(scan.__class__(points=scan.points), path, delimiter=" ", digits=digits, header=False,
              file_unit=file_unit)


FORMATS.register("csv", [".csv"], reader=read_pointlist, writer=write_csv,
                 description="CSV point list with a header (x,y,z[,nx,ny,nz][,r,g,b][,scalars])")
FORMATS.register("xyz", [".xyz", ".txt"], reader=read_pointlist, writer=write_xyz,
                 description="whitespace point list (x y z [...]), optional header")
FORMATS.register("asc", [".asc"], reader=read_pointlist,
                 description="CloudCompare ASCII point list (//X Y Z ... header line)")
FORMATS.register("pts", [".pts"], reader=read_pointlist,
                 description="Leica PTS point list (count line, x y z intensity r g b)")
