"""Structured, ribbon-aligned meshing of a Bi_n corner.

Every seam ``s`` gets one 1D grid on ``[0, L_s]`` whose breakpoints are the seam's ends,
the edges and centrelines of its ribbon group (so every ribbon, spacing and crossing
centre is resolved), each interval split evenly into ``ceil(length / h)`` pieces.
Patch ``p`` is the tensor grid (seam ``p``'s grid along ``u``) x (seam ``p-1``'s grid
along ``v``); so the two patches sharing a seam use the same nodes on it (same vertex
ids), and the centre vertex (id 0) is shared by all n patches. Each grid cell is split
into two triangles (``element="tri"``) or into four around a centre node
(``element="n5b8"``, the N5B8 panel of MERLIN2). All of it is numpy index arithmetic,
no loop per node or element (only one per patch, n <= 8).

Global vertex numbering: 0 = centre; then the nodes of seam 0, 1, ..., n-1 (without
the centre, ordered from the centre outwards); then the interior nodes of patch 0, 1,
...; then (n5b8) the panel centre nodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import GeometryError, InputError
from ..validation import check_choice, check_positive
from .corner import Corner
from .embed import cone_curve, embed_polar
from .ribbons import ribbon_layout, ribbon_offsets, top_is_v_runner
from .sheet import REGION_GAP, REGION_OVERLAP, REGION_SINGLE, SheetMesh

_SNAP_RTOL = 1e-9


@dataclass(frozen=True, eq=False)
class SeamGrid:
    """1D grid along one seam.

    Attributes
    ----------
    x : (N,) float
        Node positions from the centre (``x[0] = 0``, ``x[-1] = L``).
    centre_idx : (count,) int
        Node index of every ribbon centreline (``-1`` where it lies beyond the seam).
    line_idx : (q,) int
        Node indices of the lines between neighbouring parallel ribbons (dense weave).
    """

    x: np.ndarray
    centre_idx: np.ndarray
    line_idx: np.ndarray


def seam_grid(length: float, group, h: float, centrelines: bool = True) -> SeamGrid:
    """Ribbon-aligned 1D grid on ``[0, length]`` with spacing at most ``h``; with
    ``centrelines=False`` only the ribbon edges are breakpoints (a ribbon-scale grid:
    one cell per ribbon width at ``h`` = the width)."""
    L = float(length)
    tol = _SNAP_RTOL * L
    e = group.edges()
    c = group.centres()
    bp = np.concatenate([[0.0, L], e.ravel(), c if centrelines else []])
    bp = np.where(np.abs(bp - L) <= tol, L, bp)
    bp = np.unique(bp[bp <= L])
    keep = np.concatenate([[True], np.diff(bp) > tol])
    bp = bp[keep]
    bp[-1] = L
    d = np.diff(bp)
    m = np.maximum(1, np.ceil(d / h * (1 - 1e-12)).astype(np.int64))
    start = np.concatenate([[0], np.cumsum(m)[:-1]])
    rep = np.repeat(np.arange(len(d)), m)
    local = np.arange(int(m.sum())) - start[rep]
    x = np.concatenate([bp[rep] + d[rep] * (local / m[rep]), [L]])

    def node_of(pos):
        pos = np.asarray(pos, dtype=np.float64)
        i = np.clip(np.searchsorted(x, pos), 0, len(x) - 1)
        i0 = np.clip(i - 1, 0, len(x) - 1)
        best = np.where(np.abs(x[i0] - pos) < np.abs(x[i] - pos), i0, i)
        return np.where(pos <= L + tol, best, -1)

    cidx = node_of(c)
    if group.gap <= tol and group.count > 1:
        lines = e[:-1, 1]
        lines = lines[lines < L - tol]
        lidx = node_of(lines)
    else:
        lidx = np.zeros(0, dtype=np.int64)
    return SeamGrid(x=x, centre_idx=cidx.astype(np.int64), line_idx=lidx.astype(np.int64))


def patch_angle(n: int, p: int) -> float:
    """Polar angle of patch ``p``'s ``u`` axis in the corner's development (rad).

    Patch p occupies polar angles ``[alpha_p, alpha_p + pi/2]`` with
    ``alpha_p = ((n - p) mod n) * pi/2``; its ``u`` axis (seam p) coincides with patch
    p+1's ``v`` axis. The development is cut along seam 0 (angles 0 and n*pi/2).
    """
    return ((n - p) % n) * math.pi / 2


@dataclass(frozen=True, eq=False)
class _Grid:
    """Everything the structured mesher produces (internal)."""

    corner: Corner
    grids: list
    ids: list            # per patch (Nu, Nv) vertex ids
    vert_patch: np.ndarray
    vert_uv: np.ndarray
    quads: np.ndarray    # (P, 4) ids c00, c10, c11, c01 (CCW in the patch frame)
    quad_uv: np.ndarray  # (P, 4, 2)
    quad_patch: np.ndarray
    quad_ab: np.ndarray  # (P, 2) cell indices in its patch grid


def _structured(corner: Corner, h: float, centrelines: bool = True) -> _Grid:
    n = corner.n
    L = corner.seam_lengths
    grids = [seam_grid(L[s], corner.groups[s], h, centrelines) for s in range(n)]
    nseam = np.array([len(g.x) - 1 for g in grids])
    seam_off = 1 + np.concatenate([[0], np.cumsum(nseam)[:-1]])
    n_int = np.array([nseam[p] * nseam[(p - 1) % n] for p in range(n)])
    int_off = 1 + nseam.sum() + np.concatenate([[0], np.cumsum(n_int)[:-1]])
    nv_total = int(1 + nseam.sum() + n_int.sum())

    vert_patch = np.zeros(nv_total, dtype=np.int64)
    vert_uv = np.zeros((nv_total, 2))
    ids, quads, quad_uv, quad_patch, quad_ab = [], [], [], [], []
    for p in range(n):
        U, V = grids[p].x, grids[(p - 1) % n].x
        Nu, Nv = len(U), len(V)
        I = np.empty((Nu, Nv), dtype=np.int64)
        I[0, 0] = 0
        I[1:, 0] = seam_off[p] + np.arange(Nu - 1)
        I[0, 1:] = seam_off[(p - 1) % n] + np.arange(Nv - 1)
        I[1:, 1:] = int_off[p] + np.arange((Nu - 1) * (Nv - 1)).reshape(Nu - 1, Nv - 1)
        ids.append(I)
        # owner of seam p's nodes is patch p (v = 0 row); interior nodes belong to p
        vert_patch[I[1:, 0]] = p
        vert_uv[I[1:, 0], 0] = U[1:]
        vert_patch[I[1:, 1:]] = p
        uu, vv = np.meshgrid(U[1:], V[1:], indexing="ij")
        vert_uv[I[1:, 1:].ravel()] = np.stack([uu.ravel(), vv.ravel()], axis=1)
        A, B = np.meshgrid(np.arange(Nu - 1), np.arange(Nv - 1), indexing="ij")
        A, B = A.ravel(), B.ravel()
        q = np.stack([I[A, B], I[A + 1, B], I[A + 1, B + 1], I[A, B + 1]], axis=1)
        qu = np.stack([U[A], U[A + 1], U[A + 1], U[A]], axis=1)
        qv = np.stack([V[B], V[B], V[B + 1], V[B + 1]], axis=1)
        quads.append(q)
        quad_uv.append(np.stack([qu, qv], axis=-1))
        quad_patch.append(np.full(len(A), p, dtype=np.int64))
        quad_ab.append(np.stack([A, B], axis=1))
    return _Grid(corner=corner, grids=grids, ids=ids, vert_patch=vert_patch, vert_uv=vert_uv,
                 quads=np.concatenate(quads), quad_uv=np.concatenate(quad_uv),
                 quad_patch=np.concatenate(quad_patch), quad_ab=np.concatenate(quad_ab))


def _quad_tags(G: _Grid):
    """Region, ribbon ids (top first) of every grid cell."""
    corner = G.corner
    n = corner.n
    off = ribbon_offsets(corner)
    region = np.empty(len(G.quads), dtype=np.int64)
    ribbons = np.full((len(G.quads), 2), -1, dtype=np.int64)
    uc = G.quad_uv[:, [0, 2], 0].mean(axis=1)
    vc = G.quad_uv[:, [0, 2], 1].mean(axis=1)
    for p in range(n):
        sel = G.quad_patch == p
        gv, gu = corner.groups[p], corner.groups[(p - 1) % n]  # along v (at u), along u (at v)
        k = np.floor(uc[sel] / gv.pitch).astype(np.int64)
        in_v = (k < gv.count) & (uc[sel] - k * gv.pitch < gv.width)
        j = np.floor(vc[sel] / gu.pitch).astype(np.int64)
        in_u = (j < gu.count) & (vc[sel] - j * gu.pitch < gu.width)
        rid_v = np.where(in_v, off[p] + k, -1)
        rid_u = np.where(in_u, off[(p - 1) % n] + j, -1)
        both = in_u & in_v
        vtop = top_is_v_runner(j, k)
        first = np.where(both, np.where(vtop, rid_v, rid_u), np.where(in_v, rid_v, rid_u))
        second = np.where(both, np.where(vtop, rid_u, rid_v), -1)
        ribbons[sel] = np.stack([first, second], axis=1)
        region[sel] = in_u.astype(np.int64) + in_v.astype(np.int64)
    return region, ribbons


def _line_edges(G: _Grid) -> np.ndarray:
    n = G.corner.n
    out = []
    for p in range(n):
        I = G.ids[p]
        lu = G.grids[p].line_idx          # u = const lines (between group p's ribbons)
        lv = G.grids[(p - 1) % n].line_idx  # v = const lines (between group p-1's ribbons)
        if len(lu):
            a = I[lu, :]
            out.append(np.stack([a[:, :-1].ravel(), a[:, 1:].ravel()], axis=1))
        if len(lv):
            b = I[:, lv].T
            out.append(np.stack([b[:, :-1].ravel(), b[:, 1:].ravel()], axis=1))
    if not out:
        return np.zeros((0, 2), dtype=np.int64)
    e = np.sort(np.concatenate(out), axis=1)
    return np.unique(e, axis=0)


def _pins(G: _Grid, extra_pins, seed: int) -> np.ndarray:
    corner = G.corner
    lay = ribbon_layout(corner)
    cr = lay.crossings
    n = corner.n
    vid = np.empty(len(cr["patch"]), dtype=np.int64)
    for p in range(n):
        sel = cr["patch"] == p
        cu = G.grids[p].centre_idx[cr["k"][sel]]
        cv = G.grids[(p - 1) % n].centre_idx[cr["j"][sel]]
        ok = (cu >= 0) & (cv >= 0)
        vid[np.flatnonzero(sel)] = np.where(ok, G.ids[p][np.maximum(cu, 0), np.maximum(cv, 0)], -1)
    ext = cr["external"] & (vid >= 0)
    chosen = [vid[ext]]
    if extra_pins:
        internal = ~cr["external"] & (vid >= 0)
        if extra_pins == "all":
            chosen.append(vid[internal])
        else:
            k = int(extra_pins)
            rng = np.random.default_rng(seed)
            for p in range(n):
                cand = vid[internal & (cr["patch"] == p)]
                if k > len(cand):
                    raise InputError(f"extra_pins: {k} extra pins per patch requested but "
                                     f"patch P{p + 1} has only {len(cand)} internal crossings")
                chosen.append(rng.choice(cand, size=k, replace=False))
    return np.unique(np.concatenate(chosen))


def _polar(G: _Grid):
    n = G.corner.n
    alpha = np.array([patch_angle(n, p) for p in range(n)])
    u, v = G.vert_uv[:, 0], G.vert_uv[:, 1]
    r = np.hypot(u, v)
    theta = alpha[G.vert_patch] + np.arctan2(v, u)
    return r, theta


def development_polar(sheet: SheetMesh):
    """Polar development coordinates ``(r, theta)`` of a corner mesh's vertices
    (``theta`` in ``[0, n*pi/2)``, cut along seam 0)."""
    return np.array(sheet.meta["vertex_r"]), np.array(sheet.meta["vertex_theta"])


def _check_h(h) -> float:
    return check_positive(h, "h")


def _extra_pins_arg(extra_pins):
    if extra_pins in (None, 0, False):
        return 0
    if extra_pins == "all":
        return "all"
    if isinstance(extra_pins, bool) or int(extra_pins) != extra_pins or extra_pins < 0:
        raise InputError(f"extra_pins: expected a non-negative integer or 'all', got {extra_pins!r}")
    return int(extra_pins)


#: seam directions of the polyhedral ("folded") embeddings: patch p spans
#: (E[p], E[p-1]); consecutive directions are orthogonal and no two quadrants overlap
_FOLDED = {
    3: [(1, 0, 0), (0, 1, 0), (0, 0, 1)],                                   # cube corner
    4: [(1, 0, 0), (0, -1, 0), (-1, 0, 0), (0, 1, 0)],                       # flat sheet
    5: [(1, 0, 0), (0, 1, 0), (0, 0, 1), (-1, 0, 0), (0, -1, 0)],
    6: [(1, 0, 0), (0, 1, 0), (0, 0, 1), (-1, 0, 0), (0, -1, 0), (0, 0, -1)],
}


@dataclass(frozen=True)
class _FoldedCurve:
    n: int

    def as_dict(self) -> dict:
        return {"kind": "folded", "sector_angle_deg": self.n * 90.0,
                "seam_directions": _FOLDED[self.n]}


def _folded_points(n: int, patch: np.ndarray, uv: np.ndarray) -> np.ndarray:
    E = np.array(_FOLDED[n], dtype=np.float64)
    return uv[:, :1] * E[patch] + uv[:, 1:] * E[(patch - 1) % n]


def _embed_points(n, curve, patch, uv):
    """3D positions of development points ``uv`` (patch frames) for a curve/folding."""
    if isinstance(curve, _FoldedCurve):
        return _folded_points(n, patch, uv)
    alpha = np.array([patch_angle(n, p) for p in range(n)])
    r = np.hypot(uv[:, 0], uv[:, 1])
    th = alpha[patch] + np.arctan2(uv[:, 1], uv[:, 0])
    return embed_polar(r, th, curve)


def _embed(G: _Grid, embedding, saddle_k, amplitude, seed):
    n = G.corner.n
    r, theta = _polar(G)
    if embedding == "folded":
        if n not in _FOLDED:
            raise GeometryError(f"embedding: 'folded' (a polyhedral, exactly isometric start) "
                                f"exists here for n = 3, 4, 5, 6, not Bi{n}; use 'auto'")
        curve = _FoldedCurve(n)
        return _folded_points(n, G.vert_patch, G.vert_uv), curve, r, theta
    curve = cone_curve(n, embedding=embedding, saddle_k=saddle_k, amplitude=amplitude, seed=seed)
    return embed_polar(r, theta, curve), curve, r, theta


def corner_mesh(n, *, h: float = 5.0, woven: bool = True, patch_lengths=None, ribbons=None,
                embedding: str = "auto", saddle_k=None, amplitude=None, seed: int = 0,
                extra_pins=0, element: str = "tri", diagonal: str = "uniform",
                centrelines: bool = True) -> SheetMesh:
    """Conforming, ribbon-aligned triangle mesh of a Bi_n corner with its rest metric.

    Parameters
    ----------
    n : int or Corner
        Number of patches (2..8), or a prepared :class:`Corner`.
    h : float
        Target (maximum) edge length along the grid directions (mm).
    woven : bool
        False: the continuous counterpart (all faces ``REGION_OVERLAP``, no ribbon
        lines, no pins).
    patch_lengths, ribbons
        See :meth:`Corner.build`.
    embedding : {"auto", "cone", "flat", "saddle", "folded"}
        Initial 3D shape: cone (n < 4), flat (n = 4), k-fold wavy saddle (n > 4);
        all exactly isometric to the development as smooth surfaces (see
        :mod:`wovenscan.geometry.embed`; mesh chords are exact along radial lines, and
        elsewhere shorter by O((h/r)^2)). "folded" (n = 3..6): flat patches folded 90 deg
        along the seams (n = 3: the cube corner), exactly isometric edge by edge.
    saddle_k : int, optional
        Waves of the saddle (default 2 for n = 5, 6 and 3 for n = 7, 8).
    amplitude : float, optional
        Saddle symmetry-breaking amplitude (relative, default 0.05).
    seed : int
        Seeds the symmetry-breaking phase and the choice of extra pins.
    extra_pins : int or "all"
        Extra local pins per patch at internal crossings (the paper's friction proxy).
    element : {"tri", "n5b8"}
        Two triangles per grid cell, or four around a cell-centre node (N5B8 panels;
        ``meta["n5b8"]`` then holds the panels).
    diagonal : {"uniform", "alternate"}
        Cell diagonal of ``element="tri"``: all along +u+v, or alternating per cell.
    centrelines : bool
        Put grid lines on the ribbon centrelines (default). False: only on the ribbon
        edges, so that ``h`` = the ribbon width gives one cell per crossing (the paper's
        ribbon-scale N5B8 panels); such a mesh has no pins (the crossing centres are
        not grid nodes).

    Returns
    -------
    SheetMesh
        ``face_uv`` are the exact development coordinates of each face in its patch
        frame; ``centre`` is vertex 0; ``face_ribbons`` lists the ribbon ids of each face
        (top first). ``meta`` keys: ``n, topology, h, element, woven, lbar,
        patch_lengths, seam_lengths, length_source, thickness, shell_thickness,
        n_vertices, n_faces, face_counts, region_areas, patch_areas, sector_angle_deg,
        angle_defect_deg, embedding`` (parameters of the start shape), ``seam_vertices``
        (per seam, from the centre outwards), ``seam_tips``, ``patch_far_corners``
        (vertex ids, e.g. for supports), ``boundary_edges`` (per outer edge P<p>.a/b:
        vertices, arc length t, length), ``ribbons`` (group, index, edges, patches of
        every ribbon id), ``vertex_r, vertex_theta`` (polar development coordinates),
        ``vertex_patch, vertex_uv`` (a patch frame of every vertex), ``n5b8`` (panels,
        for ``element="n5b8"``).

    Raises
    ------
    CompatibilityError
        Incompatible patch lengths (the message names the seams).
    GeometryError
        Ribbons that do not fit their seam, an impossible embedding.
    InputError
        Bad parameters (the message names the parameter).
    """
    h = _check_h(h)
    corner = _corner_arg(n, patch_lengths, ribbons, woven)
    element = check_choice(element, ("tri", "n5b8"), "element")
    diagonal = check_choice(diagonal, ("uniform", "alternate"), "diagonal")
    extra = _extra_pins_arg(extra_pins)
    G = _structured(corner, h, bool(centrelines))
    qregion, qrib = _quad_tags(G)
    X, curve, r, theta = _embed(G, embedding, saddle_k, amplitude, seed)
    if element == "tri":
        m = _tri_cells(G, X, diagonal, r, theta)
    else:
        m = _n5b8_cells(G, corner, X, curve, r, theta, qregion)
    faces, face_uv, face_quad = m["faces"], m["face_uv"], m["face_quad"]
    face_patch = G.quad_patch[face_quad]
    if corner.woven:
        face_region = qregion[face_quad]
        face_ribbons = qrib[face_quad]
        rl = _line_edges(G)
        pins = _pins(G, extra, seed) if centrelines else np.zeros(0, dtype=np.int64)
    else:
        face_region = np.full(len(faces), REGION_OVERLAP, dtype=np.int64)
        face_ribbons = None
        rl = np.zeros((0, 2), dtype=np.int64)
        pins = np.zeros(0, dtype=np.int64)
    meta = _corner_meta(corner, G, h, curve, faces, face_uv, face_region, face_patch,
                        element, diagonal, extra, seed)
    meta["centrelines"] = bool(centrelines)
    meta["vertex_r"] = m["r"]
    meta["vertex_theta"] = m["theta"]
    meta["vertex_patch"] = m["vpatch"]
    meta["vertex_uv"] = m["vuv"]
    if "n5b8" in m:
        meta["n5b8"] = m["n5b8"]
    return SheetMesh(vertices=m["vertices"], faces=faces, face_uv=face_uv, face_patch=face_patch,
                     face_region=face_region, ribbon_line_edges=rl, centre=0, pins=pins,
                     thickness=corner.thickness, woven=corner.woven, lbar=corner.lbar,
                     meta=meta, face_ribbons=face_ribbons)


def _corner_arg(n, patch_lengths, ribbons, woven) -> Corner:
    """The Corner of :func:`corner_mesh`'s ``n`` (a Corner, or built from n, lengths, ribbons)."""
    if isinstance(n, Corner) and (patch_lengths is not None or ribbons is not None):
        raise InputError("corner_mesh: give either a Corner or n with patch_lengths/ribbons, "
                         "not both")
    corner = n if isinstance(n, Corner) else Corner.build(n, patch_lengths=patch_lengths,
                                                          ribbons=ribbons, woven=woven)
    if isinstance(n, Corner) and bool(woven) != corner.woven:
        from dataclasses import replace
        corner = replace(corner, woven=bool(woven))
    return corner


def _tri_cells(G, X, diagonal: str, r, theta) -> dict:
    """Two triangles per grid cell (diagonal along +u+v, or alternating per cell)."""
    q, quv = G.quads, G.quad_uv
    nq = len(q)
    if diagonal == "uniform":
        flip = np.zeros(nq, dtype=bool)
    else:
        flip = (G.quad_ab.sum(axis=1) % 2) == 1
    t1 = np.where(flip[:, None], [0, 1, 3], [0, 1, 2])
    t2 = np.where(flip[:, None], [1, 2, 3], [0, 2, 3])
    loc = np.stack([t1, t2], axis=1).reshape(-1, 3)          # (2P, 3) local corners
    qi = np.repeat(np.arange(nq), 2)
    return {"faces": np.take_along_axis(q[qi], loc, axis=1),
            "face_uv": np.take_along_axis(quv[qi], loc[:, :, None], axis=1), "face_quad": qi,
            "vertices": X, "vpatch": G.vert_patch, "vuv": G.vert_uv, "r": r, "theta": theta}


def _n5b8_cells(G, corner: Corner, X, curve, r, theta, qregion) -> dict:
    """Four triangles around a node at every cell's centre (N5B8 panels)."""
    q, quv = G.quads, G.quad_uv
    nq = len(q)
    cid = len(X) + np.arange(nq)
    cuv = quv.mean(axis=1)
    # panel centres: embedded like every other point of the development
    alpha = np.array([patch_angle(corner.n, p) for p in range(corner.n)])
    rc = np.hypot(cuv[:, 0], cuv[:, 1])
    thc = alpha[G.quad_patch] + np.arctan2(cuv[:, 1], cuv[:, 0])
    Xc = _embed_points(corner.n, curve, G.quad_patch, cuv)
    nxt = np.array([1, 2, 3, 0])
    cu = np.repeat(cuv[:, None, :], 4, axis=1)
    return {"faces": np.stack([q, q[:, nxt], np.repeat(cid[:, None], 4, axis=1)], axis=2).reshape(-1, 3),
            "face_uv": np.stack([quv, quv[:, nxt], cu], axis=2).reshape(-1, 3, 2),
            "face_quad": np.repeat(np.arange(nq), 4),
            "vertices": np.concatenate([X, Xc]), "vpatch": np.concatenate([G.vert_patch, G.quad_patch]),
            "vuv": np.concatenate([G.vert_uv, cuv]), "r": np.concatenate([r, rc]),
            "theta": np.concatenate([theta, thc]),
            "n5b8": {"panels": q, "panel_centres": cid, "panel_uv": quv,
                     "panel_patch": G.quad_patch, "panel_region": qregion if corner.woven
                     else np.full(nq, REGION_OVERLAP)}}


def uv_areas(face_uv: np.ndarray) -> np.ndarray:
    """``(m,)`` signed areas of faces from their development coordinates."""
    d1 = face_uv[:, 1] - face_uv[:, 0]
    d2 = face_uv[:, 2] - face_uv[:, 0]
    return 0.5 * (d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


def _corner_meta(corner, G, h, curve, faces, face_uv, face_region, face_patch, element,
                 diagonal, extra, seed) -> dict:
    n = corner.n
    area = uv_areas(face_uv)
    names = {REGION_OVERLAP: "overlap", REGION_SINGLE: "single", REGION_GAP: "gap"}
    region_areas = {names[c]: float(area[face_region == c].sum()) for c in names}
    counts = {names[c]: int((face_region == c).sum()) for c in names}
    seam_vertices = [G.ids[s][:, 0] for s in range(n)]  # patch s's v = 0 row = seam s
    far = [int(G.ids[p][-1, -1]) for p in range(n)]
    tips = [int(G.ids[s][-1, 0]) for s in range(n)]
    lay = ribbon_layout(corner)
    boundary = []
    for p in range(n):
        I = G.ids[p]
        U, V = G.grids[p].x, G.grids[(p - 1) % n].x
        # CCW along the unit's outline: side a (u = L_{p,1}) upwards, then side b (v = L_{p,2})
        boundary.append({"patch": p, "side": "a", "vertices": I[-1, :], "t": V.copy(),
                         "length": float(V[-1])})
        boundary.append({"patch": p, "side": "b", "vertices": I[::-1, -1], "t": U[-1] - U[::-1],
                         "length": float(U[-1])})
    return {
        "kind": "corner", "topology": corner.name, "n": n, "h": h, "element": element,
        "diagonal": diagonal, "woven": corner.woven, "lbar": corner.lbar,
        "patch_lengths": corner.lengths.tolist(), "seam_lengths": corner.seam_lengths.tolist(),
        "length_source": None if corner.source is None else corner.source.tolist(),
        "thickness": corner.thickness, "shell_thickness": corner.shell_thickness,
        "n_vertices": int(faces.max()) + 1, "n_faces": int(len(faces)),
        "n_patches": n, "face_counts": counts, "region_areas": region_areas,
        "patch_areas": corner.patch_areas().tolist(),
        "sector_angle_deg": n * 90.0, "angle_defect_deg": 360.0 - n * 90.0,
        "embedding": curve.as_dict(), "seed": seed, "extra_pins": extra,
        "seam_vertices": seam_vertices, "seam_tips": tips, "patch_far_corners": far,
        "ribbon_groups": [g.as_dict() for g in corner.groups],
        "ribbons": {"group": lay.ribbon_group, "index": lay.ribbon_index,
                    "edges": lay.ribbon_edges, "patches": lay.ribbon_patches,
                    "length_needed": lay.ribbon_length_needed},
        "patch_angles": [patch_angle(n, p) for p in range(n)],
        "boundary_edges": boundary,
    }


def corner_quad_mesh(n, **kwargs) -> SheetMesh:
    """N5B8 variant of :func:`corner_mesh`: every grid cell is a quad panel with its four
    corners and a centre node (``meta["n5b8"]``: ``panels (P, 4)`` corner ids CCW,
    ``panel_centres (P,)``, ``panel_uv (P, 4, 2)``, ``panel_patch``, ``panel_region``);
    the triangles are the panel's four corner-corner-centre triangles."""
    kwargs["element"] = "n5b8"
    return corner_mesh(n, **kwargs)
