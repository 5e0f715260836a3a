"""Compiled (numba) bounding-volume hierarchy for exact point-to-triangle distances.

Internal module of :mod:`wovenscan.deviation.distance` (the ``"numba"`` backend).

Build
-----
Top-down median split: a node's triangles (index range of a permutation) are sorted
(stable) by centroid along the longest axis of their centroid box and split at the
middle index, down to leaves of at most ``leaf_size`` triangles. Nodes are stored flat;
the two children of an internal node are adjacent (``left``, ``left + 1``). Node boxes
are the exact (min/max, no rounding) bounds of the triangles' centred vertices.

Query
-----
Blocks of spatially sorted queries, shared among threads (a serial ``nogil`` kernel per
range of blocks, :func:`wovenscan._parallel.run_ranges`), one query after the other.
Per query: the closest face of the previous query in the block is tested first (a
bound), then a depth-first traversal, nearer child first, prunes a node when its box
squared distance exceeds ``(sqrt(best) + margin)^2``. The box contains every triangle
of the node, so the box distance is a lower bound on each triangle's distance; the
margin (relative to the mesh size) and a relative slack of 1e-12 on the radius (both far
above rounding, at any distance) mean rounding can only keep extra nodes, never drop a
triangle whose computed distance is the smallest. Leaves run the exact Ericson region test
with the same operations, in the same order, as the numpy kernel of ``distance.py``, so
both backends give the same bits for the same face. Ties (equal squared distance) go to
the lowest face index, so the answer does not depend on the traversal order.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .._parallel import run_ranges

#: triangles per leaf
LEAF_SIZE = 4
#: queries per block, the unit shared among threads (sequential inside: warm start from the previous query)
BLOCK = 256
#: relative slack on the pruning radius: the computed box and triangle squared
#: distances carry a relative rounding error of a few 1e-16 each (plus an absolute one
#: covered by the margin), so a node is dropped only when it is provably farther
_REL = 1.0 + 1e-12
#: traversal stack entries per query (depth-first with nearer child first grows the
#: stack by at most one entry per level; the median split keeps depth ~ log2(m))
_STACK = 128


@njit(cache=True)
def _stable_argsort(keys):
    """The permutation sorting ``keys`` (n,) with ties in index order, i.e. that of
    ``np.argsort(keys, kind="stable")`` (a stable sort is unique), by a bottom-up merge
    sort: numba's own mergesort compiles several times longer (7 s of 13 s CPU of
    :func:`build`, ``pipelines/results/coldstart.md``)."""
    n = keys.shape[0]
    a = np.arange(n)
    b = np.empty(n, np.int64)
    width = 1
    while width < n:
        for lo in range(0, n, 2 * width):
            mid = min(lo + width, n)
            hi = min(lo + 2 * width, n)
            i, j, k = lo, mid, lo
            while i < mid and j < hi:
                if keys[a[j]] < keys[a[i]]:
                    b[k] = a[j]
                    j += 1
                else:
                    b[k] = a[i]
                    i += 1
                k += 1
            while i < mid:
                b[k] = a[i]
                i += 1
                k += 1
            while j < hi:
                b[k] = a[j]
                j += 1
                k += 1
        a, b = b, a
        width *= 2
    return a


@njit(cache=True)
def build(lo, hi, cen, leaf_size):
    """BVH over triangles with boxes ``lo``/``hi`` (m, 3) and centroids ``cen`` (m, 3).

    Returns ``(box (nn, 6), first (nn,), count (nn,), perm (m,))``: for a leaf
    ``count > 0`` and its triangles are ``perm[first:first + count]``; for an internal
    node ``count == 0`` and its children are ``first`` and ``first + 1``.
    """
    m = cen.shape[0]
    perm = np.arange(m)
    maxn = max(1, 2 * m)
    box = np.empty((maxn, 6))
    first = np.zeros(maxn, np.int64)
    count = np.zeros(maxn, np.int64)
    st_node = np.empty(4 * _STACK, np.int64)
    st_s = np.empty(4 * _STACK, np.int64)
    st_e = np.empty(4 * _STACK, np.int64)
    sp = 0
    st_node[0] = 0
    st_s[0] = 0
    st_e[0] = m
    sp = 1
    nn = 1
    while sp > 0:
        sp -= 1
        node = st_node[sp]
        s = st_s[sp]
        e = st_e[sp]
        b0 = np.inf; b1 = np.inf; b2 = np.inf
        b3 = -np.inf; b4 = -np.inf; b5 = -np.inf
        c0 = np.inf; c1 = np.inf; c2 = np.inf
        c3 = -np.inf; c4 = -np.inf; c5 = -np.inf
        for k in range(s, e):
            j = perm[k]
            b0 = min(b0, lo[j, 0]); b1 = min(b1, lo[j, 1]); b2 = min(b2, lo[j, 2])
            b3 = max(b3, hi[j, 0]); b4 = max(b4, hi[j, 1]); b5 = max(b5, hi[j, 2])
            c0 = min(c0, cen[j, 0]); c1 = min(c1, cen[j, 1]); c2 = min(c2, cen[j, 2])
            c3 = max(c3, cen[j, 0]); c4 = max(c4, cen[j, 1]); c5 = max(c5, cen[j, 2])
        box[node, 0] = b0; box[node, 1] = b1; box[node, 2] = b2
        box[node, 3] = b3; box[node, 4] = b4; box[node, 5] = b5
        if e - s <= leaf_size:
            first[node] = s
            count[node] = e - s
            continue
        ex = c3 - c0; ey = c4 - c1; ez = c5 - c2
        axis = 0
        if ey > ex and ey >= ez:
            axis = 1
        elif ez > ex and ez > ey:
            axis = 2
        sub = perm[s:e].copy()
        keys = np.empty(e - s)
        for k in range(e - s):
            keys[k] = cen[sub[k], axis]
        order = _stable_argsort(keys)
        for k in range(e - s):
            perm[s + k] = sub[order[k]]
        mid = (s + e) // 2
        left = nn
        nn += 2
        first[node] = left
        count[node] = 0
        st_node[sp] = left + 1; st_s[sp] = mid; st_e[sp] = e
        sp += 1
        st_node[sp] = left; st_s[sp] = s; st_e[sp] = mid
        sp += 1
    return box[:nn].copy(), first[:nn].copy(), count[:nn].copy(), perm


@njit(cache=True, inline="always")
def _box_d2(box, nd, qx, qy, qz):
    dx = max(box[nd, 0] - qx, 0.0, qx - box[nd, 3])
    dy = max(box[nd, 1] - qy, 0.0, qy - box[nd, 4])
    dz = max(box[nd, 2] - qz, 0.0, qz - box[nd, 5])
    return dx * dx + dy * dy + dz * dz


@njit(cache=True)
def _degenerate(px, py, pz, bx, by, bz, cx, cy, cz):
    """Closest point on the three edges; returns (v, w, feature, squared distance)."""
    best = np.inf
    bv = 0.0; bw = 0.0; bf = 0
    for seg in range(3):
        if seg == 0:      # A -> B
            s0x = 0.0; s0y = 0.0; s0z = 0.0
            sdx = bx; sdy = by; sdz = bz
            v0 = 0.0; w0 = 0.0; dv = 1.0; dw = 0.0
            code = 4; f0 = 1; f1 = 2
        elif seg == 1:    # B -> C
            s0x = bx; s0y = by; s0z = bz
            sdx = cx - bx; sdy = cy - by; sdz = cz - bz
            v0 = 1.0; w0 = 0.0; dv = -1.0; dw = 1.0
            code = 5; f0 = 2; f1 = 3
        else:             # C -> A
            s0x = cx; s0y = cy; s0z = cz
            sdx = -cx; sdy = -cy; sdz = -cz
            v0 = 0.0; w0 = 1.0; dv = 0.0; dw = -1.0
            code = 6; f0 = 3; f1 = 1
        len2 = sdx * sdx + sdy * sdy + sdz * sdz
        ux = px - s0x; uy = py - s0y; uz = pz - s0z
        t = 0.0
        if len2 > 0:
            t = (ux * sdx + uy * sdy + uz * sdz) / len2
            t = min(max(t, 0.0), 1.0)
        rx = ux - t * sdx; ry = uy - t * sdy; rz = uz - t * sdz
        d2 = rx * rx + ry * ry + rz * rz
        if d2 < best:
            best = d2
            bv = v0 + t * dv
            bw = w0 + t * dw
            bf = code
            if t == 0.0:
                bf = f0
            elif t == 1.0:
                bf = f1
    return bv, bw, bf, best


@njit(cache=True)
def _sliver(px, py, pz, bx, by, bz, cx, cy, cz):
    """Sliver (thin but not flat): the closest of the three edges and, when the plane
    projection of ``p`` falls inside, the interior point at the plane distance.

    Ericson's barycentrics square the triangle's conditioning (they cancel products of
    size |ab|^2 |ap|^2 against an area^2), so on a sliver they can place the closest
    point far off; here the barycentrics come from cross products with the normal
    ``n = ab x ac`` (one power of the conditioning) and the distance is ``|ap.n| / |n|``.
    Returns ``(v, w, feature, squared distance, interior)``.
    """
    v, w, f, best = _degenerate(px, py, pz, bx, by, bz, cx, cy, cz)
    nx = by * cz - bz * cy
    ny = bz * cx - bx * cz
    nz = bx * cy - by * cx
    n2 = nx * nx + ny * ny + nz * nz
    inside = False
    if n2 > 0:
        vi = ((py * cz - pz * cy) * nx + (pz * cx - px * cz) * ny + (px * cy - py * cx) * nz) / n2
        wi = ((by * pz - bz * py) * nx + (bz * px - bx * pz) * ny + (bx * py - by * px) * nz) / n2
        if vi >= 0 and wi >= 0 and vi + wi <= 1:
            h = px * nx + py * ny + pz * nz
            d2 = h * h / n2
            if d2 < best:
                v = vi; w = wi; f = 0; best = d2; inside = True
    return v, w, f, best, inside


@njit(cache=True, error_model="numpy")
def _triangle(T, deg, j, qx, qy, qz):
    """Exact squared distance and (v, w, feature) from q to triangle ``j`` of ``T``.

    ``T[j]`` = (a, ab, ac, |ab|^2, |ac|^2, ab.ac) in centred coordinates; ``deg[j]``
    the triangle's kind (0 regular, 1 sliver, 2 zero area: ``distance._TriangleData``).
    The same operations in the same order as ``distance._pair_kernel``.
    """
    ax = T[j, 0]; ay = T[j, 1]; az = T[j, 2]
    bx = T[j, 3]; by = T[j, 4]; bz = T[j, 5]
    cx = T[j, 6]; cy = T[j, 7]; cz = T[j, 8]
    ab2 = T[j, 9]; ac2 = T[j, 10]; abac = T[j, 11]
    px = qx - ax; py = qy - ay; pz = qz - az
    d1 = bx * px + by * py + bz * pz
    d2 = cx * px + cy * py + cz * pz
    d3 = d1 - ab2
    d4 = d2 - abac
    d5 = d1 - abac
    d6 = d2 - ac2
    vc = d1 * d4 - d3 * d2
    vb = d5 * d2 - d1 * d6
    va = d3 * d6 - d5 * d4
    if d1 <= 0 and d2 <= 0:
        v = 0.0; w = 0.0; f = 1
    elif d3 >= 0 and d4 <= d3:
        v = 1.0; w = 0.0; f = 2
    elif vc <= 0 and d1 >= 0 and d3 <= 0:
        v = d1 / (d1 - d3); w = 0.0; f = 4
    elif d6 >= 0 and d5 <= d6:
        v = 0.0; w = 1.0; f = 3
    elif vb <= 0 and d2 >= 0 and d6 <= 0:
        v = 0.0; w = d2 / (d2 - d6); f = 6
    else:
        e43 = d4 - d3
        e56 = d5 - d6
        if va <= 0 and e43 >= 0 and e56 >= 0:
            t = e43 / (e43 + e56)
            v = 1.0 - t; w = t; f = 5
        else:
            denom = va + vb + vc
            v = vb / denom; w = vc / denom; f = 0
    if deg[j] == 1:
        v, w, f, d2, inside = _sliver(px, py, pz, bx, by, bz, cx, cy, cz)
        if inside:
            return d2, v, w, f
    elif deg[j] == 2 or not (np.isfinite(v) and np.isfinite(w)):
        v, w, f, d2 = _degenerate(px, py, pz, bx, by, bz, cx, cy, cz)
    rx = px - v * bx - w * cx
    ry = py - v * by - w * cy
    rz = pz - v * bz - w * cz
    return rx * rx + ry * ry + rz * rz, v, w, f


def _spread_table():
    """Bits 0..9 of k spread to bits 0, 3, 6, ..., 27 (one Morton axis), for k < 1024."""
    k = np.arange(1024, dtype=np.int64)
    out = np.zeros(1024, np.int64)
    for b in range(10):
        out |= ((k >> b) & 1) << (3 * b)
    return out


_SPREAD = _spread_table()


@njit(cache=True)
def morton_codes(pts, lo, scale):
    """30-bit Morton (Z-order) codes (n,) int32 of ``pts`` (n, 3) quantised as
    ``(p - lo) * scale`` to 0..1023 per axis (NaN goes to cell 0)."""
    n = pts.shape[0]
    out = np.empty(n, np.int32)
    for i in range(n):
        code = 0
        for ax in range(3):
            x = (pts[i, ax] - lo[ax]) * scale
            k = 0
            if x >= 1023.0:
                k = 1023
            elif x > 0.0:
                k = int(x)
            code |= _SPREAD[k] << ax
        out[i] = code
    return out


@njit(cache=True)
def bounds(pts):
    """Per-axis minimum and maximum (3,), (3,) of ``pts`` (n >= 1, 3), in one pass."""
    lo = pts[0].copy()
    hi = pts[0].copy()
    for i in range(1, pts.shape[0]):
        for ax in range(3):
            x = pts[i, ax]
            if x < lo[ax]:
                lo[ax] = x
            if x > hi[ax]:
                hi[ax] = x
    return lo, hi


@njit(cache=True, error_model="numpy")
def gather(pts, order):
    """``pts[order]`` (rows, (n, 3))."""
    n = order.shape[0]
    out = np.empty((n, 3))
    for k in range(n):
        i = order[k]
        out[k, 0] = pts[i, 0]
        out[k, 1] = pts[i, 1]
        out[k, 2] = pts[i, 2]
    return out


def _outputs(n):
    """The arrays :func:`query` fills: distance, face, closest, barycentric, feature, pairs."""
    return (np.empty(n), np.empty(n, np.int64), np.empty((n, 3)), np.empty((n, 3)),
            np.empty(n, np.int8), np.empty(n, np.int64))


def query(pts, centre, order, box, first, count, perm, T, deg, tri, margin, block, threads=1):
    """Closest points on the mesh for the rows ``order`` of ``pts`` (n, 3).

    Queries are visited in the sequence ``order`` (ideally spatially sorted) and worked
    on in centred coordinates ``pts - centre``; ``T``/``deg`` are in BVH (permuted)
    order, ``tri`` (m, 9) = (a, ab, ac) centred in original face order. Outputs are at
    the queries' original rows: ``(distance, face, closest, barycentric, feature,
    pairs)``. ``threads`` share the blocks of ``block`` queries (each block starts
    afresh, so the result is the same for any count).
    """
    outs = _outputs(pts.shape[0])
    run_ranges(_query_blocks, (pts, centre, order, box, first, count, perm, T, deg, tri,
                               float(margin), int(block)) + outs,
               (pts.shape[0] + block - 1) // block, threads=threads)
    return outs


@njit(cache=True, error_model="numpy")
def _store(i, best, bface, bv, bw, bf, pairs, tri, centre, out_d, out_face, out_c, out_b, out_f,
           out_pairs):
    """Query ``i``'s nearest point into the ``out_*`` arrays: as numpy, a + v*ab + w*ac,
    then + centre; barycentrics (1 - v - w, v, w)."""
    out_d[i] = np.sqrt(best)
    out_face[i] = bface
    for ax in range(3):
        out_c[i, ax] = (tri[bface, ax] + bv * tri[bface, 3 + ax]
                        + bw * tri[bface, 6 + ax]) + centre[ax]
    out_b[i, 0] = 1.0 - bv - bw
    out_b[i, 1] = bv
    out_b[i, 2] = bw
    out_f[i] = bf
    out_pairs[i] = pairs


@njit(cache=True, nogil=True, error_model="numpy")
def _query_blocks(pts, centre, order, box, first, count, perm, T, deg, tri, margin, block,
                  out_d, out_face, out_c, out_b, out_f, out_pairs, b0, b1):
    """:func:`query` for the blocks ``b0 <= bi < b1``, into the ``out_*`` arrays."""
    n = pts.shape[0]
    for bi in range(b0, b1):
        st_node = np.empty(_STACK, np.int64)
        st_d = np.empty(_STACK)
        prev = np.int64(-1)  # not the literal -1: one specialisation of _triangle
        i1 = min(n, (bi + 1) * block)
        for ii in range(bi * block, i1):
            i = order[ii]
            qx = pts[i, 0] - centre[0]; qy = pts[i, 1] - centre[1]; qz = pts[i, 2] - centre[2]
            best = np.inf
            bj = -1
            bface = np.iinfo(np.int64).max
            bv = 0.0; bw = 0.0; bf = 0
            pairs = 0
            bound = np.inf
            if prev >= 0:
                d2, v, w, f = _triangle(T, deg, prev, qx, qy, qz)
                pairs += 1
                best = d2; bj = prev; bface = perm[prev]; bv = v; bw = w; bf = f
                r = np.sqrt(best) * _REL + margin
                bound = r * r
            st_node[0] = 0
            st_d[0] = _box_d2(box, 0, qx, qy, qz)
            sp = 1
            while sp > 0:
                sp -= 1
                nd = st_node[sp]
                if st_d[sp] > bound:
                    continue
                c = count[nd]
                if c > 0:
                    s = first[nd]
                    for j in range(s, s + c):
                        if j == prev:
                            continue
                        d2, v, w, f = _triangle(T, deg, j, qx, qy, qz)
                        pairs += 1
                        fid = perm[j]
                        if d2 < best or (d2 == best and fid < bface):
                            best = d2; bj = j; bface = fid; bv = v; bw = w; bf = f
                            r = np.sqrt(best) * _REL + margin
                            bound = r * r
                else:
                    lch = first[nd]
                    dl = _box_d2(box, lch, qx, qy, qz)
                    dr = _box_d2(box, lch + 1, qx, qy, qz)
                    if dl <= dr:
                        if dr <= bound:
                            st_node[sp] = lch + 1; st_d[sp] = dr; sp += 1
                        if dl <= bound:
                            st_node[sp] = lch; st_d[sp] = dl; sp += 1
                    else:
                        if dl <= bound:
                            st_node[sp] = lch; st_d[sp] = dl; sp += 1
                        if dr <= bound:
                            st_node[sp] = lch + 1; st_d[sp] = dr; sp += 1
            _store(i, best, bface, bv, bw, bf, pairs, tri, centre,
                   out_d, out_face, out_c, out_b, out_f, out_pairs)
            prev = bj


# -- 4-wide BVH ---------------------------------------------------------------------
# Node ``w`` of the wide tree: ``WB[w]`` (24,) holds its four child boxes as
# structure-of-arrays (lo x, y, z, hi x, y, z; four lanes each: ``WB[w, 4 * a + k]``),
# ``WC[w, k]`` the child index and ``WC[w, 4 + k]`` its kind: ``> 0`` a leaf of that many
# triangles ``T[WC[w, k]:WC[w, k] + count]``, ``0`` an internal wide node, ``-1`` an
# empty slot (box lo = +inf, hi = -inf: its box distance is +inf, never visited).


@njit(cache=True)
def build_wide(box, first, count):
    """Collapse the binary BVH (``build``) into a 4-wide one.

    Each wide node takes the two children of a binary node and, while it has fewer than
    four, opens the internal child of largest box area into its two children. Leaves
    are the binary leaves (same triangle ranges). Returns ``(WB (nw, 24), WC (nw, 8))``.
    """
    nn = box.shape[0]
    maxw = max(1, nn)
    WB = np.empty((maxw, 24))
    WC = np.empty((maxw, 8), np.int64)
    src = np.empty(maxw, np.int64)       # the binary node each wide node stands for
    for k in range(4):
        for a in range(3):
            WB[0, 4 * a + k] = np.inf
            WB[0, 12 + 4 * a + k] = -np.inf
        WC[0, k] = 0
        WC[0, 4 + k] = -1
    if count[0] > 0:                      # the whole mesh is one leaf
        for a in range(6):
            WB[0, 4 * a] = box[0, a]
        WC[0, 0] = first[0]
        WC[0, 4] = count[0]
        return WB[:1].copy(), WC[:1].copy()
    src[0] = 0
    nw = 1
    head = 0
    kids = np.empty(4, np.int64)
    while head < nw:
        b = src[head]
        nk = 2
        kids[0] = first[b]
        kids[1] = first[b] + 1
        while nk < 4:
            bi = -1
            ba = -1.0
            for k in range(nk):
                c = kids[k]
                if count[c] == 0:
                    ex = box[c, 3] - box[c, 0]; ey = box[c, 4] - box[c, 1]; ez = box[c, 5] - box[c, 2]
                    area = ex * ey + ey * ez + ez * ex
                    if area > ba:
                        ba = area
                        bi = k
            if bi < 0:
                break
            c = kids[bi]
            kids[bi] = first[c]
            kids[nk] = first[c] + 1
            nk += 1
        w = head
        for k in range(4):
            if k < nk:
                c = kids[k]
                for a in range(6):
                    WB[w, 4 * a + k] = box[c, a]
                if count[c] > 0:
                    WC[w, k] = first[c]
                    WC[w, 4 + k] = count[c]
                else:
                    WC[w, k] = nw
                    WC[w, 4 + k] = 0
                    src[nw] = c
                    nw += 1
            else:
                for a in range(3):
                    WB[w, 4 * a + k] = np.inf
                    WB[w, 12 + 4 * a + k] = -np.inf
                WC[w, k] = 0
                WC[w, 4 + k] = -1
        head += 1
    return WB[:nw].copy(), WC[:nw].copy()


@njit(cache=True, inline="always")
def _wbox_d2(WB, nd, k, qx, qy, qz):
    dx = max(WB[nd, k] - qx, 0.0, qx - WB[nd, 12 + k])
    dy = max(WB[nd, 4 + k] - qy, 0.0, qy - WB[nd, 16 + k])
    dz = max(WB[nd, 8 + k] - qz, 0.0, qz - WB[nd, 20 + k])
    return dx * dx + dy * dy + dz * dz


@njit(cache=True, error_model="numpy")
def _leaf(T, deg, perm, s, c, qx, qy, qz, best, bj, bface, bv, bw, bf, margin, bound):
    """Exact tests of triangles ``s .. s + c - 1``; keeps (squared distance, lowest face
    id) lexicographically smallest and updates the pruning bound."""
    for j in range(s, s + c):
        d2, v, w, f = _triangle(T, deg, j, qx, qy, qz)
        fid = perm[j]
        if d2 < best or (d2 == best and fid < bface):
            best = d2; bj = j; bface = fid; bv = v; bw = w; bf = f
            r = np.sqrt(best) * _REL + margin
            bound = r * r
    return best, bj, bface, bv, bw, bf, bound


def query_wide(pts, centre, order, WB, WC, perm, T, deg, tri, margin, block, threads=1):
    """As :func:`query`, on the 4-wide tree of :func:`build_wide`, except that ``pts``
    (n, 3) are already in visiting order: row ``ii`` is answered into output row
    ``order[ii]`` (gathering the points first reads them sequentially; the scattered
    writes do not stall the traversal).

    Per query: the previous query's closest face (a bound) or, for the first query of a
    block, a greedy descent to the nearest leaf; then a depth-first traversal that
    computes the four child box distances of a node together, tests leaf children at
    once and pushes internal ones nearest-on-top, pruning as :func:`query` does.
    """
    outs = _outputs(pts.shape[0])
    run_ranges(_query_wide_blocks, (pts, centre, order, WB, WC, perm, T, deg, tri,
                                    float(margin), int(block)) + outs,
               (pts.shape[0] + block - 1) // block, threads=threads)
    return outs


@njit(cache=True, error_model="numpy")
def _first_leaf(WB, WC, T, deg, perm, qx, qy, qz, best, bj, bface, bv, bw, bf, margin, bound):
    """Greedy descent to the leaf under the nearest child box at every level: its
    triangles give the first bound; returns the best hit so far, the bound and the
    number of triangles tested."""
    nd = 0
    while True:
        kb = -1
        db = np.inf
        for k in range(4):
            if WC[nd, 4 + k] >= 0:
                d = _wbox_d2(WB, nd, k, qx, qy, qz)
                if kb < 0 or d < db:
                    db = d
                    kb = k
        c = WC[nd, 4 + kb]
        if c > 0:
            best, bj, bface, bv, bw, bf, bound = _leaf(
                T, deg, perm, WC[nd, kb], c, qx, qy, qz,
                best, bj, bface, bv, bw, bf, margin, bound)
            return best, bj, bface, bv, bw, bf, bound, c
        nd = WC[nd, kb]


@njit(cache=True, nogil=True, error_model="numpy")
def _query_wide_blocks(pts, centre, order, WB, WC, perm, T, deg, tri, margin, block,
                       out_d, out_face, out_c, out_b, out_f, out_pairs, b0, b1):
    """:func:`query_wide` for the blocks ``b0 <= bi < b1``, into the ``out_*`` arrays."""
    n = pts.shape[0]
    imax = np.iinfo(np.int64).max
    for bi in range(b0, b1):
        st_node = np.empty(_STACK, np.int64)
        st_d = np.empty(_STACK)
        prev = np.int64(-1)  # not the literal -1: one specialisation of _triangle
        i1 = min(n, (bi + 1) * block)
        for ii in range(bi * block, i1):
            i = order[ii]
            qx = pts[ii, 0] - centre[0]; qy = pts[ii, 1] - centre[1]; qz = pts[ii, 2] - centre[2]
            best = np.inf
            bj = np.int64(-1)  # typed, not literal: _leaf gets one specialisation
            bface = imax
            bv = 0.0; bw = 0.0; bf = np.int64(0)
            bound = np.inf
            pairs = 0
            if prev >= 0:
                d2, v, w, f = _triangle(T, deg, prev, qx, qy, qz)
                pairs += 1
                best = d2; bj = prev; bface = perm[prev]; bv = v; bw = w; bf = f
                r = np.sqrt(best) * _REL + margin
                bound = r * r
            else:
                best, bj, bface, bv, bw, bf, bound, c = _first_leaf(
                    WB, WC, T, deg, perm, qx, qy, qz, best, bj, bface, bv, bw, bf, margin, bound)
                pairs += c
            st_node[0] = 0
            st_d[0] = 0.0
            sp = 1
            while sp > 0:
                sp -= 1
                nd = st_node[sp]
                if st_d[sp] > bound:
                    continue
                base = sp
                for k in range(4):
                    d = _wbox_d2(WB, nd, k, qx, qy, qz)
                    if d > bound:
                        continue
                    c = WC[nd, 4 + k]
                    if c > 0:
                        best, bj, bface, bv, bw, bf, bound = _leaf(
                            T, deg, perm, WC[nd, k], c, qx, qy, qz,
                            best, bj, bface, bv, bw, bf, margin, bound)
                        pairs += c
                    else:
                        st_node[sp] = WC[nd, k]
                        st_d[sp] = d
                        sp += 1
                        # nearest on top: sink the new entry below nearer siblings
                        t = sp - 1
                        while t > base and st_d[t - 1] < st_d[t]:
                            dd = st_d[t]; st_d[t] = st_d[t - 1]; st_d[t - 1] = dd
                            nx = st_node[t]; st_node[t] = st_node[t - 1]; st_node[t - 1] = nx
                            t -= 1
            _store(i, best, bface, bv, bw, bf, pairs, tri, centre,
                   out_d, out_face, out_c, out_b, out_f, out_pairs)
            prev = bj
