"""Assemblies: corner units joined along edges by the local edge-length compatibility.

A unit is a :class:`~wovenscan.geometry.corner.Corner` with a placement. Its outline
consists of ``2n`` outer edges, named ``P<p>.a`` (the side ``u = L_{p,1}`` of patch p,
length ``L_{p,2}``, traversed with ``v`` increasing) and ``P<p>.b`` (the side
``v = L_{p,2}``, length ``L_{p,1}``, traversed with ``u`` decreasing); both directions
are counter-clockwise around the unit in its development.

A :class:`Joint` glues a chain of outer edges ``a`` to a chain ``b`` traversed the other
way (the surface stays oriented): the point at arc length ``t`` along ``a`` is the point
at ``L - t`` along ``b``. One edge against one edge is the paper's local condition
(equal lengths); an edge against several consecutive edges (an upper loop of a column
against a lower loop, a 130 mm wall against two 65 mm sheet edges) is the system-level
one (``L_upper = sum L^{#k} = L_lower``). Every joint is checked; the first violation
raises :class:`CompatibilityError` naming the joint, the units and the edges.

Builders (``ASSEMBLY_NAMES``) place units whose *folded* embedding (flat patches, 90 deg
folds along the seams; Bi3/Bi4/Bi5/Bi6) makes the reference shape an exact polyhedral
surface, so joints can be found geometrically; loop joints (the column's mid-height loop,
rotated or replaced) are made explicitly. The merged :class:`SheetMesh` keeps every
face's exact development coordinates (``face_uv``) from its unit; its 3D embedding is
the units' embeddings with joined vertices averaged (a start for the solver).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..catalog import ASSEMBLY_NAMES  # noqa: F401 - the names built here, exported
from ..errors import CompatibilityError, GeometryError, InputError
from ..tolerances import TOL
from ..validation import check_positive
from .corner import Corner, RibbonGroup, DEFAULT_RIBBON_WIDTH
from .mesh import corner_mesh, uv_areas
from .sheet import REGION_GAP, REGION_OVERLAP, REGION_SINGLE, SheetMesh

EdgeRef = tuple  # (unit index, patch index, side "a" | "b")


def _fmt(x: float) -> str:
    return f"{x:.6g}"


@dataclass(frozen=True, eq=False)
class Unit:
    """A corner unit with its placement.

    Attributes
    ----------
    corner : Corner
    label : str
    origin : (3,) float
        Position of the unit's centre (mm).
    seam_dirs : (n, 3) float or None
        Unit directions of the seams for the folded start (patch p spans
        ``(seam_dirs[p], seam_dirs[p-1])``); None: the corner's cone / saddle start
        rotated by ``rotation``.
    rotation : (3, 3) float
    """

    corner: Corner
    label: str = ""
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    seam_dirs: np.ndarray | None = None
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    place: object = None  # optional callable(unit_sheet) -> (n, 3) start positions

    def edge_length(self, patch: int, side: str) -> float:
        L = self.corner.lengths[patch]
        return float(L[1] if side == "a" else L[0])

    def edge_points(self, patch: int, side: str):
        """3D start and end of an outer edge in the folded reference (needs seam_dirs)."""
        E = self.seam_dirs
        n = self.corner.n
        a, b = self.corner.lengths[patch]
        eu, ev = E[patch], E[(patch - 1) % n]
        far = self.origin + a * eu + b * ev
        if side == "a":
            return self.origin + a * eu, far
        return far, self.origin + b * ev


@dataclass(frozen=True)
class Joint:
    """Chain ``a`` of outer edges glued to chain ``b`` (reversed)."""

    a: tuple
    b: tuple
    kind: str = "local"


def _edge_name(units, ref) -> str:
    u, p, s = ref
    lab = f" {units[u].label}" if units[u].label else ""
    return f"unit #{u + 1} ({units[u].corner.name}{lab}) edge P{p + 1}.{s}"


@dataclass(frozen=True, eq=False)
class Assembly:
    """Units joined along edges.

    Attributes
    ----------
    name : str
    units : tuple of Unit
    joints : tuple of Joint
    meta : dict
    """

    name: str
    units: tuple
    joints: tuple
    meta: dict = field(default_factory=dict)

    # ----------------------------------------------------------------- checks
    def check(self, rtol: float | None = None) -> None:
        """Check every joint's edge lengths; raise at the first violation."""
        rtol = TOL.compat_rtol if rtol is None else float(rtol)
        units = self.units
        for j, J in enumerate(self.joints):
            la = [units[u].edge_length(p, s) for u, p, s in J.a]
            lb = [units[u].edge_length(p, s) for u, p, s in J.b]
            La, Lb = sum(la), sum(lb)
            if abs(La - Lb) <= rtol * max(La, Lb):
                continue
            if len(la) == len(lb) == 1:
                raise CompatibilityError(
                    f"assembly {self.name}: joint {j + 1}: {_edge_name(units, J.a[0])} has "
                    f"L = {_fmt(La)} mm but {_edge_name(units, J.b[0])} has L = {_fmt(Lb)} mm "
                    f"(local edge-length compatibility: joined edges must be equally long)")
            # a chain: report the first edge pair whose ends stop coinciding
            ca, cb = np.cumsum(la), np.cumsum(lb[::-1])[::-1]
            k = 0
            for k in range(min(len(la), len(lb))):
                if abs(la[k] - lb[len(lb) - 1 - k]) > rtol * max(la[k], lb[len(lb) - 1 - k]):
                    break
            ea, eb = J.a[k], J.b[len(lb) - 1 - k]
            raise CompatibilityError(
                f"assembly {self.name}: joint {j + 1} ({J.kind}): {_edge_name(units, ea)} "
                f"(L = {_fmt(la[k])} mm) meets {_edge_name(units, eb)} "
                f"(L = {_fmt(lb[len(lb) - 1 - k])} mm); the joined chains have "
                f"L = {_fmt(La)} mm and {_fmt(Lb)} mm (edge-length compatibility: "
                f"sum of L on one side = sum of L on the other)")
        used = {}
        for j, J in enumerate(self.joints):
            for ref in J.a + J.b:
                if ref in used:
                    raise GeometryError(f"assembly {self.name}: {_edge_name(units, ref)} is in "
                                        f"joints {used[ref] + 1} and {j + 1}")
                used[ref] = j

    @property
    def lbar(self) -> float:
        """Mean of all patch side lengths of all units (mm)."""
        return float(np.concatenate([u.corner.lengths.ravel() for u in self.units]).mean())

    def with_unit(self, index: int, corner: Corner) -> "Assembly":
        """Copy with unit ``index`` (0-based) given another corner (same n); not checked."""
        units = list(self.units)
        if corner.n != units[index].corner.n:
            raise InputError(f"with_unit: unit #{index + 1} is {units[index].corner.name}, "
                             f"got {corner.name}")
        units[index] = replace(units[index], corner=corner)
        return replace(self, units=tuple(units))

    def summary(self) -> dict:
        counts = {}
        for u in self.units:
            counts[u.corner.name] = counts.get(u.corner.name, 0) + 1
        return {"name": self.name, "n_units": len(self.units), "unit_counts": counts,
                "n_joints": len(self.joints), "lbar": self.lbar,
                "joint_kinds": sorted({J.kind for J in self.joints}), **self.meta}

    # ----------------------------------------------------------------- meshing
    def mesh(self, *, h: float = 5.0, woven: bool = True, extra_pins=0, seed: int = 0,
             element: str = "tri", smooth_start: bool = True) -> SheetMesh:
        """Merged, conforming mesh of the whole assembly (checks every joint first).

        The start embedding is the units' embeddings with joined vertices averaged; with
        ``smooth_start`` the move of the joined vertices is spread harmonically into each
        unit (its centre kept), so units whose placements do not meet exactly (the
        rotated column, Bi2 tops) bend smoothly instead of kinking at the joint.
        """
        h = check_positive(h, "h")
        self.check()
        sheets, X, off = self._unit_meshes(h, woven, extra_pins, seed, element)
        nv = off["v"][-1]
        new, n_new = self._merged_labels(sheets, off["v"], h, nv)
        Xall = np.concatenate(X)
        cnt = np.bincount(new, minlength=n_new).astype(np.float64)

        def average(Xa):
            V = np.stack([np.bincount(new, weights=Xa[:, c], minlength=n_new) for c in range(3)], axis=1)
            return V / cnt[:, None]

        V = average(Xall)
        joint_gap = float(np.linalg.norm(Xall - V[new], axis=1).max()) if nv else 0.0
        if smooth_start and joint_gap > 1e-9 * self.lbar:
            Xall = self._smooth_units(sheets, Xall, V[new] - Xall, off["v"], cnt[new] > 1)
            V = average(Xall)
        parts = _joined_parts(sheets, new, off)
        vertex_unit = np.full(n_new, -1, dtype=np.int64)
        vertex_unit[parts["faces"][::-1].ravel()] = np.repeat(parts["funit"][::-1], 3)
        meta = self._mesh_meta(h, woven, element, parts, vertex_unit, n_new, nv, off["patch"][-1])
        if element == "n5b8":
            meta["n5b8"] = _joined_panels(sheets, new, off)
        meta["start_max_strain"] = _max_strain(V, parts["faces"], parts["face_uv"])
        meta["start_joint_gap"] = joint_gap  # largest move of a joined vertex when averaged (mm)
        t0 = self.units[0].corner.thickness
        return SheetMesh(vertices=V, faces=parts["faces"], face_uv=parts["face_uv"],
                         face_patch=parts["face_patch"], face_region=parts["face_region"],
                         ribbon_line_edges=parts["ribbon_lines"], centre=-1, pins=parts["pins"],
                         thickness=t0, woven=bool(woven), lbar=self.lbar, meta=meta,
                         face_ribbons=parts["face_ribbons"])

    def _unit_meshes(self, h, woven, extra_pins, seed, element):
        """Every unit's corner mesh, its placed start vertices, and the offsets of its
        vertices, ribbons and patches in the merged numbering (``off["v"|"rib"|"patch"]``)."""
        sheets, X = [], []
        off = {"v": [0], "rib": [0], "patch": [0]}
        cache = {}
        for k, u in enumerate(self.units):
            # identical units (same lengths and ribbons) share one mesh unless pins are random
            key = (u.corner.n, u.corner.lengths.tobytes(), u.corner.groups)
            s = cache.get(key) if not extra_pins else None
            if s is None:
                s = corner_mesh(u.corner, h=h, woven=woven, extra_pins=extra_pins,
                                seed=seed + k, element=element)
                cache[key] = s
            sheets.append(s)
            X.append(_placed(u, s))
            off["v"].append(off["v"][-1] + s.n_vertices)
            off["rib"].append(off["rib"][-1] + len(s.meta["ribbons"]["group"]))
            off["patch"].append(off["patch"][-1] + u.corner.n)
        return sheets, X, off

    def _merged_labels(self, sheets, v_off, h, nv) -> tuple[np.ndarray, int]:
        """The merged vertex of every unit vertex (joined nodes share one), numbered in
        order of first appearance, and the number of merged vertices."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        pa, pb = [], []
        for j, J in enumerate(self.joints):
            a, b = self._joint_pairs(sheets, v_off, j, J, 1e-6 * h)
            pa.append(a)
            pb.append(b)
        if pa:
            pa, pb = np.concatenate(pa), np.concatenate(pb)
            g = coo_matrix((np.ones(len(pa)), (pa, pb)), shape=(nv, nv))
            _, labels = connected_components(g, directed=False)
        else:
            labels = np.arange(nv)
        # relabel in order of first appearance
        _, first_idx, inv = np.unique(labels, return_index=True, return_inverse=True)
        rank = np.empty(len(first_idx), dtype=np.int64)
        rank[np.argsort(first_idx)] = np.arange(len(first_idx))
        return rank[inv], len(first_idx)

    def _joint_pairs(self, sheets, v_off, j, J, tol):
        """Pairs of vertices that joint ``J`` glues (nodes at the same arc length, within
        ``tol``); refused where a node of one side has no partner on the other."""
        ta, va = self._chain_nodes(sheets, v_off, J.a)
        tb, vb = self._chain_nodes(sheets, v_off, J.b)
        L = ta[-1]
        tb = L - tb
        t = np.concatenate([ta, tb])
        side = np.concatenate([np.zeros(len(ta), bool), np.ones(len(tb), bool)])
        vid = np.concatenate([va, vb])
        order = np.argsort(t, kind="stable")
        t, side, vid = t[order], side[order], vid[order]
        cl = np.concatenate([[0], np.cumsum(np.diff(t) > tol)])
        has_a = np.bincount(cl, weights=~side) > 0
        has_b = np.bincount(cl, weights=side) > 0
        if not (has_a.all() and has_b.all()):
            bad = int(np.flatnonzero(~(has_a & has_b))[0])
            tt = float(t[cl == bad][0])
            which = J.a if not has_a[bad] else J.b
            raise GeometryError(
                f"assembly {self.name}: joint {j + 1}: mesh nodes do not match at "
                f"{_fmt(tt)} mm along {_edge_name(self.units, J.a[0])}: no node on the "
                f"side of {_edge_name(self.units, which[0])} (the ribbon layouts along "
                f"the joint differ; use the same ribbon width on both sides)")
        first = np.zeros(cl[-1] + 1, dtype=np.int64)
        first[cl[::-1]] = vid[::-1]
        return first[cl], vid

    def _mesh_meta(self, h, woven, element, parts, vertex_unit, n_new, nv, n_patches) -> dict:
        face_region = parts["face_region"]
        area = uv_areas(parts["face_uv"])
        names = {REGION_OVERLAP: "overlap", REGION_SINGLE: "single", REGION_GAP: "gap"}
        return {
            "kind": "assembly", "name": self.name, "h": h, "woven": bool(woven), "element": element,
            "n_units": len(self.units),
            "units": [{"label": u.corner.name + (" " + u.label if u.label else ""), "n": u.corner.n,
                       "patch_lengths": u.corner.lengths.tolist(), "origin": np.asarray(u.origin).tolist()}
                      for u in self.units],
            "joints": [{"a": [list(r) for r in J.a], "b": [list(r) for r in J.b], "kind": J.kind}
                       for J in self.joints],
            "unit_centres": parts["centres"], "face_unit": parts["funit"], "vertex_unit": vertex_unit,
            "n_vertices": n_new, "n_faces": int(len(parts["faces"])), "lbar": self.lbar,
            "n_patches": n_patches,
            "face_counts": {names[c]: int((face_region == c).sum()) for c in names},
            "region_areas": {names[c]: float(area[face_region == c].sum()) for c in names},
            "merged_vertices": int(nv - n_new), **self.meta,
        }

    @staticmethod
    def _smooth_units(sheets, Xall, disp, v_off, joined):
        """Harmonic extension (graph Laplacian) of the joined vertices' moves into every
        unit, with the unit's centre fixed."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.linalg import splu

        X = Xall.copy()
        for k, s in enumerate(sheets):
            sl = slice(v_off[k], v_off[k + 1])
            d, fixed = disp[sl], joined[sl].copy()
            if not fixed.any() or np.abs(d[fixed]).max() <= 0.0:
                continue
            fixed[s.centre] = True
            d = np.where(joined[sl][:, None], d, 0.0)
            n = s.n_vertices
            e = np.concatenate([s.faces[:, [0, 1]], s.faces[:, [1, 2]], s.faces[:, [2, 0]]])
            A = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
            A = ((A + A.T) > 0).astype(np.float64)
            Lap = (coo_matrix((np.asarray(A.sum(axis=1)).ravel(), (np.arange(n), np.arange(n))),
                              shape=(n, n)) - A).tocsr()
            free = np.flatnonzero(~fixed)
            fx = np.flatnonzero(fixed)
            if len(free):
                lu = splu(Lap[free][:, free].tocsc())
                rhs = -(Lap[free][:, fx] @ d[fx])
                d[free] = lu.solve(rhs)
            X[sl] += d
        return X

    @staticmethod
    def _chain_nodes(sheets, v_off, chain):
        ts, vs, base = [], [], 0.0
        for u, p, s in chain:
            e = sheets[u].meta["boundary_edges"][2 * p + (s == "b")]
            ts.append(base + np.asarray(e["t"]))
            vs.append(np.asarray(e["vertices"]) + v_off[u])
            base += e["length"]
        t = np.concatenate(ts)
        # the chain's arc length runs to its total length (last node = total)
        t[-1] = base
        return t, np.concatenate(vs)


def _placed(u, s) -> np.ndarray:
    """Start vertices of unit ``u``'s mesh ``s``: its placement function, its seam
    directions (each patch spanned by its two seams), or its rotation and origin."""
    if u.place is not None:
        return np.asarray(u.place(s), dtype=np.float64)
    if u.seam_dirs is not None:
        E = np.asarray(u.seam_dirs, dtype=np.float64)
        vp = np.asarray(s.meta["vertex_patch"])
        uv = np.asarray(s.meta["vertex_uv"])
        return u.origin + uv[:, :1] * E[vp] + uv[:, 1:] * E[(vp - 1) % u.corner.n]
    return s.vertices @ np.asarray(u.rotation).T + u.origin


def _joined_parts(sheets, new, off) -> dict:
    """The units' faces, rest metric, patches, regions, ribbons, ribbon lines, pins and
    centres in the merged numbering."""
    faces, fuv, fpatch, freg, frib, rl, pins, funit, centres = [], [], [], [], [], [], [], [], []
    any_rib = all(s.face_ribbons is not None for s in sheets)
    for k, s in enumerate(sheets):
        o = off["v"][k]
        faces.append(new[s.faces + o])
        fuv.append(s.face_uv)
        fpatch.append(s.face_patch + off["patch"][k])
        freg.append(s.face_region)
        if any_rib:
            fr = s.face_ribbons
            frib.append(np.where(fr >= 0, fr + off["rib"][k], -1))
        rl.append(new[s.ribbon_line_edges + o])
        pins.append(new[s.pins + o])
        funit.append(np.full(s.n_faces, k, dtype=np.int64))
        centres.append(int(new[o + s.centre]))
    rl = np.concatenate(rl)
    rl = np.unique(np.sort(rl, axis=1), axis=0) if len(rl) else np.zeros((0, 2), np.int64)
    return {"faces": np.concatenate(faces), "funit": np.concatenate(funit), "ribbon_lines": rl,
            "face_uv": np.concatenate(fuv), "face_region": np.concatenate(freg),
            "face_patch": np.concatenate(fpatch), "pins": np.unique(np.concatenate(pins)),
            "face_ribbons": np.concatenate(frib) if any_rib else None, "centres": centres}


def _joined_panels(sheets, new, off) -> dict:
    """The units' N5B8 panels in the merged numbering."""
    v_off, patch_off = off["v"], off["patch"]
    P = [s.meta["n5b8"] for s in sheets]
    return {
        "panels": np.concatenate([new[p["panels"] + v_off[k]] for k, p in enumerate(P)]),
        "panel_centres": np.concatenate([new[p["panel_centres"] + v_off[k]]
                                         for k, p in enumerate(P)]),
        "panel_uv": np.concatenate([p["panel_uv"] for p in P]),
        "panel_patch": np.concatenate([p["panel_patch"] + patch_off[k] for k, p in enumerate(P)]),
        "panel_region": np.concatenate([p["panel_region"] for p in P]),
    }


def _max_strain(V, faces, face_uv) -> float:
    """Largest |3D edge length / rest length - 1| of a start embedding."""
    worst = 0.0
    for a, b in ((0, 1), (1, 2), (2, 0)):
        d3 = V[faces[:, a]] - V[faces[:, b]]
        du = face_uv[:, a] - face_uv[:, b]
        l3 = np.sqrt(np.einsum("ij,ij->i", d3, d3))
        rest = np.sqrt(np.einsum("ij,ij->i", du, du))
        worst = max(worst, float(np.abs(l3 / rest - 1.0).max()))
    return worst


# ===================================================================== construction
def default_ribbons(length: float, width: float = DEFAULT_RIBBON_WIDTH) -> RibbonGroup:
    """Ribbons of a seam in an assembly: the prototype's 13 mm ribbons side by side when
    the seam is a multiple of the width (so the grids of joined edges match), else five
    ribbons filling the seam."""
    c = length / width
    if abs(c - round(c)) < 1e-9 and round(c) >= 1:
        return RibbonGroup(count=int(round(c)), width=width)
    return RibbonGroup(count=5, width=length / 5)


def _quad(centre, d1, d2, l1, l2, outward):
    """A patch with its corner at ``centre`` spanning ``l1*d1`` and ``l2*d2``, ordered so
    that ``u x v`` points along ``outward``."""
    d1, d2 = np.asarray(d1, float), np.asarray(d2, float)
    if np.dot(np.cross(d1, d2), outward) > 0:
        return (np.asarray(centre, float), d1, d2, float(l1), float(l2))
    return (np.asarray(centre, float), d2, d1, float(l2), float(l1))


def units_from_patches(patches, *, labels=None, ribbon_width=DEFAULT_RIBBON_WIDTH,
                       key_tol=1e-6) -> list:
    """Group patches ``(centre, u_dir, v_dir, L_u, L_v)`` by their centre into units.

    Around a centre the patches must form one cycle (patch i+1's ``v`` direction is
    patch i's ``u`` direction); the cycle fixes the corner's patch order.
    """
    groups = {}
    for i, (c, a, b, la, lb) in enumerate(patches):
        key = tuple(np.round(np.asarray(c) / key_tol).astype(np.int64))
        groups.setdefault(key, []).append(i)
    units = []
    for key, idx in groups.items():
        P = [patches[i] for i in idx]
        vdir = {tuple(np.round(p[2]).astype(int)): j for j, p in enumerate(P)}
        order, j = [], 0
        for _ in range(len(P)):
            order.append(j)
            nxt = vdir.get(tuple(np.round(P[j][1]).astype(int)))
            if nxt is None:
                raise GeometryError(f"units_from_patches: the patches around "
                                    f"{np.asarray(P[0][0]).tolist()} do not close into a corner")
            j = nxt
        if j != 0 or len(set(order)) != len(P):
            raise GeometryError(f"units_from_patches: the patches around "
                                f"{np.asarray(P[0][0]).tolist()} do not form one cycle")
        lengths = np.array([[P[k][3], P[k][4]] for k in order])
        seams = lengths[:, 0]
        corner = Corner(n=len(P), lengths=lengths,
                        groups=tuple(default_ribbons(L, ribbon_width) for L in seams))
        E = np.array([P[k][1] for k in order])
        lab = labels(P[0][0]) if callable(labels) else ""
        units.append(Unit(corner=corner, label=lab, origin=np.asarray(P[0][0], float), seam_dirs=E))
    return units


def detect_joints(units, *, offset: int = 0, tol: float = 1e-6) -> list:
    """Joints between folded units found geometrically: an outer edge ``F`` lying on an
    outer edge ``E`` of another unit, traversed the other way, joins ``E``'s chain."""
    refs, P0, P1 = [], [], []
    for k, u in enumerate(units):
        for p in range(u.corner.n):
            for s in ("a", "b"):
                a, b = u.edge_points(p, s)
                refs.append((k + offset, p, s))
                P0.append(a)
                P1.append(b)
    P0, P1 = np.array(P0), np.array(P1)
    D = P1 - P0
    Ln = np.linalg.norm(D, axis=1)
    Dn = D / Ln[:, None]
    unit_of = np.array([r[0] for r in refs])
    joints, taken = [], set()

    def on_segment(E, pts):
        w = pts - P0[E]
        t = w @ Dn[E]
        perp = np.linalg.norm(w - t[:, None] * Dn[E], axis=1)
        return (perp < tol) & (t > -tol) & (t < Ln[E] + tol), t

    order = np.argsort(-Ln, kind="stable")
    for E in order:
        if E in taken:
            continue
        cand = np.flatnonzero((unit_of != unit_of[E]) & (Dn @ Dn[E] < -1 + 1e-9))
        cand = np.array([c for c in cand if c not in taken], dtype=np.int64)
        if len(cand) == 0:
            continue
        ok0, t0 = on_segment(E, P0[cand])
        ok1, _ = on_segment(E, P1[cand])
        sel = cand[ok0 & ok1]
        if len(sel) == 0:
            continue
        ts = t0[ok0 & ok1]
        chain = sel[np.argsort(-ts)]          # from E's end towards its start
        if abs(Ln[chain].sum() - Ln[E]) > tol:
            raise GeometryError(f"detect_joints: edge {refs[E]} is only partly covered by "
                                f"{[refs[c] for c in chain]}")
        taken.add(E)
        taken.update(chain.tolist())
        joints.append(Joint(a=(refs[E],), b=tuple(refs[c] for c in chain),
                            kind="local" if len(chain) == 1 else "chain"))
    return joints


def free_loops(units, joints, *, offset: int = 0, tol: float = 1e-6) -> list:
    """Free outer edges (in no joint) chained into closed loops, each as a list of refs
    (consecutive edges: one's end is the next one's start)."""
    used = {r for J in joints for r in J.a + J.b}
    refs, P0, P1 = [], [], []
    for k, u in enumerate(units):
        for p in range(u.corner.n):
            for s in ("a", "b"):
                r = (k + offset, p, s)
                if r in used:
                    continue
                a, b = u.edge_points(p, s)
                refs.append(r)
                P0.append(a)
                P1.append(b)
    P0, P1 = np.array(P0), np.array(P1)
    left = set(range(len(refs)))
    loops = []
    while left:
        i = min(left)
        loop = [i]
        left.discard(i)
        while True:
            d = np.linalg.norm(P0 - P1[loop[-1]], axis=1)
            nxt = [j for j in np.flatnonzero(d < tol) if j in left]
            if not nxt:
                break
            loop.append(nxt[0])
            left.discard(nxt[0])
        loops.append([refs[j] for j in loop])
    return loops


def loop_joints(units, upper, lower, *, shift: int = 0, kind: str = "loop", rtol=None) -> list:
    """Glue loop ``upper`` to loop ``lower`` (reversed), starting ``shift`` edges along
    ``lower``; split into the smallest joints whose ends coincide on both sides."""
    rtol = TOL.compat_rtol if rtol is None else rtol
    lower = list(lower)
    # traversing upper forwards = traversing lower backwards
    m = len(lower)
    start = (-shift) % m
    low_rev = [lower[(start - 1 - i) % m] for i in range(m)]
    la = np.array([units[u].edge_length(p, s) for u, p, s in upper])
    lb = np.array([units[u].edge_length(p, s) for u, p, s in low_rev])
    ca, cb = np.cumsum(la), np.cumsum(lb)
    tol = rtol * max(ca[-1], cb[-1])
    joints, ia, ib = [], 0, 0
    while ia < len(la) and ib < len(lb):
        ja, jb = ia, ib
        while abs(ca[ja] - cb[jb]) > tol:
            if ca[ja] < cb[jb]:
                ja += 1
            else:
                jb += 1
            if ja >= len(la) or jb >= len(lb):
                ja, jb = len(la) - 1, len(lb) - 1
                break
        a = tuple(upper[ia:ja + 1])
        b = tuple(reversed(low_rev[ib:jb + 1]))
        single = len(a) == len(b) == 1
        joints.append(Joint(a=a, b=b, kind="local" if single else kind))
        ia, ib = ja + 1, jb + 1
    if ia < len(la) or ib < len(lb):  # leftover edges: glue them to the last joint
        last = joints.pop()
        joints.append(Joint(a=last.a + tuple(upper[ia:]),
                            b=tuple(reversed(low_rev[ib:])) + last.b, kind=kind))
    return joints


# ===================================================================== builders
_X, _Y, _Z = np.eye(3)
ROT45_SIGN = 1.0


def half_column_patches(x0, y0, z0, A, B, H, *, up: bool = True, side=None):
    """Patches of a half-column (4 Bi3): a box face ``A x B`` at height ``z0 + H`` (or
    ``z0`` when ``up`` is False) with walls of height H, open at the other end.

    Returns a list of patches ``(centre, u, v, L_u, L_v)``.
    """
    ztop = z0 + H if up else z0
    zdir = -_Z if up else _Z          # walls run from the face towards the open end
    out_face = _Z if up else -_Z
    cx, cy = x0 + A / 2, y0 + B / 2
    patches = []
    for sx in (0, 1):
        for sy in (0, 1):
            c = np.array([x0 + sx * A, y0 + sy * B, ztop])
            dx = _X * (1 if sx == 0 else -1)
            dy = _Y * (1 if sy == 0 else -1)
            patches.append(_quad(c, dx, dy, A / 2, B / 2, out_face))
            patches.append(_quad(c, dx, zdir, A / 2, H, -dy))   # wall in the plane y = c_y
            patches.append(_quad(c, dy, zdir, B / 2, H, -dx))   # wall in the plane x = c_x
    return patches


def _build(name, patches, *, labels=None, ribbon_width=DEFAULT_RIBBON_WIDTH, meta=None):
    units = units_from_patches(patches, labels=labels, ribbon_width=ribbon_width)
    joints = detect_joints(units)
    return units, joints


def half_column(*, side: float = 65.0, height: float = 65.0, depth: float | None = None,
                ribbon_width: float = DEFAULT_RIBBON_WIDTH, up: bool = True,
                name: str = "half_column") -> Assembly:
    """Half-column of 4 Bi3: box top ``2*side x 2*depth`` with walls of height ``height``."""
    side = check_positive(side, "side")
    depth = side if depth is None else check_positive(depth, "depth")
    height = check_positive(height, "height")
    units, joints = _build(name, half_column_patches(0, 0, 0, 2 * side, 2 * depth, height, up=up),
                           ribbon_width=ribbon_width)
    asm = Assembly(name=name, units=tuple(units), joints=tuple(joints),
                   meta={"side": side, "depth": depth, "height": height})
    asm.check()
    return asm


def _column_halves(side_up, height_up, side_low, height_low, ribbon_width, lower_label="lower",
                   upper_label="upper"):
    up = units_from_patches(half_column_patches(0, 0, height_low, 2 * side_up, 2 * side_up,
                                                height_up, up=True), ribbon_width=ribbon_width)
    low = units_from_patches(half_column_patches(0, 0, 0, 2 * side_low, 2 * side_low,
                                                 height_low, up=False), ribbon_width=ribbon_width)
    up = [replace(u, label=f"{upper_label} #{k + 1}") for k, u in enumerate(up)]
    low = [replace(u, label=f"{lower_label} #{k + 5}") for k, u in enumerate(low)]
    return up, low


def column8(*, side: float = 65.0, height: float = 65.0, upper_side: float | None = None,
            upper_height: float | None = None, rotate45: bool = False,
            ribbon_width: float = DEFAULT_RIBBON_WIDTH) -> Assembly:
    """The 8 x Bi3 column: upper half-column #1-4 on a lower half-column #5-8.

    ``side`` is half the column's width (a patch side), ``height`` half its height.
    ``upper_side`` / ``upper_height`` build the upper part with other lengths; the
    mid-height loop then violates ``L_upper = L_lower`` unless the loops are equally long.
    ``rotate45`` glues the upper loop one patch edge (1/8 of the loop, 45 deg) further.
    """
    side = check_positive(side, "side")
    height = check_positive(height, "height")
    su = side if upper_side is None else check_positive(upper_side, "upper_side")
    hu = height if upper_height is None else check_positive(upper_height, "upper_height")
    up, low = _column_halves(su, hu, side, height, ribbon_width)
    units = up + low
    ju = detect_joints(up)
    jl = detect_joints(low, offset=len(up))
    (loop_u,) = free_loops(up, ju)
    (loop_l,) = free_loops(low, jl, offset=len(up))
    loop_u = _start_at_min(units, loop_u)
    loop_l = _align_loop(units, loop_l, loop_u)
    jm = loop_joints(units, loop_u, loop_l, shift=1 if rotate45 else 0)
    name = "column8_rot45" if rotate45 else "column8"
    if rotate45:
        # start shape: the upper half turned by 45 deg about the column axis
        c = np.array([side, side, 0.0])
        R = _rot_z(ROT45_SIGN * math.pi / 4)
        up = [replace(u, origin=(R @ (u.origin - c)) + c, seam_dirs=u.seam_dirs @ R.T) for u in up]
        units = up + low
    asm = Assembly(name=name, units=tuple(units), joints=tuple(ju + jl + jm),
                   meta={"side": side, "height": height, "upper_side": su, "upper_height": hu,
                         "L_upper": _loop_length(units, loop_u),
                         "L_lower": _loop_length(units, loop_l)})
    asm.check()
    return asm


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _loop_length(units, loop):
    return float(sum(units[u].edge_length(p, s) for u, p, s in loop))


def _edge_mid(units, ref):
    u, p, s = ref
    a, b = units[u].edge_points(p, s)
    return 0.5 * (a + b)


def _start_at_min(units, loop):
    """Rotate a loop to start at the edge whose start point has the smallest (x, y)."""
    keys = []
    for r in loop:
        a, _ = units[r[0]].edge_points(r[1], r[2])
        keys.append((round(a[0], 6), round(a[1], 6)))
    k = min(range(len(loop)), key=lambda i: keys[i])
    return loop[k:] + loop[:k]


def _align_loop(units, lower, upper):
    """Rotate ``lower`` so that its last edge ends where ``upper``'s first edge starts
    (in plan view), i.e. shift 0 glues edges that lie above each other."""
    a0, _ = units[upper[0][0]].edge_points(upper[0][1], upper[0][2])
    best, bi = None, 0
    for i, r in enumerate(lower):
        _, e = units[r[0]].edge_points(r[1], r[2])
        d = np.hypot(e[0] - a0[0], e[1] - a0[1])
        if best is None or d < best:
            best, bi = d, i
    k = (bi + 1) % len(lower)
    return lower[k:] + lower[:k]


def column_bi2(*, side: float = 65.0, height: float = 65.0, ridge_height: float | None = None,
               ribbon_width: float = DEFAULT_RIBBON_WIDTH) -> Assembly:
    """Column with the upper part replaced by two Bi2 (a pinched, gable-like top).

    Each Bi2 has a ridge seam (to the ridge midpoint, length ``2*side``) and a seam down
    the middle of a column face (length ``ridge_height``, default ``height``); each of its
    two patches meets the lower loop along one ``2*side`` edge (two lower patch edges)
    and the other Bi2 along a vertical edge.
    """
    side = check_positive(side, "side")
    height = check_positive(height, "height")
    rh = height if ridge_height is None else check_positive(ridge_height, "ridge_height")
    low = units_from_patches(half_column_patches(0, 0, 0, 2 * side, 2 * side, height, up=False),
                             ribbon_width=ribbon_width)
    low = [replace(u, label=f"lower #{k + 3}") for k, u in enumerate(low)]
    jl = detect_joints(low, offset=2)
    R_, V_ = 2 * side, rh
    bi2 = []
    r = math.sqrt(max(V_ * V_ - side * side, 0.0)) or 0.5 * V_
    for k in range(2):
        # seam 0: the ridge (length R_), seam 1: down the middle of a face (length V_)
        corner = Corner(n=2, lengths=[[R_, V_], [V_, R_]],
                        groups=(default_ribbons(R_, ribbon_width), default_ribbons(V_, ribbon_width)))
        bi2.append(Unit(corner=corner, label=f"upper #{k + 1}",
                        origin=np.array([-side if k == 0 else 3 * side, side, height + r]),
                        place=_gable_start(k, side, height, r, R_, V_)))
    units = bi2 + low
    (loop_l,) = free_loops(low, jl, offset=2)
    # Bi2 k: outline P1.a (V), P1.b (R), P2.a (R), P2.b (V) [0-based patches 0, 1]
    # joints between the two Bi2: the vertical edges (patch 0 side a of one with patch 1
    # side b of the other)
    jb = [Joint(a=((0, 0, "a"),), b=((1, 1, "b"),)), Joint(a=((1, 0, "a"),), b=((0, 1, "b"),))]
    upper_loop = [(0, 0, "b"), (0, 1, "a"), (1, 0, "b"), (1, 1, "a")]
    # start the lower loop at the middle of face x = 0 (where Bi2 #1's face seam lands)
    loop_l = _start_lower_at(units, loop_l, np.array([side, 2 * side]))
    jm = loop_joints(units, upper_loop, loop_l, kind="chain")
    asm = Assembly(name="column_bi2", units=tuple(units), joints=tuple(jb + jl + jm),
                   meta={"side": side, "height": height, "ridge_height": rh,
                         "L_upper": _loop_length(units, upper_loop),
                         "L_lower": _loop_length(units, loop_l)})
    asm.check()
    return asm


def _start_lower_at(units, loop, xy):
    """Rotate a loop so it *ends* at the plan point ``xy`` (so it is glued, reversed,
    starting there)."""
    best, bi = None, 0
    for i, r in enumerate(loop):
        _, e = units[r[0]].edge_points(r[1], r[2])
        d = np.hypot(e[0] - xy[0], e[1] - xy[1])
        if best is None or d < best:
            best, bi = d, i
    k = (bi + 1) % len(loop)
    return loop[k:] + loop[:k]


def _gable_start(k, s, H, r, R, V):
    """Start positions of Bi2 #k of :func:`column_bi2`: a pinched (gable) top. The ridge
    (seam 0, length R = 2s) runs along x at height H + r from the ridge end beyond the
    column face to the column's mid-plane; patch 0 blends from the ridge down to the back
    half-rim, patch 1 to the front half-rim (rim points by arc length), so seams, ridge
    and rim are placed at their rest lengths and the rest is a bilinear blend."""

    def rim(w, back):
        w = np.clip(w, 0.0, 2 * s)
        yc = 2 * s if back else 0.0
        first = w <= s                      # from the face middle (0, s) to the rim corner
        x = np.where(first, 0.0, w - s)
        y = np.where(first, s + (w if back else -w), yc)
        return np.stack([x, y, np.full_like(w, H)], axis=1)

    def ridge(w):
        return np.stack([-s + w, np.full_like(w, s), np.full_like(w, H + r)], axis=1)

    def place(sheet):
        vp = np.asarray(sheet.meta["vertex_patch"])
        uv = np.asarray(sheet.meta["vertex_uv"])
        u, v = uv[:, 0], uv[:, 1]
        w_r = np.where(vp == 0, u, v)                 # along the ridge
        f = np.where(vp == 0, v, u) / V               # 0 at the ridge, 1 at the rim
        X = (1 - f)[:, None] * ridge(w_r) + f[:, None] * np.where(
            (vp == 0)[:, None], rim(w_r, True), rim(w_r, False))
        if k == 1:  # Bi2 #2: turned by 180 deg about the column axis
            X = np.stack([2 * s - X[:, 0], 2 * s - X[:, 1], X[:, 2]], axis=1)
        return X

    return place


def polycube_patches(cells, size, *, skip_faces=()):
    """Quadrant patches of the surface of a union of cubes.

    Every boundary face (``size x size`` square) is split into four quadrants, each
    assigned to the lattice vertex at its corner, so units sit at the lattice vertices
    (convex corners Bi3, flat Bi4, L-shaped reflex vertices Bi5, ...).
    """
    cells = {tuple(int(v) for v in c) for c in cells}
    half = size / 2.0
    patches = []
    for c in sorted(cells):
        for ax in range(3):
            for sgn in (-1, 1):
                nb = list(c)
                nb[ax] += sgn
                if tuple(nb) in cells or (c, ax, sgn) in skip_faces:
                    continue
                normal = np.zeros(3)
                normal[ax] = sgn
                centre = (np.array(c, float) + 0.5) * size
                centre[ax] += sgn * half
                o1, o2 = [a for a in range(3) if a != ax]
                for s1 in (-1, 1):
                    for s2 in (-1, 1):
                        corner = centre.copy()
                        corner[o1] += s1 * half
                        corner[o2] += s2 * half
                        d1 = np.zeros(3)
                        d1[o1] = -s1
                        d2 = np.zeros(3)
                        d2[o2] = -s2
                        patches.append(_quad(corner, d1, d2, half, half, normal))
    return patches


def _rotate_patches(patches, R, t):
    R = np.asarray(R, dtype=np.float64)
    return [(R @ c + t, R @ a, R @ b, la, lb) for c, a, b, la, lb in patches]


def elbow_patches(side: float):
    """Patches of the paper's elbow link (edge ``2*side`` square tube bent 90 deg):

    - half-column "z" (4 Bi3): cap at ``z = 4s``, walls down to ``z = 3s``;
    - half-column "x" (4 Bi3): cap at ``x = 4s``, walls back to ``x = 3s``;
    - two Bi5 at the inner bend ``(2s, 0|2s, 2s)``: a quarter of each leg's inner wall,
      the whole side face of the bend and the two side walls up to the caps;
    - one Bi4 at the middle of the outer bend edge ``(0, s, 0)``: the outer walls of both
      legs up to the caps (four 65 x 195 mm patches at the default size).
    The outer bend corners ``(0, 0|2s, 0)`` are junctions of three patch corners (+90 deg).
    """
    s = side
    out = half_column_patches(0, 0, 3 * s, 2 * s, 2 * s, s, up=True)          # leg along z
    Ry = np.array([[0, 0, 1.0], [0, 1, 0], [-1, 0, 0]])                       # +z -> +x
    out += _rotate_patches(half_column_patches(0, 0, 0, 2 * s, 2 * s, s, up=True), Ry,
                           np.array([3 * s, 0.0, 2 * s]))                     # leg along x
    for yc, sy in ((0.0, 1.0), (2 * s, -1.0)):
        c = np.array([2 * s, yc, 2 * s])
        side_out = -sy * _Y
        out += [_quad(c, _X, sy * _Y, s, s, _Z),            # x-leg's inner (top) wall
                _quad(c, _Z, sy * _Y, s, s, _X),            # z-leg's inner wall
                _quad(c, -_X, -_Z, 2 * s, 2 * s, side_out),  # the bend's side face
                _quad(c, _X, -_Z, s, 2 * s, side_out),       # x-leg's side wall
                _quad(c, -_X, _Z, 2 * s, s, side_out)]       # z-leg's side wall
    c = np.array([0.0, s, 0.0])
    for sy in (-1.0, 1.0):
        out.append(_quad(c, sy * _Y, _Z, s, 3 * s, -_X))     # outer wall of the z-leg
        out.append(_quad(c, sy * _Y, _X, s, 3 * s, -_Z))     # outer wall of the x-leg
    return out


def elbow(*, side: float = 65.0, ribbon_width: float = DEFAULT_RIBBON_WIDTH,
          remove_cap: bool = False, reading: str = "paper") -> Assembly:
    """Elbow link: two half-columns joined by two Bi5 and one Bi4 (see
    :func:`elbow_patches`); ``remove_cap``: the arm (the half-column at the end of the
    z-leg removed, leaving its open loop, where the arm is fixed to its support).

    ``reading="polycube"``: the alternative L of three cubes with a unit at every
    lattice vertex (10 Bi3, 4 Bi4, 2 Bi5).
    """
    from ..validation import check_choice

    side = check_positive(side, "side")
    reading = check_choice(reading, ("paper", "polycube"), "reading")
    if reading == "paper":
        patches = elbow_patches(side)
        zend, xend = 4 * side, 4 * side
    else:
        patches = polycube_patches([(0, 0, 0), (1, 0, 0), (0, 0, 1)], 2 * side)
        zend, xend = 4 * side, 4 * side
    units = units_from_patches(patches, ribbon_width=ribbon_width)
    labelled = []
    for u in units:
        o = u.origin
        if u.corner.n == 3 and abs(o[0] - xend) < 1e-6:
            lab = "half-column x"
        elif u.corner.n == 3 and abs(o[2] - zend) < 1e-6:
            lab = "half-column z"
        elif u.corner.n == 5:
            lab = "inner bend"
        else:
            lab = "bend"
        labelled.append(replace(u, label=lab))
    if remove_cap:
        labelled = [u for u in labelled if u.label != "half-column z"]
    # order: half-column z, half-column x, Bi5, the rest
    rank = {"half-column z": 0, "half-column x": 1, "inner bend": 2, "bend": 3}
    labelled.sort(key=lambda u: rank[u.label])
    joints = detect_joints(labelled)
    name = "arm" if remove_cap else "elbow"
    asm = Assembly(name=name, units=tuple(labelled), joints=tuple(joints),
                   meta={"side": side, "reading": reading})
    asm.check()
    return asm


def metasurface(pattern, *, side: float = 65.0, height: float = 65.0,
                ribbon_width: float = DEFAULT_RIBBON_WIDTH, name: str = "metasurface") -> Assembly:
    """A Bi4 sheet of ``N x M`` squares (each ``2*side``, one Bi4 unit) where the squares
    marked 1 are replaced by half-columns of 4 Bi3 (walls ``height``).

    Each 4-connected group of marked squares must be a rectangle; it becomes one
    rectangular half-column (4 Bi3 with longer seams). Groups may not touch, not even at
    a corner (the surface would not be a manifold there).
    """
    from scipy.ndimage import label as cc_label

    P = np.asarray(pattern)
    if P.ndim != 2 or P.size == 0:
        raise InputError(f"pattern: expected a 2D array of 0/1, got shape {P.shape}")
    P = P.astype(bool)
    side = check_positive(side, "side")
    height = check_positive(height, "height")
    s2 = 2 * side
    lab, nlab = cc_label(P)
    lab8, nlab8 = cc_label(P, structure=np.ones((3, 3)))
    if nlab8 != nlab:
        raise GeometryError("pattern: two half-columns touch at a corner (the sheet would not "
                            "be a manifold there); separate them by a substrate square")
    patches = []
    rects = []
    for k in range(1, nlab + 1):
        ii, jj = np.nonzero(lab == k)
        i0, i1, j0, j1 = ii.min(), ii.max(), jj.min(), jj.max()
        if len(ii) != (i1 - i0 + 1) * (j1 - j0 + 1):
            raise GeometryError(f"pattern: the half-column group at row {i0}, column {j0} is "
                                f"not a rectangle (rectangular cross-sections only)")
        rects.append((int(i0), int(j0), int(i1 - i0 + 1), int(j1 - j0 + 1)))
        patches += half_column_patches(j0 * s2, i0 * s2, 0.0, (j1 - j0 + 1) * s2,
                                       (i1 - i0 + 1) * s2, height, up=True)
    for i, j in zip(*np.nonzero(~P)):
        c = np.array([(j + 0.5) * s2, (i + 0.5) * s2, 0.0])
        for dx in (-1, 1):
            for dy in (-1, 1):
                patches.append(_quad(c, dx * _X, dy * _Y, side, side, _Z))
    units = units_from_patches(patches, ribbon_width=ribbon_width)
    units = [replace(u, label="half-column" if u.corner.n == 3 else "sheet") for u in units]
    joints = detect_joints(units)
    asm = Assembly(name=name, units=tuple(units), joints=tuple(joints),
                   meta={"pattern": P.astype(int).tolist(), "half_columns": rects,
                         "side": side, "height": height})
    asm.check()
    return asm


#: Surface I: 16 single half-columns on a 9 x 9 Bi4 sheet (every other square, with a
#: substrate border) -- our reading of the paper's "sixteen squares removed"
SURFACE_I = np.zeros((9, 9), dtype=int)
SURFACE_I[1::2, 1::2] = 1


def open_corner(n: int = 7, *, side: float = 65.0,
                ribbon_width: float = DEFAULT_RIBBON_WIDTH) -> Assembly:
    """An open assembly around a Bi7 or Bi8: the Bi_n centre with a Bi4 joined to the
    side a of each of its patches (n skirt squares, free outer boundary). Our reading of
    the supplementary's open assemblies; the start embedding is the corner's saddle with
    the Bi4 skirts laid roughly outward."""
    if n not in (7, 8):
        raise InputError(f"n: open assemblies are built here around Bi7 or Bi8, got {n!r}")
    side = check_positive(side, "side")
    centre = Corner(n=n, lengths=np.full((n, 2), side),
                    groups=tuple(default_ribbons(side, ribbon_width) for _ in range(n)))
    units = [Unit(corner=centre, label="centre")]
    joints = []
    sq = Corner(n=4, lengths=np.full((4, 2), side),
                groups=tuple(default_ribbons(side, ribbon_width) for _ in range(4)))
    # place each skirt square beyond its edge (rough start; joined vertices are averaged)
    from .embed import cone_curve
    from .mesh import patch_angle

    curve = cone_curve(n)
    alpha = np.array([patch_angle(n, p) for p in range(n)])
    for p in range(n):  # a skirt square on every patch's side a (skirts never touch)
        k = len(units)
        units.append(Unit(corner=sq, label=f"skirt P{p + 1}",
                          place=_skirt_start(curve, alpha[p], side, side, side)))
        joints.append(Joint(a=((0, p, "a"),), b=((k, 0, "a"),)))
    asm = Assembly(name=f"open_bi{n}", units=tuple(units), joints=tuple(joints),
                   meta={"side": side, "centre": f"Bi{n}"})
    asm.check()
    return asm


def _skirt_start(curve, alpha_p, a_p, b_p, a_sq):
    """Start positions of a Bi4 skirt glued (reversed) to side a of a centre patch: its
    flat development is laid beyond that side in the centre patch's frame,
    ``(x, y) -> (a_p + a_sq - x, b_p - y)``, and embedded with the centre's cone map, so
    the start is exactly isometric as a smooth surface."""
    from .mesh import patch_angle

    def place(sheet):
        vp = np.asarray(sheet.meta["vertex_patch"])
        uv = np.asarray(sheet.meta["vertex_uv"])
        al = np.array([patch_angle(4, q) for q in range(4)])[vp]
        r0 = np.hypot(uv[:, 0], uv[:, 1])
        th0 = al + np.arctan2(uv[:, 1], uv[:, 0])
        x, y = r0 * np.cos(th0), r0 * np.sin(th0)      # the skirt's flat development
        u, v = a_p + a_sq - x, b_p - y                  # in the centre patch's frame
        r = np.hypot(u, v)
        th = alpha_p + np.arctan2(v, u)
        return r[:, None] * curve.gamma(curve.phi_of_theta(th))

    return place




def build_assembly(name: str, **kwargs) -> Assembly:
    """Build a named assembly (see :data:`ASSEMBLY_NAMES`)."""
    from ..validation import check_choice

    name = check_choice(name, ASSEMBLY_NAMES + ("metasurface",), "assembly")
    if name == "column8":
        return column8(**kwargs)
    if name == "column8_rot45":
        return column8(rotate45=True, **kwargs)
    if name == "column_bi2":
        return column_bi2(**kwargs)
    if name == "half_column":
        return half_column(**kwargs)
    if name == "elbow":
        return elbow(**kwargs)
    if name == "arm":
        return elbow(remove_cap=True, **kwargs)
    if name in ("open_bi7", "open_bi8"):
        return open_corner(int(name[-1]), **kwargs)
    if name == "surface_I":
        return metasurface(SURFACE_I, name="surface_I", **kwargs)
    pattern = kwargs.pop("pattern", None)
    if pattern is None:
        raise InputError("assembly metasurface: give pattern= (a 2D 0/1 array)")
    return metasurface(pattern, **kwargs)


def assembly_mesh(name, *, h: float = 5.0, woven: bool = True, extra_pins=0, seed: int = 0,
                  element: str = "tri", smooth_start: bool = True, **kwargs) -> SheetMesh:
    """Mesh of a named assembly (or of an :class:`Assembly`) with exact rest metric.

    Parameters
    ----------
    name : str or Assembly
        One of :data:`ASSEMBLY_NAMES` (or "metasurface" with ``pattern=``).
    h, woven, extra_pins, seed, element
        As in :func:`~wovenscan.geometry.mesh.corner_mesh`.
    **kwargs
        Builder parameters (``side``, ``height``, ``upper_side``, ``pattern`` ...).
    """
    asm = name if isinstance(name, Assembly) else build_assembly(name, **kwargs)
    return asm.mesh(h=h, woven=woven, extra_pins=extra_pins, seed=seed, element=element,
                    smooth_start=smooth_start)
