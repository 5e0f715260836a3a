"""Point-cloud surface models: their error is measured against analytic surfaces."""

from __future__ import annotations

import numpy as np
import pytest

from wovenscan.deviation import CloudSurface, point_to_cloud_distance
from wovenscan.errors import InputError

R = 50.0  # sphere radius (mm)


def fibonacci_sphere(n, radius):
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    th = np.pi * (1 + 5 ** 0.5) * i
    return radius * np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], 1)


def sphere_queries(rng, n=2000, spread=2.0):
    q = rng.normal(size=(n, 3))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    off = rng.uniform(-spread, spread, n)
    return q * (R + off)[:, None], np.abs(off)


@pytest.mark.parametrize("model", ["quadric", "plane"])
def test_tilted_plane_is_exact(rng, model):
    """On a plane both models are exact (up to rounding), whatever the tilt."""
    u, v = np.meshgrid(np.linspace(-20, 20, 60), np.linspace(-20, 20, 60))
    n = np.array([0.3, -0.5, 0.81])
    n /= np.linalg.norm(n)
    e1 = np.cross(n, [1.0, 0, 0]); e1 /= np.linalg.norm(e1)
    e2 = np.cross(n, e1)
    P = u.reshape(-1, 1) * e1 + v.reshape(-1, 1) * e2 + [3.0, 4.0, 5.0]
    h = rng.uniform(-3, 3, 500)
    Q = rng.uniform(-15, 15, (500, 1)) * e1 + rng.uniform(-15, 15, (500, 1)) * e2 + [3.0, 4.0, 5.0] + h[:, None] * n
    res = point_to_cloud_distance(Q, P, model=model, k=20)
    np.testing.assert_allclose(res.distance, np.abs(h), atol=1e-9)
    # foot points lie on the plane, below the query
    np.testing.assert_allclose((res.foot - [3.0, 4.0, 5.0]) @ n, 0.0, atol=1e-9)


def sphere_model_errors(rng, model, ks):
    """``(result, |error|)`` of the cloud model with each ``k`` on a noise-free sphere of
    40,000 points (one set of queries for all)."""
    P = fibonacci_sphere(40000, R)
    Q, truth = sphere_queries(rng)
    for k in ks:
        res = point_to_cloud_distance(Q, P, model=model, k=k)
        yield res, np.abs(res.distance - truth)


def test_plane_model_error_is_bounded_by_the_neighbourhood_sagitta(rng):
    """Sphere, noise free: plane model error <= r_k^2 / (2R) (sagitta of the k-neighbourhood)."""
    for res, err in sphere_model_errors(rng, "plane", (10, 20)):
        bound = res.neighbourhood_radius ** 2 / (2 * R)
        assert np.all(err <= bound)
        assert err.max() > 0.1 * bound.max()   # the bias is real: the plane model is biased


def test_quadric_model_bias_is_fourth_order(rng):
    """Sphere, noise free: quadric model error <= r_k^4 / R^3 (far below the plane's)."""
    for res, err in sphere_model_errors(rng, "quadric", (20, 40)):
        assert np.all(err <= res.neighbourhood_radius ** 4 / R ** 3)


def test_noise_averages_down_as_documented(rng):
    """Normal noise sigma: RMS error of the quadric model <= sigma * sqrt(6 / k)."""
    P = fibonacci_sphere(40000, R)
    sigma = 0.05
    Pn = P + rng.normal(size=(len(P), 1)) * sigma * P / R
    Q, truth = sphere_queries(rng, n=3000)
    for k in (20, 40):
        res = point_to_cloud_distance(Q, Pn, model="quadric", k=k)
        err = res.distance - truth
        assert np.sqrt(np.mean(err ** 2)) <= sigma * np.sqrt(6.0 / k)
        # and it is far below the noise itself
        assert np.sqrt(np.mean(err ** 2)) < sigma


def test_foot_gap_flags_holes(rng):
    P = fibonacci_sphere(20000, R)
    hole_dir = np.array([0, 0, 1.0])
    keep = P @ hole_dir < R * np.cos(np.deg2rad(20))     # a 20-degree cap removed
    surf = CloudSurface(P[keep])
    spacing = surf.spacing()
    inside = np.array([[0, 0, R + 0.5], [R * np.sin(0.1), 0, R * np.cos(0.1)]])
    outside = np.array([[R, 0, 0.3], [0, -R - 1.0, 0]])
    res = surf.query(np.vstack([inside, outside]))
    assert np.all(res.foot_gap[:2] > 10 * spacing)
    assert np.all(res.foot_gap[2:] < 3 * spacing)


def test_bad_input_messages():
    P = np.random.default_rng(0).normal(size=(50, 3))
    with pytest.raises(InputError, match=r"k: the quadric surface model needs k >= 10, got 5"):
        CloudSurface(P, k=5)
    with pytest.raises(InputError, match=r"surface points: 50 points, fewer than k=60 needed for one local plane fit"):
        CloudSurface(P, model="plane", k=60)
    with pytest.raises(InputError, match=r"surface_model: unknown value 'quadratic' \(did you mean 'quadric'\?\)"):
        CloudSurface(P, model="quadratic")
