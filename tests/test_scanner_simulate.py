"""Scanner simulator: geometry of the hits, noise model, dropouts, fixtures, pose, files."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from wovenscan.deviation import closest_point_on_triangles, point_to_mesh_distance
from wovenscan.errors import InputError
from wovenscan.io import read_scan
from wovenscan.scanner import (LABEL_OBJECT, LABEL_OUTLIER, LABEL_PLATE, LABEL_TABLE, ScannerConfig,
                               simulate_scan, write_simulated_scan)

SPHERE = trimesh.creation.icosphere(3)
V, F = SPHERE.vertices * 30.0, SPHERE.faces


def to_true(sim):
    T = sim.truth.T_true_from_scan
    return sim.scan.points @ T[:3, :3].T + T[:3, 3]


def test_noise_free_hits_lie_on_the_surface_and_pose_is_rigid():
    sim = simulate_scan(V, F, ScannerConfig(n_points=5000, noise=0.0, seed=1))
    T = sim.truth.matrix
    R = T[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    P = to_true(sim)
    np.testing.assert_allclose(P, sim.truth.true_points, atol=1e-10)
    d = point_to_mesh_distance(P, V, F)
    assert d.distance.max() < 1e-9
    obj = sim.truth.label == LABEL_OBJECT
    assert obj.all()
    # each point lies on the face recorded for it
    fi = sim.truth.face_index
    _, d_own, _, _ = closest_point_on_triangles(P, V[F[fi, 0]], V[F[fi, 1]], V[F[fi, 2]])
    assert d_own.max() < 1e-9


def test_large_offset_keeps_float64_precision():
    """Ray casting is float32, but hits are refined in float64: 1e6 mm offsets are safe."""
    off = np.array([1e6, -1e6, 5e5])
    sim = simulate_scan(V + off, F, ScannerConfig(n_points=3000, noise=0.0, pose="identity",
                                                  offset=(1e6, 0.0, 0.0), seed=2))
    P = to_true(sim)
    assert point_to_mesh_distance(P, V + off, F).distance.max() < 1e-7


def test_noise_is_along_the_ray_and_grows_with_depth_squared():
    sigma = 0.2
    cfg = ScannerConfig(n_points=20000, noise=sigma, pose="identity", seed=3)
    sim = simulate_scan(V, F, cfg)
    tr = sim.truth
    resid = sim.scan.points - tr.true_points
    cams = tr.camera_positions[tr.view]
    ray = tr.true_points - cams
    depth = np.linalg.norm(ray, axis=1)
    ray /= depth[:, None]
    # parallel to the ray
    perp = resid - np.einsum("ij,ij->i", resid, ray)[:, None] * ray
    assert np.abs(perp).max() < 1e-9
    # documented depth law, with distance = 3 x the bounding radius
    radius = np.linalg.norm(V, axis=1).max()
    np.testing.assert_allclose(tr.point_sigma, sigma * (depth / (3 * radius)) ** 2, rtol=1e-9)
    # standardised residuals have unit variance (chi-square, n = 20000: +-5%)
    z = np.einsum("ij,ij->i", resid, ray) / tr.point_sigma
    assert abs(np.mean(z ** 2) - 1.0) < 0.05


def test_dropout_holes_outliers_and_grazing():
    base = dict(n_points=None, resolution=(120, 120), noise=0.0, pose="identity", seed=4)
    full = simulate_scan(V, F, ScannerConfig(**base))
    drop = simulate_scan(V, F, ScannerConfig(**base, dropout=0.3))
    ratio = drop.scan.n_points / full.scan.n_points
    n = full.scan.n_points
    assert abs(ratio - 0.7) < 4 * np.sqrt(0.21 / n)
    holes = simulate_scan(V, F, ScannerConfig(**base, holes=3, hole_radius=6.0))
    obj = holes.truth.true_points[holes.truth.label == LABEL_OBJECT]
    d = np.linalg.norm(obj[:, None] - holes.truth.hole_centres[None], axis=2).min(1)
    assert len(holes.truth.hole_centres) == 3 and d.min() >= 6.0
    out = simulate_scan(V, F, ScannerConfig(**base, outliers=0.05))
    n_out = int((out.truth.label == LABEL_OUTLIER).sum())
    assert n_out == round(0.05 * full.scan.n_points)
    # grazing: no kept hit beyond the incidence limit
    g = simulate_scan(V, F, ScannerConfig(**base, grazing_deg=45.0))
    tr = g.truth
    ray = tr.true_points - tr.camera_positions[tr.view]
    ray /= np.linalg.norm(ray, axis=1, keepdims=True)
    tri = V[F[tr.face_index]]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    assert np.abs(np.einsum("ij,ij->i", ray, nrm)).min() >= np.cos(np.deg2rad(45.0)) - 1e-12


def test_table_and_plates_are_planes_beside_the_object():
    sim = simulate_scan(V, F, ScannerConfig(n_points=20000, noise=0.0, table=True, plates=True,
                                            pose="identity", elevation_deg=50.0, seed=5))
    tr = sim.truth
    assert (tr.label == LABEL_TABLE).any() and (tr.label == LABEL_PLATE).any()
    zmin, zmax = V[:, 2].min(), V[:, 2].max()
    table = tr.true_points[tr.label == LABEL_TABLE]
    np.testing.assert_allclose(table[:, 2], table[0, 2], atol=1e-9)
    assert table[0, 2] < zmin
    plate = tr.true_points[tr.label == LABEL_PLATE]
    assert ((plate[:, 2] > zmax - 1e-9) | (plate[:, 2] < zmin + 1e-9)).all()
    assert tr.is_fixture.sum() == len(table) + len(plate)


def test_transparent_ribbons_drop_out_and_are_coloured():
    cen = V[F].mean(1)
    labels = (cen[:, 0] > 0).astype(int)                 # "ribbon" 1: the x > 0 half
    cfg = ScannerConfig(n_points=None, resolution=(100, 100), noise=0.0, pose="identity",
                        face_labels=tuple(labels), transparent_labels=(1,), seed=6)
    none = simulate_scan(V, F, cfg, transparent_dropout=1.0)
    assert not (labels[none.truth.face_index] == 1).any()
    some = simulate_scan(V, F, cfg, transparent_dropout=0.5)
    t = labels[some.truth.face_index] == 1
    assert t.any() and (~t).any()
    assert not np.allclose(some.scan.colors[t][0], some.scan.colors[~t][0])


def test_seeded_and_repeatable():
    a = simulate_scan(V, F, ScannerConfig(n_points=2000, seed=7))
    b = simulate_scan(V, F, ScannerConfig(n_points=2000, seed=7))
    c = simulate_scan(V, F, ScannerConfig(n_points=2000, seed=8))
    np.testing.assert_array_equal(a.scan.points, b.scan.points)
    assert not np.array_equal(a.truth.matrix, c.truth.matrix)


@pytest.mark.parametrize("unit", ["mm", "m"])
def test_written_files_round_trip_with_truth(tmp_path, unit):
    sim = simulate_scan(V, F, ScannerConfig(n_points=3000, noise=0.05, outliers=0.02, unit=unit, seed=9))
    files = write_simulated_scan(sim, tmp_path)
    doc = json.loads(files["truth"].read_text())
    assert doc["unit"] == unit and doc["scan_file"] == "scan.ply"
    np.testing.assert_allclose(doc["matrix"], sim.truth.matrix)
    back = read_scan(tmp_path / doc["scan_file"], unit=doc["unit"])
    np.testing.assert_allclose(back.points, sim.scan.points, rtol=1e-12, atol=1e-9)
    labels = np.load(files["truth_npz"])["label"]
    np.testing.assert_array_equal(labels, sim.truth.label)
    assert doc["counts"]["outlier"] == int((labels == LABEL_OUTLIER).sum())
    surf = read_scan(files["true_surface"])
    np.testing.assert_allclose(surf.points, V)


def test_bad_config_messages():
    with pytest.raises(InputError, match=r"dropout: must be a probability in \[0, 1\], got 1\.5"):
        simulate_scan(V, F, ScannerConfig(dropout=1.5))
    with pytest.raises(InputError, match=r"face_labels: expected 1280 labels \(one per face\), got 3"):
        simulate_scan(V, F, ScannerConfig(face_labels=(1, 2, 3)))
    with pytest.raises(InputError, match=r"distance: cameras at 10 mm would sit inside the object"):
        simulate_scan(V, F, ScannerConfig(distance=10.0))
    with pytest.raises(InputError, match=r"unit: unknown unit 'mx'"):
        simulate_scan(V, F, ScannerConfig(unit="mx"))
    with pytest.raises(InputError, match=r"pose: unknown value 'randm'"):
        simulate_scan(V, F, ScannerConfig(pose="randm"))


def test_mesh_scans_triangulate_each_range_image():
    from wovenscan.deviation import compute_deviation

    true = trimesh.creation.icosphere(5)
    Vt, Ft = true.vertices * 30.0, true.faces
    sigma = 0.02
    sim = simulate_scan(Vt, Ft, ScannerConfig(n_points=15000, noise=sigma, mesh=True, outliers=0.01,
                                              seed=12))
    scan, tr = sim.scan, sim.truth
    assert scan.is_mesh
    f = scan.faces
    # faces join points of one view, never outliers; oriented towards their camera
    assert (tr.view[f] == tr.view[f[:, :1]]).all()
    assert not (tr.label[f] == LABEL_OUTLIER).any()
    P = to_true(sim)
    n = np.cross(P[f[:, 1]] - P[f[:, 0]], P[f[:, 2]] - P[f[:, 0]])
    cam = tr.camera_positions[tr.view[f[:, 0]]]
    assert (np.einsum("ij,ij->i", n, cam - P[f].mean(1)) > 0).all()
    # deviation of a sphere 0.5 mm outside, against the mesh scan: within the noise
    ref = trimesh.creation.icosphere(3)
    res = compute_deviation(ref.vertices * 30.5, scan.transformed(tr.T_true_from_scan), lbar=30.0,
                            reference_faces=ref.faces)
    assert res.surface_model == "mesh"
    c = res.covered
    assert abs(np.mean(res.delta[c]) - 0.5) < sigma
    assert np.abs(res.delta[c] - 0.5).max() < 5 * sigma      # Gaussian tail over ~400 nodes
