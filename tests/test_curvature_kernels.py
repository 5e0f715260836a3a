"""The compiled curvature kernels agree with their vectorized numpy references.

Truths: the batched numpy quadric fit (``_curvature_reference.quadric_fits_numpy`` with the PCA frame from
every neighbour), the vectorized mixed Voronoi areas and cotangents, and cKDTree
k-nearest-neighbour interpolation. Only the summation order differs, so agreement is
to rounding (``RTOL``).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from wovenscan.curvature import _geom, _kernels, surfaces
import _curvature_reference as R
from wovenscan.curvature import estimators as E

#: rounding-level agreement (different summation order, Cholesky vs LU)
RTOL = 1e-9


@pytest.mark.parametrize("name", ["sphere", "cylinder", "torus", "saddle"])
@pytest.mark.parametrize("case", [
    dict(radius=6.0),  # radii in units of the sampling spacing h
    dict(radius=25.0, max_neighbours=200),  # ~500 expected neighbours, thinned
    dict(radius=4.0, weight="uniform", correction=False, want_residual=True),
])
def test_numba_quadric_fits_match_numpy_reference(name, case):
    s = surfaces.make_surface(name, 6000, noise_rel=1e-3, seed=3)
    tree = cKDTree(s.points)
    idx = np.arange(0, len(s.points), 5)
    kw = dict(case)
    r = kw.pop("radius") * _geom.median_spacing(s.points, tree)
    a = R.quadric_fits_numpy(s.points, tree, idx, s.normals, r, want_var=True, pca_stride=1, **kw)
    b = E._quadric_fits(s.points, tree, idx, s.normals, r, want_var=True, **kw)
    assert a["valid"].sum() > 0.5 * len(idx)
    np.testing.assert_array_equal(a["valid"], b["valid"])
    np.testing.assert_array_equal(a["n_nb"], b["n_nb"])
    v = a["valid"]
    keys = ["H", "k1", "k2", "var_factor", "offset"] + (["ssr_dof"] if kw.get("want_residual") else [])
    for k in keys:
        scale = np.nanmax(np.abs(a[k][v]))
        np.testing.assert_allclose(b[k][v], a[k][v], rtol=0, atol=RTOL * scale, err_msg=k)
    np.testing.assert_allclose(b["normal"][v], a["normal"][v], rtol=0, atol=RTOL)


def test_too_few_neighbours_are_invalid_in_both():
    s = surfaces.sphere(2000, R=50.0, seed=4)
    tree = cKDTree(s.points)
    idx = np.arange(0, 2000, 10)
    r = 1.5 * _geom.median_spacing(s.points, tree)  # a handful of neighbours only
    a = R.quadric_fits_numpy(s.points, tree, idx, s.normals, r, pca_stride=1)
    b = E._quadric_fits(s.points, tree, idx, s.normals, r)
    assert (~a["valid"]).sum() > 0
    np.testing.assert_array_equal(a["valid"], b["valid"])


def test_mixed_voronoi_and_normals_match_numpy():
    s = surfaces.torus(5000, noise_rel=1e-2, seed=5)
    a, c = _geom.mixed_voronoi_areas(s.points, s.faces)
    a0, c0 = R.mixed_voronoi_areas_numpy(s.points, s.faces)
    np.testing.assert_allclose(a, a0, rtol=1e-12)
    np.testing.assert_allclose(c, c0, rtol=1e-10, atol=1e-12)
    # vertex normals: the area-weighted face normal sum, turned outward on a closed mesh
    vn = _geom.mesh_vertex_normals(s.points, s.faces[:, ::-1])
    P, F = s.points, s.faces
    cr = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    ref = np.zeros_like(P)
    for k in range(3):
        np.add.at(ref, F[:, k], cr)
    ref /= np.linalg.norm(ref, axis=1, keepdims=True)
    np.testing.assert_allclose(vn, ref, atol=1e-12)
    assert np.einsum("ij,ij->i", vn, s.normals).min() > 0.5


@pytest.mark.parametrize("scale", [0.7, 3.0, 12.0])
def test_grid_interpolation_matches_kdtree(scale):
    s = surfaces.saddle(20000, seed=6)
    sites = _geom.voxel_subsample(s.points, scale)
    vals = np.random.default_rng(0).normal(size=(len(sites), 3))
    a = E._interpolate(s.points, s.points[sites], vals, scale)
    b = R.interpolate_kdtree(s.points, s.points[sites], vals, scale)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_build_grid_is_a_partition():
    pts = np.random.default_rng(1).normal(size=(3000, 3)) * [10, 1, 0.1]
    order, start, lo, dims, size = _kernels.build_grid(pts, 0.5, 1 << 14)
    assert np.prod(dims) <= 1 << 14 and size >= 0.5
    np.testing.assert_array_equal(np.sort(order), np.arange(3000))
    assert start[0] == 0 and start[-1] == 3000 and np.all(np.diff(start) >= 0)
    key = np.minimum(np.floor((pts[order] - lo) / size).astype(int), dims - 1)
    flat = key[:, 0] + dims[0] * (key[:, 1] + dims[1] * key[:, 2])
    np.testing.assert_array_equal(flat, np.repeat(np.arange(np.prod(dims)), np.diff(start)))


def test_cubic_jet_removes_the_one_sided_bias_of_a_cubic_surface():
    # z = c (x^3 - 3 x y^2) + (x^2 + y^2) / (2 R), H from the exact derivatives at a node on
    # the patch's edge: the cubic term biases a quadric fit through the one-sided
    # neighbourhood (measured 58 %); the cubic jet leaves only the error of the tilted
    # fit frame (measured 0.47 %)
    rng = np.random.default_rng(7)
    xy = rng.uniform(-10, 10, size=(20000, 2))
    xy[0] = [10.0, 0.0]  # fit centre on the patch's edge
    c, R = 2e-3, 100.0
    x, y = xy[:, 0], xy[:, 1]
    z = c * (x**3 - 3 * x * y**2) + (x * x + y * y) / (2 * R)
    P = np.stack([x, y, z], 1)
    nrm = np.tile([0.0, 0.0, 1.0], (len(P), 1))
    # exact H at (10, 0): f = c(x^3 - 3xy^2) + rho^2/(2R)
    fx, fy = 3 * c * 100 + 10 / R, 0.0
    fxx, fyy, fxy = 6 * c * 10 + 1 / R, -6 * c * 10 + 1 / R, 0.0
    # our sign: H > 0 where the surface bends away from its (+z) normal, so minus Monge's
    Htrue = -((1 + fx**2) * fyy - 2 * fx * fy * fxy + (1 + fy**2) * fxx) / (2 * (1 + fx**2 + fy**2) ** 1.5)
    tree = cKDTree(P)
    e = {}
    for deg in (2, 3):
        f = E._quadric_fits(P, tree, np.array([0]), nrm, 4.0, correction=False, degree=deg)
        e[deg] = abs(f["H"][0] - Htrue) / abs(Htrue)
    assert e[2] > 0.1 and e[3] < 0.02 * e[2]
    s = surfaces.sphere(500, seed=1)
    with pytest.raises(Exception, match=r"^degree: expected 2 \(quadric\) or 3 \(cubic jet\), got 4$"):
        from wovenscan.curvature import estimate_curvature
        estimate_curvature(s.points, degree=4)
