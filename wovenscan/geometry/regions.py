"""Regions of the woven section with physical extent, and their exact areas per face.

The woven section (DESIGN.md, "Effective section properties") has three kinds of
region besides the two-layer overlap:

- **bands** of width ``band_width`` centred on the lines where one ribbon layer is
  cut: the lines between neighbouring parallel ribbons of a dense weave (the sheet's
  ``ribbon_line_edges``) and the patch seams (edges whose two faces lie in different
  patches: only the group crossing the seam continues over it);
- **pins**: discs of radius ``pin_radius`` about the pin vertices (split pins bond the
  two layers there);
- the rest keeps the section of its face's weave region.

The regions live in the flat development of each patch (``face_uv``), where ribbon
lines and seams run along the patch axes; a band is the rectangle
``[c − b/2, c + b/2] × [lo, hi]`` about the line segment ``u = c, v ∈ [lo, hi]`` (or
the same with u and v swapped). The area of every face inside the pins and inside the
union of bands is computed exactly by clipping the face's triangle against convex
pieces (Sutherland–Hodgman, vectorised over face–piece pairs): bands along one axis of
a patch are disjoint, so area(U ∪ V) = Σ area(U_i) + Σ area(V_j) − Σ area(U_i ∩ V_j);
a pin disc is clipped as the regular 64-gon of the same area (its area exact, its
outline within 0.1 % of the radius). Pins must not touch a band nor each other
(checked), so the three areas of a face add up to its area.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import GeometryError
from .sheet import SheetMesh

#: sides of the polygon standing in for a pin's disc (same area as the disc)
PIN_POLYGON_SIDES = 64
#: coordinates of line segments are merged when they agree to this (mm)
_LINE_ATOL = 1e-6


@dataclass(frozen=True, eq=False)
class SectionRegions:
    """Bands and pins of a sheet, in patch development coordinates.

    Attributes
    ----------
    band_width, pin_radius : float
        mm.
    lines : (k, 5) float
        ``patch, axis (0: line u = c, 1: line v = c), c, lo, hi`` of every maximal band
        line segment.
    pins : (q, 3) float
        ``patch, u, v`` of every pin centre (a pin on a seam appears in both patches).
    """

    band_width: float
    pin_radius: float
    lines: np.ndarray
    pins: np.ndarray

    def rectangles(self) -> np.ndarray:
        """``(k, 5)`` ``patch, u0, u1, v0, v1`` of every band."""
        p, ax, c, lo, hi = self.lines.T
        b = 0.5 * self.band_width
        u0 = np.where(ax == 0, c - b, lo)
        u1 = np.where(ax == 0, c + b, hi)
        v0 = np.where(ax == 0, lo, c - b)
        v1 = np.where(ax == 0, hi, c + b)
        return np.stack([p, u0, u1, v0, v1], axis=1)


# ------------------------------------------------------------------------ clipping
def clip_convex_area(tri: np.ndarray, planes: np.ndarray) -> np.ndarray:
    """Areas of triangles clipped by half-planes.

    Parameters
    ----------
    tri : (k, 3, 2) float
        Triangles (any orientation).
    planes : (k, H, 3) float
        Half-planes ``a x + b y <= c`` (rows ``a, b, c``); each triangle is intersected
        with all H of its own.

    Returns
    -------
    (k,) float
        Area of each intersection (0 where empty).
    """
    tri = np.asarray(tri, dtype=np.float64)
    planes = np.asarray(planes, dtype=np.float64)
    k, H = planes.shape[0], planes.shape[1]
    M = 3 + H
    P = np.zeros((k, M, 2))
    P[:, :3] = tri
    cnt = np.full(k, 3, dtype=np.int64)
    for h in range(H):
        w = min(int(cnt.max(initial=0)), M - 1)   # vertices in use (one more after a cut)
        idx = np.arange(w)
        a, b, c = planes[:, h, 0:1], planes[:, h, 1:2], planes[:, h, 2:3]
        s = a * P[:, :w, 0] + b * P[:, :w, 1] - c                    # (k, w)
        valid = idx[None] < cnt[:, None]
        # only polygons this half-plane cuts change (most pairs lie wholly inside)
        cut = np.flatnonzero((valid & (s > 0)).any(axis=1))
        if not len(cut):
            continue
        Pc, sc, cc, vc = P[cut, :w], s[cut], cnt[cut], valid[cut]
        rows = np.arange(len(cut))[:, None]
        nxt = (idx[None] + 1) % np.maximum(cc, 1)[:, None]
        Pn, sn = Pc[rows, nxt], sc[rows, nxt]
        ins, insn = sc <= 0, sn <= 0
        denom = np.where(sc != sn, sc - sn, 1.0)
        X = Pc + (Pn - Pc) * (sc / denom)[..., None]
        out = np.stack([Pc, X], axis=2).reshape(len(cut), 2 * w, 2)
        keep = np.stack([vc & ins, vc & (ins != insn)], axis=2).reshape(len(cut), 2 * w)
        order = np.argsort(~keep, axis=1, kind="stable")[:, :w + 1]
        P[cut, :w + 1] = np.take_along_axis(out, order[..., None], axis=1)
        cnt[cut] = keep.sum(axis=1)
    idx = np.arange(M)
    rows = np.arange(k)[:, None]
    valid = idx[None] < cnt[:, None]
    nxt = (idx[None] + 1) % np.maximum(cnt, 1)[:, None]
    Pn = P[rows, nxt]
    cross = P[..., 0] * Pn[..., 1] - Pn[..., 0] * P[..., 1]
    return 0.5 * np.abs(np.where(valid, cross, 0.0).sum(axis=1))


def _rect_planes(u0, u1, v0, v1) -> np.ndarray:
    """(k, 4, 3) half-planes of axis-aligned rectangles."""
    one, zero = np.ones_like(u0), np.zeros_like(u0)
    return np.stack([np.stack([-one, zero, -u0], -1), np.stack([one, zero, u1], -1),
                     np.stack([zero, -one, -v0], -1), np.stack([zero, one, v1], -1)], axis=1)


def _disc_planes(cu, cv, r, sides: int = PIN_POLYGON_SIDES) -> np.ndarray:
    """(k, sides, 3) half-planes of the regular polygon with the disc's area."""
    apothem = r * np.sqrt(np.pi / (sides * np.tan(np.pi / sides)))
    phi = 2 * np.pi * (np.arange(sides) + 0.5) / sides
    nx, ny = np.cos(phi)[None], np.sin(phi)[None]
    c = nx * cu[:, None] + ny * cv[:, None] + apothem
    return np.stack([np.broadcast_to(nx, c.shape), np.broadcast_to(ny, c.shape), c], axis=-1)


# ------------------------------------------------------------------------ the regions
def _seam_edges(sheet: SheetMesh):
    """Half-edges (face, local k) whose edge is a ribbon line or a seam."""
    f = sheet.faces
    m = len(f)
    he = np.stack([f, np.roll(f, -1, axis=1)], axis=2).reshape(-1, 2)
    key2 = np.sort(he, axis=1)
    n = sheet.n_vertices
    key = key2[:, 0] * n + key2[:, 1]
    uk, inv = np.unique(key, return_inverse=True)
    fp = np.repeat(sheet.face_patch, 3)
    pmin = np.full(len(uk), np.iinfo(np.int64).max)
    pmax = np.full(len(uk), np.iinfo(np.int64).min)
    np.minimum.at(pmin, inv, fp)
    np.maximum.at(pmax, inv, fp)
    seam = (pmin != pmax)[inv]
    rl = sheet.ribbon_line_edges
    line = np.isin(key, rl[:, 0] * n + rl[:, 1]) if len(rl) else np.zeros(len(key), bool)
    sel = np.flatnonzero(seam | line)
    return sel // 3, sel % 3, m


def _merge_segments(p, ax, c, lo, hi) -> np.ndarray:
    """Maximal collinear segments ``(k, 5)`` from pieces (same patch, axis, c)."""
    cq = np.round(c / _LINE_ATOL).astype(np.int64)
    order = np.lexsort((lo, cq, ax, p))
    p, ax, c, cq, lo, hi = p[order], ax[order], c[order], cq[order], lo[order], hi[order]
    out = []
    i = 0
    while i < len(p):  # one pass over sorted pieces (a few hundred lines per sheet)
        j = i
        cur_hi = hi[i]
        while j + 1 < len(p) and (p[j + 1], ax[j + 1], cq[j + 1]) == (p[i], ax[i], cq[i]) \
                and lo[j + 1] <= cur_hi + _LINE_ATOL:
            j += 1
            cur_hi = max(cur_hi, hi[j])
        out.append((p[i], ax[i], c[i], lo[i], cur_hi))
        i = j + 1
    return np.array(out, dtype=np.float64).reshape(-1, 5)


def section_regions(sheet: SheetMesh, band_width: float, pin_radius: float,
                    pins: bool = True) -> SectionRegions:
    """Bands about the ribbon lines and seams of ``sheet``, and its pin discs.

    Parameters
    ----------
    sheet : SheetMesh
        Ribbon lines and seams must run along the patch axes of ``face_uv`` (true for
        every mesh of :mod:`wovenscan.geometry`, refined ones included).
    band_width, pin_radius : float
        mm (0 removes the bands or the pins).
    pins : bool
        Include the sheet's pins.

    Raises
    ------
    GeometryError
        A band line that is not along a patch axis, bands of one patch that overlap
        (``band_width`` at least the ribbon pitch), or pins that touch a band or each
        other.
    """
    fi, k, _ = _seam_edges(sheet)
    a = sheet.face_uv[fi, k]
    b = sheet.face_uv[fi, (k + 1) % 3]
    d = np.abs(b - a)
    scale = max(float(np.abs(sheet.face_uv).max()), 1.0)
    along_v = d[:, 0] <= 1e-9 * scale          # line u = c
    along_u = d[:, 1] <= 1e-9 * scale          # line v = c
    if not np.all(along_u | along_v):
        raise GeometryError("section: a ribbon line or seam edge does not run along its patch's u or v axis; "
                            "the banded woven section needs axis-aligned lines (use section='edges')")
    ax = np.where(along_v, 0, 1)
    c = np.where(along_v, a[:, 0], a[:, 1])
    lo = np.where(along_v, np.minimum(a[:, 1], b[:, 1]), np.minimum(a[:, 0], b[:, 0]))
    hi = np.where(along_v, np.maximum(a[:, 1], b[:, 1]), np.maximum(a[:, 0], b[:, 0]))
    lines = _merge_segments(sheet.face_patch[fi].astype(float), ax.astype(float), c, lo, hi) \
        if band_width > 0 else np.zeros((0, 5))
    pin_rows = _pin_centres(sheet) if (pins and pin_radius > 0) else np.zeros((0, 3))
    reg = SectionRegions(float(band_width), float(pin_radius), lines, pin_rows)
    _check_disjoint(reg)
    return reg


def _pin_centres(sheet: SheetMesh) -> np.ndarray:
    if not len(sheet.pins):
        return np.zeros((0, 3))
    hit = np.isin(sheet.faces, sheet.pins)
    fi, k = np.nonzero(hit)
    rows = np.column_stack([sheet.face_patch[fi], sheet.face_uv[fi, k]])
    return np.unique(np.round(rows, 9), axis=0)


def _check_disjoint(reg: SectionRegions) -> None:
    L = reg.lines
    for axis in (0, 1):
        for p in np.unique(L[:, 0]):
            s = L[(L[:, 0] == p) & (L[:, 1] == axis)]
            cs = np.unique(np.round(s[:, 2], 6))
            if len(cs) > 1 and np.diff(cs).min() < reg.band_width - 1e-9:
                raise GeometryError(f"band_width: {reg.band_width:g} mm bands overlap in patch {int(p) + 1} "
                                    f"(parallel lines {np.diff(cs).min():g} mm apart); use a smaller band width")
    P = reg.pins
    if len(P) > 1:
        same = P[:, None, 0] == P[None, :, 0]
        dist = np.hypot(P[:, None, 1] - P[None, :, 1], P[:, None, 2] - P[None, :, 2])
        np.fill_diagonal(same, False)
        if (same & (dist < 2 * reg.pin_radius)).any():
            raise GeometryError(f"pin_radius: {reg.pin_radius:g} mm pins overlap; use a smaller radius")
    if len(P) and len(L):
        R = reg.rectangles()
        same = P[:, None, 0] == R[None, :, 0]
        du = np.maximum(np.maximum(R[None, :, 1] - P[:, None, 1], P[:, None, 1] - R[None, :, 2]), 0)
        dv = np.maximum(np.maximum(R[None, :, 3] - P[:, None, 2], P[:, None, 2] - R[None, :, 4]), 0)
        if (same & (np.hypot(du, dv) < reg.pin_radius - 1e-9)).any():
            raise GeometryError(f"pin_radius: {reg.pin_radius:g} mm pins reach a {reg.band_width:g} mm band; "
                                "use a smaller pin radius or band width")


def _pairs(sheet, lo_u, hi_u, lo_v, hi_v, patch):
    """Face–piece pairs whose bounding boxes overlap (same patch)."""
    uv = sheet.face_uv
    fu0, fu1 = uv[..., 0].min(1), uv[..., 0].max(1)
    fv0, fv1 = uv[..., 1].min(1), uv[..., 1].max(1)
    fi, pi = [], []
    for p in np.unique(patch):  # patches: a handful per sheet
        fs = np.flatnonzero(sheet.face_patch == p)
        ps = np.flatnonzero(patch == p)
        if not len(fs) or not len(ps):
            continue
        hit = ((fu1[fs, None] > lo_u[None, ps]) & (fu0[fs, None] < hi_u[None, ps])
               & (fv1[fs, None] > lo_v[None, ps]) & (fv0[fs, None] < hi_v[None, ps]))
        a, b = np.nonzero(hit)
        fi.append(fs[a])
        pi.append(ps[b])
    if not fi:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(fi), np.concatenate(pi)


def _area_sum(sheet, planes, boxes, patch) -> np.ndarray:
    m = sheet.n_faces
    fi, pi = _pairs(sheet, *boxes, patch)
    out = np.zeros(m)
    if len(fi):
        np.add.at(out, fi, clip_convex_area(sheet.face_uv[fi], planes[pi]))
    return out


def face_region_areas(sheet: SheetMesh, reg: SectionRegions) -> dict:
    """Exact area (mm²) of every face inside the pins and inside the bands.

    Returns
    -------
    dict
        ``pin (m,)``, ``band (m,)`` (outside pins), ``rest (m,)`` (= face area − pin − band).
    """
    uv = sheet.face_uv
    d1, d2 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
    area = 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])
    band = np.zeros(sheet.n_faces)
    if len(reg.lines):
        R = reg.rectangles()
        p, u0, u1, v0, v1 = R.T
        band += _area_sum(sheet, _rect_planes(u0, u1, v0, v1), (u0, u1, v0, v1), p)
        U, V = R[reg.lines[:, 1] == 0], R[reg.lines[:, 1] == 1]
        iu, iv = np.nonzero(U[:, None, 0] == V[None, :, 0])
        if len(iu):
            a0, a1 = np.maximum(U[iu, 1], V[iv, 1]), np.minimum(U[iu, 2], V[iv, 2])
            b0, b1 = np.maximum(U[iu, 3], V[iv, 3]), np.minimum(U[iu, 4], V[iv, 4])
            ok = (a1 > a0) & (b1 > b0)
            a0, a1, b0, b1, pp = a0[ok], a1[ok], b0[ok], b1[ok], U[iu[ok], 0]
            band -= _area_sum(sheet, _rect_planes(a0, a1, b0, b1), (a0, a1, b0, b1), pp)
    pin = np.zeros(sheet.n_faces)
    if len(reg.pins):
        p, cu, cv = reg.pins.T
        r = reg.pin_radius
        pin = _area_sum(sheet, _disc_planes(cu, cv, r), (cu - r, cu + r, cv - r, cv + r), p)
    band = np.clip(band, 0.0, area)
    return {"pin": pin, "band": band, "rest": np.clip(area - pin - band, 0.0, None), "area": area}
