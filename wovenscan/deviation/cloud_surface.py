"""Distance to a surface known only as a point cloud (a documented surface model).

Model ``"quadric"`` (default): for a query point x, take the ``k`` scan points nearest to
x, fit their plane by PCA (centroid c, normal n, tangent axes e1, e2), express the points
in that frame as heights ``h(u, v)`` and fit ``h = a0 + a1 u + a2 v + a3 u² + a4 uv +
a5 v²`` by least squares (a local MLS-like quadric patch). The distance is the height
difference at the query's tangent coordinates, corrected to first order for the slope:
``|h_x - h(u_x, v_x)| / sqrt(1 + |∇h|²)``. Model ``"plane"`` keeps only the PCA plane:
``|n · (x - c)|``.

Error model (measured in ``tests/test_deviation_surface.py``): on a sphere of radius R
sampled with spacing s, with r_k the neighbourhood radius (r_k ≈ s·sqrt(k/π)), the plane
model errs by about the mean sagitta r_k²/(4R); the quadric model's bias is of order
r_k⁴/R³ plus the slope-linearisation term. Noise of standard deviation σ along the
normal averages down to about σ·sqrt(6/k) (quadric) or σ/sqrt(k) (plane). A node whose
foot point falls in a hole of the scan has no data: ``foot_gap`` (distance from the foot
point to the nearest scan point) flags it for coverage.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..errors import InputError
from ..validation import as_points, check_choice

SURFACE_MODELS = ("quadric", "plane")


@dataclass(frozen=True, eq=False)
class CloudDistanceResult:
    """Distances from query points to a point-cloud surface model.

    Attributes
    ----------
    distance : (n,) float
        Unsigned distance to the local surface model (mm).
    foot : (n, 3) float
        Foot point of the query on the local model.
    normal : (n, 3) float
        Unit normal of the local fit (sign arbitrary).
    foot_gap : (n,) float
        Distance from ``foot`` to the nearest scan point (large inside holes).
    neighbourhood_radius : (n,) float
        Distance from the query to its k-th nearest scan point.
    spread : (n,) float
        Ratio of the two in-plane PCA eigenvalues of the neighbourhood (1: a round
        patch; near 0: the neighbours lie on a line, e.g. the scan's edge seen from a
        node far outside it, where the local plane is undefined).
    model : str
    k : int
    """

    distance: np.ndarray
    foot: np.ndarray
    normal: np.ndarray
    foot_gap: np.ndarray
    neighbourhood_radius: np.ndarray
    spread: np.ndarray
    model: str
    k: int


class CloudSurface:
    """A point-cloud surface model with a KD-tree, reusable for many queries.

    Parameters
    ----------
    points : (m, 3) float
        Scan points (mm). Coordinates are centred internally.
    model : {"quadric", "plane"}
    k : int
        Neighbours per local fit (``>= 10`` for the quadric, ``>= 3`` for the plane).
    """

    def __init__(self, points, *, model: str = "quadric", k: int = 20):
        pts = as_points(points, "surface points")
        self.model = check_choice(model, SURFACE_MODELS, "surface_model")
        need = 10 if self.model == "quadric" else 3
        k = int(k)
        if k < need:
            raise InputError(f"k: the {self.model} surface model needs k >= {need}, got {k}")
        if len(pts) < k:
            raise InputError(f"surface points: {len(pts)} points, fewer than k={k} needed for "
                             f"one local {self.model} fit")
        self.k = k
        self.centre = 0.5 * (pts.min(0) + pts.max(0))
        self._pts = pts - self.centre
        self._tree = cKDTree(self._pts)

    def spacing(self, sample: int = 20000, seed: int = 0) -> float:
        """Median nearest-neighbour spacing of the scan points (mm)."""
        rng = np.random.default_rng(seed)
        n = len(self._pts)
        idx = rng.choice(n, min(sample, n), replace=False) if n > sample else np.arange(n)
        d, _ = self._tree.query(self._pts[idx], k=2)
        return float(np.median(d[:, 1]))

    def nearest_gap(self, points) -> np.ndarray:
        """Distance from each point to its nearest scan point (mm)."""
        q = as_points(points, "points", allow_empty=True) - self.centre
        return self._tree.query(q, k=1)[0] if len(q) else np.zeros(0)

    def query(self, points, *, chunk: int = 20000) -> CloudDistanceResult:
        """Distance of each point to the local surface model.

        Parameters
        ----------
        points : (n, 3) float
        chunk : int
            Queries fitted per vectorized block.
        """
        q_all = as_points(points, "points", allow_empty=True) - self.centre
        n = len(q_all)
        dist = np.empty(n); foot = np.empty((n, 3)); nrm = np.empty((n, 3)); rad = np.empty(n)
        spread = np.empty(n)
        for s in range(0, n, chunk):
            e = min(n, s + chunk)
            dist[s:e], foot[s:e], nrm[s:e], rad[s:e], spread[s:e] = self._fit(q_all[s:e])
        gap = self._tree.query(foot, k=1)[0] if n else np.zeros(0)
        return CloudDistanceResult(distance=dist, foot=foot + self.centre, normal=nrm,
                                   foot_gap=gap, neighbourhood_radius=rad, spread=spread, model=self.model,
                                   k=self.k)

    def _fit(self, q):
        dk, jj = self._tree.query(q, k=self.k)
        nb = self._pts[jj]                                   # (b, k, 3)
        c = nb.mean(1)
        X = nb - c[:, None, :]
        cov = np.einsum("bki,bkj->bij", X, X)
        lam, evec = np.linalg.eigh(cov)                      # ascending eigenvalues
        spread = lam[:, 1] / np.maximum(lam[:, 2], np.finfo(float).tiny)
        n = evec[:, :, 0]
        e1 = evec[:, :, 2]
        e2 = evec[:, :, 1]
        r = q - c
        hq = np.einsum("bi,bi->b", r, n)
        if self.model == "plane":
            return np.abs(hq), q - hq[:, None] * n, n, dk[:, -1], spread
        u = np.einsum("bki,bi->bk", X, e1)
        v = np.einsum("bki,bi->bk", X, e2)
        h = np.einsum("bki,bi->bk", X, n)
        # scale the tangent coordinates for conditioning
        sc = np.sqrt((u * u + v * v).mean(1)).clip(1e-300)[:, None]
        us, vs = u / sc, v / sc
        A = np.stack([np.ones_like(us), us, vs, us * us, us * vs, vs * vs], axis=2)   # (b, k, 6)
        AtA = np.einsum("bki,bkj->bij", A, A)
        Atb = np.einsum("bki,bk->bi", A, h)
        AtA += 1e-12 * np.trace(AtA, axis1=1, axis2=2)[:, None, None] * np.eye(6)
        coef = np.linalg.solve(AtA, Atb[..., None])[..., 0]
        uq = np.einsum("bi,bi->b", r, e1) / sc[:, 0]
        vq = np.einsum("bi,bi->b", r, e2) / sc[:, 0]
        H = coef[:, 0] + coef[:, 1] * uq + coef[:, 2] * vq + coef[:, 3] * uq ** 2 \
            + coef[:, 4] * uq * vq + coef[:, 5] * vq ** 2
        gu = (coef[:, 1] + 2 * coef[:, 3] * uq + coef[:, 4] * vq) / sc[:, 0]
        gv = (coef[:, 2] + coef[:, 4] * uq + 2 * coef[:, 5] * vq) / sc[:, 0]
        g2 = gu * gu + gv * gv
        dh = hq - H
        dist = np.abs(dh) / np.sqrt(1.0 + g2)
        # foot point: step back along the surface normal (-gu, -gv, 1)/sqrt(1+g2)
        nloc = (n - gu[:, None] * e1 - gv[:, None] * e2) / np.sqrt(1.0 + g2)[:, None]
        foot = q - (dh / np.sqrt(1.0 + g2))[:, None] * nloc
        return dist, foot, nloc, dk[:, -1], spread


def point_to_cloud_distance(points, surface_points, *, model: str = "quadric", k: int = 20) -> CloudDistanceResult:
    """Distance from ``points`` to the surface sampled by ``surface_points``.

    Parameters
    ----------
    points : (n, 3) float
    surface_points : (m, 3) float
    model : {"quadric", "plane"}
        The local surface model (see the module docstring for its error).
    k : int
        Neighbours per local fit.

    Returns
    -------
    CloudDistanceResult
    """
    return CloudSurface(surface_points, model=model, k=k).query(points)
