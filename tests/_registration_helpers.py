"""Shared helpers of the registration tests (synthetic surfaces, poses, bunny ground truth)."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from wovenscan.registration._common import apply, rotation_angle, sample_mesh


def surface_points(vertices, faces, spacing, sigma, rng):
    """Area-uniform samples on a mesh (no vertices) plus Gaussian noise ``sigma`` (mm)."""
    p, _ = sample_mesh(np.asarray(vertices, float), np.asarray(faces), spacing, rng)
    p = p[len(vertices):]
    return p + rng.normal(0.0, sigma, p.shape)


def random_pose(rng, max_angle_deg=180.0, max_shift=100.0):
    """A 4x4 rigid transform: random axis, angle uniform in [0, max_angle], random shift."""
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    ang = np.radians(rng.uniform(0.0, max_angle_deg))
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(axis * ang).as_matrix()
    T[:3, 3] = rng.uniform(-max_shift, max_shift, 3)
    return T


def pose_errors(M, T_true, pts):
    """(rotation error in degrees, max displacement error over ``pts`` in mm)."""
    ang = np.degrees(rotation_angle(M[:3, :3] @ T_true[:3, :3].T))
    disp = float(np.max(np.linalg.norm(apply(M, pts) - apply(T_true, pts), axis=1)))
    return float(ang), disp


def best_equivalent(result, T_true, pts):
    """Smallest errors over the result's matrix and its symmetric equivalents."""
    errs = [pose_errors(M, T_true, pts) for M in [result.matrix, *result.equivalent_matrices]]
    return min(errs, key=lambda e: e[1])


def bunny_truth(bunny_dir, name):
    """T_world_from_scan (mm) for a Stanford scan from bun.conf (world = R^T p + t)."""
    for line in (bunny_dir / "scans" / "bun.conf").read_text().splitlines():
        f = line.split()
        if f and f[0] == "bmesh" and f[1] == name:
            tx, ty, tz, qx, qy, qz, qw = map(float, f[2:9])
            T = np.eye(4)
            T[:3, :3] = Rotation.from_quat([qx, qy, qz, qw]).as_matrix().T
            T[:3, 3] = np.array([tx, ty, tz]) * 1000.0
            return T
    raise KeyError(name)
