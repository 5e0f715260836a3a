"""Analytic test surfaces with known curvature (irregular meshes and point clouds).

Used by the accuracy tests, the benchmark and the generated regression baselines.
Every generator is seeded and returns an :class:`AnalyticSurface`: irregular vertices
(random samples in parameter space, triangulated by Delaunay there, or a jittered
grid for the periodic torus), optional seeded noise, and the exact signed mean
curvature at each *noise-free* vertex under the convention of
:mod:`wovenscan.curvature.estimators` (``H > 0`` where the surface bends away from its
normal; normals outward / up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, Delaunay

from ..errors import InputError


@dataclass(frozen=True, eq=False)
class AnalyticSurface:
    """A sampled analytic surface.

    Attributes
    ----------
    name : str
    points : (n, 3) float
        Vertices in mm (noise included).
    faces : (m, 3) int
        Triangles, wound with the outward / upward normal.
    H : (n,) float
        Exact signed mean curvature at the noise-free vertex (1/mm).
    normals : (n, 3) float
        Exact unit normals (outward / up).
    radius : float
        The curvature radius noise is quoted against (mm).
    noise : float
        Noise sigma added per coordinate (mm).
    scale : float
        Curvature scale for relative errors (1/mm): ``|H|`` for sphere and cylinder,
        ``1 / radius`` otherwise.
    """

    name: str
    points: np.ndarray
    faces: np.ndarray
    H: np.ndarray
    normals: np.ndarray
    radius: float
    noise: float
    scale: float


def _orient(points, faces, normals):
    """Flip triangles whose winding disagrees with the exact normals."""
    a, b, c = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    fn = np.cross(b - a, c - a)
    ref = normals[faces].sum(axis=1)
    flip = np.einsum("ij,ij->i", fn, ref) < 0
    f = faces.copy()
    f[flip] = f[flip][:, [0, 2, 1]]
    return f


def _noisy(points, noise_rel, radius, rng):
    sigma = float(noise_rel) * radius
    if sigma < 0:
        raise InputError(f"noise_rel: must be non-negative, got {noise_rel!r}")
    return points + rng.normal(scale=sigma, size=points.shape) if sigma > 0 else points.copy(), sigma


def sphere(n: int = 5000, R: float = 50.0, *, noise_rel: float = 0.0, seed: int = 0) -> AnalyticSurface:
    """Sphere of radius R: uniform random points, convex-hull triangulation. H = 1/R."""
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    nrm = p / np.linalg.norm(p, axis=1, keepdims=True)
    x = R * nrm
    faces = _orient(x, ConvexHull(x).simplices.astype(np.int64), nrm)
    pts, sigma = _noisy(x, noise_rel, R, rng)
    return AnalyticSurface("sphere", pts, faces, np.full(n, 1.0 / R), nrm, R, sigma, 1.0 / R)


def cylinder(n: int = 5000, R: float = 50.0, *, length: float | None = None, span: float = np.pi,
             noise_rel: float = 0.0, seed: int = 0) -> AnalyticSurface:
    """Open cylinder patch (angle ``span``, axial ``length``, default 2R). H = 1/(2R).

    Random points in (theta, z), Delaunay in the (R theta, z) plane; the patch has open
    boundary edges on all four sides.
    """
    rng = np.random.default_rng(seed)
    length = 2 * R if length is None else float(length)
    th = rng.uniform(-span / 2, span / 2, n)
    z = rng.uniform(-length / 2, length / 2, n)
    nrm = np.stack([np.cos(th), np.sin(th), np.zeros(n)], 1)
    x = np.stack([R * np.cos(th), R * np.sin(th), z], 1)
    faces = _orient(x, Delaunay(np.stack([R * th, z], 1)).simplices.astype(np.int64), nrm)
    pts, sigma = _noisy(x, noise_rel, R, rng)
    return AnalyticSurface("cylinder", pts, faces, np.full(n, 1.0 / (2 * R)), nrm, R, sigma,
                           1.0 / (2 * R))


def torus_mean_curvature(v, R: float, r: float):
    """Signed H of a torus (outward normal) at tube angle v: (R + 2r cos v)/(2r(R + r cos v))."""
    return (R + 2 * r * np.cos(v)) / (2 * r * (R + r * np.cos(v)))


def torus(n: int = 5000, R: float = 60.0, r: float = 20.0, *, noise_rel: float = 0.0,
          jitter: float = 0.3, seed: int = 0) -> AnalyticSurface:
    """Closed torus (centre radius R, tube radius r) from a jittered periodic grid.

    The grid in (u, v) has about ``n`` vertices with aspect matched to the two
    circumferences; each vertex is jittered by ``jitter`` cells in parameter space.
    H varies with the tube angle v; noise is relative to the tube radius r.
    """
    rng = np.random.default_rng(seed)
    nu = max(3, int(round(np.sqrt(n * R / r))))
    nv = max(3, int(round(n / nu)))
    iu, iv = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    u = (iu.ravel() + rng.uniform(-jitter, jitter, iu.size)) * 2 * np.pi / nu
    v = (iv.ravel() + rng.uniform(-jitter, jitter, iv.size)) * 2 * np.pi / nv
    idx = (iu * nv + iv)
    a = idx
    b = np.roll(idx, -1, axis=0)
    c = np.roll(idx, -1, axis=1)
    d = np.roll(np.roll(idx, -1, axis=0), -1, axis=1)
    faces = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3),
                            np.stack([a, d, c], -1).reshape(-1, 3)]).astype(np.int64)
    x = np.stack([(R + r * np.cos(v)) * np.cos(u), (R + r * np.cos(v)) * np.sin(u), r * np.sin(v)], 1)
    nrm = np.stack([np.cos(v) * np.cos(u), np.cos(v) * np.sin(u), np.sin(v)], 1)
    faces = _orient(x, faces, nrm)
    pts, sigma = _noisy(x, noise_rel, r, rng)
    return AnalyticSurface("torus", pts, faces, torus_mean_curvature(v, R, r), nrm, r, sigma, 1.0 / r)


def saddle_mean_curvature(x, y, a: float):
    """Signed H of z = (x^2 - y^2)/(2a) with the upward normal (our sign convention)."""
    return (x * x - y * y) / (2 * a**3 * (1 + (x * x + y * y) / a**2) ** 1.5)


def saddle(n: int = 5000, a: float = 50.0, *, extent: float | None = None, noise_rel: float = 0.0,
           seed: int = 0) -> AnalyticSurface:
    """Saddle z = (x^2 - y^2)/(2a) over a disc of radius ``extent`` (default a); H(0) = 0."""
    rng = np.random.default_rng(seed)
    extent = a if extent is None else float(extent)
    rho = extent * np.sqrt(rng.uniform(0, 1, n))
    phi = rng.uniform(0, 2 * np.pi, n)
    xy = np.stack([rho * np.cos(phi), rho * np.sin(phi)], 1)
    xy[0] = 0.0  # a vertex at the origin, where H = 0
    x, y = xy[:, 0], xy[:, 1]
    z = (x * x - y * y) / (2 * a)
    nrm = np.stack([-x / a, y / a, np.ones(n)], 1)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    X = np.stack([x, y, z], 1)
    faces = _orient(X, Delaunay(xy).simplices.astype(np.int64), nrm)
    pts, sigma = _noisy(X, noise_rel, a, rng)
    return AnalyticSurface("saddle", pts, faces, saddle_mean_curvature(x, y, a), nrm, a, sigma, 1.0 / a)


GENERATORS = {"sphere": sphere, "cylinder": cylinder, "torus": torus, "saddle": saddle}


def make_surface(name: str, n: int = 5000, *, noise_rel: float = 0.0, seed: int = 0) -> AnalyticSurface:
    """One of :data:`GENERATORS` by name with default dimensions."""
    from ..validation import check_choice

    check_choice(name, GENERATORS, "surface")
    return GENERATORS[name](n, noise_rel=noise_rel, seed=seed)
