"""NumPy ``.npz`` scans: arrays ``points`` (or ``vertices``), optional ``faces``, ``normals``,
``colors``, ``scalar_<name>`` and a 0-d string ``unit``. Pickles are never loaded."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from ..errors import FormatError, ScanIOError
from .registry import FORMATS, RawScan

_KNOWN = {"points", "vertices", "faces", "normals", "colors", "unit"}


def read_npz(path, **_options) -> RawScan:
    path = Path(path)
    with open(path, "rb") as fh:
        magic = fh.read(4)
    if magic not in (b"PK\x03\x04", b"PK\x05\x06"):
        raise ScanIOError(f"{path}: not a readable .npz archive (no zip signature)")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except (zipfile.BadZipFile, EOFError) as exc:
        raise ScanIOError(f"{path}: not a readable .npz archive ({exc})") from None
    except ValueError as exc:  # object arrays (pickles) or bad headers
        raise FormatError(f"{path}: .npz contains an unreadable array ({exc})") from None
    key = "points" if "points" in arrays else ("vertices" if "vertices" in arrays else None)
    if key is None:
        raise FormatError(f"{path}: .npz has no 'points' (or 'vertices') array; it has "
                          f"{', '.join(sorted(arrays)) or 'no arrays'}")
    pts = arrays[key]
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.issubdtype(pts.dtype, np.number):
        raise FormatError(f"{path}: .npz array {key!r} must be numeric (n, 3), got {pts.dtype} {pts.shape}")
    n = len(pts)
    out = RawScan(points=pts.astype(np.float64))
    if "faces" in arrays:
        f = arrays["faces"]
        if f.size == 0:
            out.faces = None
        elif f.ndim != 2 or f.shape[1] != 3 or f.dtype.kind not in "iu":
            # float indices would be truncated silently: integers only
            raise FormatError(f"{path}: .npz array 'faces' must be integer (m, 3), got {f.dtype} {f.shape}")
        else:
            out.faces = f
    for name in ("normals", "colors"):
        if name in arrays:
            a = arrays[name]
            if a.shape != (n, 3) or not np.issubdtype(a.dtype, np.number):
                raise FormatError(f"{path}: .npz array {name!r} must be numeric ({n}, 3), got {a.dtype} {a.shape}")
            setattr(out, name, a.astype(np.float64))
    for k, a in arrays.items():
        if k.startswith("scalar_"):
            if a.shape != (n,) or not np.issubdtype(a.dtype, np.number):
                raise FormatError(f"{path}: .npz array {k!r} must be numeric ({n},), got {a.dtype} {a.shape}")
            out.scalars[k[len("scalar_"):]] = a.astype(np.float64)
        elif k not in _KNOWN:
            out.warnings.append(f"{path}: .npz array {k!r} ignored (not points/faces/normals/colors/scalar_*)")
    if "unit" in arrays:
        u = arrays["unit"]
        if u.ndim != 0 or u.dtype.kind not in "US":
            raise FormatError(f"{path}: .npz array 'unit' must be a 0-d string, got {u.dtype} {u.shape}")
        out.unit = str(u.item() if u.dtype.kind == "U" else u.item().decode("ascii", "replace"))
    return out


def write_npz(scan, path, *, compressed: bool = True, file_unit: str = "mm") -> None:
    arrays = {"points": scan.points, "unit": np.array(file_unit)}
    if scan.faces is not None:
        arrays["faces"] = scan.faces
    if scan.normals is not None:
        arrays["normals"] = scan.normals
    if scan.colors is not None:
        arrays["colors"] = scan.colors
    for k, v in scan.scalars.items():
        arrays[f"scalar_{k}"] = v
    with open(path, "wb") as fh:
        (np.savez_compressed if compressed else np.savez)(fh, **arrays)


FORMATS.register("npz", [".npz"], reader=read_npz, writer=write_npz,
                 description="NumPy archive: points, faces, normals, colors, scalar_<name>, unit")
