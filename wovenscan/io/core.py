"""``read_scan`` / ``write_scan``: the one entry point to every registered format."""

from __future__ import annotations

import os
import struct
import warnings
import zipfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import FormatError, ScanIOError, UnitError, WovenscanError
from ..files import atomic_path, file_hash
from ..units import guess_unit, normalize_unit, scale_to_mm
from .registry import FORMATS, RawScan
from .scan import Scan


class ScanWarning(UserWarning):
    """A scan was read, but something about it deserves attention (unit guessed, texture
    missing, normals dropped...). The same text is kept in :attr:`Scan.warnings`."""


_READ_ERRORS = (ValueError, IndexError, KeyError, TypeError, struct.error, UnicodeDecodeError,
                OverflowError, zipfile.BadZipFile, EOFError, MemoryError)


def read_scan(path, *, unit: str | None = None, fmt: str | None = None, **options) -> Scan:
    """Read a scan file of any registered format into a :class:`Scan` in millimetres.

    Parameters
    ----------
    path : path-like
    unit : str, optional
        The file's length unit (``mm``, ``cm``, ``m``, ``in``), usually from the scene
        manifest or the command line. Without it, a unit the file states itself (e.g.
        ``comment unit mm`` in PLY files written by wovenscan) is used; otherwise the unit
        is guessed from the bounding box with :func:`wovenscan.units.guess_unit`, a
        :class:`ScanWarning` is issued and ``Scan.unit_guessed`` is True.
    fmt : str, optional
        Format name from :data:`FORMATS` (default: from the extension).
    **options
        Passed to the format's reader (e.g. ``intrinsics=`` for depth images).

    Returns
    -------
    Scan
        ``points`` (n, 3) float64 in mm, optional faces (m, 3), normals, colours,
        scalars; ``content_hash`` is the SHA-256 of the file.

    Raises
    ------
    ScanIOError
        Missing, empty, truncated or malformed file, zero points, NaN/inf coordinates,
        face indices out of range (:class:`FormatError` for an unknown extension/format).
    UnitError
        Unknown unit.
    """
    path = Path(path)
    if unit is not None:
        unit = normalize_unit(unit, f"{path}: unit")
    if not path.exists():
        raise ScanIOError(f"{path}: file not found")
    if path.is_dir():
        raise ScanIOError(f"{path}: is a folder, not a scan file")
    spec = FORMATS.for_path(path, fmt, mode="read")
    if path.stat().st_size == 0:
        raise ScanIOError(f"{path}: empty file (0 bytes)")
    try:
        raw = spec.reader(path, **options)
    except WovenscanError:
        raise
    except OSError as exc:
        raise ScanIOError(f"{path}: cannot read file ({exc.strerror or exc})") from exc
    except _READ_ERRORS as exc:
        raise ScanIOError(f"{path}: malformed {spec.name} file ({type(exc).__name__}: {exc})") from exc
    return _finish(raw, path, unit, file_hash(path))


def _finite_rows(a, n: int, path: Path, what: str, warns: list):
    """Optional per-point ``(n, 3)`` rows as float64, or None (with a warning) when any is
    not finite."""
    if a is None:
        return None
    a = np.asarray(a, dtype=np.float64).reshape(n, 3)
    if not np.isfinite(a).all():
        warns.append(f"{path}: {what} contain NaN/inf; {what} dropped")
        return None
    return a


def _finish(raw: RawScan, path: Path, unit: str | None, content_hash: str) -> Scan:
    """Validate a reader's output, convert to mm and build the :class:`Scan`."""
    warns = list(raw.warnings)
    pts = np.asarray(raw.points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise FormatError(f"{path}: points must have shape (n, 3), got {pts.shape}")
    n = len(pts)
    if n == 0:
        raise ScanIOError(f"{path}: zero points")
    finite = np.isfinite(pts)
    if not finite.all():
        bad_rows = ~finite.all(axis=1)
        row = int(np.flatnonzero(bad_rows)[0])
        kind = "NaN" if np.isnan(pts[row]).any() else "inf"
        raise ScanIOError(f"{path}: {int(bad_rows.sum())} of {n} points have NaN/inf coordinates "
                          f"({kind} first at point {row})")
    faces = raw.faces
    if faces is not None:
        faces = np.asarray(faces)
        if faces.size == 0:
            faces = None
        else:
            if faces.ndim != 2 or faces.shape[1] != 3:
                raise FormatError(f"{path}: faces must have shape (m, 3), got {faces.shape}")
            faces = faces.astype(np.int64)
            lo, hi = int(faces.min()), int(faces.max())
            if lo < 0 or hi >= n:
                bad = int(np.flatnonzero((faces < 0).any(1) | (faces >= n).any(1))[0])
                raise ScanIOError(f"{path}: face {bad} has a vertex index out of range "
                                  f"(indices {lo}..{hi}, {n} vertices)")
    normals = _finite_rows(raw.normals, n, path, "normals", warns)
    colors = _finite_rows(raw.colors, n, path, "colours", warns)
    if colors is not None:
        colors = np.clip(colors, 0.0, 1.0)
    scalars = {}
    for k, v in raw.scalars.items():
        v = np.asarray(v, dtype=np.float64).reshape(-1)
        if v.shape[0] != n:
            raise FormatError(f"{path}: scalar {k!r} has {v.shape[0]} values for {n} points")
        scalars[k] = v
    if n > 1 and not np.any(pts != pts[0]):
        raise ScanIOError(f"{path}: all {n} points coincide (the file holds no geometry)")
    guessed = False
    if unit is None and raw.unit is not None:
        try:
            unit = normalize_unit(raw.unit, f"{path}: unit stated in the file")
        except UnitError as exc:
            warns.append(f"{exc}; ignored")
    if unit is None:
        unit = guess_unit(pts)
        guessed = True
        diag = float(np.linalg.norm(pts.max(0) - pts.min(0)))
        warns.append(f"{path}: no unit given; guessed {unit!r} from the bounding-box diagonal "
                     f"({diag:.4g}); give the unit (scene.toml 'unit' or --unit) to be sure")
    s = scale_to_mm(unit)
    if s != 1.0:
        pts = pts * s
    for w in warns:
        warnings.warn(w, ScanWarning, stacklevel=3)
    return Scan(points=pts, faces=faces, normals=normals, colors=colors, scalars=scalars, unit=unit,
                unit_guessed=guessed, source=path, content_hash=content_hash, warnings=tuple(warns))


def write_scan(scan: Scan, path, *, fmt: str | None = None, unit: str | None = None, **options) -> Path:
    """Write ``scan`` (mm) to ``path`` atomically in a registered format.

    Parameters
    ----------
    scan : Scan
    path : path-like
    fmt : str, optional
        Format name (default: from the extension).
    unit : str, optional
        Write coordinates in this unit (converted from mm) and state it in the file
        (default mm). Normals, colours and scalars are written as they are.
    **options
        Passed to the writer (e.g. ``binary=False`` for ascii PLY, ``precision="float"``).

    Returns
    -------
    Path
    """
    if not isinstance(scan, Scan):
        raise ScanIOError(f"{path}: write_scan needs a Scan, got {type(scan).__name__}")
    path = Path(path)
    spec = FORMATS.for_path(path, fmt, mode="write")
    if unit is not None:
        unit = normalize_unit(unit, f"{path}: unit")
        s = scale_to_mm(unit)
        if s != 1.0:
            scan = replace(scan, points=scan.points / s, content_hash="")
        options["file_unit"] = unit
    try:
        with atomic_path(path) as tmp:
            spec.writer(scan, tmp, **options)
    except WovenscanError:
        raise
    except OSError as exc:
        raise ScanIOError(f"{path}: cannot write file ({exc.strerror or exc})") from exc
    return path


def probe_scan(path, *, fmt: str | None = None) -> dict:
    """Cheap look at a scan file: ``{"format", "bytes", "n_points", "n_faces"}``.

    Uses the format's header reader where it has one (PLY, PCD, OFF, STL); otherwise
    reads the file fully. Raises the same errors as :func:`read_scan`.
    """
    path = Path(path)
    if not path.exists():
        raise ScanIOError(f"{path}: file not found")
    spec = FORMATS.for_path(path, fmt, mode="read")
    size = os.path.getsize(path)
    if size == 0:
        raise ScanIOError(f"{path}: empty file (0 bytes)")
    out = {"format": spec.name, "bytes": size}
    if spec.probe is not None:
        try:
            out.update(spec.probe(path))
        except WovenscanError:
            raise
        except _READ_ERRORS as exc:
            raise ScanIOError(f"{path}: malformed {spec.name} file ({type(exc).__name__}: {exc})") from exc
        return out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = read_scan(path, fmt=fmt, unit="mm")
    out.update(n_points=s.n_points, n_faces=s.n_faces if s.is_mesh else None)
    return out
