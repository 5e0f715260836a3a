"""Accuracy, signs, boundaries and bad input of the curvature estimators.

Truths are analytic (sphere 1/R, cylinder 1/(2R), torus (R + 2r cos v)/(2r(R + r cos v)),
saddle (x^2 - y^2)/(2a^3 (1 + rho^2/a^2)^(3/2))). Default tests use a few thousand
vertices; the 1e5-vertex targets of the issue are in the ``slow`` tests at the end.
Tolerances are stated beside each truth: at n vertices the noise-limited error of a
fit over a fixed fraction of the surface grows like sqrt(1e5 / n).
"""

from __future__ import annotations

import numpy as np
import pytest

from wovenscan.curvature import estimate_curvature, surfaces
from wovenscan.errors import CurvatureError, InputError


def rel_err(res, surf):
    return np.abs(res.H - surf.H) / surf.scale


# ---------------------------------------------------------------------- sphere / signs

def test_sphere_mesh_noise_free_and_sign():
    s = surfaces.sphere(3000, R=50.0, seed=1)
    res = estimate_curvature((s.points, s.faces))
    e = rel_err(res, s)
    assert np.median(e) <= 0.005  # issue target for noise-free surfaces
    assert np.all(res.H > 0)  # outward sphere: H = +1/R
    assert np.all(res.k1 >= res.k2)
    assert np.median(np.abs(res.k1 * 50 - 1)) < 0.01 and np.median(np.abs(res.k2 * 50 - 1)) < 0.01
    assert not res.boundary.any()
    # area weights of a closed mesh sum to its area (mixed Voronoi areas partition it)
    fa = 0.5 * np.linalg.norm(np.cross(s.points[s.faces[:, 1]] - s.points[s.faces[:, 0]],
                                       s.points[s.faces[:, 2]] - s.points[s.faces[:, 0]]), axis=1)
    assert res.area.sum() == pytest.approx(fa.sum(), rel=1e-9)


def test_inward_wound_sphere_is_turned_outward():
    s = surfaces.sphere(2000, R=30.0, seed=2)
    res = estimate_curvature((s.points, s.faces[:, ::-1]), radius=8.0)
    assert np.all(res.H > 0)


def test_explicit_inward_normals_flip_the_sign():
    s = surfaces.sphere(2000, R=30.0, seed=2)
    res = estimate_curvature(s.points, normals=-s.normals, radius=8.0)
    assert np.all(res.H < 0)
    assert np.median(np.abs(res.h_abs * 30 - 1)) < 0.005


def test_sphere_cloud_noise_0p1_percent():
    s = surfaces.sphere(8000, R=50.0, noise_rel=1e-3, seed=3)
    res = estimate_curvature(s.points)
    e = rel_err(res, s)
    # 1e5 target is 1 %; at 8000 points the noise part grows by sqrt(12.5) ~ 3.5
    assert np.median(e) <= 0.02
    assert np.all(res.H > 0)  # cloud normals oriented outward
    # noise and spacing are estimated from the data and reported
    assert res.noise_mm == pytest.approx(s.noise, rel=0.15)
    assert res.spacing_mm > 0 and res.radius_mm >= 4 * res.spacing_mm
    assert res.radius_scan and all(r["rmse"] >= 0 for r in res.radius_scan)
    top5 = np.mean(np.sort(res.h_abs)[-len(res.h_abs) // 20:])
    assert top5 * 50 == pytest.approx(1.0, rel=0.03)


def test_cotan_is_exact_on_a_regular_sphere_and_noise_sensitive():
    import trimesh

    m = trimesh.creation.icosphere(4, radius=10.0)
    res = estimate_curvature((m.vertices, m.faces), method="cotan")
    assert np.max(np.abs(res.H * 10 - 1)) < 1e-4
    assert np.isnan(res.radius_mm) and res.method == "cotan"
    # the one-ring estimator amplifies noise: at sigma = 0.1% R the quadric stays accurate
    rng = np.random.default_rng(0)
    noisy = m.vertices + rng.normal(scale=0.01, size=m.vertices.shape)
    ec = np.median(np.abs(estimate_curvature((noisy, m.faces), method="cotan").H * 10 - 1))
    eq = np.median(np.abs(estimate_curvature((noisy, m.faces)).H * 10 - 1))
    assert eq < 0.02 < ec


# ---------------------------------------------------------------------- cylinder / boundary

@pytest.mark.parametrize("as_cloud", [False, True])
def test_open_cylinder_patch_has_no_boundary_spike(as_cloud):
    s = surfaces.cylinder(6000, R=50.0, noise_rel=1e-3, seed=4)
    data = s.points if as_cloud else (s.points, s.faces)
    res = estimate_curvature(data)
    e = rel_err(res, s)
    assert np.median(e) <= 0.03
    # nodes within one radius of the open edges: one-sided fits, no spike
    th = np.arctan2(s.points[:, 1], s.points[:, 0])
    near_edge = (np.abs(np.abs(th) - np.pi / 2) * 50 < res.radius_mm) | \
                (np.abs(np.abs(s.points[:, 2]) - 50) < res.radius_mm)
    assert near_edge.sum() > 100
    assert np.percentile(e[near_edge], 99) <= 0.15
    assert np.max(res.h_abs) < 1.5 / (2 * 50)
    assert res.boundary.any()
    if as_cloud:  # the centroid-offset test finds the open edges, not the interior
        edge = (np.abs(np.abs(th) - np.pi / 2) * 50 < 2 * res.spacing_mm) | \
               (np.abs(np.abs(s.points[:, 2]) - 50) < 2 * res.spacing_mm)
        assert res.boundary[edge].mean() > 0.5
        assert res.boundary[~edge].mean() < 0.05


def test_cotan_marks_mesh_boundary_nan():
    s = surfaces.cylinder(3000, R=50.0, seed=5)
    res = estimate_curvature((s.points, s.faces), method="cotan")
    assert res.boundary.sum() > 0
    assert np.all(np.isnan(res.H[res.boundary])) and np.all(~res.valid[res.boundary])
    assert np.all(np.isfinite(res.H[~res.boundary]))


# ---------------------------------------------------------------------- torus (signed)

def test_torus_signed_h_with_both_signs():
    # R < 2r: H changes sign between the outer and the inner equator
    s = surfaces.torus(12000, R=35.0, r=20.0, seed=6)
    assert (s.H < 0).any() and (s.H > 0).any()
    res = estimate_curvature((s.points, s.faces), radius=5.0)
    e = rel_err(res, s)
    assert np.median(e) <= 0.005
    strong = np.abs(s.H) > 0.2 / 20
    assert np.all(np.sign(res.H[strong]) == np.sign(s.H[strong]))


def test_torus_noise_0p1_percent_mesh_and_cloud():
    s = surfaces.torus(8000, R=60.0, r=20.0, noise_rel=1e-3, seed=7)
    for data in ((s.points, s.faces), s.points):
        res = estimate_curvature(data)
        assert np.median(rel_err(res, s)) <= 0.02


# ---------------------------------------------------------------------- saddle

def test_saddle_zero_at_origin_mesh():
    s = surfaces.saddle(6000, a=50.0, noise_rel=1e-3, seed=8)
    res = estimate_curvature((s.points, s.faces))
    assert abs(res.H[0]) * 50 < 0.02  # H(0) = 0 (vertex 0 is the origin)
    assert np.median(rel_err(res, s)) <= 0.02
    assert np.all(np.abs(res.k1[:1] * 50 - 1) < 0.05) and np.all(np.abs(res.k2[:1] * 50 + 1) < 0.05)


def test_saddle_cloud_abs_h():
    # an open cloud's orientation is fixed only up to one global flip: compare |H|
    s = surfaces.saddle(6000, a=50.0, seed=9)
    res = estimate_curvature(s.points)
    assert np.median(np.abs(res.h_abs - np.abs(s.H))) * 50 <= 0.005


def test_rim_jets_remove_the_saddle_rim_bias():
    # the saddle's largest |H| lie on its open rim, where a quadric fit over a one-sided
    # neighbourhood is biased low by the curvature gradient; cubic-jet rim refits
    # (rim_degree=3, the default) bring the top-5 % mean closer to the truth
    s = surfaces.make_surface("saddle", 6000, noise_rel=1e-3, seed=21)
    k = len(s.points) // 20
    true = np.mean(np.sort(np.abs(s.H))[-k:])
    err = {}
    for rd in (None, 3):
        res = estimate_curvature((s.points, s.faces), rim_degree=rd)
        assert res.summary()["rim_degree"] == rd and res.n_one_sided_wide > 0
        err[rd] = abs(np.mean(np.sort(res.h_abs[res.valid])[-k:]) / true - 1.0)
    assert err[3] < 0.5 * err[None]
    with pytest.raises(InputError, match=r"^rim_degree: expected 3 \(cubic jet\), 2 or None, got 4$"):
        estimate_curvature((s.points, s.faces), rim_degree=4)


# ---------------------------------------------------------------------- invariance / parameters

def test_rigid_motion_invariance():
    s = surfaces.torus(3000, R=60.0, r=20.0, noise_rel=1e-3, seed=10)
    a = estimate_curvature((s.points, s.faces), radius=12.0, centre_spacing=0)
    ang = 0.7
    R = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0], [0, 0, 1.0]])
    R = R @ np.array([[1, 0, 0], [0, np.cos(0.3), -np.sin(0.3)], [0, np.sin(0.3), np.cos(0.3)]])
    b = estimate_curvature((s.points @ R.T + [100.0, -20.0, 5.0], s.faces), radius=12.0, centre_spacing=0)
    np.testing.assert_allclose(b.H, a.H, rtol=1e-8, atol=1e-10)


def test_auto_radius_grows_with_noise():
    radii = []
    for nr in (0.0, 1e-3, 1e-2):
        s = surfaces.sphere(4000, R=50.0, noise_rel=nr, seed=11)
        radii.append(estimate_curvature(s.points).radius_mm)
    assert radii[0] < radii[1] <= radii[2] * 1.0001


def test_inputs_not_mutated_and_scan_accepted():
    from wovenscan.io import Scan

    s = surfaces.sphere(1500, R=20.0, seed=12)
    pts = s.points.copy()
    res = estimate_curvature(Scan(points=s.points, faces=s.faces), radius=6.0)
    np.testing.assert_array_equal(s.points, pts)
    assert res.n == 1500 and res.faces is not None


# ---------------------------------------------------------------------- bad input (exact text)

def test_cotan_on_cloud_is_an_error():
    s = surfaces.sphere(500, seed=13)
    with pytest.raises(CurvatureError, match=r"^surface: method 'cotan' needs a triangle mesh; "
                                             r"use method='quadric' for point clouds$"):
        estimate_curvature(s.points, method="cotan")


def test_bad_inputs_messages():
    with pytest.raises(CurvatureError, match=r"^surface: 5 points; curvature needs at least 10$"):
        estimate_curvature(np.random.default_rng(0).random((5, 3)))
    pts = np.random.default_rng(0).random((50, 3))
    pts[3, 1] = np.nan
    with pytest.raises(InputError, match=r"^surface: points: 1 non-finite row\(s\) \(NaN first at row 3\)$"):
        estimate_curvature(pts)
    with pytest.raises(InputError, match=r"^method: unknown value 'quadratic' \(did you mean 'quadric'\?\)"):
        estimate_curvature(np.random.default_rng(0).random((50, 3)), method="quadratic")
    with pytest.raises(InputError, match=r"^radius: must be a finite positive number, got -1.0$"):
        estimate_curvature(np.random.default_rng(0).random((50, 3)), radius=-1.0)
    with pytest.raises(CurvatureError, match=r"^surface: all points coincide; no surface to measure$"):
        estimate_curvature(np.ones((20, 3)))


# ---------------------------------------------------------------------- 1e5-vertex targets (slow)

N_FULL = 100_000
TARGET_MEDIAN = {0.0: 0.005, 1e-3: 0.01, 1e-2: 0.08}


@pytest.mark.slow
@pytest.mark.parametrize("noise", [0.0, 1e-3, 1e-2])
@pytest.mark.parametrize("name", ["sphere", "cylinder", "torus", "saddle"])
@pytest.mark.parametrize("as_cloud", [False, True])
def test_full_size_targets(name, noise, as_cloud):
    # the saddle at 0.1 % noise was 1.01-1.13 % with neighbourhoods thinned to 200 points
    # (variance-dominated at the automatic radius); with up to 3000 it is ~0.45 % (seed 21)
    s = surfaces.make_surface(name, N_FULL, noise_rel=noise, seed=21)
    res = estimate_curvature(s.points if as_cloud else (s.points, s.faces))
    if as_cloud and name in ("cylinder", "saddle"):
        e = np.abs(res.h_abs - np.abs(s.H)) / s.scale  # open cloud: sign up to a global flip
    else:
        e = rel_err(res, s)
    assert np.median(e) <= TARGET_MEDIAN[noise]
    if noise == 1e-3:  # the saddle's top 5 % lie at the rim (cubic-jet rim refits, rim_degree=3)
        k = N_FULL // 20
        est = np.mean(np.sort(res.h_abs)[-k:])
        true = np.mean(np.sort(np.abs(s.H))[-k:])
        assert est == pytest.approx(true, rel=0.03)
