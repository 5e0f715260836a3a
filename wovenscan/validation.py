"""Validation helpers shared by every module.

Public functions coerce their inputs here, so that error text is the same everywhere
(and tested once). Each helper takes a ``name`` used in the message.
"""

from __future__ import annotations

import difflib
from typing import Iterable

import numpy as np

from .errors import InputError


def as_points(points, name: str = "points", *, dim: int = 3, allow_empty: bool = False) -> np.ndarray:
    """Coerce to a C-contiguous ``(n, dim)`` float64 array of finite values.

    Parameters
    ----------
    points : (n, dim) array_like
    name : str
        Name used in error messages.
    dim : int
        Required number of columns.
    allow_empty : bool
        Whether ``n == 0`` is acceptable.

    Returns
    -------
    points : (n, dim) float64
        A new array (never a view of the input).
    """
    try:
        arr = np.array(points, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: cannot be read as a float array ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != dim:
        raise InputError(f"{name}: expected shape (n, {dim}), got {arr.shape}")
    if arr.shape[0] == 0 and not allow_empty:
        raise InputError(f"{name}: zero points")
    check_finite(arr, name)
    return np.ascontiguousarray(arr)


def as_faces(faces, n_vertices: int, name: str = "faces", *, width: int = 3) -> np.ndarray:
    """Coerce to an ``(m, width)`` int64 array of vertex indices in ``[0, n_vertices)``."""
    try:
        arr = np.array(faces, copy=True)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: cannot be read as an index array ({exc})") from None
    if arr.size == 0:
        return np.zeros((0, width), dtype=np.int64)
    if arr.ndim != 2 or arr.shape[1] != width:
        raise InputError(f"{name}: expected shape (m, {width}), got {arr.shape}")
    if not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.isfinite(arr)) or not np.all(np.equal(np.mod(arr, 1), 0)):
            raise InputError(f"{name}: indices must be integers")
    arr = arr.astype(np.int64)
    lo, hi = int(arr.min()), int(arr.max())
    if lo < 0 or hi >= n_vertices:
        bad = int(np.flatnonzero((arr < 0).any(1) | (arr >= n_vertices).any(1))[0])
        raise InputError(
            f"{name}: face {bad} has a vertex index out of range "
            f"(indices {lo}..{hi}, {n_vertices} vertices)"
        )
    return np.ascontiguousarray(arr)


def as_scalar_field(values, n: int, name: str = "values") -> np.ndarray:
    """Coerce a per-node scalar field to ``(n,)`` float64."""
    arr = np.array(values, dtype=np.float64, copy=True).reshape(-1)
    if arr.shape[0] != n:
        raise InputError(f"{name}: expected {n} values, got {arr.shape[0]}")
    return arr


def check_surface_points(points, name: str = "points", *, faces=None, tol=None,
                         error=None) -> np.ndarray:
    """Refuse points that cannot describe a surface; return them as ``(n, 3)`` float64.

    Curvature, registration and deviation need a surface: at least
    ``tol.min_surface_points`` distinct points (duplicates-only scans have one; a mesh,
    ``faces`` given, needs 3: one triangle is a surface) that do not all lie on a line
    (their second principal spread at most ``tol.collinear_rel`` of the first). Without this check such input gives meaningless numbers (|H| ~ 1e-15,
    NaN) or a division by zero deep inside.

    Raises
    ------
    GeometryError (or ``error``, a WovenscanError subclass the caller documents)
        Naming ``name`` and what is wrong.
    """
    from .errors import GeometryError
    from .tolerances import TOL

    tol = TOL if tol is None else tol
    GeometryError = error or GeometryError  # noqa: N806 - the class raised
    pts = as_points(points, name)
    distinct = np.unique(pts, axis=0)
    need = 3 if faces is not None and len(faces) else tol.min_surface_points
    if len(distinct) < need:
        raise GeometryError(f"{name}: {len(distinct)} distinct point(s) of {len(pts)}; a surface "
                            f"needs at least {need}")
    c = distinct - distinct.mean(0)
    spread = np.sqrt(np.clip(np.linalg.eigvalsh(c.T @ c), 0.0, None))[::-1]
    if spread[1] <= tol.collinear_rel * spread[0]:
        raise GeometryError(f"{name}: the {len(distinct)} points lie on a line (they span no "
                            f"surface)")
    return pts


def check_finite(arr: np.ndarray, name: str) -> None:
    """Raise :class:`InputError` naming the first non-finite entry of ``arr``."""
    finite = np.isfinite(arr)
    if not finite.all():
        idx = np.argwhere(~finite)[0]
        row = int(idx[0])
        kind = "NaN" if np.isnan(arr[tuple(idx)]) else "inf"
        n_bad = int((~finite).any(axis=-1).sum()) if arr.ndim > 1 else int((~finite).sum())
        raise InputError(f"{name}: {n_bad} non-finite row(s) ({kind} first at row {row})")


def check_positive(value, name: str, *, allow_zero: bool = False) -> float:
    """Return ``float(value)`` or raise if it is not a finite positive number."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected a number, got {value!r}") from None
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        need = "non-negative" if allow_zero else "positive"
        raise InputError(f"{name}: must be a finite {need} number, got {value!r}")
    return v


def check_choice(value: str, choices: Iterable[str], name: str) -> str:
    """Return ``value`` if it is one of ``choices``; otherwise raise with a suggestion."""
    choices = list(choices)
    if value in choices:
        return value
    raise InputError(f"{name}: unknown value {value!r}{did_you_mean(value, choices)}; "
                     f"choose from {', '.join(map(str, choices))}")


def did_you_mean(word: str, candidates: Iterable[str]) -> str:
    """Return ``" (did you mean 'x'?)"`` for the closest candidate, or ``""``."""
    match = difflib.get_close_matches(str(word), [str(c) for c in candidates], n=1, cutoff=0.6)
    return f" (did you mean {match[0]!r}?)" if match else ""
