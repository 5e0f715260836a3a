"""Compiled (numba) kernels of the quadric curvature fit.

One fit per centre, built directly from the neighbours found in a uniform grid (one
pass gathers them into per-thread buffers): the weighted moments ``sum w u^a v^b``
(a + b <= 2 deg) fill the normal matrix of the quadric (``deg = 2``, 6x6) or cubic
(``deg = 3``, 10x10) height fit, which is factorised once per frame by a small
Cholesky and reused for the right-hand sides (the height values, the quartic bias
correction and the variance of H). The initial frame is the weighted PCA normal (closed-
form 3x3 eigenvector). Nothing of size (pairs, k) is materialised.

For ``deg = 2`` the arithmetic is that of the batched numpy reference
``quadric_fits_numpy`` in ``tests/_curvature_reference.py`` (same frames, weights,
regularisation, refinement and correction); only the summation order differs.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: output columns of :func:`fit_centres`
COLS = ("H", "k1", "k2", "ssr_dof", "var_factor", "offset", "n_nb", "nx", "ny", "nz")


def build_grid(points: np.ndarray, cell: float, max_cells: int):
    """Uniform grid over ``points``: sorted points, cell start offsets and the geometry.

    The cell edge is ``cell`` (the fit radius), enlarged where the bounding box would
    need more than ``max_cells`` cells. Returns ``(order, start, origin, dims, size)``
    with ``points[order]`` sorted by cell and ``start[c]:start[c + 1]`` the points of
    cell ``c = ix + dims[0] * (iy + dims[1] * iz)``.
    """
    lo = points.min(axis=0)
    ext = points.max(axis=0) - lo
    size = float(cell)
    while np.prod(np.floor(ext / size) + 1.0) > max_cells:
        size *= 1.5
    dims = (np.floor(ext / size) + 1).astype(np.int64)
    key = np.minimum(np.floor((points - lo) / size).astype(np.int64), dims - 1)
    flat = key[:, 0] + dims[0] * (key[:, 1] + dims[1] * key[:, 2])
    order, start = _counting_sort(flat, int(np.prod(dims)))
    return order, start, lo.astype(np.float64), dims, size


def basis(deg):
    """Monomial exponents of the fit basis (``phi``) and of the normal-matrix moments.

    ``deg = 2``: ``1, u, v, u^2, uv, v^2`` (the quadric); ``deg = 3`` adds the cubic
    terms ``u^3, u^2 v, u v^2, v^3``. Returns ``(PA, PB, MA, MB, MI)``: the phi
    exponents, the moment exponents (all a + b <= 2 deg) and the (nb, nb) index of the
    moment making up each normal-matrix entry.
    """
    phi = [(a, d - a) for d in range(deg + 1) for a in range(d, -1, -1)]
    mom = [(a, d - a) for d in range(2 * deg + 1) for a in range(d, -1, -1)]
    index = {ab: k for k, ab in enumerate(mom)}
    MI = np.array([[index[(p[0] + q[0], p[1] + q[1])] for q in phi] for p in phi], dtype=np.int64)
    PA = np.array([p[0] for p in phi], dtype=np.int64)
    PB = np.array([p[1] for p in phi], dtype=np.int64)
    MA = np.array([m[0] for m in mom], dtype=np.int64)
    MB = np.array([m[1] for m in mom], dtype=np.int64)
    return PA, PB, MA, MB, MI


@njit(cache=True, error_model="numpy")
def _chol(M, L, nb):
    """Cholesky factor ``L`` (lower) of the SPD ``M[:nb, :nb]``; False if not positive."""
    for i in range(nb):
        for j in range(i + 1):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if not s > 0.0:
                    return False
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    return True


@njit(cache=True, error_model="numpy")
def _cho_solve(L, b, x, nb):
    for i in range(nb):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(nb - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, nb):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]


@njit(cache=True, error_model="numpy")
def _frame(e3, e1, e2):
    """Tangent vectors e1, e2 with e1 x e2 = e3 (as ``_geom.tangent_frames``)."""
    ax = 0
    if abs(e3[1]) < abs(e3[ax]):
        ax = 1
    if abs(e3[2]) < abs(e3[ax]):
        ax = 2
    a0 = 1.0 if ax == 0 else 0.0
    a1 = 1.0 if ax == 1 else 0.0
    a2 = 1.0 if ax == 2 else 0.0
    c0 = a1 * e3[2] - a2 * e3[1]
    c1 = a2 * e3[0] - a0 * e3[2]
    c2 = a0 * e3[1] - a1 * e3[0]
    nn = np.sqrt(c0 * c0 + c1 * c1 + c2 * c2)
    e1[0], e1[1], e1[2] = c0 / nn, c1 / nn, c2 / nn
    e2[0] = e3[1] * e1[2] - e3[2] * e1[1]
    e2[1] = e3[2] * e1[0] - e3[0] * e1[2]
    e2[2] = e3[0] * e1[1] - e3[1] * e1[0]


@njit(cache=True, error_model="numpy")
def _smallest_eigvec(A, out):
    """Unit eigenvector of the symmetric 3x3 ``A`` for its smallest eigenvalue.

    Eigenvalues by the trigonometric formula; the vector is the largest cross product
    of two rows of ``A - lambda I`` (exact for a simple eigenvalue). Returns False
    when the eigenvalue is (numerically) not simple, e.g. ``A = I``.
    """
    a00, a01, a02, a11, a12, a22 = A[0, 0], A[0, 1], A[0, 2], A[1, 1], A[1, 2], A[2, 2]
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p2 = (b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0
    if not p2 > 0.0:
        return False
    p = np.sqrt(p2)
    detb = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02)
            + a02 * (a01 * a12 - b11 * a02)) / (p * p2)
    hr = min(max(detb / 2.0, -1.0), 1.0)
    phi = np.arccos(hr) / 3.0
    lam = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)  # the smallest
    r0x, r0y, r0z = a00 - lam, a01, a02
    r1x, r1y, r1z = a01, a11 - lam, a12
    r2x, r2y, r2z = a02, a12, a22 - lam
    c01x, c01y, c01z = r0y * r1z - r0z * r1y, r0z * r1x - r0x * r1z, r0x * r1y - r0y * r1x
    c02x, c02y, c02z = r0y * r2z - r0z * r2y, r0z * r2x - r0x * r2z, r0x * r2y - r0y * r2x
    c12x, c12y, c12z = r1y * r2z - r1z * r2y, r1z * r2x - r1x * r2z, r1x * r2y - r1y * r2x
    n01 = c01x * c01x + c01y * c01y + c01z * c01z
    n02 = c02x * c02x + c02y * c02y + c02z * c02z
    n12 = c12x * c12x + c12y * c12y + c12z * c12z
    best = max(n01, max(n02, n12))
    if not best > 1e-24 * (p2 * p2 * 36.0):
        return False
    if n01 == best:
        s = 1.0 / np.sqrt(n01)
        out[0], out[1], out[2] = c01x * s, c01y * s, c01z * s
    elif n02 == best:
        s = 1.0 / np.sqrt(n02)
        out[0], out[1], out[2] = c02x * s, c02y * s, c02z * s
    else:
        s = 1.0 / np.sqrt(n12)
        out[0], out[1], out[2] = c12x * s, c12y * s, c12z * s
    return True


@njit(cache=True, error_model="numpy")
def _assemble_d2(dx, dy, dz, w, m, e1, e2, e3, r, M, b, xs, ys, zs, MI, mom):
    """Degree-2 normal matrix M and rhs b in the frame (e1, e2, e3); stores x, y, z."""
    for k in range(15):
        mom[k] = 0.0
    for k in range(6):
        b[k] = 0.0
    for p in range(m):
        x = dx[p] * e1[0] + dy[p] * e1[1] + dz[p] * e1[2]
        y = dx[p] * e2[0] + dy[p] * e2[1] + dz[p] * e2[2]
        z = dx[p] * e3[0] + dy[p] * e3[1] + dz[p] * e3[2]
        xs[p], ys[p], zs[p] = x, y, z
        u = x / r
        v = y / r
        u1 = u
        v1 = v
        u2 = u1 * u
        v2 = v1 * v
        u3 = u2 * u
        v3 = v2 * v
        u4 = u3 * u
        v4 = v3 * v
        wp = w[p]
        mom[0] += wp
        mom[1] += wp * u1
        mom[2] += wp * v1
        mom[3] += wp * u2
        mom[4] += wp * u1 * v1
        mom[5] += wp * v2
        mom[6] += wp * u3
        mom[7] += wp * u2 * v1
        mom[8] += wp * u1 * v2
        mom[9] += wp * v3
        mom[10] += wp * u4
        mom[11] += wp * u3 * v1
        mom[12] += wp * u2 * v2
        mom[13] += wp * u1 * v3
        mom[14] += wp * v4
        wz = wp * z
        b[0] += wz
        b[1] += wz * u1
        b[2] += wz * v1
        b[3] += wz * u2
        b[4] += wz * u1 * v1
        b[5] += wz * v2
    tr = 0.0
    for i in range(6):
        for j in range(6):
            M[i, j] = mom[MI[i, j]]
        tr += M[i, i]
    for i in range(6):
        M[i, i] += 1e-12 * tr


@njit(cache=True, error_model="numpy")
def _phi_d2(u, v, out):
    """The degree-2 basis at (u, v)."""
    u1 = u
    v1 = v
    u2 = u1 * u
    v2 = v1 * v
    out[0] = 1.0
    out[1] = u1
    out[2] = v1
    out[3] = u2
    out[4] = u1 * v1
    out[5] = v2


@njit(cache=True, error_model="numpy")
def _assemble_d3(dx, dy, dz, w, m, e1, e2, e3, r, M, b, xs, ys, zs, MI, mom):
    """Degree-3 normal matrix M and rhs b in the frame (e1, e2, e3); stores x, y, z."""
    for k in range(28):
        mom[k] = 0.0
    for k in range(10):
        b[k] = 0.0
    for p in range(m):
        x = dx[p] * e1[0] + dy[p] * e1[1] + dz[p] * e1[2]
        y = dx[p] * e2[0] + dy[p] * e2[1] + dz[p] * e2[2]
        z = dx[p] * e3[0] + dy[p] * e3[1] + dz[p] * e3[2]
        xs[p], ys[p], zs[p] = x, y, z
        u = x / r
        v = y / r
        u1 = u
        v1 = v
        u2 = u1 * u
        v2 = v1 * v
        u3 = u2 * u
        v3 = v2 * v
        u4 = u3 * u
        v4 = v3 * v
        u5 = u4 * u
        v5 = v4 * v
        u6 = u5 * u
        v6 = v5 * v
        wp = w[p]
        mom[0] += wp
        mom[1] += wp * u1
        mom[2] += wp * v1
        mom[3] += wp * u2
        mom[4] += wp * u1 * v1
        mom[5] += wp * v2
        mom[6] += wp * u3
        mom[7] += wp * u2 * v1
        mom[8] += wp * u1 * v2
        mom[9] += wp * v3
        mom[10] += wp * u4
        mom[11] += wp * u3 * v1
        mom[12] += wp * u2 * v2
        mom[13] += wp * u1 * v3
        mom[14] += wp * v4
        mom[15] += wp * u5
        mom[16] += wp * u4 * v1
        mom[17] += wp * u3 * v2
        mom[18] += wp * u2 * v3
        mom[19] += wp * u1 * v4
        mom[20] += wp * v5
        mom[21] += wp * u6
        mom[22] += wp * u5 * v1
        mom[23] += wp * u4 * v2
        mom[24] += wp * u3 * v3
        mom[25] += wp * u2 * v4
        mom[26] += wp * u1 * v5
        mom[27] += wp * v6
        wz = wp * z
        b[0] += wz
        b[1] += wz * u1
        b[2] += wz * v1
        b[3] += wz * u2
        b[4] += wz * u1 * v1
        b[5] += wz * v2
        b[6] += wz * u3
        b[7] += wz * u2 * v1
        b[8] += wz * u1 * v2
        b[9] += wz * v3
    tr = 0.0
    for i in range(10):
        for j in range(10):
            M[i, j] = mom[MI[i, j]]
        tr += M[i, i]
    for i in range(10):
        M[i, i] += 1e-12 * tr


@njit(cache=True, error_model="numpy")
def _phi_d3(u, v, out):
    """The degree-3 basis at (u, v)."""
    u1 = u
    v1 = v
    u2 = u1 * u
    v2 = v1 * v
    u3 = u2 * u
    v3 = v2 * v
    out[0] = 1.0
    out[1] = u1
    out[2] = v1
    out[3] = u2
    out[4] = u1 * v1
    out[5] = v2
    out[6] = u3
    out[7] = u2 * v1
    out[8] = u1 * v2
    out[9] = v3


@njit(cache=True, error_model="numpy")
def _fit_in_frame(dx, dy, dz, w, m, e1, e2, e3, r, M, L, b, c, xs, ys, zs, MI, mom, nb):
    """The frame of normal ``e3`` (into ``e1``, ``e2``), the height fit of ``nb`` terms
    (6 quadric, 10 cubic) assembled, factorised (``L``) and solved (``c``); False when
    the normal matrix is not positive definite."""
    _frame(e3, e1, e2)
    if nb == 6:
        _assemble_d2(dx, dy, dz, w, m, e1, e2, e3, r, M, b, xs, ys, zs, MI, mom)
    else:
        _assemble_d3(dx, dy, dz, w, m, e1, e2, e3, r, M, b, xs, ys, zs, MI, mom)
    if not _chol(M, L, nb):
        return False
    _cho_solve(L, b, c, nb)
    return True


@njit(cache=True)
def _gather(P, Nref, start, dims, cx, cy, cz, x0, x1, y0, y1, z0, z1, r2, uniform, dx, dy, dz, w, sums):
    """Neighbours of (cx, cy, cz) within sqrt(r2) in the cells [x0..x1] x [y0..y1] x [z0..z1].

    Stores offsets and weights while they fit the buffers; returns the total count and
    fills ``sums`` with sum w, sum w^2, sum w d (3), sum w d d^T (6) and sum w n_ref (3).
    """
    cap = dx.shape[0]
    m = 0
    sw = sw2 = s0 = s1 = s2 = 0.0
    S00 = S01 = S02 = S11 = S12 = S22 = 0.0
    nr0 = nr1 = nr2 = 0.0
    for gz in range(z0, z1 + 1):
        for gy in range(y0, y1 + 1):
            base = dims[0] * (gy + dims[1] * gz)
            for q in range(start[base + x0], start[base + x1 + 1]):
                ddx = P[q, 0] - cx
                ddy = P[q, 1] - cy
                ddz = P[q, 2] - cz
                d2 = ddx * ddx + ddy * ddy + ddz * ddz
                if d2 <= r2:
                    t = 1.0 - d2 / r2
                    wp = 1.0 if uniform else t * t
                    if m < cap:
                        dx[m], dy[m], dz[m], w[m] = ddx, ddy, ddz, wp
                    sw += wp
                    sw2 += wp * wp
                    s0 += wp * ddx
                    s1 += wp * ddy
                    s2 += wp * ddz
                    S00 += wp * ddx * ddx
                    S01 += wp * ddx * ddy
                    S02 += wp * ddx * ddz
                    S11 += wp * ddy * ddy
                    S12 += wp * ddy * ddz
                    S22 += wp * ddz * ddz
                    nr0 += wp * Nref[q, 0]
                    nr1 += wp * Nref[q, 1]
                    nr2 += wp * Nref[q, 2]
                    m += 1
    sums[0], sums[1], sums[2], sums[3], sums[4] = sw, sw2, s0, s1, s2
    sums[5], sums[6], sums[7], sums[8], sums[9], sums[10] = S00, S01, S02, S11, S12, S22
    sums[11], sums[12], sums[13] = nr0, nr1, nr2
    return m


def fit_centres(C, P, Nref, order_start, r, uniform, correction, want_var, want_residual,
                min_nb, refine_tilt, PA, PB, MA, MB, MI, lo, dims, size, cap, threads=1):
    """Polynomial height fits at centres ``C`` (nc, 3) over grid-sorted points ``P``.

    ``Nref`` are the reference normals of ``P`` (same order); ``order_start`` the cell
    offsets of :func:`build_grid`; ``PA, PB, MA, MB, MI`` the basis of :func:`basis`;
    ``cap`` the initial neighbour-buffer length; ``threads`` how many threads share the
    centres (:func:`wovenscan._parallel.run_ranges`; the fits are independent, so the
    result is the same for any count). Returns an ``(nc, len(COLS))`` array (NaN where a
    fit is not valid).
    """
    from .._parallel import run_ranges

    out = np.full((C.shape[0], 10), np.nan)
    run_ranges(_fit_range, (C, P, Nref, order_start, float(r), bool(uniform), bool(correction),
                            bool(want_var), bool(want_residual), int(min_nb), float(refine_tilt),
                            PA, PB, MA, MB, MI, lo, dims, float(size), int(cap), out),
               C.shape[0], threads=threads, parts=64)
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def _fit_range(C, P, Nref, order_start, r, uniform, correction, want_var, want_residual,
               min_nb, refine_tilt, PA, PB, MA, MB, MI, lo, dims, size, cap, out, i0, i1):
    """The fits of :func:`fit_centres` for centres ``i0 <= i < i1``, into ``out``."""
    nb = PA.shape[0]
    r2 = r * r
    span = int(np.ceil(r / size))
    capc = max(cap, 16)
    dx = np.empty(capc)
    dy = np.empty(capc)
    dz = np.empty(capc)
    w = np.empty(capc)
    xs = np.empty(capc)
    ys = np.empty(capc)
    zs = np.empty(capc)
    ph = np.empty(nb)
    mom = np.empty(MA.shape[0])
    M = np.empty((nb, nb))
    L = np.zeros((nb, nb))
    b = np.empty(nb)
    bq = np.empty(nb)
    c = np.empty(nb)
    gv = np.zeros(nb)
    yv = np.empty(nb)
    cov = np.empty((3, 3))
    sums = np.empty(14)
    nrm = np.empty(3)
    e1 = np.empty(3)
    e2 = np.empty(3)
    e3 = np.empty(3)
    for i in range(i0, i1):
        cx, cy, cz = C[i, 0], C[i, 1], C[i, 2]
        ix = int(np.floor((cx - lo[0]) / size))
        iy = int(np.floor((cy - lo[1]) / size))
        iz = int(np.floor((cz - lo[2]) / size))
        x0, x1 = max(ix - span, 0), min(ix + span, dims[0] - 1)
        y0, y1 = max(iy - span, 0), min(iy + span, dims[1] - 1)
        z0, z1 = max(iz - span, 0), min(iz + span, dims[2] - 1)
        # gather offsets, weights, the weighted PCA sums and the reference normal (again
        # into larger buffers in the rare case the neighbourhood overflows them)
        m = _gather(P, Nref, order_start, dims, cx, cy, cz, x0, x1, y0, y1, z0, z1, r2, uniform,
                    dx, dy, dz, w, sums)
        if m > dx.shape[0]:
            capc = 2 * m
            dx, dy, dz, w = np.empty(capc), np.empty(capc), np.empty(capc), np.empty(capc)
            xs, ys, zs = np.empty(capc), np.empty(capc), np.empty(capc)
            m = _gather(P, Nref, order_start, dims, cx, cy, cz, x0, x1, y0, y1, z0, z1, r2, uniform,
                        dx, dy, dz, w, sums)
        sw, sw2 = sums[0], sums[1]
        out[i, 6] = m
        if m < min_nb or m == 0 or not sw > 0.0:
            continue
        mu0, mu1, mu2 = _pca_normal(sums, cov, nrm)
        e3[0], e3[1], e3[2] = -nrm[0], -nrm[1], -nrm[2]
        if not _fit_in_frame(dx, dy, dz, w, m, e1, e2, e3, r, M, L, b, c, xs, ys, zs, MI, mom, nb):
            continue
        if _tilted(c, r, refine_tilt, e1, e2, e3):
            if not _fit_in_frame(dx, dy, dz, w, m, e1, e2, e3, r, M, L, b, c, xs, ys, zs, MI, mom, nb):
                continue
        if correction:
            _correct_quartic(xs, ys, zs, w, m, r, L, b, bq, c, ph, nb)
        if want_residual:
            ssr = _weighted_ssr(xs, ys, zs, w, m, r, c, ph, nb)
            neff = sw * sw / sw2 if sw2 > 0 else sw * sw
            if neff > nb + 1:
                out[i, 3] = ssr / sw * neff / (neff - nb)
        _store_fit(out, i, c, r, e3, mu0, mu1, mu2, want_var, L, gv, yv, nb, sw, sw2)


@njit(cache=True, error_model="numpy")
def _tilted(c, r, refine_tilt, e1, e2, e3):
    """Where the fitted plane's slope exceeds ``refine_tilt``, turn ``e3`` to the fitted
    normal at the centre (the caller fits again in that frame); whether it turned."""
    fx, fy = c[1] / r, c[2] / r
    if not np.sqrt(fx * fx + fy * fy) > refine_tilt:
        return False
    g0 = e3[0] - fx * e1[0] - fy * e2[0]
    g1 = e3[1] - fx * e1[1] - fy * e2[1]
    g2_ = e3[2] - fx * e1[2] - fy * e2[2]
    gn = np.sqrt(g0 * g0 + g1 * g1 + g2_ * g2_)
    e3[0], e3[1], e3[2] = g0 / gn, g1 / gn, g2_ / gn
    return True


@njit(cache=True, error_model="numpy")
def _store_fit(out, i, c, r, e3, mu0, mu1, mu2, want_var, L, gv, yv, nb, sw, sw2):
    """Row ``i`` of :func:`fit_centres`' output from the fit ``c`` in the frame with normal
    ``-e3``: H, k1, k2, the model standard deviation of H, the centroid's tangential
    offset / r and the normal (the neighbour count and residual are set by the caller)."""
    r2 = r * r
    fx, fy = c[1] / r, c[2] / r
    fxx, fxy, fyy = 2 * c[3] / r2, c[4] / r2, 2 * c[5] / r2
    g2 = 1 + fx * fx + fy * fy
    H = ((1 + fx * fx) * fyy - 2 * fx * fy * fxy + (1 + fy * fy) * fxx) / (2 * g2 ** 1.5)
    K = (fxx * fyy - fxy * fxy) / (g2 * g2)
    disc = np.sqrt(max(H * H - K, 0.0))
    if want_var:
        for k in range(nb):
            gv[k] = 0.0
        gv[3] = gv[5] = 1.0 / r2
        _cho_solve(L, gv, yv, nb)
        qv = (yv[3] * gv[3] + yv[5] * gv[5]) * sw2 / sw
        out[i, 4] = np.sqrt(max(qv, 0.0))
    out[i, 0] = H
    out[i, 1] = H + disc
    out[i, 2] = H - disc
    nx, ny, nz = -e3[0], -e3[1], -e3[2]
    dot = mu0 * nx + mu1 * ny + mu2 * nz
    ox, oy, oz = mu0 - dot * nx, mu1 - dot * ny, mu2 - dot * nz
    out[i, 5] = np.sqrt(ox * ox + oy * oy + oz * oz) / r
    out[i, 7], out[i, 8], out[i, 9] = nx, ny, nz


@njit(cache=True, error_model="numpy")
def _pca_normal(sums, cov, nrm):
    """Weighted centroid of a neighbourhood and, into ``nrm``, the normal of its PCA
    plane oriented along the reference normal (``sums`` as :func:`_gather` fills it)."""
    sw, s0, s1, s2 = sums[0], sums[2], sums[3], sums[4]
    S00, S01, S02, S11, S12, S22 = sums[5], sums[6], sums[7], sums[8], sums[9], sums[10]
    nr0, nr1, nr2 = sums[11], sums[12], sums[13]
    mu0, mu1, mu2 = s0 / sw, s1 / sw, s2 / sw
    cov[0, 0] = S00 / sw - mu0 * mu0
    cov[0, 1] = cov[1, 0] = S01 / sw - mu0 * mu1
    cov[0, 2] = cov[2, 0] = S02 / sw - mu0 * mu2
    cov[1, 1] = S11 / sw - mu1 * mu1
    cov[1, 2] = cov[2, 1] = S12 / sw - mu1 * mu2
    cov[2, 2] = S22 / sw - mu2 * mu2
    if not _smallest_eigvec(cov, nrm):
        vec = np.linalg.eigh(cov)[1]  # element by element: a slice assignment compiles
        nrm[0], nrm[1], nrm[2] = vec[0, 0], vec[1, 0], vec[2, 0]  # numba's broadcast checks
    if nrm[0] * nr0 + nrm[1] * nr1 + nrm[2] * nr2 < 0:
        nrm[0], nrm[1], nrm[2] = -nrm[0], -nrm[1], -nrm[2]
    return mu0, mu1, mu2


@njit(cache=True, error_model="numpy")
def _correct_quartic(xs, ys, zs, w, m, r, L, b, bq, c, ph, nb):
    """Subtract the quartic Monge term of a constant-curvature surface (module doc) from
    the heights and the right-hand side, and solve again with the same factor ``L``."""
    r2 = r * r
    fxx, fxy, fyy = 2 * c[3] / r2, c[4] / r2, 2 * c[5] / r2
    s2xx = fxx * fxx + fxy * fxy
    s2xy = fxy * (fxx + fyy)
    s2yy = fxy * fxy + fyy * fyy
    for k in range(nb):
        bq[k] = 0.0
    for p in range(m):
        x, y = xs[p], ys[p]
        xx, xy2, yy = x * x, 2 * x * y, y * y
        q4 = (fxx * xx + fxy * xy2 + fyy * yy) * (s2xx * xx + s2xy * xy2 + s2yy * yy) / 8.0
        zs[p] -= q4
        if nb == 6:
            _phi_d2(x / r, y / r, ph)
        else:
            _phi_d3(x / r, y / r, ph)
        wq = w[p] * q4
        for k in range(nb):
            bq[k] += wq * ph[k]
    for k in range(nb):
        b[k] -= bq[k]
    _cho_solve(L, b, c, nb)


@njit(cache=True, error_model="numpy")
def _weighted_ssr(xs, ys, zs, w, m, r, c, ph, nb):
    """Weighted sum of squared height residuals of the fit ``c``."""
    ssr = 0.0
    for p in range(m):
        if nb == 6:
            _phi_d2(xs[p] / r, ys[p] / r, ph)
        else:
            _phi_d3(xs[p] / r, ys[p] / r, ph)
        fit = 0.0
        for k in range(nb):
            fit += c[k] * ph[k]
        res = zs[p] - fit
        ssr += w[p] * res * res
    return ssr


# ----------------------------------------------------------------------------------
# mesh helpers (serial loops over faces, scatter-added to vertices)


@njit(cache=True)
def vertex_normals_faces(P, F, n):
    """Sum over faces of the un-normalised face normal (2 x area x normal) per vertex."""
    vn = np.zeros((n, 3))
    for f in range(F.shape[0]):
        a, b, c = F[f, 0], F[f, 1], F[f, 2]
        ux, uy, uz = P[b, 0] - P[a, 0], P[b, 1] - P[a, 1], P[b, 2] - P[a, 2]
        vx, vy, vz = P[c, 0] - P[a, 0], P[c, 1] - P[a, 1], P[c, 2] - P[a, 2]
        cx = uy * vz - uz * vy
        cy = uz * vx - ux * vz
        cz = ux * vy - uy * vx
        for v in (a, b, c):
            vn[v, 0] += cx
            vn[v, 1] += cy
            vn[v, 2] += cz
    return vn


@njit(cache=True)
def mixed_voronoi(P, F, n):
    """Mixed Voronoi areas (n,) and corner cotangents (m, 3), as ``_geom.mixed_voronoi_areas``."""
    m = F.shape[0]
    cot = np.empty((m, 3))
    area = np.zeros(n)
    for f in range(m):
        # corner k: u = P[k+1] - P[k], v = P[k+2] - P[k]
        crn = np.empty(3)
        l2 = np.empty(3)  # squared length of the edge opposite corner k
        fa2 = 0.0
        for k in range(3):
            i0, i1, i2 = F[f, k], F[f, (k + 1) % 3], F[f, (k + 2) % 3]
            ux, uy, uz = P[i1, 0] - P[i0, 0], P[i1, 1] - P[i0, 1], P[i1, 2] - P[i0, 2]
            vx, vy, vz = P[i2, 0] - P[i0, 0], P[i2, 1] - P[i0, 1], P[i2, 2] - P[i0, 2]
            cx = uy * vz - uz * vy
            cy = uz * vx - ux * vz
            cz = ux * vy - uy * vx
            cr = np.sqrt(cx * cx + cy * cy + cz * cz)
            dot = ux * vx + uy * vy + uz * vz
            cot[f, k] = dot / cr if cr > 0 else 0.0 * dot
            if k == 0:
                fa2 = cr
            wx, wy, wz = P[i2, 0] - P[i1, 0], P[i2, 1] - P[i1, 1], P[i2, 2] - P[i1, 2]
            l2[k] = wx * wx + wy * wy + wz * wz
        obt = cot[f, 0] < 0 or cot[f, 1] < 0 or cot[f, 2] < 0
        for k in range(3):
            v = F[f, k]
            if obt:
                area[v] += 0.5 * fa2 / 4.0 * (2.0 if cot[f, k] < 0 else 1.0)
            else:
                # edges k->k+1 (length^2 l2[k+2], opposite corner k+2) and k->k+2 (l2[k+1])
                area[v] += (l2[(k + 2) % 3] * cot[f, (k + 2) % 3] + l2[(k + 1) % 3] * cot[f, (k + 1) % 3]) / 8.0
    return area, cot


@njit(cache=True)
def signed_volume(P, F):
    """Signed volume enclosed by a triangle mesh (sum of a . (b x c) / 6)."""
    s = 0.0
    for f in range(F.shape[0]):
        a, b, c = P[F[f, 0]], P[F[f, 1]], P[F[f, 2]]
        s += a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2]) \
            + a[2] * (b[0] * c[1] - b[1] * c[0])
    return s / 6.0


@njit(cache=True)
def _counting_sort(flat, ncell):
    """Stable order of ``flat`` (cell keys in [0, ncell)) and the cell start offsets."""
    start = np.zeros(ncell + 1, dtype=np.int64)
    for i in range(flat.shape[0]):
        start[flat[i] + 1] += 1
    for c in range(ncell):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(flat.shape[0], dtype=np.int64)
    for i in range(flat.shape[0]):
        c = flat[i]
        order[fill[c]] = i
        fill[c] += 1
    return order, start


def knn_interpolate(Q, S, V, start, lo, dims, size, k, scale, threads=1):
    """Gaussian-weighted mean of the values ``V`` (m, nv) at the ``k`` nearest of the
    grid-sorted sites ``S`` (m, 3) to each query ``Q`` (n, 3), with weights
    ``exp(-(d / scale)^2)`` (the nearest one at least 1e-300); ``threads`` share the
    queries (:func:`wovenscan._parallel.run_ranges`).

    The search widens ring by ring until the k-th distance is inside the searched
    block, so the neighbours are the exact k nearest (ties in any order).
    """
    from .._parallel import run_ranges

    out = np.empty((Q.shape[0], V.shape[1]))
    run_ranges(_knn_range, (Q, S, V, start, lo, dims, float(size), int(k), float(scale), out),
               Q.shape[0], threads=threads)
    return out


@njit(cache=True, nogil=True, error_model="numpy")
def _knn_range(Q, S, V, start, lo, dims, size, k, scale, out, i0, i1):
    """:func:`knn_interpolate` for the queries ``i0 <= i < i1``, into ``out``."""
    nv = V.shape[1]
    kk = min(k, S.shape[0])
    maxring = max(dims[0], max(dims[1], dims[2]))
    for i in range(i0, i1):
        qx, qy, qz = Q[i, 0], Q[i, 1], Q[i, 2]
        ix = min(max(int(np.floor((qx - lo[0]) / size)), 0), dims[0] - 1)
        iy = min(max(int(np.floor((qy - lo[1]) / size)), 0), dims[1] - 1)
        iz = min(max(int(np.floor((qz - lo[2]) / size)), 0), dims[2] - 1)
        bd = np.full(kk, np.inf)
        bj = np.full(kk, -1, dtype=np.int64)
        ring = 1
        while True:
            for t in range(kk):
                bd[t] = np.inf
                bj[t] = -1
            x0, x1 = max(ix - ring, 0), min(ix + ring, dims[0] - 1)
            y0, y1 = max(iy - ring, 0), min(iy + ring, dims[1] - 1)
            z0, z1 = max(iz - ring, 0), min(iz + ring, dims[2] - 1)
            for gz in range(z0, z1 + 1):
                for gy in range(y0, y1 + 1):
                    base = dims[0] * (gy + dims[1] * gz)
                    for q in range(start[base + x0], start[base + x1 + 1]):
                        dx = S[q, 0] - qx
                        dy = S[q, 1] - qy
                        dz = S[q, 2] - qz
                        d2 = dx * dx + dy * dy + dz * dz
                        if d2 < bd[kk - 1]:
                            t = kk - 1
                            while t > 0 and bd[t - 1] > d2:
                                bd[t] = bd[t - 1]
                                bj[t] = bj[t - 1]
                                t -= 1
                            bd[t] = d2
                            bj[t] = q
            # distance from the query to the outside of the searched block
            gx = min(qx - (lo[0] + x0 * size) if x0 > 0 else np.inf,
                     (lo[0] + (x1 + 1) * size) - qx if x1 < dims[0] - 1 else np.inf)
            gy_ = min(qy - (lo[1] + y0 * size) if y0 > 0 else np.inf,
                      (lo[1] + (y1 + 1) * size) - qy if y1 < dims[1] - 1 else np.inf)
            gz_ = min(qz - (lo[2] + z0 * size) if z0 > 0 else np.inf,
                      (lo[2] + (z1 + 1) * size) - qz if z1 < dims[2] - 1 else np.inf)
            g = min(gx, min(gy_, gz_))
            if (bj[kk - 1] >= 0 and bd[kk - 1] <= g * g) or ring > maxring:
                break
            ring += 1
        wsum = 0.0
        for c in range(nv):
            out[i, c] = 0.0
        for t in range(kk):
            j = bj[t]
            if j < 0:
                continue
            w = np.exp(-bd[t] / (scale * scale))
            if t == 0:
                w = max(w, 1e-300)
            wsum += w
            for c in range(nv):
                out[i, c] += w * V[j, c]
        for c in range(nv):
            out[i, c] /= wsum
