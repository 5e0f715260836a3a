"""Transfer of a solved shape between two meshes of the same prototype.

Used for mesh-level continuation: a rest shape solved on a coarse mesh is carried onto
a finer one as the start of its solve (the adaptive rest-shape stage of the pipeline,
and :func:`wovenscan.solver.rest_shape`).
"""

from __future__ import annotations

import numpy as np

from ..errors import GeometryError


def prolong(coarse, fine) -> np.ndarray:
    """The coarse sheet's shape carried onto the fine sheet's vertices, ``(n_fine, 3)``.

    Both sheets triangulate the same flat development (``face_uv`` per patch, the same
    patch frames at every ``h``); every fine vertex is located (by its patch and
    development coordinates ``meta["vertex_uv"]``) in a coarse triangle of the same
    patch, and the coarse vertices' 3D positions are interpolated linearly
    (barycentric weights; a vertex just outside every triangle, by round-off on the
    boundary, takes the nearest triangle's clamped weights). Exact for shapes that are
    affine in the development on every patch (e.g. the ``folded`` embedding).

    Parameters
    ----------
    coarse : SheetMesh
        Solved coarse sheet (its ``vertices`` are carried over).
    fine : SheetMesh
        Finer sheet of the same prototype (needs ``meta["vertex_patch"]`` and
        ``meta["vertex_uv"]``).

    Returns
    -------
    X : (n_fine, 3) float64
    """
    from scipy.spatial import cKDTree

    meta = fine.meta if isinstance(fine.meta, dict) else {}
    if "vertex_patch" not in meta or "vertex_uv" not in meta:
        raise GeometryError("prolong: the fine sheet has no vertex_patch/vertex_uv "
                            "in meta; cannot carry the coarse shape over")
    vp = np.asarray(meta["vertex_patch"], dtype=np.int64)
    vuv = np.asarray(meta["vertex_uv"], dtype=np.float64)
    Xc = np.asarray(coarse.vertices, dtype=np.float64)
    Fc, UVc, Pc = np.asarray(coarse.faces), np.asarray(coarse.face_uv), np.asarray(coarse.face_patch)
    out = np.full((len(vp), 3), np.nan)
    for p in np.unique(vp):
        q_idx = np.flatnonzero(vp == p)
        fs = np.flatnonzero(Pc == p)
        if not len(fs):
            raise GeometryError(f"prolong: patch {int(p)} of the fine sheet has no "
                                f"faces in the coarse sheet")
        T = UVc[fs]                                   # (k, 3, 2)
        tree = cKDTree(T.mean(1))
        kn = min(8, len(fs))
        _, cand = tree.query(vuv[q_idx], k=kn)
        cand = cand.reshape(len(q_idx), kn)           # (q, kn) local face ids
        A, B, C = T[cand, 0], T[cand, 1], T[cand, 2]  # (q, kn, 2)
        Q = vuv[q_idx][:, None, :]
        v0, v1, v2 = B - A, C - A, Q - A
        det = v0[..., 0] * v1[..., 1] - v0[..., 1] * v1[..., 0]
        det = np.where(np.abs(det) > 0, det, 1e-300)
        b1 = (v2[..., 0] * v1[..., 1] - v2[..., 1] * v1[..., 0]) / det
        b2 = (v0[..., 0] * v2[..., 1] - v0[..., 1] * v2[..., 0]) / det
        bary = np.stack([1.0 - b1 - b2, b1, b2], axis=-1)   # (q, kn, 3)
        best = np.argmax(bary.min(-1), axis=1)
        rows = np.arange(len(q_idx))
        w = np.clip(bary[rows, best], 0.0, None)
        w /= w.sum(1, keepdims=True)
        tri = Fc[fs[cand[rows, best]]]                # (q, 3) coarse vertex ids
        out[q_idx] = np.einsum("qk,qkd->qd", w, Xc[tri])
    return out
