"""Depth images (16-bit PNG / TIFF, read with OpenCV) plus an intrinsics file → point cloud.

The intrinsics file is JSON or TOML with keys ``fx``, ``fy``, ``cx``, ``cy`` (pixels) and
``depth_scale`` (length units per raw depth count), optional ``unit`` (the unit of
``depth * depth_scale``; default ``"mm"``), optional ``width`` / ``height`` (pixels,
checked against the image), optional ``dist`` (OpenCV distortion
coefficients k1 k2 p1 p2 [k3 ...]), optional ``min_depth`` / ``max_depth`` (raw counts
outside are dropped). It is found as the ``intrinsics=`` option, else ``<stem>.json``,
``<stem>.toml``, ``intrinsics.json`` or ``intrinsics.toml`` beside the image.

Back-projection (pinhole): pixel (u, v) with depth z maps to
``((u - cx) z / fx, (v - cy) z / fy, z)``; with ``dist`` the pixel is first undistorted
with ``cv2.undistortPoints``. Pixels with depth 0 are "no data" and are skipped.
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np

from ..errors import FormatError, ScanIOError, UnitError
from ..units import normalize_unit
from ..validation import did_you_mean
from .registry import FORMATS, RawScan

_KEYS = ("fx", "fy", "cx", "cy", "depth_scale", "unit", "dist", "min_depth", "max_depth", "width", "height")


def find_intrinsics(image: Path) -> Path | None:
    for cand in (image.with_suffix(".json"), image.with_suffix(".toml"),
                 image.parent / "intrinsics.json", image.parent / "intrinsics.toml"):
        if cand.is_file():
            return cand
    return None


def read_intrinsics(path) -> dict:
    """Read and check an intrinsics file (see module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise ScanIOError(f"{path}: intrinsics file not found")
    try:
        text = path.read_text(encoding="utf-8-sig")  # a BOM is not JSON/TOML
        d = tomllib.loads(text) if path.suffix.lower() == ".toml" else json.loads(text)
    except (UnicodeDecodeError, ValueError, tomllib.TOMLDecodeError) as exc:
        raise ScanIOError(f"{path}: cannot parse intrinsics ({exc})") from None
    if not isinstance(d, dict):
        raise ScanIOError(f"{path}: intrinsics must be a table/object with fx, fy, cx, cy, depth_scale")
    for k in d:
        if k not in _KEYS:
            raise ScanIOError(f"{path}: unknown intrinsics key {k!r}{did_you_mean(k, _KEYS)}")
    out = {}
    for k in ("fx", "fy", "cx", "cy", "depth_scale"):
        if k not in d:
            raise ScanIOError(f"{path}: intrinsics key {k!r} missing (need fx, fy, cx, cy, depth_scale)")
        v = d[k]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ScanIOError(f"{path}: intrinsics {k} must be a finite number, got {v!r}")
        if k in ("fx", "fy", "depth_scale") and v <= 0:
            raise ScanIOError(f"{path}: intrinsics {k} must be positive, got {v!r}")
        out[k] = float(v)
    try:
        out["unit"] = normalize_unit(d.get("unit", "mm"), "unit")
    except UnitError as exc:
        raise ScanIOError(f"{path}: intrinsics {exc}") from None
    for k in ("width", "height"):
        if k in d:
            if isinstance(d[k], bool) or not isinstance(d[k], int) or d[k] <= 0:
                raise ScanIOError(f"{path}: intrinsics {k} must be a positive integer, got {d[k]!r}")
            out[k] = int(d[k])
    dist = d.get("dist")
    if dist is not None:
        if not isinstance(dist, list) or len(dist) not in (4, 5, 8, 12, 14) or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in dist):
            raise ScanIOError(f"{path}: intrinsics dist must be a list of 4, 5, 8, 12 or 14 numbers")
        out["dist"] = [float(x) for x in dist]
    for k in ("min_depth", "max_depth"):
        if k in d:
            v = d[k]
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ScanIOError(f"{path}: intrinsics {k} must be a finite number (raw depth "
                                  f"counts), got {v!r}")
            out[k] = float(v)
    return out


def depth_to_points(depth: np.ndarray, K: dict) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a depth image.

    Parameters
    ----------
    depth : (h, w) array of raw depth counts
    K : dict
        Intrinsics as returned by :func:`read_intrinsics`.

    Returns
    -------
    points : (n, 3) float
        In ``K["unit"]``; only pixels with valid depth.
    pixels : (n, 2) int
        ``(row, col)`` of each point.
    """
    import cv2

    d = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(d) & (d > 0)  # 0 (integer images) or NaN (float images): no data
    if "min_depth" in K:
        valid &= d >= K["min_depth"]
    if "max_depth" in K:
        valid &= d <= K["max_depth"]
    rows, cols = np.nonzero(valid)
    z = d[rows, cols] * K["depth_scale"]
    if "dist" in K:
        cam = np.array([[K["fx"], 0, K["cx"]], [0, K["fy"], K["cy"]], [0, 0, 1.0]])
        pix = np.stack([cols, rows], 1).astype(np.float64).reshape(-1, 1, 2)
        norm = cv2.undistortPoints(pix, cam, np.array(K["dist"])).reshape(-1, 2)
        xn, yn = norm[:, 0], norm[:, 1]
    else:
        xn = (cols - K["cx"]) / K["fx"]
        yn = (rows - K["cy"]) / K["fy"]
    pts = np.stack([xn * z, yn * z, z], 1)
    return pts, np.stack([rows, cols], 1)


def read_depth(path, *, intrinsics=None, **_options) -> RawScan:
    import cv2

    path = Path(path)
    ipath = Path(intrinsics) if intrinsics is not None else find_intrinsics(path)
    if ipath is None:
        raise ScanIOError(f"{path}: depth image needs an intrinsics file (fx, fy, cx, cy, depth_scale): "
                          f"put {path.with_suffix('.json').name} or intrinsics.json beside it")
    K = read_intrinsics(ipath)
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ScanIOError(f"{path}: OpenCV cannot decode the image (corrupt or not an image)")
    if img.ndim == 3:
        if img.shape[2] != 1:
            raise FormatError(f"{path}: depth image must have one channel, it has {img.shape[2]}")
        img = img[:, :, 0]
    for k, got in (("width", img.shape[1]), ("height", img.shape[0])):
        if k in K and K[k] != got:
            raise ScanIOError(f"{path}: image {k} is {got} pixels but {ipath.name} says {K[k]}")
    warns = []
    if img.dtype == np.uint8:
        warns.append(f"{path}: 8-bit image read as depth (expected 16-bit); check it is a depth image")
    pts, pix = depth_to_points(img, K)
    scalars = {"pixel_row": pix[:, 0].astype(np.float64), "pixel_col": pix[:, 1].astype(np.float64)}
    return RawScan(points=pts, scalars=scalars, unit=K["unit"], warnings=warns)


FORMATS.register("depth", [".png", ".tif", ".tiff"], reader=read_depth,
                 description="16-bit depth image + intrinsics (fx, fy, cx, cy, depth_scale) -> points")
