"""compute_deviation: analytic offsets, coverage of holes, both directions, simulated scans."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from wovenscan.deviation import compute_deviation, point_to_mesh_distance, write_deviation_outputs
from wovenscan.errors import DeviationError, InputError
from wovenscan.io import Scan, read_scan
from wovenscan.scanner import ScannerConfig, simulate_scan


def grid_mesh(x0, x1, n, z=0.0):
    x, y = np.meshgrid(np.linspace(x0, x1, n), np.linspace(x0, x1, n), indexing="ij")
    V = np.stack([x.ravel(), y.ravel(), np.full(n * n, z)], 1)
    idx = np.arange(n * n).reshape(n, n)
    q = np.stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()], 1)
    return V, np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])


OFFSET = 0.3      # mm, scan plane above the reference plane
HOLE_C = np.array([30.0, 30.0])
HOLE_R = 10.0
LBAR = 60.0


@pytest.fixture(scope="module")
def plane_case():
    Vr, Fr = grid_mesh(0.0, 60.0, 31)                 # reference, 2 mm spacing
    Vs, Fs = grid_mesh(-5.0, 65.0, 71, z=OFFSET)      # scan, 1 mm spacing, larger
    cen = Vs[Fs].mean(1)[:, :2]
    Fs = Fs[np.linalg.norm(cen - HOLE_C, axis=1) > HOLE_R]  # a round hole
    return Vr, Fr, Scan(points=Vs, faces=Fs)


def test_mesh_scan_offset_plane_with_hole(plane_case):
    Vr, Fr, scan = plane_case
    res = compute_deviation(Vr, scan, lbar=LBAR, reference_faces=Fr)
    r = np.linalg.norm(Vr[:, :2] - HOLE_C, axis=1)
    cr = res.coverage_radius
    tri = np.sqrt(2.0)                               # scan triangle size: the hole rim is ragged
    assert not res.covered[r < HOLE_R - cr - tri].any()
    assert res.covered[r > HOLE_R + tri].all()
    np.testing.assert_allclose(res.delta[res.covered], OFFSET, atol=1e-12)
    assert np.isnan(res.delta[~res.covered]).all()
    for stat in (res.max, res.mean, res.rms, res.p95):
        assert stat == pytest.approx(OFFSET / LBAR, abs=1e-12)
    # coverage: between the two geometric bounds
    assert (r > HOLE_R + tri).mean() <= res.coverage <= (r >= HOLE_R - cr - tri).mean()
    # reverse: scan points beyond the reference's edge are excluded, the rest are at 0.3
    assert res.n_reverse < scan.n_points
    inside = (scan.points[:, :2] >= -1e-9).all(1) & (scan.points[:, :2] <= 60 + 1e-9).all(1)
    assert np.isfinite(res.reverse_delta[inside]).all()
    np.testing.assert_allclose(res.reverse_delta[inside], OFFSET, atol=1e-12)
    assert res.hausdorff == pytest.approx(OFFSET / LBAR, abs=1e-12)


def test_large_normal_deviation_stays_covered():
    Vr, Fr = grid_mesh(0.0, 60.0, 16)
    Vs, Fs = grid_mesh(0.0, 60.0, 31, z=7.5)
    res = compute_deviation(Vr, Scan(points=Vs, faces=Fs), lbar=LBAR)
    assert res.coverage == 1.0
    assert res.max == pytest.approx(7.5 / LBAR, abs=1e-12)
    assert np.isnan(res.hausdorff) and "no reference_faces" in res.warnings[0]


def test_point_cloud_scan_offset_plane(rng):
    Vs, _ = grid_mesh(-5.0, 65.0, 141, z=OFFSET)
    Vr, Fr = grid_mesh(0.0, 60.0, 31)
    res = compute_deviation(Vr, Vs, lbar=LBAR, reference_faces=Fr)
    assert res.surface_model == "quadric" and res.coverage == 1.0
    np.testing.assert_allclose(res.delta, OFFSET, atol=1e-9)


@pytest.fixture(scope="module")
def sphere_sim():
    true = trimesh.creation.icosphere(5)    # fine facets: their sagitta (~0.007 mm) << noise
    V, F = true.vertices * 40.0, true.faces
    sigma = 0.05
    cfg = ScannerConfig(n_points=40000, noise=sigma, n_views=6, holes=3, hole_radius=8.0,
                        pose="random", seed=3)
    return V, F, sigma, simulate_scan(V, F, cfg)


def test_simulated_scan_recovers_known_offset_within_noise(sphere_sim):
    """Reference = sphere 0.5 mm outside the scanned one: δ recovered within the noise."""
    V, F, sigma, sim = sphere_sim
    ref = trimesh.creation.icosphere(3)
    nodes = ref.vertices * 40.5
    truth = point_to_mesh_distance(nodes, V, F).distance      # exact δ to the true surface
    registered = sim.scan.transformed(sim.truth.T_true_from_scan)
    res = compute_deviation(nodes, registered, lbar=40.0, reference_faces=ref.faces)
    c = res.covered
    assert 0.3 < res.coverage < 1.0                # partial views and holes
    err = res.delta[c] - truth[c]
    assert np.sqrt(np.mean(err ** 2)) < sigma      # per node: within the noise level
    assert abs(res.max - truth[c].max() / 40.0) < sigma / 40.0
    assert abs(res.mean - truth[c].mean() / 40.0) < 0.5 * sigma / 40.0
    # holes are not reported as deviation: nodes over a hole centre are uncovered
    hc = sim.truth.hole_centres
    d_hole = np.linalg.norm(nodes[:, None, :] * (40.0 / 40.5) - hc[None], axis=2).min(1)
    assert not c[d_hole < sim.truth.hole_radius - res.coverage_radius - 2.0].any()
    # reverse direction: scan points to the reference sphere: |0.5 - noise| scale
    assert res.hausdorff_reverse * 40.0 < 0.5 + 6 * sigma


def test_empty_overlap_is_a_clear_error(plane_case):
    Vr, Fr, scan = plane_case
    far = scan.transformed(np.array([[1, 0, 0, 500.0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]))
    with pytest.raises(DeviationError, match=r"empty overlap: none of the 961 simulated nodes has "
                                             r"scan data within coverage_radius=2(\.\d+)? mm"):
        compute_deviation(Vr, far, lbar=LBAR)
    cloud = Scan(points=far.points)
    with pytest.raises(DeviationError, match=r"empty overlap"):
        compute_deviation(Vr, cloud, lbar=LBAR)


def test_bad_parameters(plane_case):
    Vr, Fr, scan = plane_case
    with pytest.raises(InputError, match=r"lbar: must be a finite positive number, got -1"):
        compute_deviation(Vr, scan, lbar=-1)
    with pytest.raises(InputError, match=r"coverage_radius: must be a finite positive number, got 0"):
        compute_deviation(Vr, scan, lbar=LBAR, coverage_radius=0)
    with pytest.raises(InputError, match=r"nodes: expected shape \(n, 3\), got \(3,\)"):
        compute_deviation([1.0, 2.0, 3.0], scan, lbar=LBAR)
    with pytest.raises(InputError, match=r"reference_faces: face 0 has a vertex index out of range"):
        compute_deviation(Vr, scan, lbar=LBAR, reference_faces=[[0, 1, 5000]])


def test_outputs_round_trip(tmp_path, plane_case):
    Vr, Fr, scan = plane_case
    res = compute_deviation(Vr, scan, lbar=LBAR, reference_faces=Fr)
    files = write_deviation_outputs(res, Vr, Fr, tmp_path, picture=True)
    assert set(files) == {"json", "ply", "vtp", "png"}
    assert files["png"].stat().st_size > 10000
    for key in ("ply", "vtp"):
        back = read_scan(files[key])
        np.testing.assert_allclose(back.points, Vr)
        np.testing.assert_array_equal(np.isnan(back.scalars["delta_rel"]), ~res.covered)
        np.testing.assert_allclose(back.scalars["delta_rel"][res.covered], res.delta_rel[res.covered])
        np.testing.assert_array_equal(back.scalars["covered"], res.covered.astype(float))
    import json
    doc = json.loads(files["json"].read_text())
    assert doc["lbar"] == LBAR and doc["max"] == pytest.approx(OFFSET / LBAR)


def test_large_offset_gives_the_same_deviation(plane_case):
    """1e6 mm coordinates (float32 trouble): the same δ statistics, mesh and cloud scans."""
    Vr, Fr, scan = plane_case
    off = np.array([1e6, -1e6, 1e6])
    T = np.eye(4)
    T[:3, 3] = off
    for surf in (scan, Scan(points=scan.points)):
        a = compute_deviation(Vr, surf, lbar=LBAR, reference_faces=Fr)
        b = compute_deviation(Vr + off, surf.transformed(T), lbar=LBAR, reference_faces=Fr)
        np.testing.assert_array_equal(a.covered, b.covered)
        np.testing.assert_allclose(b.delta[b.covered], a.delta[a.covered], rtol=1e-9, atol=1e-9)
        for key in ("max", "mean", "rms", "p95", "hausdorff", "coverage"):
            assert getattr(b, key) == pytest.approx(getattr(a, key), rel=1e-8)
