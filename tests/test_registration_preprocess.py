"""Preprocessing: every step removes what it should, reports it, never mutates input."""

from __future__ import annotations

import numpy as np
import pytest

from wovenscan.errors import InputError, RegistrationError
from wovenscan.geometry import corner_mesh
from wovenscan.io.scan import Scan
from wovenscan.registration import PreprocessConfig, preprocess

from _registration_helpers import surface_points

NOISE = 0.02  # mm, sensor noise of the synthetic scans


def _plane(rng, n=4000, size=100.0):
    xy = rng.uniform(-size / 2, size / 2, (n, 2))
    return np.column_stack([xy, rng.normal(0.0, NOISE, n)])


def _step(res, name):
    return next(s for s in res.report if s.name == name)


def test_nan_and_duplicates_are_dropped_and_reported(rng):
    p = _plane(rng, 1000)
    raw = np.vstack([p, p[:50], np.full((7, 3), np.nan)])
    raw_copy = raw.copy()
    res = preprocess(raw, PreprocessConfig(statistical_outliers=False, remove_planes=False, normals=False))
    assert np.array_equal(raw, raw_copy, equal_nan=True)  # input untouched
    assert _step(res, "drop_nonfinite").removed == 7
    assert _step(res, "drop_duplicates").removed == 50
    assert res.scan.n_points == 1000
    assert np.allclose(np.sort(res.scan.points, axis=0), np.sort(p, axis=0))


def test_scan_object_is_not_mutated(rng):
    s = Scan(points=_plane(rng, 2000))
    before = s.points.copy()
    res = preprocess(s)
    assert np.array_equal(s.points, before) and s.normals is None
    assert res.scan is not s and res.scan.normals is not None


def test_statistical_outliers_removed(rng):
    p = _plane(rng, 4000)
    out = rng.uniform(-50, 50, (200, 3))
    out[:, 2] = rng.choice([-1, 1], 200) * rng.uniform(10, 50, 200)  # clearly off the plane
    res = preprocess(np.vstack([p, out]), PreprocessConfig(remove_planes=False, normals=False))
    kept = res.kept
    assert np.sum(kept >= 4000) <= 0.2 * 200  # >= 80% of the isolated outliers gone
    assert np.sum(kept < 4000) >= 0.97 * 4000  # few inliers lost
    both = preprocess(np.vstack([p, out]), PreprocessConfig(remove_planes=False, normals=False,
                                                            radius_outliers=True, radius=3.0))
    assert np.sum(both.kept >= 4000) <= 0.02 * 200  # statistical + radius: (almost) all gone


def test_radius_outliers(rng):
    p = _plane(rng, 4000)
    far = np.array([[0, 0, 40.0], [10, 10, -40.0], [30, -20, 60.0]])
    res = preprocess(np.vstack([p, far]), PreprocessConfig(statistical_outliers=False, remove_planes=False,
                                                           normals=False, radius_outliers=True, radius=5.0))
    assert _step(res, "radius_outliers").removed >= 3
    assert not np.any(res.kept >= 4000)


def test_table_plane_removed_object_kept(rng):
    m = corner_mesh(3, h=5.0)  # Bi3 cone, apex at the top (z <= 0)
    obj = surface_points(m.vertices, m.faces, 1.5, NOISE, rng)
    z0 = obj[:, 2].min() - 0.5
    table = np.column_stack([rng.uniform(-150, 150, (8000, 2)), z0 + rng.normal(0, NOISE, 8000)])
    pts = np.vstack([obj, table])
    res = preprocess(pts, PreprocessConfig(statistical_outliers=False, normals=False),
                     reference=Scan(points=m.vertices, faces=m.faces))
    k = res.kept
    assert np.sum(k >= len(obj)) <= 0.01 * len(table)  # table gone
    assert np.sum(k < len(obj)) >= 0.97 * len(obj)  # the corner survives
    assert len(res.planes) >= 1 and abs(abs(res.planes[0][2]) - 1.0) < 1e-3


def test_flat_bi4_survives_plane_removal(rng):
    m = corner_mesh(4, h=5.0)  # flat
    pts = surface_points(m.vertices, m.faces, 2.0, NOISE, rng)
    ref = Scan(points=m.vertices, faces=m.faces)
    res = preprocess(pts, PreprocessConfig(statistical_outliers=False, normals=False), reference=ref)
    assert res.scan.n_points == len(pts)
    assert "reference is planar" in _step(res, "remove_planes").reason
    res2 = preprocess(pts, PreprocessConfig(statistical_outliers=False, normals=False))  # no reference
    assert res2.scan.n_points == len(pts)
    assert "looks planar" in _step(res2, "remove_planes").reason


def test_folded_bi3_facets_are_not_tables(rng):
    m = corner_mesh(3, h=5.0, embedding="folded")  # three flat square facets
    pts = surface_points(m.vertices, m.faces, 2.0, NOISE, rng)
    res = preprocess(pts, PreprocessConfig(statistical_outliers=False, normals=False),
                     reference=Scan(points=m.vertices, faces=m.faces))
    assert res.scan.n_points == len(pts)
    assert "largest flat facet" in _step(res, "remove_planes").reason


def test_clamp_removed_by_distance_to_reference(rng):
    m = corner_mesh(3, h=5.0)
    obj = surface_points(m.vertices, m.faces, 2.0, NOISE, rng)
    clamp = rng.normal([0, 0, 30.0], 3.0, (300, 3))  # a blob above the apex
    res = preprocess(np.vstack([obj, clamp]),
                     PreprocessConfig(statistical_outliers=False, remove_planes=False, normals=False,
                                      reference_distance=5.0),
                     reference=Scan(points=m.vertices, faces=m.faces), initial=np.eye(4))
    assert not np.any(res.kept >= len(obj))
    assert _step(res, "remove_far_from_reference").removed == 300


def test_voxel_and_normals_orientation(rng):
    d = rng.normal(size=(20000, 3))
    sphere = 50.0 * d / np.linalg.norm(d, axis=1, keepdims=True)
    res = preprocess(sphere, PreprocessConfig(remove_planes=False, voxel=4.0, normal_orientation="centroid"))
    assert res.kept is None and _step(res, "voxel_downsample").removed > 10000
    n, p = res.scan.normals, res.scan.points
    radial = p / np.linalg.norm(p, axis=1, keepdims=True)
    assert np.min(np.sum(n * radial, axis=1)) > 0.95  # outward, consistent
    inward = preprocess(sphere, PreprocessConfig(remove_planes=False, voxel=4.0,
                                                 normal_orientation="camera", camera=[0, 0, 0]))
    assert np.max(np.sum(inward.scan.normals * radial, axis=1)) < -0.95


def test_crop_to_nothing_is_a_clear_error(rng):
    with pytest.raises(RegistrationError, match=r"^preprocess: step 'crop_box' removed all 500 points "
                                                 r"\(outside the crop box\); empty scan after this step$"):
        preprocess(_plane(rng, 500), PreprocessConfig(crop_box=[[200, 200, 200], [300, 300, 300]]))


def test_bad_config_messages(rng):
    with pytest.raises(InputError, match=r"^PreprocessConfig.normal_orientation: unknown value 'centroidd' "
                                         r"\(did you mean 'centroid'\?\)"):
        preprocess(_plane(rng, 100), PreprocessConfig(normal_orientation="centroidd"))
    with pytest.raises(InputError, match=r"^PreprocessConfig.voxel: expected a length in mm or 'auto', "
                                         r"got 'big'$"):
        preprocess(_plane(rng, 100), PreprocessConfig(voxel="big"))
    with pytest.raises(InputError, match=r"^scan: no finite points \(3 rows, all NaN/inf\)$"):
        preprocess(np.full((3, 3), np.nan))
