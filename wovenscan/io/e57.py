"""ASTM E57 (``.e57``) point clouds, the exchange format of terrestrial and hand-held
laser scanners, read with ``pye57`` (libE57Format; optional: ``pip install
'wovenscan[e57]'``).

Every scan ("data3D") of the file is read in Cartesian coordinates, moved by its own
pose into the file's common frame and appended. E57 coordinates are metres by the
standard (ASTM E2807), so the unit is stated, never guessed. Colours (``colorRed`` ...)
become RGB in [0, 1]; ``intensity`` becomes a scalar. Read only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FormatError, ScanIOError
from .registry import FORMATS, RawScan


def _open(path: Path):
    try:
        import pye57
    except ImportError:
        raise FormatError(f"{path}: reading E57 needs the pye57 package "
                          f"(pip install 'wovenscan[e57]')") from None
    try:
        return pye57.E57(str(path), mode="r")
    except Exception as exc:  # noqa: BLE001 - libE57Format raises its own types
        raise ScanIOError(f"{path}: not a readable E57 file ({' '.join(str(exc).split())})") from None


def _one_scan(e, k: int, path: Path):
    header = e.get_header(k)
    fields = set(header.point_fields)
    if not {"cartesianX", "cartesianY", "cartesianZ"} <= fields:
        raise FormatError(f"{path}: E57 scan {k} has no Cartesian coordinates "
                          f"(fields: {', '.join(sorted(fields))})")
    raw = e.read_scan_raw(k)
    pts = np.column_stack([np.asarray(raw[c], dtype=np.float64)
                           for c in ("cartesianX", "cartesianY", "cartesianZ")])
    if "cartesianInvalidState" in raw:  # 0 = valid
        keep = np.asarray(raw["cartesianInvalidState"]) == 0
    else:
        keep = np.ones(len(pts), dtype=bool)
    R = np.asarray(header.rotation_matrix, dtype=np.float64)
    t = np.asarray(header.translation, dtype=np.float64).reshape(3)
    pts = pts @ R.T + t
    colors = None
    if {"colorRed", "colorGreen", "colorBlue"} <= fields:
        c = np.column_stack([np.asarray(raw[n], dtype=np.float64)
                             for n in ("colorRed", "colorGreen", "colorBlue")])
        top = float(np.nanmax(c)) if c.size else 0.0
        colors = c / (255.0 if top > 1.0 else 1.0)
    inten = np.asarray(raw["intensity"], dtype=np.float64) if "intensity" in fields else None
    return pts[keep], None if colors is None else colors[keep], None if inten is None else inten[keep]


def read_e57(path, **_options) -> RawScan:
    path = Path(path)
    e = _open(path)
    try:
        n = int(e.scan_count)
        if n == 0:
            raise ScanIOError(f"{path}: E57 file holds no scan")
        parts = [_one_scan(e, k, path) for k in range(n)]
    finally:
        e.close()
    pts = np.concatenate([p[0] for p in parts])
    colors = (np.concatenate([p[1] for p in parts]) if all(p[1] is not None for p in parts)
              else None)
    scalars = {}
    if all(p[2] is not None for p in parts):
        scalars["intensity"] = np.concatenate([p[2] for p in parts])
    warns = [f"{path}: {n} E57 scans merged into one cloud (each moved by its pose)"] if n > 1 else []
    return RawScan(points=pts, colors=colors, scalars=scalars, unit="m", warnings=warns)


FORMATS.register("e57", [".e57"], reader=read_e57,
                 description="ASTM E57 laser-scan point clouds via pye57 (all scans, posed; metres)")
