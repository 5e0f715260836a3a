"""Small shared helpers of the registration package (rotations, PCA, open3d glue)."""

from __future__ import annotations

import functools
import threading

import numpy as np

from ..primitives import apply_transform as apply  # noqa: F401 - the registration's names
from ..primitives import axis_angle_matrix, homogeneous, rotation_angle, rotvec_to_matrix  # noqa: F401

_O3D_LOCK = threading.RLock()


def open3d_single_threaded(fn):
    """Run ``fn`` with Open3D limited to one thread (then restore its limit).

    Open3D's RANSAC (``registration_ransac_based_on_feature_matching``, ``segment_plane``)
    hands its seeded draws to OpenMP threads and its ICP sums its normal equations in
    per-thread parts, so with several threads the same seed gives a different hypothesis
    order and different last bits from run to run and with the thread count, and a
    different hypothesis can win the registration. One thread makes every Open3D call a
    fixed sequence: the same input and seed give the same transform bit for bit. The
    limit is process-wide, so calls are serialised by a lock.
    """
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        import open3d as o3d

        with _O3D_LOCK:
            before = o3d.utility.get_max_threads()
            o3d.utility.set_max_threads(1)
            try:
                return fn(*args, **kwargs)
            finally:
                o3d.utility.set_max_threads(before)
    return wrapper


def pca_frame(pts: np.ndarray):
    """Principal axes of a cloud.

    Returns
    -------
    centre : (3,) float
    axes : (3, 3) float
        Columns are the principal directions, largest variance first, ``det = +1``.
    variances : (3,) float
        Descending.
    """
    c = pts.mean(0)
    cov = np.cov((pts - c).T) if len(pts) > 3 else np.eye(3)
    val, vec = np.linalg.eigh(cov)
    order = np.argsort(val)[::-1]
    val, vec = val[order], vec[:, order]
    if np.linalg.det(vec) < 0:
        vec[:, 2] *= -1.0
    return c, vec, np.clip(val, 0.0, None)


def rms_radius(pts: np.ndarray) -> float:
    """Root-mean-square distance to the centroid (a robust size for unit checks)."""
    return float(np.sqrt(np.mean(np.sum((pts - pts.mean(0)) ** 2, axis=1))))


def diagonal(pts: np.ndarray) -> float:
    return float(np.linalg.norm(pts.max(0) - pts.min(0)))


def o3d_cloud(pts: np.ndarray, normals: np.ndarray | None = None):
    import open3d as o3d

    pc = o3d.geometry.PointCloud()
    pc.points = o3d.utility.Vector3dVector(np.ascontiguousarray(pts, dtype=np.float64))
    if normals is not None:
        pc.normals = o3d.utility.Vector3dVector(np.ascontiguousarray(normals, dtype=np.float64))
    return pc


def voxel_down(pts: np.ndarray, normals: np.ndarray | None, voxel: float):
    """Voxel-grid downsampling (voxel centroids; normals averaged and renormalised)."""
    pc = o3d_cloud(pts, normals).voxel_down_sample(float(voxel))
    p = np.asarray(pc.points).copy()
    n = None
    if normals is not None:
        n = np.asarray(pc.normals).copy()
        n /= np.linalg.norm(n, axis=1, keepdims=True).clip(1e-300)
    return p, n


def estimate_normals(pts: np.ndarray, radius: float, max_nn: int = 30,
                     orient: str = "centroid", camera=None, k_tangent: int = 15) -> np.ndarray:
    """PCA normals in a ball of ``radius`` (mm), oriented consistently.

    ``orient``: ``"centroid"`` (pointing away from the cloud centroid), ``"camera"``
    (towards the point ``camera``), ``"tangent"`` (open3d's minimum-spanning-tree
    propagation, ``orient_normals_consistent_tangent_plane(k_tangent)``) or ``"none"``.
    """
    import open3d as o3d

    pc = o3d_cloud(pts)
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=float(radius), max_nn=int(max_nn)))
    n = np.asarray(pc.normals).copy()
    if orient == "tangent" and len(pts) > k_tangent + 1:
        pc.orient_normals_consistent_tangent_plane(int(k_tangent))
        n = np.asarray(pc.normals).copy()
    elif orient == "camera":
        cam = np.asarray(camera, dtype=np.float64).reshape(3)
        s = np.sign(np.sum((cam - pts) * n, axis=1))
        n *= np.where(s == 0, 1.0, s)[:, None]
    elif orient == "centroid":
        s = np.sign(np.sum((pts - pts.mean(0)) * n, axis=1))
        n *= np.where(s == 0, 1.0, s)[:, None]
    n /= np.linalg.norm(n, axis=1, keepdims=True).clip(1e-300)
    return n


def sample_mesh(vertices: np.ndarray, faces: np.ndarray, spacing: float, rng,
                max_points: int = 400_000):
    """Points on a triangle mesh: its vertices plus area-weighted samples.

    Returns points ``(k, 3)`` and unit face normals at them ``(k, 3)`` (vertices get
    area-weighted vertex normals). Samples number about ``area / spacing**2``.
    """
    v0, v1, v2 = (vertices[faces[:, i]] for i in range(3))
    cr = np.cross(v1 - v0, v2 - v0)
    area2 = np.linalg.norm(cr, axis=1)
    fn = cr / area2.clip(1e-300)[:, None]
    vn = np.zeros_like(vertices)
    for i in range(3):
        np.add.at(vn, faces[:, i], cr)
    vn /= np.linalg.norm(vn, axis=1, keepdims=True).clip(1e-300)
    total = 0.5 * area2.sum()
    k = int(np.clip(total / spacing**2, 0, max_points))
    if k == 0 or total <= 0:
        return vertices.copy(), vn
    fid = rng.choice(len(faces), size=k, p=area2 / area2.sum())
    r1, r2 = rng.random(k), rng.random(k)
    s = np.sqrt(r1)
    a, b, c = 1 - s, s * (1 - r2), s * r2
    pts = a[:, None] * v0[fid] + b[:, None] * v1[fid] + c[:, None] * v2[fid]
    return np.vstack([vertices, pts]), np.vstack([vn, fn[fid]])
