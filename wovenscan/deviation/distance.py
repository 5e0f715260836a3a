"""Exact float64 point-to-triangle-mesh distances.

Algorithm
---------
*Closest point on one triangle*: Ericson's region test ("Real-Time Collision
Detection", 5.1.5), vectorized over (query, candidate triangle) pairs. The six dot
products of the textbook version are reduced to two per pair by precomputing
``|ab|^2``, ``|ac|^2`` and ``ab.ac`` per triangle; the distance itself is taken from the
difference vector ``p - closest`` (no expansion of a quadratic form, so no cancellation).
Degenerate triangles (zero area: repeated or collinear vertices) are handled as the
union of their three edges.

*Candidate search (exact, not heuristic)*: every triangle ``j`` has a centroid ``c_j``,
a bounding radius ``r_j = max_i |v_i - c_j|``, a unit normal ``n_j`` and a slab
half-thickness ``t_j = max_i |n_j . (v_i - c_j)|`` (zero up to rounding; it keeps slivers
safe). With ``h = n_j . (q - c_j)`` and ``rho = sqrt(|q - c_j|^2 - h^2)``,

    dist(q, T_j)^2 >= max(|h| - t_j, 0)^2 + max(rho - r_j, 0)^2 >= (|q - c_j| - r_j)^2.

Triangles are grouped into levels by radius (level ``L`` holds ``r_j <= R_L``); each
level has a :class:`scipy.spatial.cKDTree` of its centroids. For a query ``q``:

1. the ``k`` nearest centroids of the main level are fetched; the triangle of the
   nearest one gives an upper bound ``d`` on the distance;
2. every fetched triangle whose lower bound (above) is below ``d`` is tested exactly
   (``d`` shrinks);
3. the query is *resolved* for a level when the ``k``-th fetched centroid satisfies
   ``|q - c_(k)| - R_L >= d``: no unfetched triangle of that level can be closer.
   Unresolved queries fetch every centroid within ``d + R_L`` at once (a per-query
   ball; those fetched before are skipped), or, where that ball would be huge, more
   nearest neighbours until resolved; the other levels are searched the same way with
   the running ``d``.

A margin of ``1e-10`` times the bounding-box diagonal is added to every comparison, so
rounding in the tree distances can only add candidates, never drop the true one.

All work is done in coordinates centred on the mesh bounding box, so meshes placed at
1e6 mm keep their sub-micrometre precision.

Backends
--------
``backend="numba"`` (``"auto"`` above :data:`SMALL_MESH_FACES` triangles, whenever numba
is installed) replaces the
KD-tree candidate search above by a compiled bounding-volume hierarchy over the
triangles (:mod:`wovenscan.deviation._bvh`): per query, a depth-first traversal with
axis-aligned-box pruning (provable: the box contains the node's triangles; the same
margin) and the same exact Ericson test at the leaves, in the same centred coordinates,
run in parallel over queries. ``backend="numpy"`` is the vectorized numpy/cKDTree path
(``"auto"`` up to :data:`SMALL_MESH_FACES` triangles). Both return the same distances
(the same bits for the same face) and, on exact ties, the lowest face index, so the same
faces, closest points and barycentrics.

The BVH's kernels cost about 6 s CPU to compile on the first run after install; on a
small mesh the numpy path answers the queries of a scene (registration and deviation)
in well under a second (a demo corner of 2,400 triangles, 2·10⁴ queries: 92 ms against
17 ms), so ``"auto"`` takes it there and compiles nothing.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..errors import InputError
from ..validation import as_faces, as_points, check_choice

#: feature codes of :attr:`DistanceResult.feature`
FEATURE_FACE = 0
FEATURE_VERTEX_A, FEATURE_VERTEX_B, FEATURE_VERTEX_C = 1, 2, 3
FEATURE_EDGE_AB, FEATURE_EDGE_BC, FEATURE_EDGE_CA = 4, 5, 6
FEATURE_NAMES = ("face", "vertex0", "vertex1", "vertex2", "edge01", "edge12", "edge20")

#: relative margin (times the bounding-box diagonal) added to pruning comparisons
_MARGIN_REL = 1e-10
#: at most this many (query, neighbour) slots per KD fetch (bounds memory)
_PAIR_BUDGET = 1 << 18
#: unresolved queries whose ball is estimated to hold at most this many centroids are
#: resolved by one ball enumeration; larger ones keep growing their k-NN fetch
_BALL_MAX = 4096
#: triangles with ``|ab x ac|^2 <= _SLIVER * longest edge^4`` take the sliver path
_SLIVER = 1e-4
#: accepted values of ``backend``
BACKENDS = ("auto", "numba", "numpy")
#: ``backend="auto"`` uses the numpy path on meshes of at most this many triangles (its
#: per-query cost is 4-5x the BVH's, a few hundredths of a second for a scene's queries
#: on such a mesh, against ~6 s CPU to compile the BVH once;
#: ``pipelines/results/coldstart_profile.md``)
SMALL_MESH_FACES = 20000


def _resolve_backend(backend, n_faces: int):
    check_choice(backend, BACKENDS, "backend")
    if backend == "numpy" or (backend == "auto" and n_faces <= SMALL_MESH_FACES):
        return "numpy"
    try:
        import numba  # noqa: F401
    except ImportError:
        if backend == "numba":
            raise InputError("backend: 'numba' requested but numba is not installed "
                             "(pip install numba, or use backend='numpy')") from None
        return "numpy"
    return "numba"


@dataclass(frozen=True, eq=False)
class DistanceResult:
    """Closest points on a triangle mesh.

    Attributes
    ----------
    distance : (n,) float
        Unsigned Euclidean distance from each query point to the mesh (input units).
    closest : (n, 3) float
        Closest point on the mesh.
    face : (n,) int
        Index of the triangle holding the closest point (the lowest index on ties).
    barycentric : (n, 3) float
        Barycentric coordinates of ``closest`` in ``face`` (weights of its vertices
        0, 1, 2; they sum to one).
    feature : (n,) int8
        Where on the face the closest point lies: ``FEATURE_FACE`` (interior),
        ``FEATURE_VERTEX_*`` or ``FEATURE_EDGE_*`` (see ``FEATURE_NAMES``).
    pairs_tested : int
        Diagnostic: number of exact point-triangle tests done.
    levels : tuple of (int, float)
        Diagnostic: (number of triangles, radius bound) of each search level.
    """

    distance: np.ndarray
    closest: np.ndarray
    face: np.ndarray
    barycentric: np.ndarray
    feature: np.ndarray
    pairs_tested: int = 0
    levels: tuple = field(default=())


def closest_point_on_triangles(p, a, b, c):
    """Closest points on triangles ``(a, b, c)`` to points ``p`` (row by row).

    A plain (unoptimised) front end to the pair kernel, for tests and small problems.

    Parameters
    ----------
    p, a, b, c : (k, 3) float

    Returns
    -------
    closest : (k, 3) float
    distance : (k,) float
    barycentric : (k, 3) float
    feature : (k,) int8
    """
    p = np.asarray(p, np.float64).reshape(-1, 3)
    a = np.asarray(a, np.float64).reshape(-1, 3)
    b = np.asarray(b, np.float64).reshape(-1, 3)
    c = np.asarray(c, np.float64).reshape(-1, 3)
    ab, ac = b - a, c - a
    tri = _TriangleData.from_abc(a, ab, ac)
    d2, v, w, feat = _pair_kernel(p, np.arange(len(p)), tri)
    closest = a + v[:, None] * ab + w[:, None] * ac
    bary = np.stack([1.0 - v - w, v, w], axis=1)
    return closest, np.sqrt(d2), bary, feat


class _TriangleData:
    """Structure-of-arrays per-triangle data for the pair kernel (centred coords)."""

    __slots__ = ("ax", "ay", "az", "bx", "by", "bz", "cx", "cy", "cz",
                 "ab2", "ac2", "abac", "degenerate", "kind")

    @classmethod
    def from_abc(cls, a, ab, ac):
        t = cls()
        t.ax, t.ay, t.az = (np.ascontiguousarray(a[:, i]) for i in range(3))
        t.bx, t.by, t.bz = (np.ascontiguousarray(ab[:, i]) for i in range(3))
        t.cx, t.cy, t.cz = (np.ascontiguousarray(ac[:, i]) for i in range(3))
        # the same sums, in the same order, as the kernel's dot products: a query exactly
        # at a vertex then lands in that vertex's region with distance exactly zero
        t.ab2 = t.bx * t.bx + t.by * t.by + t.bz * t.bz
        t.ac2 = t.cx * t.cx + t.cy * t.cy + t.cz * t.cz
        t.abac = t.bx * t.cx + t.by * t.cy + t.bz * t.cz
        cross2 = np.einsum("ij,ij->i", *(2 * [np.cross(ab, ac)]))
        bc = ac - ab
        longest2 = np.maximum(np.maximum(t.ab2, t.ac2), np.einsum("ij,ij->i", bc, bc))
        # zero area relative to the longest edge (also catches all-equal vertices)
        t.degenerate = cross2 <= (1e-24 * longest2 * longest2)
        # kind: 0 regular, 1 sliver (twice the area below 1e-2 longest edge^2: Ericson's
        # barycentrics lose more than 1e-12 of the edge length there), 2 zero area
        t.kind = np.where(t.degenerate, 2, np.where(cross2 <= _SLIVER * longest2 * longest2,
                                                    1, 0)).astype(np.int8)
        return t


def _pair_kernel(p, tri_idx, tri: _TriangleData):
    """Squared distance and (v, w) barycentrics for pairs (p[i], triangle tri_idx[i]).

    Ericson's region test with the six dot products reduced to two. Returns
    ``(dist2, v, w, feature)`` with the closest point ``a + v*ab + w*ac``.
    """
    ax = tri.ax[tri_idx]; ay = tri.ay[tri_idx]; az = tri.az[tri_idx]
    bx = tri.bx[tri_idx]; by = tri.by[tri_idx]; bz = tri.bz[tri_idx]
    cx = tri.cx[tri_idx]; cy = tri.cy[tri_idx]; cz = tri.cz[tri_idx]
    ab2 = tri.ab2[tri_idx]; ac2 = tri.ac2[tri_idx]; abac = tri.abac[tri_idx]
    px = p[:, 0] - ax; py = p[:, 1] - ay; pz = p[:, 2] - az     # ap
    d1 = bx * px + by * py + bz * pz                              # ab.ap
    d2 = cx * px + cy * py + cz * pz                              # ac.ap
    d3 = d1 - ab2                                                 # ab.bp
    d4 = d2 - abac                                                # ac.bp
    d5 = d1 - abac                                                # ab.cp
    d6 = d2 - ac2                                                 # ac.cp
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    n = len(d1)
    feat = np.zeros(n, dtype=np.int8)
    denom = va + vb + vc
    with np.errstate(divide="ignore", invalid="ignore"):
        v = vb / denom
        w = vc / denom
        # apply Ericson's tests in reverse order so that earlier tests win
        e43 = d4 - d3
        e56 = d5 - d6
        m = (va <= 0) & (e43 >= 0) & (e56 >= 0)                  # edge BC
        if m.any():
            t = e43[m] / (e43[m] + e56[m])
            v[m] = 1.0 - t; w[m] = t; feat[m] = FEATURE_EDGE_BC
        m = (vb <= 0) & (d2 >= 0) & (d6 <= 0)                    # edge CA
        if m.any():
            v[m] = 0.0; w[m] = d2[m] / (d2[m] - d6[m]); feat[m] = FEATURE_EDGE_CA
        m = (d6 >= 0) & (d5 <= d6)                               # vertex C
        v[m] = 0.0; w[m] = 1.0; feat[m] = FEATURE_VERTEX_C
        m = (vc <= 0) & (d1 >= 0) & (d3 <= 0)                    # edge AB
        if m.any():
            v[m] = d1[m] / (d1[m] - d3[m]); w[m] = 0.0; feat[m] = FEATURE_EDGE_AB
        m = (d3 >= 0) & (d4 <= d3)                               # vertex B
        v[m] = 1.0; w[m] = 0.0; feat[m] = FEATURE_VERTEX_B
        m = (d1 <= 0) & (d2 <= 0)                                # vertex A
        v[m] = 0.0; w[m] = 0.0; feat[m] = FEATURE_VERTEX_A
    kind = tri.kind[tri_idx]
    bad = (kind == 2) | ((kind == 0) & (~np.isfinite(v) | ~np.isfinite(w)))
    if bad.any():
        v[bad], w[bad], feat[bad], _ = _degenerate_pairs(px[bad], py[bad], pz[bad],
                                                         bx[bad], by[bad], bz[bad],
                                                         cx[bad], cy[bad], cz[bad])
    sl = np.flatnonzero(kind == 1)
    inside = None
    if sl.size:
        v[sl], w[sl], feat[sl], d2s, inside = _sliver_pairs(px[sl], py[sl], pz[sl],
                                                            bx[sl], by[sl], bz[sl],
                                                            cx[sl], cy[sl], cz[sl])
    rx = px - v * bx - w * cx
    ry = py - v * by - w * cy
    rz = pz - v * bz - w * cz
    d2 = rx * rx + ry * ry + rz * rz
    if inside is not None:
        d2[sl[inside]] = d2s[inside]
    return d2, v, w, feat


def _sliver_pairs(px, py, pz, bx, by, bz, cx, cy, cz):
    """Slivers: the closest edge point or, when the plane projection falls inside, the
    interior point at the plane distance ``|ap.n| / |n|`` with cross-product
    barycentrics (the numpy twin of ``_bvh._sliver``: the same operations). Returns
    ``(v, w, feature, squared distance, interior mask)``."""
    v, w, feat, best = _degenerate_pairs(px, py, pz, bx, by, bz, cx, cy, cz)
    nx = by * cz - bz * cy
    ny = bz * cx - bx * cz
    nz = bx * cy - by * cx
    n2 = nx * nx + ny * ny + nz * nz
    with np.errstate(divide="ignore", invalid="ignore"):
        vi = ((py * cz - pz * cy) * nx + (pz * cx - px * cz) * ny + (px * cy - py * cx) * nz) / n2
        wi = ((by * pz - bz * py) * nx + (bz * px - bx * pz) * ny + (bx * py - by * px) * nz) / n2
        h = px * nx + py * ny + pz * nz
        d2 = h * h / n2
    inside = (n2 > 0) & (vi >= 0) & (wi >= 0) & (vi + wi <= 1) & (d2 < best)
    v[inside] = vi[inside]; w[inside] = wi[inside]; feat[inside] = FEATURE_FACE
    best[inside] = d2[inside]
    return v, w, feat, best, inside


def _degenerate_pairs(px, py, pz, bx, by, bz, cx, cy, cz):
    """Closest point on a zero-area triangle = closest point on its three edges."""
    ap = np.stack([px, py, pz], 1)
    ab = np.stack([bx, by, bz], 1)
    ac = np.stack([cx, cy, cz], 1)
    best = np.full(len(px), np.inf)
    v = np.zeros(len(px)); w = np.zeros(len(px)); feat = np.zeros(len(px), np.int8)
    # segments in (v, w) parametrisation: start + t * dir
    segs = ((np.zeros_like(ab), ab, (0.0, 0.0), (1.0, 0.0), FEATURE_EDGE_AB),
            (ab, ac - ab, (1.0, 0.0), (-1.0, 1.0), FEATURE_EDGE_BC),
            (ac, -ac, (0.0, 1.0), (0.0, -1.0), FEATURE_EDGE_CA))
    for s0, sd, (v0, w0), (dv, dw), code in segs:
        len2 = np.einsum("ij,ij->i", sd, sd)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.einsum("ij,ij->i", ap - s0, sd) / len2
        t = np.where(len2 > 0, np.clip(t, 0.0, 1.0), 0.0)
        r = ap - s0 - t[:, None] * sd
        d2 = np.einsum("ij,ij->i", r, r)
        take = d2 < best
        best[take] = d2[take]
        v[take] = v0 + t[take] * dv
        w[take] = w0 + t[take] * dw
        f = np.full(take.sum(), code, np.int8)
        f[t[take] == 0.0] = {FEATURE_EDGE_AB: FEATURE_VERTEX_A, FEATURE_EDGE_BC: FEATURE_VERTEX_B,
                             FEATURE_EDGE_CA: FEATURE_VERTEX_C}[code]
        f[t[take] == 1.0] = {FEATURE_EDGE_AB: FEATURE_VERTEX_B, FEATURE_EDGE_BC: FEATURE_VERTEX_C,
                             FEATURE_EDGE_CA: FEATURE_VERTEX_A}[code]
        feat[take] = f
    return v, w, feat, best


@dataclass
class _Level:
    """Triangles of one radius level: ids, bounds and the centroid KD-tree."""

    ids: np.ndarray
    rmax: float
    tree: object
    cen: np.ndarray
    rad: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    nz: np.ndarray
    nc: np.ndarray
    slab: np.ndarray


class MeshDistance:
    """A reusable exact distance index over one triangle mesh.

    Parameters
    ----------
    vertices : (nv, 3) float
    faces : (m, 3) int
        At least one triangle.
    leafsize : int
        Leaf size of the centroid KD-trees (``numpy`` backend).
    backend : {"auto", "numba", "numpy"}
        ``"numba"``: compiled BVH traversal (see the module docstring); ``"numpy"``:
        vectorized cKDTree candidate search; ``"auto"`` (default): numpy up to
        :data:`SMALL_MESH_FACES` triangles, else numba when installed. All give the same
        exact distances, faces and closest points.
    bvh_width : {4, 2}
        Branching of the traversed BVH (``numba`` backend): 4 (default) collapses the
        binary tree into 4-wide nodes; 2 traverses the binary tree itself. Both give the
        same bits; 4 is faster (``pipelines/results/distance.md``).

    Examples
    --------
    >>> idx = MeshDistance(vertices, faces)          # doctest: +SKIP
    >>> res = idx.query(points)                      # doctest: +SKIP
    """

    def __init__(self, vertices, faces, *, leafsize: int = 16, backend: str = "auto",
                 bvh_width: int = 4):
        check_choice(bvh_width, (4, 2), "bvh_width")
        self.bvh_width = int(bvh_width)
        v = as_points(vertices, "vertices")
        f = as_faces(faces, len(v), "faces")
        if len(f) == 0:
            raise InputError("faces: the mesh has no triangles")
        self.backend = _resolve_backend(backend, len(f))
        lo, hi = v[f.ravel()].min(0), v[f.ravel()].max(0)
        self.centre = 0.5 * (lo + hi)
        self.diagonal = float(np.linalg.norm(hi - lo))
        self.margin = _MARGIN_REL * max(self.diagonal, np.finfo(float).tiny)
        vc = v - self.centre
        a, b, c = vc[f[:, 0]], vc[f[:, 1]], vc[f[:, 2]]
        self.n_faces = len(f)
        self._tri = _TriangleData.from_abc(a, b - a, c - a)
        self._levels = []
        if self.backend == "numba":
            self._build_bvh(a, b, c)
            return
        cen = (a + b + c) / 3.0
        rad = np.sqrt(np.max(np.stack([((a - cen) ** 2).sum(1), ((b - cen) ** 2).sum(1),
                                       ((c - cen) ** 2).sum(1)]), axis=0))
        self._radius = rad
        # unit normals and the slab half-thickness of each triangle about its plane
        # through the centroid (rounding / slivers): the pruning bound stays valid
        nrm = np.cross(b - a, c - a)
        nn = np.linalg.norm(nrm, axis=1)
        ok = nn > 0
        nrm[ok] /= nn[ok, None]
        nrm[~ok] = 0.0
        slab = np.max(np.abs(np.stack([((a - cen) * nrm).sum(1), ((b - cen) * nrm).sum(1),
                                       ((c - cen) * nrm).sum(1)])), axis=0)
        # levels: r <= 2*median, then factors of 4
        med = float(np.median(rad))
        bound = 2.0 * med if med > 0 else float(rad.max())
        order_levels = []
        remaining = np.ones(len(rad), bool)
        while remaining.any():
            sel = remaining & (rad <= bound)
            if sel.any():
                ids = np.flatnonzero(sel)
                order_levels.append((ids, float(rad[ids].max())))
                remaining &= ~sel
            bound = bound * 4.0 if bound > 0 else float(rad.max())
        self._levels = []
        for ids, rmax in order_levels:
            tree = cKDTree(cen[ids], leafsize=leafsize, balanced_tree=False, compact_nodes=False) \
                if len(ids) > 16 else None
            lv = _Level(ids=ids, rmax=rmax, tree=tree, cen=cen[ids], rad=rad[ids],
                        nx=np.ascontiguousarray(nrm[ids, 0]), ny=np.ascontiguousarray(nrm[ids, 1]),
                        nz=np.ascontiguousarray(nrm[ids, 2]),
                        nc=np.einsum("ij,ij->i", nrm[ids], cen[ids]), slab=slab[ids])
            self._levels.append(lv)

    def _build_bvh(self, a, b, c):
        from . import _bvh
        lo = np.minimum(np.minimum(a, b), c)
        hi = np.maximum(np.maximum(a, b), c)
        cen = (a + b + c) / 3.0
        box, first, count, perm = _bvh.build(lo, hi, cen, _bvh.LEAF_SIZE)
        t = self._tri
        T = np.stack([t.ax, t.ay, t.az, t.bx, t.by, t.bz, t.cx, t.cy, t.cz,
                      t.ab2, t.ac2, t.abac], axis=1)
        self._bvh = (box, first, count, perm, np.ascontiguousarray(T[perm]),
                     np.ascontiguousarray(t.kind[perm]), np.ascontiguousarray(T[:, :9]))
        self._wide = _bvh.build_wide(box, first, count) if self.bvh_width == 4 else None

    @property
    def levels(self) -> tuple:
        """(number of triangles, radius bound) of each KD search level (``numpy``
        backend; empty for ``numba``)."""
        return tuple((len(lv.ids), lv.rmax) for lv in self._levels)

    @property
    def n_bvh_nodes(self) -> int:
        """Number of BVH nodes (``numba`` backend; 0 for ``numpy``)."""
        return len(self._bvh[0]) if self.backend == "numba" else 0

    def query(self, points, *, chunk: int = 8192, k: int = 8, workers: int = 1) -> DistanceResult:
        """Exact closest points for ``points``.

        Parameters
        ----------
        points : (n, 3) float
        chunk : int
            Queries processed per vectorized block (memory ~ ``chunk * k`` pairs;
            ``numpy`` backend).
        k : int
            Initial number of centroid neighbours fetched per query (``numpy`` backend).
        workers : int
            Threads: for the compiled traversal (``numba``) or the KD-tree queries
            (``numpy``); ``-1``: all cores.

        Returns
        -------
        DistanceResult
        """
        from .._parallel import check_workers

        pts = as_points(points, "points", allow_empty=True)
        workers = check_workers(workers)
        if self.backend == "numba":
            return self._query_numba(pts, workers)
        n = len(pts)
        d2 = np.empty(n)
        face = np.empty(n, np.int64)
        v = np.empty(n)
        w = np.empty(n)
        feat = np.empty(n, np.int8)
        pairs = 0
        q_all = pts - self.centre
        # visit queries in spatial order (coarse grid cells): KD-tree traversals and
        # triangle gathers of neighbouring queries then share cache lines
        order = None
        if n > chunk:
            cell = max(self.diagonal / 64.0, np.finfo(float).tiny)
            key = np.floor((q_all - q_all.min(0)) / cell).astype(np.int64).clip(0, 1 << 20)
            order = np.lexsort((key[:, 2], key[:, 1], key[:, 0]))
            q_all = q_all[order]
        for s in range(0, n, chunk):
            e = min(n, s + chunk)
            out = self._query_block(q_all[s:e], k, workers)
            d2[s:e], face[s:e], v[s:e], w[s:e], feat[s:e], np_ = out
            pairs += np_
        if order is not None:
            inv = np.empty_like(order)
            inv[order] = np.arange(n)
            d2, face, v, w, feat = d2[inv], face[inv], v[inv], w[inv], feat[inv]
        return self._result(d2, face, v, w, feat, pairs)

    def _result(self, d2, face, v, w, feat, pairs):
        t = self._tri
        closest = np.stack([t.ax[face] + v * t.bx[face] + w * t.cx[face],
                            t.ay[face] + v * t.by[face] + w * t.cy[face],
                            t.az[face] + v * t.bz[face] + w * t.cz[face]], axis=1) + self.centre
        bary = np.stack([1.0 - v - w, v, w], axis=1)
        return DistanceResult(distance=np.sqrt(d2), closest=closest, face=face, barycentric=bary,
                              feature=feat, pairs_tested=int(pairs), levels=self.levels)

    def _query_numba(self, pts, workers):
        from .._parallel import num_threads
        from . import _bvh
        n = len(pts)
        nthreads = num_threads(workers)
        if n == 0:
            z = np.empty(0)
            return self._result(z, np.empty(0, np.int64), z, z, np.empty(0, np.int8), 0)
        box, first, count, perm, T, deg, tri = self._bvh
        pts = np.ascontiguousarray(pts, dtype=np.float64)
        if n > _bvh.BLOCK:
            # visit queries along a Morton curve of their bounding box: neighbouring
            # queries share tree nodes in cache and warm-start each other
            lo, hi = _bvh.bounds(pts)
            ext = float((hi - lo).max())
            scale = 1023.0 / ext if ext > 0 else 0.0
            order = np.argsort(_bvh.morton_codes(pts, lo, scale))
        else:
            order = np.arange(n)
        if self._wide is not None:
            WB, WC = self._wide
            dist, face, closest, bary, feat, pairs = _bvh.query_wide(
                _bvh.gather(pts, order), self.centre, order, WB, WC, perm, T, deg, tri,
                self.margin, _bvh.BLOCK, threads=nthreads)
        else:
            dist, face, closest, bary, feat, pairs = _bvh.query(
                pts, self.centre, order, box, first, count, perm, T, deg, tri,
                self.margin, _bvh.BLOCK, threads=nthreads)
        return DistanceResult(distance=dist, closest=closest, face=face, barycentric=bary,
                              feature=feat, pairs_tested=int(pairs.sum()), levels=self.levels)

    # -- internals ----------------------------------------------------------------
    def _test(self, q, active, r, col, fj, ncols, best):
        """Exact tests of pairs (q[active[r]], face fj); keep each query's best in ``best``.

        ``(r, col)`` locate the pairs in a dense (len(active), ncols) layout, which turns
        the per-query minimum into one ``argmin``; on exact ties the lowest face index
        wins, as in the numba backend (so both return the same face and closest point).
        """
        qi = active[r]
        d2, v, w, feat = _pair_kernel(q[qi], fj, self._tri)
        if ncols > 1:
            dense = np.full((len(active), ncols), np.inf)
            dense[r, col] = d2
            pidx = np.zeros((len(active), ncols), np.int64)
            pidx[r, col] = np.arange(len(d2))
            rows = np.arange(len(active))
            am = np.argmin(dense, axis=1)
            low = dense[rows, am]
            tied = np.flatnonzero(np.isfinite(low) & ((dense == low[:, None]).sum(1) > 1))
            if tied.size:  # among the tied columns, the lowest face
                fdense = np.full((len(tied), ncols), np.iinfo(np.int64).max)
                at = dense[tied] == low[tied, None]
                fdense[at] = fj[pidx[tied][at]]
                am[tied] = np.argmin(fdense, axis=1)
            sel = pidx[rows, am][np.isfinite(low)]
        else:
            sel = np.arange(len(d2))
        self._keep_better(best, qi[sel], fj[sel], d2[sel], v[sel], w[sel], feat[sel])
        return len(d2)

    @staticmethod
    def _keep_better(best, qs, fs, d2, v, w, feat) -> None:
        """Store the candidates (one per query ``qs``) that beat the query's best so far:
        a smaller distance, or the same distance on a lower face index."""
        bd2, bface, bv, bw, bfeat = best
        better = (d2 < bd2[qs]) | ((d2 == bd2[qs]) & (fs < bface[qs]))
        qs = qs[better]
        bd2[qs] = d2[better]; bface[qs] = fs[better]; bv[qs] = v[better]; bw[qs] = w[better]
        bfeat[qs] = feat[better]

    def _lower_bound(self, lv, qa, j, dc):
        """Lower bound on dist(q, T_j): the triangle lies in the slab |n.(x - c)| <= slab
        and in the ball |x - c| <= r, so dist^2 >= max(|h| - slab, 0)^2 + max(rho - r, 0)^2
        with h the normal and rho the tangential offset of q from the centroid c."""
        h = qa[:, 0:1] * lv.nx[j] + qa[:, 1:2] * lv.ny[j] + qa[:, 2:3] * lv.nz[j] - lv.nc[j]
        # rho^2 = dc^2 - h^2 cancels when q is far along the normal: lower it by a
        # generous bound on its rounding error so that rho is never overestimated
        slack = 1e-14 * (dc + self.diagonal) ** 2
        rho = np.sqrt(np.maximum(dc * dc - h * h - slack, 0.0))
        hn = np.maximum(np.abs(h) - lv.slab[j], 0.0)
        g = np.maximum(rho - lv.rad[j], 0.0)
        return np.sqrt(hn * hn + g * g)

    def _search(self, q, active, lv, kk, first, skip_below, workers, best):
        """One KD fetch of ``kk`` centroids for queries ``active``; exact tests of the
        candidates that survive the bound and were not fetched before (centroid distance
        below ``skip_below``). Returns (pairs tested, unresolved mask, k-th distance)."""
        margin = self.margin
        pairs = 0
        qa = q[active]
        if first:
            dc, jj = lv.tree.query(qa, k=kk, workers=workers)
        else:
            # one scalar bound for the block (cKDTree takes no per-query bound);
            # the per-query test below is what decides
            ub = float(np.sqrt(best[0][active]).max() + lv.rmax + 2 * margin)
            dc, jj = lv.tree.query(qa, k=kk, distance_upper_bound=ub, workers=workers)
        dc = dc.reshape(len(active), kk)
        jj = jj.reshape(len(active), kk)
        found = np.isfinite(dc)
        if first:
            # the nearest centroid's triangle gives the first upper bound
            pairs += self._test(q, active, np.arange(len(active)), np.zeros(len(active), np.int64),
                                lv.ids[jj[:, 0]], 1, best)
        cur = np.sqrt(best[0][active])
        jsafe = np.where(found, jj, 0)
        dcs = np.where(found, dc, 0.0)
        cand = found & (self._lower_bound(lv, qa, jsafe, dcs) - margin < cur[:, None])
        if first:
            cand[:, 0] = False
        if skip_below is not None:
            cand &= dc >= skip_below[:, None]
        r, col = np.nonzero(cand)
        if r.size:
            pairs += self._test(q, active, r, col, lv.ids[jj[r, col]], kk, best)
        cur = np.sqrt(best[0][active])
        unresolved = found[:, -1] & (dc[:, -1] - lv.rmax - margin < cur)
        # neighbours needed to resolve, assuming surface-like (2D) centroid density
        need = kk * ((cur + lv.rmax) / np.maximum(dc[:, -1], 1e-300)) ** 2
        return pairs, unresolved, dc[:, -1], need

    def _ball_search(self, q, active, lv, skip_below, workers, best):
        """Exact enumeration for unresolved queries: every centroid within
        ``d + R_L`` (a per-query ball) that was not fetched before is bounded and, if it
        survives, tested. Resolves the queries for this level in one tree traversal."""
        margin = self.margin
        qa = q[active]
        cur = np.sqrt(best[0][active])
        lists = lv.tree.query_ball_point(qa, cur + lv.rmax + 2 * margin, workers=workers)
        lens = np.fromiter(map(len, lists), np.int64, len(lists))
        total = int(lens.sum())
        if total == 0:
            return 0
        j = np.fromiter(itertools.chain.from_iterable(lists), np.int64, total)
        rows = np.repeat(np.arange(len(active)), lens)
        d = qa[rows] - lv.cen[j]
        dc = np.sqrt(np.einsum("ij,ij->i", d, d))
        keep = dc >= skip_below[rows] - margin      # ties at the k-th distance: retest
        rows, j, dc = rows[keep], j[keep], dc[keep]
        lb = self._lower_bound(lv, qa[rows], j[:, None], dc[:, None])[:, 0]
        keep = lb - margin < cur[rows]
        rows, j = rows[keep], j[keep]
        if rows.size == 0:
            return 0
        return self._test_sparse(q, active[rows], lv.ids[j], best)

    def _test_sparse(self, q, qi, fj, best):
        """Exact tests of pairs (q[qi], face fj), any number per query; keep the best
        (ties: the lowest face)."""
        d2, v, w, feat = _pair_kernel(q[qi], fj, self._tri)
        order = np.lexsort((fj, d2, qi))
        qs = qi[order]
        first = np.ones(len(qs), bool)
        first[1:] = qs[1:] != qs[:-1]
        sel = order[first]
        self._keep_better(best, qi[sel], fj[sel], d2[sel], v[sel], w[sel], feat[sel])
        return len(d2)

    def _query_block(self, q, k, workers):
        nq = len(q)
        best = (np.full(nq, np.inf), np.full(nq, np.iinfo(np.int64).max), np.zeros(nq),
                np.zeros(nq), np.zeros(nq, np.int8))
        pairs = 0
        margin = self.margin
        for li, lv in enumerate(self._levels):
            ids = lv.ids
            if lv.tree is None:                    # a few triangles: test all pairs
                r = np.repeat(np.arange(nq), len(ids))
                col = np.tile(np.arange(len(ids)), nq)
                fj = ids[col]
                if li > 0:
                    dc = np.sqrt(((q[r] - lv.cen[col]) ** 2).sum(1))
                    keep = dc - lv.rad[col] - margin < np.sqrt(best[0][r])
                    r, col, fj = r[keep], col[keep], fj[keep]
                pairs += self._test(q, np.arange(nq), r, col, fj, len(ids), best)
                continue
            kk = min(k, len(ids))
            active = np.arange(nq)
            skip = None
            first = li == 0
            while active.size:
                step = max(1, _PAIR_BUDGET // kk)
                unresolved, lasts, needs = [], [], []
                for s0 in range(0, active.size, step):
                    sub = active[s0:s0 + step]
                    sk = None if skip is None else skip[s0:s0 + step]
                    pairs_sub, unres, last, need = self._search(q, sub, lv, kk, first, sk, workers, best)
                    pairs += pairs_sub
                    unresolved.append(sub[unres])
                    lasts.append(last[unres])
                    needs.append(need[unres])
                first = False
                if kk >= len(ids):
                    break
                active = np.concatenate(unresolved)
                skip = np.concatenate(lasts)
                need = np.concatenate(needs)
                # queries whose ball is of modest size: one exact ball enumeration
                ball = need <= _BALL_MAX
                if ball.any():
                    ba, bs, bn = active[ball], skip[ball], need[ball]
                    csum = np.cumsum(bn)
                    starts = np.searchsorted(csum, np.arange(0, csum[-1], _PAIR_BUDGET), side="right")
                    bounds = np.unique(np.concatenate([[0], starts, [len(ba)]]))
                    for s0, s1 in zip(bounds[:-1], bounds[1:]):
                        pairs += self._ball_search(q, ba[s0:s1], lv, bs[s0:s1], workers, best)
                active, skip, need = active[~ball], skip[~ball], need[~ball]
                if active.size:
                    kk = min(int(np.clip(1.25 * need.max(), 2 * kk, 16 * kk)), len(ids))
        bd2, bface, bv, bw, bfeat = best
        return bd2, bface, bv, bw, bfeat, pairs


def point_to_mesh_distance(points, vertices, faces, *, chunk: int = 8192, workers: int = 1,
                           backend: str = "auto") -> DistanceResult:
    """Exact float64 distances from points to a triangle mesh.

    Parameters
    ----------
    points : (n, 3) float
        Query points.
    vertices : (nv, 3) float
    faces : (m, 3) int
    chunk : int
        Queries per vectorized block (``numpy`` backend).
    workers : int
        Threads (``-1``: all cores).
    backend : {"auto", "numba", "numpy"}
        See :class:`MeshDistance`.

    Returns
    -------
    DistanceResult
        Distances, closest points, face ids, barycentrics and feature codes.

    Notes
    -----
    Exact up to float64 rounding: the candidate search prunes only triangles that
    provably cannot be closer (see the module docstring). Never a nearest-vertex
    approximation.
    """
    return MeshDistance(vertices, faces, backend=backend).query(points, chunk=chunk, workers=workers)
