"""Inputs of the solver: OBJ polygon panels (as MERLIN2 reads them), FOLD crease patterns,
and a MERLIN2-compatible N5B8 model.

- :func:`read_obj_panels` -- ``v``/``f`` records of an OBJ file (polygons kept whole;
  ``f a/b/c`` forms accepted), 0-based.
- :func:`read_fold` -- a FOLD file (``vertices_coords``, ``faces_vertices``,
  ``edges_vertices``, ``edges_assignment``, ``edges_foldAngle``).
- :func:`fold_model` -- a triangulated bar-and-hinge model of a FOLD pattern: CST bars,
  panel bending, creases (M/V) as independent hinges with rest angle π − foldAngle.
- :func:`merlin_n5b8` -- the N5B8 model of MERLIN2 v1.1 (Liu & Paulino 2018) with its
  automatic calibration: a centre node per quadrilateral panel (the diagonals'
  intersection), bars on panel edges and spokes, the same bar areas, bending hinges
  along the spokes (super-linear law), fold hinges on panel edges (enhanced linear
  law, 45°/315°), Ogden bars in the Green--Lagrange strain -- so that the same model
  can be run in both codes. Reimplemented from the published formulas; no MERLIN2
  code is included.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FormatError, ScanIOError
from . import elements as el
from .model import BarSet, HingeSet, Model, bending_modulus, model_from_mesh


def read_obj_panels(path) -> tuple[np.ndarray, list]:
    """Vertices ``(n, 3)`` and polygon panels (list of 0-based index arrays) of an OBJ file."""
    path = Path(path)
    if not path.is_file():
        raise ScanIOError(f"{path}: file not found")
    verts, panels = [], []
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        for lineno, line in enumerate(fh, 1):
            parts = line.split()
            if not parts:
                continue
            try:
                if parts[0] == "v":
                    verts.append([float(v) for v in parts[1:4]])
                elif parts[0] == "f":
                    idx = [int(p.split("/")[0]) for p in parts[1:]]
                    panels.append(np.array([i - 1 if i > 0 else len(verts) + i for i in idx], np.int64))
            except (ValueError, IndexError):
                raise FormatError(f"{path}: line {lineno}: malformed '{parts[0]}' record") from None
    if not verts or not panels:
        raise FormatError(f"{path}: no vertices or no faces")
    V = np.array(verts, float)
    for p in panels:
        if len(p) < 3 or p.min() < 0 or p.max() >= len(V):
            raise FormatError(f"{path}: a face refers to a vertex out of range or has < 3 vertices")
    return V, panels


@dataclass
class FoldPattern:
    """A FOLD crease pattern.

    Attributes
    ----------
    vertices : (n, 3) float
    faces : list of (k,) int
    edges : (e, 2) int
    assignment : (e,) str
        M (mountain), V (valley), F (flat), B (boundary), U (unassigned).
    fold_angle : (e,) float
        Degrees, FOLD convention (positive valley).
    """

    vertices: np.ndarray
    faces: list
    edges: np.ndarray
    assignment: np.ndarray
    fold_angle: np.ndarray


def read_fold(path) -> FoldPattern:
    """Read a FOLD file (JSON)."""
    path = Path(path)
    try:
        data = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise ScanIOError(f"{path}: file not found") from None
    except json.JSONDecodeError as exc:
        raise FormatError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    for key in ("vertices_coords", "faces_vertices"):
        if key not in data:
            raise FormatError(f"{path}: missing '{key}'")
    V = np.array([list(v) + [0.0] * (3 - len(v)) for v in data["vertices_coords"]], float)
    faces = [np.asarray(f, np.int64) for f in data["faces_vertices"]]
    E = np.asarray(data.get("edges_vertices", np.zeros((0, 2))), np.int64).reshape(-1, 2)
    A = np.asarray(data.get("edges_assignment", ["U"] * len(E)), dtype="<U1")
    ang = np.asarray(data.get("edges_foldAngle", [0.0] * len(E)), float)
    if len(A) != len(E) or len(ang) != len(E):
        raise FormatError(f"{path}: edges_assignment/edges_foldAngle do not match edges_vertices")
    for f in faces:
        if len(f) < 3 or f.min() < 0 or f.max() >= len(V):
            raise FormatError(f"{path}: a face refers to a vertex out of range or has < 3 vertices")
    return FoldPattern(V, faces, E, A, ang)


def _fan(faces):
    tris, owner = [], []
    for i, f in enumerate(faces):
        for k in range(1, len(f) - 1):
            tris.append([f[0], f[k], f[k + 1]])
            owner.append(i)
    return np.array(tris, np.int64), np.array(owner)


def _flat_uv(x, tris):
    """Each triangle's own isometric 2D coordinates (rest metric = the given geometry)."""
    a, b, c = x[tris[:, 0]], x[tris[:, 1]], x[tris[:, 2]]
    e1 = b - a
    l1 = np.linalg.norm(e1, axis=1)
    u = e1 / l1[:, None]
    w = c - a
    cu = np.einsum("ij,ij->i", w, u)
    cv = np.linalg.norm(w - cu[:, None] * u, axis=1)
    return np.stack([np.zeros((len(tris), 2)), np.stack([l1, np.zeros(len(tris))], 1), np.stack([cu, cv], 1)], 1)


def fold_model(pattern: FoldPattern, *, E=4900.0, nu=0.38, thickness=0.2, crease_k=None,
               fold_state: str = "rest") -> Model:
    """Bar-and-hinge model of a FOLD crease pattern.

    Panels are fan-triangulated; the rest metric is the given vertex geometry (a flat
    crease pattern or any folded state of it); M/V creases become independent hinges
    with rest angle π − foldAngle (rad) and stiffness ``crease_k`` per unit length
    (N·mm/rad/mm, default D/10 with D the panel bending modulus); F and interior U
    edges are panel bending; B edges are free boundaries.
    """
    tris, _ = _fan(pattern.faces)
    x = pattern.vertices
    uv = _flat_uv(x, tris)
    # orient consistently with the first face's normal? FOLD faces are CCW by spec.
    from .model import mesh_edges

    edges, _, _, _ = mesh_edges(tris)
    key = {tuple(sorted(map(int, e))): i for i, e in enumerate(pattern.edges)}
    crease = np.zeros(len(edges), bool)
    th0 = np.full(len(edges), np.pi)
    for i, (p, q) in enumerate(edges):
        j = key.get((int(p), int(q)))
        if j is not None and pattern.assignment[j] in ("M", "V"):
            crease[i] = True
            th0[i] = np.pi - np.deg2rad(pattern.fold_angle[j])
    D = float(bending_modulus(E, nu, thickness))
    kc = np.full(len(edges), D / 10.0 if crease_k is None else float(crease_k))
    return model_from_mesh(x, tris, uv, E=E, nu=nu, h_membrane=thickness, strain="green", bending="hinge",
                           crease_mask=crease, crease_theta0=th0, crease_k=kc, hinge_law="enhanced",
                           meta={"source": "FOLD"})


# ================================================================================ MERLIN2
def _quad_centre(P):
    L1 = np.linalg.norm(P[2] - P[0])
    L2 = np.linalg.norm(P[3] - P[1])
    m = (P[2] - P[0]) / L1
    n = (P[3] - P[1]) / L2
    coeff = np.linalg.lstsq(np.stack([m, -n], 1), P[1] - P[0], rcond=None)[0]
    return P[0] + coeff[0] * m if L1 < L2 else P[1] + coeff[1] * n


def _poly_centre(P):
    from scipy.optimize import minimize

    k = len(P)
    I, J = np.triu_indices(k, 2)
    keep = ~((I == 0) & (J == k - 1))
    I, J = I[keep], J[keep]
    L2 = ((P[J] - P[I]) ** 2).sum(1)

    def obj(xc):
        return float((np.linalg.norm(np.cross(P[J] - xc, P[I] - xc), axis=1) / L2).sum())

    i0 = int(np.argmin(L2))
    starts = [(P[I[i0]] + P[J[i0]]) / 2, P.mean(0)]
    sols = [minimize(obj, s, method="BFGS") for s in starts]
    return sols[0].x if sols[0].fun <= sols[1].fun else sols[1].x


def merlin_n5b8(nodes, panels, *, E=1e3, nu=0.3, t=0.25, ls=None, zero_bend="asis") -> Model:
    """MERLIN2 v1.1's N5B8 model with automatic calibration (``MaterCalib='auto'``).

    Parameters
    ----------
    nodes : (n, 3) float
    panels : list of (k,) int
        0-based polygons (as :func:`read_obj_panels` returns them).
    E, nu, t : float
        ``ModElastic``, ``Poisson``, ``Thickness``.
    ls : float, optional
        ``LScaleFactor`` (the length scale L* of the fold stiffness); default
        2 × mean fold length as in MERLIN2.
    zero_bend : {"asis", "flat"}
        Rest angles of the bending hinges (MERLIN2 ``ZeroBend``).

    Returns
    -------
    Model
        Nodes: the input nodes followed by one centre node per panel with more than
        three vertices (MERLIN2's order). ``model.meta['merlin']`` holds the bar, bend
        and fold lists in MERLIN2's order.
    """
    Nn = len(nodes)
    Xall, bend, centres = _merlin_centres(np.asarray(nodes, float), panels)
    fold, bdry = _merlin_folds(bend, panels)
    Bars = np.concatenate([bend[:, :2], fold[:, :2], bdry])
    L = np.linalg.norm(Xall[Bars[:, 1]] - Xall[Bars[:, 0]], axis=1)
    Nb, Nf = len(bend), len(fold)
    G = E * t ** 3 / (12 * (1 - nu ** 2))
    Lf = L[Nb:Nb + Nf]
    Ls = (2 * Lf.mean() if len(Lf) else 1.0) if ls is None else float(ls)
    Kl = G / Ls
    Km = 0.55 * G * (Lf / t) ** (1.0 / 3.0)
    kpf = (1.0 / (1.0 / Kl + 1.0 / Km)) / Lf
    Abar, kpb = _merlin_calibration(Xall, panels, centres, bend, fold, bdry, E=E, nu=nu, t=t)
    bars = BarSet(Bars, L, E * Abar * L, Abar, "green", "ogden")
    rot = np.concatenate([bend, fold])
    th_now = el.dihedral(*(Xall[rot[:, c]] for c in range(4)), hessian=False)[0]
    th0 = th_now.copy()
    if zero_bend == "flat":
        th0[:Nb] = np.pi
    k = np.concatenate([kpb * L[:Nb], kpf * Lf])
    law = np.concatenate([np.full(Nb, 2), np.full(Nf, 1)])
    hinges = HingeSet(rot, th0, k, law=law, theta1=np.deg2rad(45.0), theta2=np.deg2rad(315.0),
                      kind=np.concatenate([np.zeros(Nb, np.int64), np.ones(Nf, np.int64)]))
    return Model(Xall, bars=bars, hinges=hinges,
                 meta={"model": "MERLIN2 N5B8 auto", "E": E, "nu": nu, "t": t, "Ls": Ls,
                       "merlin": {"bars": Bars, "bend": bend, "fold": fold, "n_input_nodes": Nn}})


def _merlin_centres(nodes, panels):
    """Centre node of every panel with more than three vertices and its bending hinges
    (centre, vertex, previous, next), in MERLIN2's order.

    Returns the nodes with the centres appended (N', 3), the bends (b, 4) and each
    panel's centre node (−1 for triangles)."""
    X = [nodes]
    Nn = len(nodes)
    bend, centres = [], []
    for p in panels:
        p = np.asarray(p, np.int64)
        if len(p) < 4:
            centres.append(-1)
            continue
        P = nodes[p]
        c = _quad_centre(P) if len(p) == 4 else _poly_centre(P)
        cid = Nn + len(X) - 1
        X.append(c[None])
        centres.append(cid)
        k = len(p)
        for i in range(k):
            bend.append([cid, p[i], p[(i - 1) % k], p[(i + 1) % k]])
    return np.vstack(X), np.array(bend, np.int64).reshape(-1, 4), centres


def _merlin_folds(bend, panels):
    """Fold hinges -- pairs of triangles sharing an edge that is not a spoke, in MERLIN's
    ``find(triu(Ge==2))`` order -- and the boundary edges (one triangle)."""
    tri = [bend[:, [0, 1, 2]], bend[:, [0, 1, 3]]] + [np.asarray(p)[None] for p in panels if len(p) == 3]
    Trigl = np.unique(np.sort(np.concatenate(tri), axis=1), axis=0)
    he = np.concatenate([Trigl[:, [0, 1]], Trigl[:, [1, 2]], Trigl[:, [0, 2]]])
    opp = np.concatenate([Trigl[:, 2], Trigl[:, 0], Trigl[:, 1]])
    tid = np.tile(np.arange(len(Trigl)), 3)
    ekey, inv, cnt = np.unique(he, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    spokes = {tuple(sorted(r)) for r in bend[:, :2].tolist()}
    order = np.argsort(inv, kind="stable")
    starts = np.concatenate([[0], np.cumsum(cnt)[:-1]])
    pairs = []
    for e in np.flatnonzero(cnt == 2):
        a, b = order[starts[e]], order[starts[e] + 1]
        ta, tb = tid[a], tid[b]
        if ta > tb:
            a, b, ta, tb = b, a, tb, ta
        pairs.append((tb, ta, e, a, b))
    pairs.sort()  # by second triangle, then first
    fold = []
    for tb, ta, e, a, b in pairs:
        link = tuple(ekey[e])
        if link in spokes:
            continue
        fold.append([link[0], link[1], opp[a], opp[b]])
    return np.array(fold, np.int64).reshape(-1, 4), ekey[cnt == 1]


def _merlin_calibration(Xall, panels, centres, bend, fold, bdry, *, E, nu, t):
    """MERLIN2's automatic bar areas ``Abar`` (one per bar: bends' spokes, folds, boundary
    edges) and panel-bending stiffnesses per unit length ``kpb`` (one per bend)."""
    Nb, Nf = len(bend), len(fold)
    G = E * t ** 3 / (12 * (1 - nu ** 2))
    Abar = np.zeros(Nb + Nf + len(bdry))
    kpb = np.zeros(Nb)
    fold_idx = {tuple(sorted(r)): i for i, r in enumerate(fold[:, :2].tolist())}
    bdry_idx = {tuple(r): i for i, r in enumerate(bdry.tolist())}
    bend_idx = {tuple(sorted(r)): i for i, r in enumerate(bend[:, :2].tolist())}
    for p, cid in zip(panels, centres):
        p = np.asarray(p, np.int64)
        pairs_p = np.sort(np.stack([p, np.roll(p, -1)], 1), axis=1)
        Lp = np.linalg.norm(Xall[pairs_p[:, 1]] - Xall[pairs_p[:, 0]], axis=1)
        edge_bar = []  # (bar index, Pairs index, is a fold)
        for j, pr in enumerate(map(tuple, pairs_p.tolist())):
            if pr in fold_idx:
                edge_bar.append((Nb + fold_idx[pr], j, True))
            elif pr in bdry_idx:
                edge_bar.append((Nb + Nf + bdry_idx[pr], j, False))
        if len(p) == 3:
            S = 0.5 * np.linalg.norm(np.cross(Xall[p[1]] - Xall[p[0]], Xall[p[2]] - Xall[p[0]]))
            A = t * 2 * S / (Lp.sum() * (1 - nu))
            nfold = sum(1 for e in edge_bar if e[2])
            for bi, j, isf in edge_bar:
                if isf or nfold < 3:
                    Abar[bi] += A
            continue
        spk = np.sort(np.stack([p, np.full(len(p), cid)], 1), axis=1)
        Lb = np.linalg.norm(Xall[p] - Xall[cid], axis=1)
        # MERLIN assigns per-spoke values in the lexicographic order of the spoke rows
        lex = np.lexsort((spk[:, 1], spk[:, 0]))
        spoke_bars = np.array([bend_idx[tuple(spk[i])] for i in lex])
        if len(p) == 4:
            _merlin_quad(Abar, kpb, Lp, Lb, pairs_p, spoke_bars, edge_bar, fold_idx, Nb, G=G, nu=nu, t=t)
        else:
            cr = np.cross(Xall[p] - Xall[cid], Xall[np.roll(p, -1)] - Xall[cid])
            S = 0.5 * np.linalg.norm(cr, axis=1).sum()
            A = t * 2 * S / ((Lp.sum() + Lb.sum()) * (1 - nu))
            Abar[spoke_bars] += A
            for bi, j, isf in edge_bar:
                Abar[bi] += A
            Sa = (Xall[p] - Xall[cid]) / Lb[:, None]
            Id = np.argmin(Sa @ Sa.T, axis=0)
            Dsl = Lb + Lb[Id]
            kpb[spoke_bars] += G * (Dsl / t) ** (1.0 / 3.0) / Dsl
    return Abar, kpb


def _merlin_quad(Abar, kpb, Lp, Lb, pairs_p, spoke_bars, edge_bar, fold_idx, Nb, *, G, nu, t):
    """A quadrilateral panel's share of ``Abar`` and ``kpb`` (MERLIN2's N5B8 formulas), in place."""
    Dsl = Lb + Lb[[2, 3, 0, 1]]
    kpb[spoke_bars] += G * (Dsl / t) ** (1.0 / 3.0) / Dsl    # i-th sorted spoke gets kb[i] (MERLIN's order)
    W = (Lp[0] + Lp[2]) / 2
    H = (Lp[1] + Lp[3]) / 2
    Af = np.zeros(4)
    Af[[0, 2]] = t * abs(H ** 2 - nu * W ** 2) / (2 * H * (1 - nu ** 2))
    Af[[1, 3]] = t * abs(W ** 2 - nu * H ** 2) / (2 * W * (1 - nu ** 2))
    Abar[spoke_bars] += t * nu * (H ** 2 + W ** 2) ** 1.5 / (2 * H * W * (1 - nu ** 2))
    if sum(1 for e in edge_bar if e[2]) == 4:
        # all edges are folds: MERLIN pairs Af (panel order) with the folds in the
        # lexicographic order of their rows
        lexf = np.lexsort((pairs_p[:, 1], pairs_p[:, 0]))
        for rank, j in enumerate(lexf):
            Abar[Nb + fold_idx[tuple(pairs_p[j])]] += Af[rank]
    else:
        for bi, j, isf in edge_bar:
            Abar[bi] += Af[j]
