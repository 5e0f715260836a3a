"""Mesh primitives: face and vertex normals, areas, boundary edges, rotations and tangent frames.

The one home of the small geometric helpers every layer needs (io writes STL normals,
the scanner orients its triangles, registration rotates clouds, the solver places its
supports, the pipeline aligns solved shapes). The module sits at the bottom of the
package, beside :mod:`wovenscan.units` and :mod:`wovenscan.tolerances`, and imports
nothing from it, so that every layer may use it.

Conventions (``CONVENTIONS.md``): points ``(n, 3)`` float64, faces ``(m, 3)`` int64,
counter-clockwise winding gives the normal by the right-hand rule, angles in radians,
rotation matrices act on column vectors.

The area-weighted vertex normals are trimesh's sparse incidence product
(``trimesh.geometry.mean_vertex_normals`` [3]_ fed the un-normalised face normals, so
each face counts with its area): it gives the same normals as a weighted
``numpy.bincount`` over the face corners to the last bit or two, in the same time, and
is imported only when first called (importing trimesh costs ~0.3 s of CPU, which
commands that need no vertex normals do not pay). The curvature estimators keep their
own compiled kernel for the same sum (:func:`wovenscan.curvature._geom.mesh_vertex_normals`),
since they run it on the largest meshes inside a compiled pipeline. Rotations are
closed forms in numpy: a few 3x3 products, cheaper than a library call.

References
----------
.. [1] O. Rodrigues, "Des lois géométriques qui régissent les déplacements d'un système
   solide dans l'espace", J. Math. Pures Appl. 5 (1840) 380-440 (the rotation formula).
.. [2] K. Shoemake, "Uniform random rotations", Graphics Gems III (1992) 124-132.
.. [3] M. Dawson-Haggerty et al., trimesh, https://trimesh.org (``trimesh.geometry``).
.. [4] G. Thürmer and C. A. Wüthrich, "Computing vertex normals from polygonal facets",
   J. Graphics Tools 3 (1998) 43-46 (weightings of face normals; area weights here).
"""

from __future__ import annotations

import numpy as np

#: rotation vectors shorter than this (rad) use the second-order series of Rodrigues'
#: formula (sin(t)/t and (1 - cos t)/t^2 lose all digits in float64 below ~1e-8)
_SMALL_ANGLE = 1e-12
#: |sin| of the angle between a direction and +z below which it counts as parallel
_PARALLEL = 1e-14


def face_cross(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Un-normalised face normals ``(m, 3)``: ``(b - a) x (c - a)``, length twice the area."""
    p = np.asarray(points, dtype=np.float64)
    f = np.asarray(faces)
    a = p[f[:, 0]]
    return np.cross(p[f[:, 1]] - a, p[f[:, 2]] - a)


def face_normals_areas(points: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals ``(m, 3)`` and face areas ``(m,)``.

    A degenerate (zero-area) face gets the zero vector as its normal.
    """
    cr = face_cross(points, faces)
    area2 = np.linalg.norm(cr, axis=1)
    nrm = cr / np.where(area2 > 0, area2, 1.0)[:, None]
    return nrm, 0.5 * area2


def face_areas(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangle areas ``(m,)``."""
    return 0.5 * np.linalg.norm(face_cross(points, faces), axis=1)


def vertex_areas(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Lumped (barycentric) vertex areas ``(n,)``: one third of each adjacent face's area."""
    area = face_areas(points, faces)
    return np.bincount(np.asarray(faces).reshape(-1), weights=np.repeat(area / 3.0, 3),
                       minlength=len(points))


def vertex_normals(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals ``(n, 3)`` following the face winding.

    The normal of vertex ``i`` is the normalised sum of ``(b - a) x (c - a)`` over the
    faces around it (each face weighted by its area, [4]_), summed by trimesh [3]_.
    Vertices used by no face, or whose faces cancel, get the zero vector (a sum shorter
    than trimesh's zero tolerance, ~1e-13 mm², is left unnormalised, so it stays below
    that length).
    """
    from trimesh.geometry import mean_vertex_normals

    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return np.zeros((len(points), 3))
    return np.asarray(mean_vertex_normals(len(points), f, face_cross(points, f)), dtype=np.float64)


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """Edges ``(b, 2)`` used by exactly one triangle: sorted vertex pairs, in
    lexicographic order (the open boundary of an edge-manifold mesh)."""
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    nv = int(e.max()) + 1
    key = e[:, 0] * nv + e[:, 1]
    uniq, counts = np.unique(key, return_counts=True)
    once = uniq[counts == 1]
    return np.stack([once // nv, once % nv], 1)


def skew(v) -> np.ndarray:
    """The ``(3, 3)`` cross-product matrix ``[v]_x`` with ``[v]_x u = v x u``."""
    v = np.asarray(v, dtype=np.float64)
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def rotvec_to_matrix(w) -> np.ndarray:
    """Rodrigues [1]_: ``(3,)`` rotation vector (axis x angle, rad) -> ``(3, 3)`` rotation."""
    w = np.asarray(w, dtype=np.float64)
    th = float(np.linalg.norm(w))
    K = skew(w)
    if th < _SMALL_ANGLE:
        return np.eye(3) + K + 0.5 * K @ K
    return np.eye(3) + np.sin(th) / th * K + (1.0 - np.cos(th)) / th**2 * K @ K


def axis_angle_matrix(axis, angle: float) -> np.ndarray:
    """Rotation by ``angle`` (rad) about ``axis`` (any length but zero)."""
    a = np.asarray(axis, dtype=np.float64)
    return rotvec_to_matrix(a / np.linalg.norm(a) * angle)


def rotation_angle(R: np.ndarray) -> float:
    """Angle (rad, in [0, pi]) of a rotation matrix (the upper-left 3x3 block is read)."""
    c = (np.trace(np.asarray(R)[:3, :3]) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def rotation_to_z(d) -> np.ndarray:
    """The smallest rotation ``R`` with ``R d = e_z`` for a unit vector ``d``.

    Rodrigues' formula about ``d x e_z``; ``d = -e_z`` (no unique smallest rotation)
    gives the half turn about ``e_x``.
    """
    d = np.asarray(d, dtype=np.float64)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(d, z)
    c = float(d @ z)
    s = float(np.linalg.norm(v))
    if s < _PARALLEL:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    K = skew(v / s)
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A rotation matrix uniformly distributed on SO(3): a normalised Gaussian quaternion [2]_."""
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def homogeneous(R: np.ndarray, t) -> np.ndarray:
    """The 4x4 rigid transform ``[R t; 0 1]``."""
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(t, dtype=np.float64)
    return T


def apply_transform(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply a 4x4 transform to ``(n, 3)`` points: ``pts @ R.T + t``."""
    return pts @ T[:3, :3].T + T[:3, 3]


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal tangent vectors ``e1, e2`` (each ``(n, 3)``) with ``e1 x e2 = normal``.

    ``e1`` is ``a x normal`` for the coordinate axis ``a`` least aligned with the normal
    (so the cross product is never short), ``e2 = normal x e1``.
    """
    nrm = np.asarray(normals, dtype=np.float64)
    ax = np.argmin(np.abs(nrm), axis=1)
    a = np.zeros_like(nrm)
    a[np.arange(len(nrm)), ax] = 1.0
    e1 = np.cross(a, nrm)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(nrm, e1)
    return e1, e2
