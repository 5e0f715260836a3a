"""Symmetric shapes: δ statistics do not depend on which symmetric pose registration picks."""

from __future__ import annotations

import numpy as np
import pytest

from wovenscan.deviation import compute_deviation
from wovenscan.scanner import ScannerConfig, simulate_scan

geometry = pytest.importorskip("wovenscan.geometry")


def rotation_z(theta):
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_bi3_corner_three_fold_poses_give_the_same_statistics():
    sheet = geometry.corner_mesh(3, h=6.0)
    V, F = sheet.vertices, sheet.faces
    apex = V[sheet.centre]
    R = rotation_z(2 * np.pi / 3)
    # the truth this test rests on: the rest shape is 3-fold symmetric about z (node to node)
    from scipy.spatial import cKDTree
    assert cKDTree(V).query((V - apex) @ R.T + apex)[0].max() < 1e-9
    sigma = 0.05
    sim = simulate_scan(V, F, ScannerConfig(n_points=15000, noise=sigma, n_views=4, seed=11))
    base = sim.truth.T_true_from_scan
    stats = []
    for k in range(3):
        S = np.eye(4)
        S[:3, :3] = np.linalg.matrix_power(R, k)
        S[:3, 3] = apex - S[:3, :3] @ apex
        res = compute_deviation(V, sim.scan.transformed(S @ base), lbar=sheet.lbar, reference_faces=F)
        stats.append([res.max, res.mean, res.rms, res.p95, res.coverage, res.hausdorff])
    stats = np.array(stats)
    np.testing.assert_allclose(stats[1:], np.broadcast_to(stats[0], (2, 6)), rtol=1e-9, atol=1e-12)
    # the reference is the scanned surface itself: δ is noise only
    assert stats[0, 1] < sigma / sheet.lbar
