"""Test-only vectorized references of the compiled curvature kernels.

``quadric_fits_numpy`` is the batched numpy quadric fit (every neighbourhood sum a
weighted ``np.bincount`` over (centre, neighbour) pairs) with the arithmetic of
:func:`wovenscan.curvature.estimators._quadric_fits`; ``mixed_voronoi_areas_numpy`` the
vectorized mixed Voronoi areas of Meyer et al. (2003); ``interpolate_kdtree`` the k-NN
Gaussian interpolation by cKDTree. ``test_curvature_kernels.py``
compares the compiled kernels with them; the library does not use them.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from wovenscan.curvature.estimators import _REFINE_TILT, _density
from wovenscan.primitives import face_normals_areas, tangent_frames

# monomials u^a v^b of the quadric basis phi = [1, u, v, u^2, uv, v^2]
_PHI_AB = ((0, 0), (1, 0), (0, 1), (2, 0), (1, 1), (0, 2))
# the 15 moments u^a v^b, a + b <= 4, that make up the normal matrix
_MOM_AB = tuple((a, d - a) for d in range(5) for a in range(d, -1, -1))
_MOM_INDEX = {ab: k for k, ab in enumerate(_MOM_AB)}
_PHI_ROWS = [_MOM_INDEX[ab] for ab in _PHI_AB]
#: the initial PCA frame of large neighbourhoods uses every _PCA_STRIDE-th pair
_PCA_STRIDE = 4
_M_FROM_MOM = np.array([[_MOM_INDEX[(pa + qa, pb + qb)] for (qa, qb) in _PHI_AB]
                        for (pa, pb) in _PHI_AB])


def _dot_rows(dT, e, ii):
    """Per-pair dot products ``d_p . e[ii_p]`` with ``dT`` of shape (3, m)."""
    return dT[0] * e[:, 0][ii] + dT[1] * e[:, 1][ii] + dT[2] * e[:, 2][ii]


def _monomials(u, v):
    """Rows ``u^a v^b`` for every (a, b) in :data:`_MOM_AB` -> (15, m)."""
    m = len(u)
    up = [np.ones(m), u, u * u]
    up += [up[2] * u, up[2] * up[2]]
    vp = [np.ones(m), v, v * v]
    vp += [vp[2] * v, vp[2] * vp[2]]
    out = np.empty((len(_MOM_AB), m))
    for k, (a, b) in enumerate(_MOM_AB):
        if a == 0:
            out[k] = vp[b]
        elif b == 0:
            out[k] = up[a]
        else:
            np.multiply(up[a], vp[b], out=out[k])
    return out




def quadric_fits_numpy(points, tree, centre_idx, ref_normals, radius, *, correction=True,
                        weight="wendland", want_var=False, min_neighbours=10,
                        block_pairs=500_000, density=None, max_neighbours=None, want_residual=False,
                        seed=0, pca_stride=None):
    """Quadric fits at ``points[centre_idx]``; returns a dict of per-centre arrays.

    Keys: ``H, k1, k2, normal, n_nb, ssr_dof, var_factor, valid`` where ``ssr_dof`` is
    the weighted residual variance (SSR / sum w, times n_eff / (n_eff - 6)) and
    ``var_factor`` the standard deviation of H per unit noise sigma (if ``want_var``).

    Every neighbourhood sum is a weighted segment sum over (centre, neighbour) pairs
    (``np.bincount``); the normal matrix is assembled from the 15 moments
    ``sum w u^a v^b`` (a + b <= 4) and the 6x6 systems are solved batched.
    """
    r = float(radius)
    C = points[centre_idx]
    nc = len(C)
    out = {k: np.full(nc, np.nan) for k in ("H", "k1", "k2", "ssr_dof", "var_factor", "offset")}
    out["normal"] = np.full((nc, 3), np.nan)
    out["n_nb"] = np.zeros(nc)
    if density is None:
        density = _density(points, tree)
    est_nb = max(8.0, density * np.pi * r * r)
    npts = points
    ref_n = ref_normals
    if max_neighbours is not None and est_nb > max_neighbours:
        # thin the neighbour set (seeded): cost per fit bounded; the variance model
        # below sees the thinned set, so H_std stays honest
        keep = np.random.default_rng(seed).random(len(points)) < max_neighbours / est_nb
        npts = points[keep]
        ref_n = ref_normals[keep]
        tree = cKDTree(npts)
        est_nb = float(max_neighbours)
    bsize = int(max(1, min(nc, block_pairs // est_nb)))
    eye6 = np.eye(6)
    for s0 in range(0, nc, bsize):  # blocks of centres bound the memory, not a per-node loop
        sl = slice(s0, min(nc, s0 + bsize))
        Cb = C[sl]
        B = len(Cb)
        pr = cKDTree(Cb).sparse_distance_matrix(tree, r, output_type="ndarray")
        ii = np.ascontiguousarray(pr["i"])
        jj = np.ascontiguousarray(pr["j"])
        dist = np.ascontiguousarray(pr["v"])
        del pr
        m = len(ii)
        # per-pair arrays are rows (k, m); sums over pairs are weighted bincounts
        dT = npts.T[:, jj] - Cb.T[:, ii]
        w = np.ones(m) if weight == "uniform" else (1.0 - (dist / r) ** 2) ** 2

        def ssum(rows, wt=w):
            return np.stack([np.bincount(ii, weights=wt * row, minlength=B) for row in rows], axis=1)

        cnt = np.bincount(ii, minlength=B).astype(float)
        sw = np.bincount(ii, weights=w, minlength=B)
        ok = cnt >= min_neighbours
        # initial frame: weighted PCA normal of the neighbourhood, oriented by the
        # summed reference normals (robust to single flipped normals on noisy input)
        # (on every _PCA_STRIDE-th pair for large neighbourhoods: the frame only has to be
        # roughly tangent, pass 2 and the exact H formula take care of the rest)
        stride = pca_stride or (_PCA_STRIDE if est_nb >= 8 * _PCA_STRIDE * min_neighbours else 1)
        ps = slice(None, None, stride)
        iip, dTp, wp = ii[ps], dT[:, ps], w[ps]
        swp = np.bincount(iip, weights=wp, minlength=B)
        swd = np.where(swp > 0, swp, 1.0)

        def psum(rows):
            return np.stack([np.bincount(iip, weights=wp * row, minlength=B) for row in rows], axis=1)

        mu = psum(dTp) / swd[:, None]
        pairs6 = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
        cv = psum([dTp[ka] * dTp[kb] for ka, kb in pairs6]) / swd[:, None]
        cov = np.empty((B, 3, 3))
        for k, (ka, kb) in enumerate(pairs6):
            cov[:, ka, kb] = cov[:, kb, ka] = cv[:, k] - mu[:, ka] * mu[:, kb]
        cov[~ok | (swp <= 0)] = np.eye(3)
        nrm = np.linalg.eigh(cov)[1][:, :, 0]
        nref = psum(ref_n.T[:, jj[ps]])
        sgn = np.sign(np.einsum("ij,ij->i", nrm, nref))
        nrm *= np.where(sgn == 0, 1.0, sgn)[:, None]
        e3 = -nrm  # fit axis: H > 0 where the surface bends away from the normal
        # pass 1 in that frame; pass 2 in the frame refined by the fitted gradient, for
        # the centres whose fitted tangent plane is tilted by more than _REFINE_TILT
        # (one-sided neighbourhoods at open edges; interior PCA frames are already
        # tangent to O(sigma / (r sqrt(N))) and the H formula is exact for the tilt)
        e1, e2 = tangent_frames(e3)
        x = _dot_rows(dT, e1, ii)
        y = _dot_rows(dT, e2, ii)
        z = _dot_rows(dT, e3, ii)
        mono = _monomials(x / r, y / r)
        phiT = mono[_PHI_ROWS]
        M = ssum(mono)[:, _M_FROM_MOM]
        M[~ok] = eye6
        M += eye6[None] * (1e-12 * np.trace(M, axis1=1, axis2=2))[:, None, None]
        b = ssum(phiT * z)
        c = np.linalg.solve(M, b[:, :, None])[:, :, 0]
        fx, fy = c[:, 1] / r, c[:, 2] / r
        need = ok & (np.hypot(fx, fy) > _REFINE_TILT)
        if need.any():
            g = e3 - fx[:, None] * e1 - fy[:, None] * e2
            e3 = np.where(need[:, None], g / np.linalg.norm(g, axis=1, keepdims=True), e3)
            e1, e2 = tangent_frames(e3)
            sel = np.flatnonzero(need[ii])
            iis = ii[sel]
            dTs = dT[:, sel]
            x[sel] = _dot_rows(dTs, e1, iis)
            y[sel] = _dot_rows(dTs, e2, iis)
            z[sel] = _dot_rows(dTs, e3, iis)
            mono_s = _monomials(x[sel] / r, y[sel] / r)
            mono[:, sel] = mono_s
            phiT = mono[_PHI_ROWS]
            ws = w[sel]

            def ssum_s(rows):
                return np.stack([np.bincount(iis, weights=ws * row, minlength=B) for row in rows], axis=1)

            Mn = ssum_s(mono_s)[:, _M_FROM_MOM]
            Mn += eye6[None] * (1e-12 * np.trace(Mn, axis1=1, axis2=2))[:, None, None]
            M[need] = Mn[need]
            b[need] = ssum_s(mono_s[_PHI_ROWS] * z[sel])[need]
            c[need] = np.linalg.solve(M[need], b[need][:, :, None])[:, :, 0]
        nrm = -e3
        if correction:
            # one fixed-point pass: the quartic Monge term from the uncorrected fit
            fxx, fxy, fyy = 2 * c[:, 3] / r**2, c[:, 4] / r**2, 2 * c[:, 5] / r**2
            s2xx = fxx * fxx + fxy * fxy
            s2xy = fxy * (fxx + fyy)
            s2yy = fxy * fxy + fyy * fyy
            xx, xy2, yy = x * x, 2 * x * y, y * y
            q4 = ((fxx[ii] * xx + fxy[ii] * xy2 + fyy[ii] * yy)
                  * (s2xx[ii] * xx + s2xy[ii] * xy2 + s2yy[ii] * yy)) / 8.0
            b = b - ssum(phiT * q4)
            c = np.linalg.solve(M, b[:, :, None])[:, :, 0]
            zc = z - q4
        else:
            zc = z
        sw2 = np.bincount(ii, weights=w * w, minlength=B)
        if want_residual:
            res = zc - np.einsum("ji,ij->i", phiT, c[ii])
            ssr = np.bincount(ii, weights=w * res * res, minlength=B)
            neff = sw * sw / np.where(sw2 > 0, sw2, 1)
            with np.errstate(divide="ignore", invalid="ignore"):
                out["ssr_dof"][sl] = np.where(neff > 7, ssr / np.where(sw > 0, sw, 1) * neff / (neff - 6),
                                              np.nan)
        fx, fy = c[:, 1] / r, c[:, 2] / r
        fxx, fxy, fyy = 2 * c[:, 3] / r**2, c[:, 4] / r**2, 2 * c[:, 5] / r**2
        g2 = 1 + fx * fx + fy * fy
        H = ((1 + fx * fx) * fyy - 2 * fx * fy * fxy + (1 + fy * fy) * fxx) / (2 * g2**1.5)
        K = (fxx * fyy - fxy * fxy) / (g2 * g2)
        disc = np.sqrt(np.maximum(H * H - K, 0.0))
        if want_var:
            # Cov(c) = sigma^2 M^-1 M2 M^-1 with M2 = sum w^2 phi phi^T, approximated by
            # M2 ~ (sum w^2 / sum w) M (exact for uniform weights); H ~ (c3 + c5) / r^2
            gv = np.zeros((B, 6))
            gv[:, 3] = gv[:, 5] = 1.0 / r**2
            yv = np.linalg.solve(M, gv[:, :, None])[:, :, 0]
            q = np.einsum("ni,ni->n", yv, gv) * sw2 / np.where(sw > 0, sw, 1)
            out["var_factor"][sl] = np.sqrt(np.maximum(q, 0))
        H[~ok] = np.nan
        out["H"][sl] = H
        out["k1"][sl] = H + disc
        out["k2"][sl] = H - disc
        out["normal"][sl] = nrm
        off = mu - np.einsum("ij,ij->i", mu, nrm)[:, None] * nrm
        out["offset"][sl] = np.linalg.norm(off, axis=1) / r
        out["n_nb"][sl] = cnt
    out["valid"] = np.isfinite(out["H"])
    return out


def mixed_voronoi_areas_numpy(points: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorized reference of :func:`wovenscan.curvature._geom.mixed_voronoi_areas` (same return values)."""
    n = len(points)
    P = [points[faces[:, k]] for k in range(3)]
    # edge opposite corner k: from corner k+1 to k+2
    cot = np.empty((len(faces), 3))
    for k in range(3):
        u = P[(k + 1) % 3] - P[k]
        v = P[(k + 2) % 3] - P[k]
        cr = np.linalg.norm(np.cross(u, v), axis=1)
        cot[:, k] = np.einsum("ij,ij->i", u, v) / np.where(cr > 0, cr, np.inf)
    _, farea = face_normals_areas(points, faces)
    obtuse = cot < 0  # angle > 90 deg
    any_obtuse = obtuse.any(axis=1)
    contrib = np.zeros((len(faces), 3))
    for k in range(3):
        # Voronoi part at corner k: edges k->k+1 (opposite corner k+2) and k->k+2 (opposite k+1)
        l01 = np.sum((P[(k + 1) % 3] - P[k]) ** 2, axis=1)
        l02 = np.sum((P[(k + 2) % 3] - P[k]) ** 2, axis=1)
        contrib[:, k] = (l01 * cot[:, (k + 2) % 3] + l02 * cot[:, (k + 1) % 3]) / 8.0
    contrib[any_obtuse] = (farea[any_obtuse, None] / 4.0) * (1 + obtuse[any_obtuse])
    area = np.bincount(faces.ravel(), weights=contrib.ravel(), minlength=n)
    return area, cot


def interpolate_kdtree(points, sites, values, scale, k=8):
    """cKDTree version of :func:`wovenscan.curvature.estimators._interpolate`."""
    kk = min(k, len(sites))
    dist, j = cKDTree(sites).query(points, k=kk)
    if kk == 1:
        dist, j = dist[:, None], j[:, None]
    wgt = np.exp(-((dist / scale) ** 2))
    wgt[:, 0] = np.maximum(wgt[:, 0], 1e-300)
    return np.einsum("nk,nkv->nv", wgt, values[j]) / wgt.sum(axis=1)[:, None]
