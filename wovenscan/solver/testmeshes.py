"""Small analytic meshes for tests and benchmarks: flat strips and plates.

These are built as :class:`~wovenscan.geometry.sheet.SheetMesh` objects (flat rest
metric = the planar coordinates) so they exercise the same path as the geometry
module's corner meshes.
"""

from __future__ import annotations

import numpy as np

from ..geometry.sheet import REGION_OVERLAP, SheetMesh


def grid_faces(nx: int, ny: int, pattern: str = "alternating") -> np.ndarray:
    """Triangles of an (nx × ny)-cell grid of (nx+1)(ny+1) vertices (index i + j(nx+1)).

    pattern : "right" (every cell split along the same diagonal) or "alternating"
    (diagonals alternate in a checkerboard, which keeps the mesh symmetric).
    Faces are counter-clockwise in (u, v).
    """
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    i, j = i.ravel(), j.ravel()
    v00 = i + j * (nx + 1)
    v10 = v00 + 1
    v01 = v00 + nx + 1
    v11 = v01 + 1
    flip = ((i + j) % 2 == 1) if pattern == "alternating" else np.zeros_like(i, bool)
    if pattern not in ("alternating", "right"):
        raise ValueError(f"pattern: unknown {pattern!r}")
    a = np.where(flip[:, None], np.stack([v00, v10, v01], 1), np.stack([v00, v10, v11], 1))
    b = np.where(flip[:, None], np.stack([v10, v11, v01], 1), np.stack([v00, v11, v01], 1))
    return np.concatenate([a, b]).astype(np.int64)


def rect_sheet(Lx: float, Ly: float, nx: int, ny: int, *, thickness: float = 0.1905,
               woven: bool = False, pattern: str = "alternating", z=None) -> SheetMesh:
    """Flat rectangular sheet [0, Lx] × [0, Ly] in the xy plane (optionally lifted by ``z(x, y)``).

    The rest metric is always the flat (x, y) coordinates.
    """
    u = np.linspace(0.0, Lx, nx + 1)
    v = np.linspace(0.0, Ly, ny + 1)
    U, V = np.meshgrid(u, v, indexing="xy")
    uv = np.stack([U.ravel(), V.ravel()], 1)
    faces = grid_faces(nx, ny, pattern)
    zz = np.zeros(len(uv)) if z is None else np.asarray(z(uv[:, 0], uv[:, 1]), float)
    verts = np.column_stack([uv, zz])
    m = len(faces)
    return SheetMesh(vertices=verts, faces=faces, face_uv=uv[faces], face_patch=np.zeros(m, np.int64),
                     face_region=np.full(m, REGION_OVERLAP), ribbon_line_edges=np.zeros((0, 2), np.int64),
                     thickness=thickness, woven=woven, lbar=float((Lx + Ly) / 2),
                     meta={"kind": "rect_sheet", "Lx": Lx, "Ly": Ly, "nx": nx, "ny": ny})
