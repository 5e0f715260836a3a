"""Compiled (numba) kernels of the quadric curvature fit.

One fit per centre, built directly from the neighbours found in a uniform grid: the
15 weighted moments ``sum w u^a v^b`` (a + b <= 4) fill the 6x6 normal matrix, which
is factorised once per frame by a closed-form Cholesky and reused for the right-hand
sides (the height values, the quartic bias correction and the variance of H). Nothing
of size (pairs, k) is materialised; memory per centre is its neighbour list.

The arithmetic is that of the batched numpy reference
:func:`wovenscan.curvature.estimators._quadric_fits_numpy` (same frames, weights,
regularisation, refinement and correction); only the summation order differs.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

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


@njit(cache=True, inline="always")
def _chol6(M, L):
    """Cholesky factor ``L`` (lower) of the 6x6 SPD ``M``; False if not positive."""
    for i in range(6):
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


@njit(cache=True, inline="always")
def _cho_solve6(L, b, x):
    for i in range(6):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(5, -1, -1):
        s = x[i]
        for k in range(i + 1, 6):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]


@njit(cache=True, inline="always")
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


@njit(cache=True, inline="always")
def _assemble(dx, dy, dz, w, m, e1, e2, e3, r, M, b, xs, ys, zs):
    """Project the neighbours into the frame; fill the normal matrix M and rhs b."""
    mom = np.zeros(15)
    for k in range(6):
        b[k] = 0.0
    for p in range(m):
        x = dx[p] * e1[0] + dy[p] * e1[1] + dz[p] * e1[2]
        y = dx[p] * e2[0] + dy[p] * e2[1] + dz[p] * e2[2]
        z = dx[p] * e3[0] + dy[p] * e3[1] + dz[p] * e3[2]
        xs[p], ys[p], zs[p] = x, y, z
        u = x / r
        v = y / r
        wp = w[p]
        u2 = u * u
        v2 = v * v
        uv = u * v
        # moments in the order of estimators._MOM_AB: (0,0),(1,0),(0,1),(2,0),(1,1),(0,2),
        # (3,0),(2,1),(1,2),(0,3),(4,0),(3,1),(2,2),(1,3),(0,4)
        mom[0] += wp
        mom[1] += wp * u
        mom[2] += wp * v
        mom[3] += wp * u2
        mom[4] += wp * uv
        mom[5] += wp * v2
        mom[6] += wp * u2 * u
        mom[7] += wp * u2 * v
        mom[8] += wp * u * v2
        mom[9] += wp * v2 * v
        mom[10] += wp * u2 * u2
        mom[11] += wp * u2 * uv
        mom[12] += wp * u2 * v2
        mom[13] += wp * uv * v2
        mom[14] += wp * v2 * v2
        wz = wp * z
        b[0] += wz
        b[1] += wz * u
        b[2] += wz * v
        b[3] += wz * u2
        b[4] += wz * uv
        b[5] += wz * v2
    return mom


@njit(cache=True, inline="always")
def _fill_M(mom, MI, M):
    tr = 0.0
    for i in range(6):
        for j in range(6):
            M[i, j] = mom[MI[i, j]]
        tr += M[i, i]
    for i in range(6):
        M[i, i] += 1e-12 * tr


@njit(cache=True, parallel=True)
def fit_centres(C, P, Nref, order_start, r, uniform, correction, want_var, want_residual,
                min_nb, refine_tilt, MI, lo, dims, size):
    """Quadric fits at centres ``C`` (nc, 3) over grid-sorted points ``P`` (m, 3).

    ``Nref`` are the reference normals of ``P`` (same order); ``order_start`` the cell
    offsets of :func:`build_grid`; ``MI`` the (6, 6) moment index of the normal matrix.
    Returns an ``(nc, len(COLS))`` array (NaN where a fit is not valid).
    """
    nc = C.shape[0]
    out = np.full((nc, 10), np.nan)
    r2 = r * r
    span = int(np.ceil(r / size))
    for i in prange(nc):
        cx, cy, cz = C[i, 0], C[i, 1], C[i, 2]
        ix = int(np.floor((cx - lo[0]) / size))
        iy = int(np.floor((cy - lo[1]) / size))
        iz = int(np.floor((cz - lo[2]) / size))
        x0, x1 = max(ix - span, 0), min(ix + span, dims[0] - 1)
        y0, y1 = max(iy - span, 0), min(iy + span, dims[1] - 1)
        z0, z1 = max(iz - span, 0), min(iz + span, dims[2] - 1)
        # pass 0: count the neighbours
        m = 0
        for gz in range(z0, z1 + 1):
            for gy in range(y0, y1 + 1):
                base = dims[0] * (gy + dims[1] * gz)
                for q in range(order_start[base + x0], order_start[base + x1 + 1]):
                    ddx = P[q, 0] - cx
                    ddy = P[q, 1] - cy
                    ddz = P[q, 2] - cz
                    if ddx * ddx + ddy * ddy + ddz * ddz <= r2:
                        m += 1
        out[i, 6] = m
        if m < min_nb or m == 0:
            continue
        dx = np.empty(m)
        dy = np.empty(m)
        dz = np.empty(m)
        w = np.empty(m)
        xs = np.empty(m)
        ys = np.empty(m)
        zs = np.empty(m)
        # pass 1: gather offsets, weights, the weighted PCA sums and the reference normal
        p = 0
        sw = 0.0
        sw2 = 0.0
        s = np.zeros(3)
        S = np.zeros((3, 3))
        nr = np.zeros(3)
        for gz in range(z0, z1 + 1):
            for gy in range(y0, y1 + 1):
                base = dims[0] * (gy + dims[1] * gz)
                for q in range(order_start[base + x0], order_start[base + x1 + 1]):
                    ddx = P[q, 0] - cx
                    ddy = P[q, 1] - cy
                    ddz = P[q, 2] - cz
                    d2 = ddx * ddx + ddy * ddy + ddz * ddz
                    if d2 <= r2:
                        t = 1.0 - d2 / r2
                        wp = 1.0 if uniform else t * t
                        dx[p], dy[p], dz[p], w[p] = ddx, ddy, ddz, wp
                        sw += wp
                        sw2 += wp * wp
                        s[0] += wp * ddx
                        s[1] += wp * ddy
                        s[2] += wp * ddz
                        S[0, 0] += wp * ddx * ddx
                        S[0, 1] += wp * ddx * ddy
                        S[0, 2] += wp * ddx * ddz
                        S[1, 1] += wp * ddy * ddy
                        S[1, 2] += wp * ddy * ddz
                        S[2, 2] += wp * ddz * ddz
                        nr[0] += wp * Nref[q, 0]
                        nr[1] += wp * Nref[q, 1]
                        nr[2] += wp * Nref[q, 2]
                        p += 1
        if not sw > 0.0:
            continue
        mu = s / sw
        cov = np.empty((3, 3))
        for a in range(3):
            for bb in range(a, 3):
                cov[a, bb] = S[a, bb] / sw - mu[a] * mu[bb]
                cov[bb, a] = cov[a, bb]
        vec = np.linalg.eigh(cov)[1]
        nrm = vec[:, 0].copy()
        sg = nrm[0] * nr[0] + nrm[1] * nr[1] + nrm[2] * nr[2]
        if sg < 0:
            nrm = -nrm
        e3 = -nrm
        e1 = np.empty(3)
        e2 = np.empty(3)
        _frame(e3, e1, e2)
        M = np.empty((6, 6))
        L = np.zeros((6, 6))
        b = np.empty(6)
        c = np.empty(6)
        mom = _assemble(dx, dy, dz, w, m, e1, e2, e3, r, M, b, xs, ys, zs)
        _fill_M(mom, MI, M)
        if not _chol6(M, L):
            continue
        _cho_solve6(L, b, c)
        fx, fy = c[1] / r, c[2] / r
        if np.sqrt(fx * fx + fy * fy) > refine_tilt:
            g = e3 - fx * e1 - fy * e2
            e3 = g / np.sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2])
            _frame(e3, e1, e2)
            mom = _assemble(dx, dy, dz, w, m, e1, e2, e3, r, M, b, xs, ys, zs)
            _fill_M(mom, MI, M)
            if not _chol6(M, L):
                continue
            _cho_solve6(L, b, c)
        if correction:
            fxx, fxy, fyy = 2 * c[3] / r2, c[4] / r2, 2 * c[5] / r2
            s2xx = fxx * fxx + fxy * fxy
            s2xy = fxy * (fxx + fyy)
            s2yy = fxy * fxy + fyy * fyy
            bq = np.zeros(6)
            for p in range(m):
                x, y = xs[p], ys[p]
                xx, xy2, yy = x * x, 2 * x * y, y * y
                q4 = (fxx * xx + fxy * xy2 + fyy * yy) * (s2xx * xx + s2xy * xy2 + s2yy * yy) / 8.0
                zs[p] -= q4
                u = x / r
                v = y / r
                wq = w[p] * q4
                bq[0] += wq
                bq[1] += wq * u
                bq[2] += wq * v
                bq[3] += wq * u * u
                bq[4] += wq * u * v
                bq[5] += wq * v * v
            for k in range(6):
                b[k] -= bq[k]
            _cho_solve6(L, b, c)
        if want_residual:
            ssr = 0.0
            for p in range(m):
                u = xs[p] / r
                v = ys[p] / r
                res = zs[p] - (c[0] + c[1] * u + c[2] * v + c[3] * u * u + c[4] * u * v + c[5] * v * v)
                ssr += w[p] * res * res
            neff = sw * sw / sw2 if sw2 > 0 else sw * sw
            if neff > 7:
                out[i, 3] = ssr / sw * neff / (neff - 6)
        fx, fy = c[1] / r, c[2] / r
        fxx, fxy, fyy = 2 * c[3] / r2, c[4] / r2, 2 * c[5] / r2
        g2 = 1 + fx * fx + fy * fy
        H = ((1 + fx * fx) * fyy - 2 * fx * fy * fxy + (1 + fy * fy) * fxx) / (2 * g2 ** 1.5)
        K = (fxx * fyy - fxy * fxy) / (g2 * g2)
        disc = np.sqrt(max(H * H - K, 0.0))
        if want_var:
            gv = np.zeros(6)
            gv[3] = gv[5] = 1.0 / r2
            yv = np.empty(6)
            _cho_solve6(L, gv, yv)
            qv = (yv[3] * gv[3] + yv[5] * gv[5]) * sw2 / sw
            out[i, 4] = np.sqrt(max(qv, 0.0))
        out[i, 0] = H
        out[i, 1] = H + disc
        out[i, 2] = H - disc
        nx, ny, nz = -e3[0], -e3[1], -e3[2]
        dot = mu[0] * nx + mu[1] * ny + mu[2] * nz
        ox, oy, oz = mu[0] - dot * nx, mu[1] - dot * ny, mu[2] - dot * nz
        out[i, 5] = np.sqrt(ox * ox + oy * oy + oz * oz) / r
        out[i, 7], out[i, 8], out[i, 9] = nx, ny, nz
    return out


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


@njit(cache=True, parallel=True)
def knn_interpolate(Q, S, V, start, lo, dims, size, k, scale):
    """Gaussian-weighted mean of the values ``V`` (m, nv) at the ``k`` nearest of the
    grid-sorted sites ``S`` (m, 3) to each query ``Q`` (n, 3), with weights
    ``exp(-(d / scale)^2)`` (the nearest one at least 1e-300).

    The search widens ring by ring until the k-th distance is inside the searched
    block, so the neighbours are the exact k nearest (ties in any order).
    """
    n = Q.shape[0]
    nv = V.shape[1]
    out = np.empty((n, nv))
    kk = min(k, S.shape[0])
    maxring = max(dims[0], max(dims[1], dims[2]))
    for i in prange(n):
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
    return out
