"""Distance between two solved shapes of one prototype, up to a rigid motion.

The adaptive rest-shape stage compares the shape solved at mesh size ``h`` with the one
at ``h/2`` (:func:`wovenscan.geometry.adaptive.choose_mesh_size`); the distance is the
deviation of DESIGN.md (node-to-surface, /L̄) taken after a rigid alignment, because two
solves under the same minimal supports may differ by a small rigid motion.
"""

from __future__ import annotations

import numpy as np


def shape_distance(coarse, fine, *, iterations: int = 50) -> float:
    """Largest distance (/L̄) from the coarse sheet's nodes to the fine sheet's surface.

    The two solved shapes are aligned rigidly by point-to-plane Gauss–Newton ICP
    (:func:`wovenscan.registration.icp.point_to_surface_icp`) from the identity (both solves use the same supports, so they start close; a small
    point-to-point term fixes the directions a symmetric surface leaves free), with the
    exact closest points of :func:`wovenscan.deviation.point_to_mesh_distance`. The
    smaller of the aligned and unaligned maxima is returned (both bound the shape
    difference up to a rigid motion).
    """
    from .distance import point_to_mesh_distance
    from ..primitives import face_normals_areas
    from ..registration.icp import point_to_surface_icp

    P = np.asarray(coarse.vertices, dtype=np.float64)
    V, F = np.asarray(fine.vertices, dtype=np.float64), np.asarray(fine.faces)
    fn, _ = face_normals_areas(V, F)
    c = P.mean(0)
    P = P - c  # rotate about the centroid (conditioning)
    V = V - c
    scale = float(fine.lbar)

    def closest(X):
        res = point_to_mesh_distance(X, V, F)
        return res.closest, fn[res.face]

    # point-to-point weight 1e-2 (rows squared: 1e-4): keeps tangential sliding in check
    icp = point_to_surface_icp(P, closest, length=scale, iterations=iterations, point_weight=0.01)
    R, t = icp.rotation, icp.translation
    d_aligned = point_to_mesh_distance(P @ R.T + t, V, F).distance.max()
    # least squares can trade a larger maximum for a smaller sum: both poses give an
    # upper bound of the shape difference up to a rigid motion, keep the smaller
    d_identity = point_to_mesh_distance(P, V, F).distance.max()
    return float(min(d_aligned, d_identity) / scale)
