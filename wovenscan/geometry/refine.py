"""Uniform refinement of a sheet mesh: every triangle split into four at edge midpoints.

The rest metric stays exact (midpoints of each face's development coordinates), the
tags are inherited, ribbon-line edges and seams are split in two, the Euler
characteristic is kept and every edge length is halved. New vertices of a corner mesh
are placed on the corner's start surface (cone / saddle / folded) at their development
position; otherwise at the midpoint of their edge.
"""

from __future__ import annotations

import math

import numpy as np

from .sheet import SheetMesh

_STALE = ("seam_vertices", "boundary_edges", "n5b8", "seam_tips", "patch_far_corners")


def mesh_edges(faces: np.ndarray):
    """Unique sorted edges ``(k, 2)`` and, per face corner pair (0-1, 1-2, 2-0), the edge id
    ``(m, 3)``."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.sort(e, axis=1)
    ue, inv = np.unique(e, axis=0, return_inverse=True)
    return ue, inv.reshape(3, -1).T


def refine(sheet: SheetMesh) -> SheetMesh:
    """Return ``sheet`` with every face split into four (h halves, topology kept)."""
    f = sheet.faces
    n = sheet.n_vertices
    ue, fe = mesh_edges(f)
    mid = n + fe                     # (m, 3): midpoint ids of edges 01, 12, 20
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    ab, bc, ca = mid[:, 0], mid[:, 1], mid[:, 2]
    faces = np.stack([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
                      np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)], axis=1).reshape(-1, 3)
    uv = sheet.face_uv
    uab, ubc, uca = (uv[:, 0] + uv[:, 1]) / 2, (uv[:, 1] + uv[:, 2]) / 2, (uv[:, 2] + uv[:, 0]) / 2
    face_uv = np.stack([np.stack([uv[:, 0], uab, uca], 1), np.stack([uab, uv[:, 1], ubc], 1),
                        np.stack([uca, ubc, uv[:, 2]], 1), np.stack([uab, ubc, uca], 1)],
                       axis=1).reshape(-1, 3, 2)
    rep = lambda x: np.repeat(x, 4, axis=0)  # noqa: E731
    # new vertices: midpoint in 3D, or on the corner's start surface
    X = np.concatenate([sheet.vertices, 0.5 * (sheet.vertices[ue[:, 0]] + sheet.vertices[ue[:, 1]])])
    meta = {k: v for k, v in sheet.meta.items() if k not in _STALE}
    # one (face, corner pair) per edge gives each new vertex a patch frame
    first = np.full(len(ue), -1, dtype=np.int64)
    fid = np.repeat(np.arange(len(f)), 3)
    first[fe.ravel()[::-1]] = fid[::-1]
    slot = np.empty(len(ue), dtype=np.int64)
    slot[fe.ravel()[::-1]] = np.tile([0, 1, 2], len(f))[::-1]
    new_uv = np.stack([uab, ubc, uca], axis=1)[first, slot]
    new_patch = sheet.face_patch[first]
    if "vertex_uv" in meta and "vertex_patch" in meta:
        meta["vertex_uv"] = np.concatenate([np.asarray(meta["vertex_uv"]), new_uv])
        meta["vertex_patch"] = np.concatenate([np.asarray(meta["vertex_patch"]), new_patch])
    if meta.get("kind") == "corner":
        X = _reembed(meta, X, n, new_patch, new_uv)
    rl = sheet.ribbon_line_edges
    if len(rl):
        eid = _edge_ids(ue, rl)
        rl = np.concatenate([np.stack([rl[:, 0], n + eid], 1), np.stack([n + eid, rl[:, 1]], 1)])
    if meta.get("h") is not None:
        meta["h"] = meta["h"] / 2
    meta["refined"] = int(meta.get("refined", 0)) + 1
    meta["n_vertices"], meta["n_faces"] = len(X), len(faces)
    if "face_counts" in meta:
        meta["face_counts"] = {k: 4 * v for k, v in meta["face_counts"].items()}
    return SheetMesh(vertices=X, faces=faces, face_uv=face_uv, face_patch=rep(sheet.face_patch),
                     face_region=rep(sheet.face_region), ribbon_line_edges=rl, centre=sheet.centre,
                     pins=sheet.pins, thickness=sheet.thickness, woven=sheet.woven, lbar=sheet.lbar,
                     meta=meta,
                     face_ribbons=None if sheet.face_ribbons is None else rep(sheet.face_ribbons))


def _edge_ids(ue, pairs):
    pairs = np.sort(pairs, axis=1)
    key = ue[:, 0] * (ue.max() + 1) + ue[:, 1]
    q = pairs[:, 0] * (ue.max() + 1) + pairs[:, 1]
    order = np.argsort(key)
    return order[np.searchsorted(key[order], q)]


def _reembed(meta, X, n, patch, uv):
    from .embed import ConeCurve, embed_polar
    from .mesh import _folded_points, patch_angle

    emb = meta.get("embedding") or {}
    N = int(meta["n"])
    if emb.get("kind") == "folded":
        X[n:] = _folded_points(N, patch, uv)
    elif emb.get("kind") in ("cone", "flat", "saddle"):
        curve = ConeCurve(kind=emb["kind"], theta_total=math.radians(emb["sector_angle_deg"]),
                          c=emb["c"], A=emb["wave_amplitude"], k=emb["k"],
                          eps=emb["symmetry_breaking"], psi=emb["phase"])
        alpha = np.array([patch_angle(N, p) for p in range(N)])
        r = np.hypot(uv[:, 0], uv[:, 1])
        th = alpha[patch] + np.arctan2(uv[:, 1], uv[:, 0])
        X[n:] = embed_polar(r, th, curve)
        meta["vertex_r"] = np.concatenate([np.asarray(meta["vertex_r"]), r])
        meta["vertex_theta"] = np.concatenate([np.asarray(meta["vertex_theta"]), th])
    return X
