"""The one scan data object returned by every reader."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..files import array_hash
from ..validation import as_faces, as_points


@dataclass(frozen=True, eq=False)
class Scan:
    """A scanned (or simulated) surface: a point cloud or a triangle mesh, in mm.

    Attributes
    ----------
    points : (n, 3) float
        Vertex / point coordinates in millimetres (converted from ``unit`` on read).
    faces : (m, 3) int or None
        Triangles; ``None`` for a point cloud.
    normals : (n, 3) float or None
    colors : (n, 3) float or None
        RGB in [0, 1].
    scalars : dict of str -> (n,) float
        Named per-vertex scalars.
    unit : str
        The unit the source data was in (``mm``, ``cm``, ``m``, ``in``).
    unit_guessed : bool
        True when ``unit`` was guessed from the bounding box (a warning was issued).
    source : Path or None
        File the scan was read from.
    content_hash : str
        SHA-256 of the source file's bytes, or of the arrays when there is no file.
    warnings : tuple of str
        Warnings raised while reading (also issued through :mod:`warnings`).
    """

    points: np.ndarray
    faces: np.ndarray | None = None
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    scalars: dict = field(default_factory=dict)
    unit: str = "mm"
    unit_guessed: bool = False
    source: Path | None = None
    content_hash: str = ""
    warnings: tuple = ()

    def __post_init__(self):
        pts = as_points(self.points, f"{self.source or 'scan'}: points")
        object.__setattr__(self, "points", pts)
        n = len(pts)
        if self.faces is not None:
            f = as_faces(self.faces, n, f"{self.source or 'scan'}: faces")
            object.__setattr__(self, "faces", f if len(f) else None)
        if self.normals is not None:
            object.__setattr__(self, "normals", as_points(self.normals, "normals").reshape(n, 3))
        if self.colors is not None:
            object.__setattr__(self, "colors", np.array(self.colors, dtype=np.float64).reshape(n, 3))
        sc = {str(k): np.array(v, dtype=np.float64).reshape(n) for k, v in dict(self.scalars).items()}
        object.__setattr__(self, "scalars", sc)
        if self.source is not None:
            object.__setattr__(self, "source", Path(self.source))
        if not self.content_hash:
            object.__setattr__(self, "content_hash", array_hash(self.points, self.faces))

    @property
    def is_mesh(self) -> bool:
        return self.faces is not None and len(self.faces) > 0

    @property
    def n_points(self) -> int:
        return len(self.points)

    @property
    def n_faces(self) -> int:
        return 0 if self.faces is None else len(self.faces)

    def bounds(self) -> np.ndarray:
        """(2, 3) array: min and max corner of the bounding box (mm)."""
        return np.stack([self.points.min(0), self.points.max(0)])

    def transformed(self, matrix) -> "Scan":
        """Return a copy with a 4x4 rigid (or similarity) transform applied."""
        T = np.asarray(matrix, dtype=np.float64).reshape(4, 4)
        pts = self.points @ T[:3, :3].T + T[:3, 3]
        nrm = None
        if self.normals is not None:
            nrm = self.normals @ T[:3, :3].T
            nrm /= np.linalg.norm(nrm, axis=1, keepdims=True).clip(1e-300)
        return replace(self, points=pts, normals=nrm, content_hash="")

    def with_scalars(self, **scalars) -> "Scan":
        """Return a copy with scalars added or replaced."""
        sc = dict(self.scalars)
        sc.update(scalars)
        return replace(self, scalars=sc)
