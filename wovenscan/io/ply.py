"""PLY reader and writer (ascii, binary little/big endian) written with numpy.

The reader checks the header strictly and every element's size against the bytes (binary)
or values (ascii) present, so a truncated or malformed file raises
:class:`~wovenscan.errors.ScanIOError` naming the file and the problem instead of
returning a short or empty cloud. Vertex properties ``x y z`` give points, ``nx ny nz``
normals, ``red green blue`` colours; every other scalar vertex property becomes a named
per-vertex scalar. Polygon faces are fan-triangulated. A header line ``comment unit mm``
(written by :func:`write_ply`) states the file's unit.

Named scalars are written as ``scalar_<name>`` properties, the prefix by which
CloudCompare's PLY filter loads a vertex property as a scalar field without asking
(checked with its command line in ``pipelines/bench_io.py``); the reader drops the
prefix again, so ``H`` round-trips as ``H``. (ParaView's PLY reader, VTK's, loads no
custom vertex property at all: per-node data for ParaView is the ``.vtp`` beside it.)
"""

from __future__ import annotations

import io
import re
import struct
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import FormatError, ScanIOError
from .registry import FORMATS, RawScan, strip_bom

#: PLY type name -> numpy type code (without byte order)
PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_STRUCT = {"i1": "b", "u1": "B", "i2": "h", "u2": "H", "i4": "i", "u4": "I", "f4": "f", "f8": "d"}
_FORMATS = {"ascii": None, "binary_little_endian": "<", "binary_big_endian": ">"}
_MAX_HEADER = 1 << 20
_END_RE = re.compile(rb"[\r\n][ \t]*end_header[ \t]*(?:\r\n|\n|\r)")
_COLOR_NAMES = (("red", "green", "blue", "alpha"), ("r", "g", "b", "a"),
                ("diffuse_red", "diffuse_green", "diffuse_blue", "diffuse_alpha"))
_NORMAL_NAMES = ("nx", "ny", "nz")


@dataclass
class _Prop:
    name: str
    code: str  # numpy code of the value (or list item)
    count_code: str | None = None  # numpy code of the list length; None for a scalar

    @property
    def is_list(self) -> bool:
        return self.count_code is not None


@dataclass
class _Element:
    name: str
    count: int
    props: list = field(default_factory=list)


@dataclass
class PlyHeader:
    """Parsed PLY header."""

    fmt: str
    elements: list
    comments: list
    body_offset: int

    def element(self, name: str):
        for el in self.elements:
            if el.name == name:
                return el
        return None


def _parse_header(data: bytes, path) -> PlyHeader:
    if not data.startswith(b"ply"):
        raise FormatError(f"{path}: not a PLY file (it does not start with 'ply')")
    m = _END_RE.search(data, 0, _MAX_HEADER)
    if m is None:
        raise ScanIOError(f"{path}: PLY header has no 'end_header' line (truncated or not a PLY file)")
    head, body_offset = data[: m.start()], m.end()
    try:
        text = head.decode("ascii")
    except UnicodeDecodeError:
        raise FormatError(f"{path}: PLY header contains non-ASCII bytes") from None
    lines = text.replace("\r", "\n").split("\n")
    if lines[0].strip() != "ply":
        raise FormatError(f"{path}: not a PLY file (the first line is not 'ply')")
    fmt = None
    elements: list[_Element] = []
    comments: list[str] = []
    for lineno, raw in enumerate(lines[1:], start=2):
        words = raw.split()
        if not words:
            continue
        key = words[0]
        where = f"{path}: PLY header line {lineno}"
        if key == "format":
            if len(words) < 2 or words[1] not in _FORMATS:
                raise FormatError(f"{where}: unknown format {' '.join(words[1:])!r}; expected ascii, "
                                  f"binary_little_endian or binary_big_endian")
            fmt = words[1]
        elif key in ("comment", "obj_info"):
            comments.append(raw.strip()[len(key):].strip())
        elif key == "element":
            if len(words) != 3:
                raise FormatError(f"{where}: expected 'element NAME COUNT', got {raw.strip()!r}")
            try:
                count = int(words[2])
            except ValueError:
                raise FormatError(f"{where}: element count {words[2]!r} is not an integer") from None
            if count < 0:
                raise FormatError(f"{where}: element count {count} is negative")
            elements.append(_Element(words[1], count))
        elif key == "property":
            if not elements:
                raise FormatError(f"{where}: property before any element")
            el = elements[-1]
            if len(words) >= 2 and words[1] == "list":
                if len(words) != 5:
                    raise FormatError(f"{where}: expected 'property list COUNT_TYPE ITEM_TYPE NAME', "
                                      f"got {raw.strip()!r}")
                ct, it, name = words[2], words[3], words[4]
                for t in (ct, it):
                    if t not in PLY_TYPES:
                        raise FormatError(f"{where}: unknown property type {t!r}")
                if PLY_TYPES[ct][0] == "f":
                    raise FormatError(f"{where}: list count type {ct!r} must be an integer type")
                prop = _Prop(name, PLY_TYPES[it], PLY_TYPES[ct])
            else:
                if len(words) != 3:
                    raise FormatError(f"{where}: expected 'property TYPE NAME', got {raw.strip()!r}")
                if words[1] not in PLY_TYPES:
                    raise FormatError(f"{where}: unknown property type {words[1]!r}")
                prop = _Prop(words[2], PLY_TYPES[words[1]])
            if any(p.name == prop.name for p in el.props):
                raise FormatError(f"{where}: property {prop.name!r} repeated in element {el.name!r}")
            el.props.append(prop)
        else:
            raise FormatError(f"{where}: unexpected keyword {key!r}")
    if fmt is None:
        raise FormatError(f"{path}: PLY header has no 'format' line")
    for el in elements:
        if not el.props and el.count:
            raise FormatError(f"{path}: PLY element {el.name!r} has no properties")
    return PlyHeader(fmt, elements, comments, body_offset)


# --------------------------------------------------------------------------------------
# binary body
# --------------------------------------------------------------------------------------
def _truncated(path, el, got_rows, what="bytes"):
    return ScanIOError(f"{path}: truncated PLY file: element {el.name!r} declares {el.count} rows "
                       f"but the file ends after {got_rows} ({what} missing)")


def _read_binary_element(data: bytes, pos: int, el: _Element, bo: str, path):
    """Return ``(columns dict, new pos)``; list columns are lists or 2-D arrays."""
    n_left = len(data) - pos
    if not any(p.is_list for p in el.props):
        dt = np.dtype([(p.name, bo + p.code) for p in el.props])
        need = el.count * dt.itemsize
        if need > n_left:
            raise _truncated(path, el, n_left // dt.itemsize)
        arr = np.frombuffer(data, dtype=dt, count=el.count, offset=pos)
        return {p.name: arr[p.name] for p in el.props}, pos + need
    min_row = sum(np.dtype(p.count_code if p.is_list else p.code).itemsize for p in el.props)
    if el.count * min_row > n_left:
        raise _truncated(path, el, n_left // max(min_row, 1))
    if el.count == 0:
        return {p.name: (np.zeros((0, 0), np.int64) if p.is_list else np.zeros(0)) for p in el.props}, pos
    # fast path: every list has the length of the first row's list
    fields, k_of, off = [], {}, pos
    for p in el.props:
        if p.is_list:
            (k,) = np.frombuffer(data, dtype=bo + p.count_code, count=1, offset=off)
            k = int(k)
            if k < 0:
                raise FormatError(f"{path}: PLY element {el.name!r} row 0 has a negative list length")
            k_of[p.name] = k
            fields.append((p.name + "__n", bo + p.count_code))
            fields.append((p.name, bo + p.code, (k,)))
            off += np.dtype(bo + p.count_code).itemsize + k * np.dtype(p.code).itemsize
        else:
            fields.append((p.name, bo + p.code))
            off += np.dtype(p.code).itemsize
        if off > len(data):
            raise _truncated(path, el, 0)
    dt = np.dtype(fields)
    need = el.count * dt.itemsize
    if need <= n_left:
        arr = np.frombuffer(data, dtype=dt, count=el.count, offset=pos)
        if all(np.all(arr[name + "__n"] == k) for name, k in k_of.items()):
            out = {}
            for p in el.props:
                out[p.name] = np.asarray(arr[p.name]).reshape(el.count, -1) if p.is_list else arr[p.name]
            return out, pos + need
    # slow path: variable-length lists, one row at a time
    cols = {p.name: [] for p in el.props}
    fmts = []
    for p in el.props:
        fmts.append((p, struct.Struct(bo + _STRUCT[p.code]),
                     struct.Struct(bo + _STRUCT[p.count_code]) if p.is_list else None))
    row = 0
    try:
        for row in range(el.count):
            for p, st, cst in fmts:
                if cst is None:
                    cols[p.name].append(st.unpack_from(data, pos)[0])
                    pos += st.size
                else:
                    (k,) = cst.unpack_from(data, pos)
                    pos += cst.size
                    if k < 0:
                        raise FormatError(f"{path}: PLY element {el.name!r} row {row} has a negative "
                                          f"list length")
                    end = pos + k * st.size
                    if end > len(data):
                        raise struct.error("short")
                    cols[p.name].append(np.frombuffer(data, dtype=bo + p.code, count=k, offset=pos))
                    pos = end
    except struct.error:
        raise _truncated(path, el, row) from None
    out = {p.name: (cols[p.name] if p.is_list else np.array(cols[p.name], dtype=p.code)) for p in el.props}
    return out, pos


# --------------------------------------------------------------------------------------
# ascii body
# --------------------------------------------------------------------------------------
def ascii_floats(body, path, what: str = "PLY ascii data") -> np.ndarray:
    """Parse whitespace-separated numbers; a non-number raises :class:`FormatError`
    naming the value's position and text."""
    if isinstance(body, str):
        body = body.encode("utf-8", "replace")
    tokens = body.split()
    vals = np.zeros(0)
    if tokens:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                vals = np.fromstring(body, dtype=np.float64, sep=" ")
            except ValueError:
                vals = np.zeros(0)
    if vals.size != len(tokens):
        try:
            return np.array([float(t) for t in tokens], dtype=np.float64)
        except ValueError:
            pass
        for i, tok in enumerate(tokens):
            try:
                float(tok)
            except ValueError:
                raise FormatError(f"{path}: {what} value {i} is not a number") from None
    return vals


_ascii_values = ascii_floats


@dataclass
class Ragged:
    """Variable-length lists as one flat array plus the length of each list."""

    flat: np.ndarray
    lengths: np.ndarray


class _TokenLines:
    """Which (non-empty) line each whitespace-separated token of an ascii body is on."""

    def __init__(self, body: bytes):
        b = np.frombuffer(body, dtype=np.uint8)
        ws = (b == 32) | (b == 9) | (b == 10) | (b == 13) | (b == 11) | (b == 12)
        start = ~ws
        start[1:] &= ws[:-1]
        nl = b == 10
        line = np.cumsum(nl) - nl
        tok_line = line[start]
        if tok_line.size:
            _, self.line_of_token = np.unique(tok_line, return_inverse=True)
        else:
            self.line_of_token = np.zeros(0, np.int64)
        n_lines = int(self.line_of_token[-1]) + 1 if tok_line.size else 0
        self.ntok = np.bincount(self.line_of_token, minlength=n_lines)
        self.first = np.concatenate([[0], np.cumsum(self.ntok)[:-1]]).astype(np.int64)


def _ascii_list_by_lines(t, pos, el, lines: _TokenLines):
    """Vectorized read of an element with one list property, one row per line; None if
    the file is not laid out that way (the caller then walks the rows)."""
    lists = [i for i, p in enumerate(el.props) if p.is_list]
    if len(lists) != 1 or pos >= lines.line_of_token.size:
        return None
    li = lists[0]
    l0 = int(lines.line_of_token[pos])
    if lines.first[l0] != pos or l0 + el.count > lines.first.size:
        return None
    starts = lines.first[l0:l0 + el.count]
    lens = lines.ntok[l0:l0 + el.count]
    if not np.all(lens > li):
        return None
    counts = t[starts + li]
    if not np.all((counts >= 0) & (counts == np.round(counts)) & (lens == len(el.props) + counts)):
        return None
    counts = counts.astype(np.int64)
    out = {}
    for j, p in enumerate(el.props):
        if j < li:
            out[p.name] = t[starts + j]
        elif j > li:
            out[p.name] = t[starts + li + counts + (j - li)]
    tot = int(counts.sum())
    seg = np.repeat(starts + li + 1 - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    out[el.props[li].name] = Ragged(t[seg + np.arange(tot)], counts)
    end = int(starts[-1] + lens[-1]) if el.count else pos
    return out, end


def _read_ascii_element(t: np.ndarray, pos: int, el: _Element, path, lines=None):
    n_left = t.size - pos
    if not any(p.is_list for p in el.props):
        k = len(el.props)
        need = el.count * k
        if need > n_left:
            raise ScanIOError(f"{path}: truncated PLY file: element {el.name!r} declares {el.count} rows "
                              f"of {k} values but only {n_left} values remain")
        block = t[pos:pos + need].reshape(el.count, k)
        # values keep the precision the header declares (as a binary file of it would)
        return {p.name: (block[:, j].astype(np.float32) if p.code == "f4" else block[:, j])
                for j, p in enumerate(el.props)}, pos + need
    min_row = len(el.props)
    if el.count * min_row > n_left:
        raise ScanIOError(f"{path}: truncated PLY file: element {el.name!r} declares {el.count} rows "
                          f"but only {n_left} values remain")
    if el.count == 0:
        return {p.name: (np.zeros((0, 0), np.int64) if p.is_list else np.zeros(0)) for p in el.props}, pos
    # fast path: constant list lengths (taken from row 0)
    offs, ks, off = [], [], 0
    for p in el.props:
        offs.append(off)
        if p.is_list:
            if pos + off >= t.size:
                break
            k = t[pos + off]
            if not (k >= 0 and k == int(k)):
                raise FormatError(f"{path}: PLY element {el.name!r} row 0 has an invalid list length {k!r}")
            ks.append(int(k))
            off += 1 + int(k)
        else:
            ks.append(None)
            off += 1
    row_len = off
    if len(ks) == len(el.props) and el.count * row_len <= n_left:
        block = t[pos:pos + el.count * row_len].reshape(el.count, row_len)
        if all(k is None or np.all(block[:, o] == k) for o, k in zip(offs, ks)):
            out = {}
            for p, o, k in zip(el.props, offs, ks):
                out[p.name] = block[:, o + 1:o + 1 + k] if p.is_list else block[:, o]
            return out, pos + el.count * row_len
    if lines is not None:
        got = _ascii_list_by_lines(t, pos, el, lines())
        if got is not None:
            return got
    # slow path: walk rows
    vals = t[pos:].tolist()
    cols = {p.name: [] for p in el.props}
    i = 0
    row = 0
    try:
        for row in range(el.count):
            for p in el.props:
                if p.is_list:
                    k = vals[i]
                    if not (k >= 0 and k == int(k)):
                        raise FormatError(f"{path}: PLY element {el.name!r} row {row} has an invalid "
                                          f"list length {k!r}")
                    k = int(k)
                    if i + 1 + k > len(vals):
                        raise IndexError
                    cols[p.name].append(np.asarray(vals[i + 1:i + 1 + k]))
                    i += 1 + k
                else:
                    cols[p.name].append(vals[i])
                    i += 1
    except IndexError:
        raise ScanIOError(f"{path}: truncated PLY file: element {el.name!r} declares {el.count} rows "
                          f"but the values end in row {row}") from None
    out = {p.name: (cols[p.name] if p.is_list else np.asarray(cols[p.name], dtype=np.float64))
           for p in el.props}
    return out, pos + i


# --------------------------------------------------------------------------------------
def _triangulate(lists, path) -> tuple[np.ndarray, int]:
    """Fan-triangulate polygon index lists; returns ``(faces (m, 3) int64, n_dropped)``."""
    if isinstance(lists, np.ndarray):
        a = lists
        if a.ndim != 2 or a.shape[0] == 0:
            return np.zeros((0, 3), np.int64), 0
        if a.shape[1] < 3:
            return np.zeros((0, 3), np.int64), a.shape[0]
        ai = _as_int_indices(a, path)
        if a.shape[1] == 3:
            return ai, 0
        k = a.shape[1]
        tris = np.stack([np.repeat(ai[:, :1], k - 2, 1), ai[:, 1:-1], ai[:, 2:]], axis=-1)
        return tris.reshape(-1, 3), 0
    if isinstance(lists, Ragged):
        lengths, flat_all = lists.lengths.astype(np.int64), lists.flat
    else:
        lengths = np.array([len(x) for x in lists], dtype=np.int64)
        flat_all = np.concatenate([np.asarray(x, dtype=np.float64) for x in lists]) if lists else np.zeros(0)
    ok = lengths >= 3
    dropped = int((~ok).sum())
    if not ok.any():
        return np.zeros((0, 3), np.int64), dropped
    keep = np.repeat(ok, lengths)
    flat = _as_int_indices(flat_all[keep], path)
    lens = lengths[ok]
    starts = np.concatenate([[0], np.cumsum(lens)[:-1]])
    ntri = lens - 2
    first = np.repeat(starts, ntri)
    local = np.arange(ntri.sum()) - np.repeat(np.cumsum(ntri) - ntri, ntri)
    tris = np.stack([flat[first], flat[first + local + 1], flat[first + local + 2]], axis=1)
    return tris, dropped


def _as_int_indices(a, path) -> np.ndarray:
    a = np.asarray(a)
    if not np.issubdtype(a.dtype, np.integer):
        if not np.all(np.isfinite(a)) or not np.all(a == np.round(a)):
            raise FormatError(f"{path}: PLY face indices are not integers")
        if a.size and np.abs(a).max() > 2**62:
            raise FormatError(f"{path}: PLY face index out of range ({np.abs(a).max():.3g})")
    return a.astype(np.int64)


def _unit_from_comments(comments) -> str | None:
    for c in comments:
        w = c.split()
        if len(w) == 2 and w[0].lower() in ("unit", "units"):
            return w[1]
    return None


def read_ply(path, **_options) -> RawScan:
    """Read a PLY file (see module docstring). Returns a :class:`RawScan`."""
    path = Path(path)
    data = strip_bom(path.read_bytes(), b"ply")
    header = _parse_header(data, path)
    cols = {}
    if header.fmt == "ascii":
        body = data[header.body_offset:]
        t = _ascii_values(body, path)
        pos = 0
        cache = []

        def lines():
            if not cache:
                cache.append(_TokenLines(body))
            return cache[0]
        for el in header.elements:
            cols[el.name], pos = _read_ascii_element(t, pos, el, path, lines)
        extra = t.size - pos
    else:
        bo = _FORMATS[header.fmt]
        pos = header.body_offset
        for el in header.elements:
            cols[el.name], pos = _read_binary_element(data, pos, el, bo, path)
        extra = len(data) - pos
    warns = []
    if extra > 0:
        warns.append(f"{path}: {extra} {'values' if header.fmt == 'ascii' else 'bytes'} after the last "
                     f"PLY element ignored")
    vel = header.element("vertex")
    if vel is None:
        raise FormatError(f"{path}: PLY file has no 'vertex' element")
    v = cols["vertex"]
    for c in "xyz":
        if c not in v or isinstance(v[c], list) or (isinstance(v[c], np.ndarray) and v[c].ndim != 1):
            raise FormatError(f"{path}: PLY vertex element has no scalar property {c!r}")
    points = np.stack([np.asarray(v[c], dtype=np.float64) for c in "xyz"], axis=1)
    used = {"x", "y", "z"}
    normals = None
    if all(c in v for c in _NORMAL_NAMES):
        normals = np.stack([np.asarray(v[c], dtype=np.float64) for c in _NORMAL_NAMES], axis=1)
        used |= set(_NORMAL_NAMES)
    colors = None
    for *names, alpha in _COLOR_NAMES:
        if all(c in v for c in names):
            props = {p.name: p for p in vel.props}
            raw = np.stack([np.asarray(v[c], dtype=np.float64) for c in names], axis=1)
            code = props[names[0]].code
            if code[0] in "iu":
                raw = raw / float(np.iinfo(np.dtype(code)).max)
            colors = raw
            used |= set(names)
            used |= {alpha} & set(v)
            break
    scalars = {}
    for p in vel.props:
        if p.name not in used and not p.is_list:
            name = p.name[len(SCALAR_PREFIX):] if p.name.startswith(SCALAR_PREFIX) else p.name
            if not name or name in scalars:
                name = p.name
            scalars[name] = np.asarray(v[p.name], dtype=np.float64)
    faces = None
    fel = header.element("face")
    if fel is not None:
        lp = [p for p in fel.props if p.is_list]
        lp = sorted(lp, key=lambda p: p.name not in ("vertex_indices", "vertex_index"))
        if not lp:
            raise FormatError(f"{path}: PLY face element has no list property 'vertex_indices'")
        faces, dropped = _triangulate(cols["face"][lp[0].name], path)
        if dropped:
            warns.append(f"{path}: {dropped} PLY face(s) with fewer than 3 vertices ignored")
    return RawScan(points=points, faces=faces, normals=normals, colors=colors, scalars=scalars,
                   unit=_unit_from_comments(header.comments), warnings=warns)


def probe_ply(path) -> dict:
    """Header-only read: ``{"n_points", "n_faces", "format"}``."""
    path = Path(path)
    with open(path, "rb") as fh:
        data = strip_bom(fh.read(_MAX_HEADER), b"ply")
    h = _parse_header(data, path)
    v = h.element("vertex")
    f = h.element("face")
    if v is None:
        raise FormatError(f"{path}: PLY file has no 'vertex' element")
    if h.fmt != "ascii":  # cheap size check: every row needs at least its fixed-size part
        size = path.stat().st_size
        pos = h.body_offset
        for el in h.elements:
            row = sum(np.dtype(p.count_code if p.is_list else p.code).itemsize for p in el.props)
            if pos + el.count * row > size:
                raise _truncated(path, el, (size - pos) // max(row, 1))
            pos += el.count * row
    return {"n_points": v.count, "n_faces": None if f is None else f.count, "encoding": h.fmt}


# --------------------------------------------------------------------------------------
# writer
# --------------------------------------------------------------------------------------
#: prefix of named vertex scalars in written files (CloudCompare's scalar-field marker)
SCALAR_PREFIX = "scalar_"


def _safe_name(name: str) -> str:
    s = "".join(ch if (ch.isalnum() or ch in "_-.") else "_" for ch in str(name))
    return SCALAR_PREFIX + (s or "value")


def write_ply(scan, path, *, binary: bool = True, byte_order: str = "<", precision: str = "double",
              ascii_digits: int = 17, unit_comment: bool = True, file_unit: str = "mm",
              scalar_units: dict | None = None) -> None:
    """Write a :class:`~wovenscan.io.scan.Scan` (mm) to PLY.

    Parameters
    ----------
    scan : Scan
    path : path-like
    binary : bool
        Binary (default) or ascii.
    byte_order : {"<", ">"}
        Little or big endian for binary files.
    precision : {"double", "float"}
        Type of coordinates, normals and scalars (float64 round-trips exactly).
    ascii_digits : int
        Significant digits in ascii files (17 round-trips float64 exactly).
    unit_comment : bool
        Write ``comment unit <file_unit>`` so that readers need not guess the unit.
    file_unit : str
        Unit of ``scan.points`` as given (``write_scan(..., unit=)`` converts and sets it).
    scalar_units : dict, optional
        ``{scalar name: unit}``, written as ``comment scalar_<name> unit <unit>`` lines.
    """
    if byte_order not in "<>" or len(byte_order) != 1:
        raise FormatError(f"{path}: byte_order must be '<' or '>', got {byte_order!r}")
    if precision not in ("double", "float"):
        raise FormatError(f"{path}: precision must be 'double' or 'float', got {precision!r}")
    fcode = "f8" if precision == "double" else "f4"
    n = scan.n_points
    cols, names = _vertex_columns(scan, fcode)
    tname = {"f8": "double", "f4": "float", "u1": "uchar"}
    enc = "ascii" if not binary else ("binary_little_endian" if byte_order == "<" else "binary_big_endian")
    lines = ["ply", f"format {enc} 1.0", "comment written by wovenscan"]
    if unit_comment:
        lines.append(f"comment unit {file_unit}")
    for name, u in (scalar_units or {}).items():
        if name in names:
            lines.append(f"comment {names[name]} unit {' '.join(str(u).split())}")
    lines.append(f"element vertex {n}")
    lines += [f"property {tname[c]} {nm}" for nm, c, _ in cols]
    faces = scan.faces if scan.faces is not None else np.zeros((0, 3), np.int64)
    if scan.faces is not None:
        lines += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    lines.append("end_header")
    buf = io.BytesIO()
    buf.write(("\n".join(lines) + "\n").encode("ascii"))
    if binary:
        _binary_body(buf, cols, None if scan.faces is None else faces, n, byte_order)
    else:
        _ascii_body(buf, cols, None if scan.faces is None else faces, n, ascii_digits)
    with open(path, "wb") as fh:
        fh.write(buf.getvalue())


def _vertex_columns(scan, fcode: str):
    """``(property name, type code, values)`` of every vertex property, and the property
    name each scalar got (prefixed, made unique)."""
    cols = [("x", fcode, scan.points[:, 0]), ("y", fcode, scan.points[:, 1]), ("z", fcode, scan.points[:, 2])]
    if scan.normals is not None:
        cols += [(c, fcode, scan.normals[:, j]) for j, c in enumerate(_NORMAL_NAMES)]
    if scan.colors is not None:
        rgb = np.clip(np.round(np.asarray(scan.colors) * 255.0), 0, 255)
        cols += [(c, "u1", rgb[:, j]) for j, c in enumerate(("red", "green", "blue"))]
    taken = {c[0] for c in cols}
    names = {}  # scalar name -> property name
    for name, vals in scan.scalars.items():
        nm = _safe_name(name)
        while nm in taken:
            nm += "_"
        taken.add(nm)
        names[name] = nm
        cols.append((nm, fcode, vals))
    return cols, names


def _binary_body(buf, cols, faces, n: int, byte_order: str) -> None:
    dt = np.dtype([(nm, byte_order + c) for nm, c, _ in cols])
    arr = np.empty(n, dtype=dt)
    for nm, _, vals in cols:
        arr[nm] = vals
    buf.write(arr.tobytes())
    if faces is not None:
        fdt = np.dtype([("n", "u1"), ("v", byte_order + "i4", (3,))])
        fa = np.empty(len(faces), dtype=fdt)
        fa["n"] = 3
        fa["v"] = faces
        buf.write(fa.tobytes())


def _ascii_body(buf, cols, faces, n: int, ascii_digits: int) -> None:
    fmt_f = f"%.{int(ascii_digits)}g"
    fmts = [("%d" if c == "u1" else fmt_f) for _, c, _ in cols]
    table = np.column_stack([np.asarray(v, dtype=np.float64) for _, _, v in cols]) if n else np.zeros((0, len(cols)))
    tbuf = io.StringIO()
    np.savetxt(tbuf, table, fmt=fmts, delimiter=" ")
    buf.write(tbuf.getvalue().encode("ascii"))
    if faces is not None and len(faces):
        fbuf = io.StringIO()
        np.savetxt(fbuf, np.column_stack([np.full(len(faces), 3), faces]), fmt="%d", delimiter=" ")
        buf.write(fbuf.getvalue().encode("ascii"))


FORMATS.register("ply", [".ply"], reader=read_ply, writer=write_ply, probe=probe_ply,
                 description="Stanford PLY (ascii / binary little and big endian), named vertex scalars")
