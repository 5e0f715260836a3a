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


#: mesh families of the patch tests and the shell obstacle course
MESH_FAMILIES = ("uniform", "alternating", "delaunay", "graded")


def plate_mesh(family: str, nx: int, ny: int | None = None, *, Lx: float = 1.0, Ly: float | None = None,
               seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Planar triangulation of [0, Lx] × [0, Ly] with (nx+1)(ny+1) vertices.

    Parameters
    ----------
    family : {"uniform", "alternating", "delaunay", "graded"}
        ``uniform``: every cell split along the same diagonal; ``alternating``: the
        diagonals alternate in a checkerboard; ``delaunay``: the grid's interior vertices
        moved at random by up to 0.3 of a cell (seeded), then Delaunay-triangulated;
        ``graded``: alternating diagonals on a grid whose spacing grows geometrically
        (ratio 4 between the largest and the smallest cell) towards +x and +y.
    nx, ny : int
        Cells per side (ny defaults to nx).
    Lx, Ly : float
    seed : int
        Seed of the ``delaunay`` perturbation.

    Returns
    -------
    uv : (n, 2) float
        Vertex coordinates (boundary vertices exactly on the rectangle's sides).
    faces : (m, 3) int
        Counter-clockwise triangles.
    """
    ny = nx if ny is None else ny
    Ly = Lx if Ly is None else Ly
    if family not in MESH_FAMILIES:
        raise ValueError(f"family: unknown mesh family {family!r}; choose one of {', '.join(MESH_FAMILIES)}")
    s, t = np.linspace(0.0, 1.0, nx + 1), np.linspace(0.0, 1.0, ny + 1)
    if family == "graded":
        s, t = _graded(nx), _graded(ny)
    U, V = np.meshgrid(s * Lx, t * Ly, indexing="xy")
    uv = np.stack([U.ravel(), V.ravel()], 1)
    if family != "delaunay":
        return uv, grid_faces(nx, ny, "right" if family == "uniform" else "alternating")
    rng = np.random.default_rng(seed)
    inner = (uv[:, 0] > 0) & (uv[:, 0] < Lx) & (uv[:, 1] > 0) & (uv[:, 1] < Ly)
    step = np.array([Lx / nx, Ly / ny])
    uv[inner] += rng.uniform(-0.3, 0.3, (int(inner.sum()), 2)) * step
    return uv, ccw_delaunay(uv)


def ccw_delaunay(uv: np.ndarray) -> np.ndarray:
    """Delaunay triangles (m, 3) of planar points uv (n, 2), counter-clockwise."""
    from scipy.spatial import Delaunay

    faces = Delaunay(uv).simplices.astype(np.int64)
    d1, d2 = uv[faces[:, 1]] - uv[faces[:, 0]], uv[faces[:, 2]] - uv[faces[:, 0]]
    cw = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] < 0
    faces[cw] = faces[cw][:, [0, 2, 1]]
    return faces


def _graded(n: int, ratio: float = 4.0) -> np.ndarray:
    """n + 1 points on [0, 1], spacing growing geometrically by ``ratio`` overall."""
    if n == 1:
        return np.array([0.0, 1.0])
    q = ratio ** (1.0 / (n - 1))
    h = q ** np.arange(n)
    s = np.concatenate([[0.0], np.cumsum(h) / h.sum()])
    s[-1] = 1.0                                  # exactly on the far side (boundary predicates)
    return s
