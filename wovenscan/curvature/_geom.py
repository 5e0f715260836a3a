"""Geometry helpers for the curvature estimators: normals, boundaries, areas, spacing.

All functions are vectorized (numpy / scipy.sparse); none loops over nodes.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree

from ..primitives import boundary_edges as mesh_boundary_edges  # noqa: F401 - used here and by estimators
from ..primitives import face_normals_areas, tangent_frames  # noqa: F401 - used here and by estimators


def mesh_vertex_normals(points: np.ndarray, faces: np.ndarray, closed: bool | None = None) -> np.ndarray:
    """Area-weighted vertex normals ``(n, 3)`` following the face winding.

    A closed mesh wound inward (negative signed volume) is flipped so that the normals
    point outward. Vertices without faces get the zero vector. ``closed`` (whether the
    mesh has no boundary edge) is computed when not given.
    """
    from . import _kernels

    n = len(points)
    P = np.ascontiguousarray(points, dtype=np.float64)
    F = np.ascontiguousarray(faces, dtype=np.int64)
    vn = _kernels.vertex_normals_faces(P, F, n)
    if closed is None:
        closed = len(mesh_boundary_edges(faces)) == 0
    if closed and _kernels.signed_volume(P, F) < 0:
        vn = -vn
    norm = np.linalg.norm(vn, axis=1)
    return vn / np.where(norm > 0, norm, 1.0)[:, None]


def mesh_boundary_vertices(faces: np.ndarray, n: int, edges: np.ndarray | None = None) -> np.ndarray:
    """Boolean mask ``(n,)`` of vertices on a boundary edge (or used by no face).

    ``edges``: the result of :func:`mesh_boundary_edges` when already computed.
    """
    mask = np.zeros(n, dtype=bool)
    be = mesh_boundary_edges(faces) if edges is None else edges
    mask[be.ravel()] = True
    used = np.zeros(n, dtype=bool)
    used[faces.ravel()] = True
    return mask | ~used


def mixed_voronoi_areas(points: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mixed Voronoi areas per vertex (Meyer et al. 2003) and the face cotangents.

    Returns
    -------
    area : (n,) float
        Voronoi area for non-obtuse triangles; for an obtuse triangle half its area goes
        to the obtuse vertex and a quarter to each other vertex.
    cot : (m, 3) float
        ``cot[f, k]`` is the cotangent of the angle of face ``f`` at its corner ``k``.

    Computed by a compiled loop over faces (:func:`._kernels.mixed_voronoi`);
    the vectorized version the tests compare it with is
    ``tests/_curvature_reference.py:mixed_voronoi_areas_numpy``.
    """
    from . import _kernels

    return _kernels.mixed_voronoi(np.ascontiguousarray(points, dtype=np.float64),
                                  np.ascontiguousarray(faces, dtype=np.int64), len(points))


def median_spacing(points: np.ndarray, tree: cKDTree | None = None) -> float:
    """Sampling spacing: the median nearest-neighbour distance (mm)."""
    tree = tree or cKDTree(points)
    d, _ = tree.query(points, k=2)
    d1 = d[:, 1]
    d1 = d1[np.isfinite(d1) & (d1 > 0)]
    return float(np.median(d1)) if d1.size else 0.0


def pca_normals(points: np.ndarray, tree: cKDTree, k: int = 16,
                idx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Unoriented PCA normals ``(n, 3)`` from k nearest neighbours, and their index array."""
    if idx is None:
        k = int(min(k, len(points)))
        _, idx = tree.query(points, k=k)
    nb = points[idx]  # (n, k, 3)
    d = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", d, d)
    _, vec = np.linalg.eigh(cov)
    return vec[:, :, 0].copy(), idx


def orient_normals(points: np.ndarray, normals: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """Orient unoriented normals consistently over a k-NN graph, then globally outward.

    The sign is propagated over a minimum spanning tree of the k-NN graph whose edge
    weight is ``1 - |n_i . n_j|`` (Hoppe et al. 1992); the parity of each node relative
    to its component's root is computed by pointer jumping (log-depth, vectorized).
    Each connected component is then flipped so that its normals point away from its
    centroid on average (outward for closed, convex-ish shapes).
    """
    n = len(points)
    idx = idx[:, : min(idx.shape[1], 9)]  # 8 nearest neighbours make the spanning graph
    k = idx.shape[1]
    rows = np.repeat(np.arange(n), k - 1)
    cols = idx[:, 1:].ravel()
    dots = np.einsum("ij,ij->i", normals[rows], normals[cols])
    w = 1.0 - np.abs(dots) + 1e-9
    g = sparse.coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
    g = g.maximum(g.T)
    mst = csgraph.minimum_spanning_tree(g)
    mst = mst + mst.T
    ncomp, labels = csgraph.connected_components(mst, directed=False)
    out = normals.copy()
    # one root per component
    roots = np.full(ncomp, -1)
    roots[labels[::-1]] = np.arange(n)[::-1]
    parent = np.full(n, -1)
    for r in roots:  # one BFS per connected component (few), each vectorized in C
        order, pred = csgraph.breadth_first_order(mst, r, directed=False, return_predecessors=True)
        parent[order] = pred[order]
        parent[r] = r
    parent[parent < 0] = np.arange(n)[parent < 0]
    # flip[i]: whether n_i must be flipped relative to its parent
    flip = np.einsum("ij,ij->i", normals, normals[parent]) < 0
    parity = flip.copy()
    anc = parent.copy()
    for _ in range(64):  # pointer jumping: parity to the root
        if np.all(anc[anc] == anc):
            break
        parity = parity ^ parity[anc]
        anc = anc[anc]
    out[parity] *= -1
    for c in range(ncomp):
        m = labels == c
        cen = points[m].mean(axis=0)
        if np.einsum("ij,ij->", out[m], points[m] - cen) < 0:
            out[m] *= -1
    return out


def cloud_boundary(points: np.ndarray, normals: np.ndarray, idx: np.ndarray,
                   offset_rel: float, dist: np.ndarray | None = None) -> np.ndarray:
    """Boundary flag of a point cloud by the neighbourhood-centroid offset test.

    A node is on the boundary when the tangential offset of its k-NN centroid exceeds
    ``offset_rel`` times the k-NN radius (about 0 inside, 4/(3 pi) = 0.42 on a straight
    edge for uniform sampling). ``dist`` are the k-NN distances (sorted, as from
    ``cKDTree.query``); without them the radius is recomputed.
    """
    k = idx.shape[1]
    cen = np.zeros_like(points)
    for c in range(k):  # k column gathers (k ~ 32), not a loop over nodes
        cen += points[idx[:, c]]
    off = cen / k - points
    if dist is None:
        rad = np.sqrt(np.max(np.sum((points[idx] - points[:, None, :]) ** 2, axis=2), axis=1))
    else:
        rad = dist[:, -1]
    off -= np.einsum("ij,ij->i", off, normals)[:, None] * normals
    return np.linalg.norm(off, axis=1) > offset_rel * np.where(rad > 0, rad, np.inf)


def cloud_areas(points: np.ndarray, tree: cKDTree, k: int = 12) -> np.ndarray:
    """Area weight per point of a cloud: ``pi d_k^2 / k`` from the k-th neighbour distance."""
    k = int(min(k + 1, len(points)))
    d, _ = tree.query(points, k=k)
    return np.pi * d[:, -1] ** 2 / max(k - 1, 1)


def voxel_subsample(points: np.ndarray, size: float) -> np.ndarray:
    """Indices of one point per voxel of edge ``size`` (the point nearest the voxel mean)."""
    key = np.floor((points - points.min(axis=0)) / size).astype(np.int64)
    dims = key.max(axis=0) + 1
    flat = key[:, 0] + dims[0] * (key[:, 1] + dims[1] * key[:, 2])
    _, inv = np.unique(flat, return_inverse=True)
    inv = inv.ravel()
    nv = inv.max() + 1
    cnt = np.bincount(inv, minlength=nv)
    mean = np.stack([np.bincount(inv, weights=points[:, k], minlength=nv) for k in range(3)], 1)
    mean /= cnt[:, None]
    d2 = np.sum((points - mean[inv]) ** 2, axis=1)
    order = np.lexsort((d2, inv))
    first = np.ones(len(order), dtype=bool)
    first[1:] = inv[order][1:] != inv[order][:-1]
    return np.sort(order[first])
