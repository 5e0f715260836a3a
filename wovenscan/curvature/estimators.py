"""Mean-curvature estimators for triangle meshes and point clouds.

Two estimators, one entry point :func:`estimate_curvature`:

``"quadric"`` (robust, default)
    A weighted local fit of the height function ``f(u, v) = c0 + c1 u + c2 v + c3 u^2 +
    c4 u v + c5 v^2`` over a Euclidean neighbourhood of radius ``r`` (mm) around each
    fit centre, in a tangent frame whose normal is first estimated by weighted PCA and
    then refined by the fitted gradient (a second fit in the refined frame). ``H`` comes
    from the fitted first and second derivatives at the centre,

        H = ((1 + fx^2) fyy - 2 fx fy fxy + (1 + fy^2) fxx) / (2 (1 + fx^2 + fy^2)^(3/2)),

    ``K = (fxx fyy - fxy^2) / (1 + fx^2 + fy^2)^2`` and ``k1,2 = H +- sqrt(H^2 - K)``.
    A quadric fitted over a disc of radius r to a surface of constant principal
    curvatures is biased by ``O((k r)^2)`` through the surface's own quartic Monge
    term ``(k1 x^2 + k2 y^2)(k1^2 x^2 + k2^2 y^2) / 8`` (exact for spheres and
    cylinders); with ``correction=True`` (default) that term, evaluated from the fit's
    own curvatures, is subtracted and the fit repeated (two fixed-point passes, the
    normal matrix is reused). The remaining bias comes from curvature *variation* over
    the neighbourhood. Neighbourhoods are summed with sparse segment sums over
    (centre, neighbour) pairs and the 6x6 systems solved batched. Weights are the
    Wendland-type ``(1 - (d/r)^2)^2``.

    On large inputs fits are made at *fit centres*, a voxel subsample of spacing
    ``r / 4`` (every node when that spacing is below the sampling spacing), and carried
    to every node by Gaussian-weighted interpolation from the nearest centres; the
    fitted field is smooth on the scale ``r`` so this costs little accuracy and keeps the
    work at about ``50 n`` pairs independent of ``r``.

``"cotan"`` (fast, one-ring)
    The cotangent Laplace–Beltrami operator with mixed Voronoi areas (Meyer, Desbrun,
    Schröder & Barr 2003), ``K(x_i) = 1/(2 A_i) sum_j (cot a_ij + cot b_ij)(x_i - x_j) =
    2 H n``, the sign from the vertex normal. Meshes only; boundary vertices are NaN.
    One-ring estimators amplify noise: use it on clean meshes only.

Sign convention: ``H > 0`` where the surface bends away from its normal, i.e. an
outward-oriented sphere of radius R has ``H = +1/R``. Mesh normals follow the face
winding (closed meshes are turned outward); cloud normals are the scan's own normals
when present, otherwise PCA normals oriented consistently over a k-NN spanning tree
and turned away from the centroid.

Neighbourhood scale: ``radius=None`` chooses it automatically (see
:func:`choose_radius`): fits on a subsample at radii ``4 h * 1.5^k`` give the model
variance (from the estimated noise ``sigma``) and a bias estimate from the change of H
between consecutive radii (bias ~ r^2); the radius of least estimated mean squared
error is used. The sampling spacing ``h`` is the median nearest-neighbour distance; the
noise ``sigma`` comes from the residuals of small-radius (3.5 h) quadric fits. Both
are reported in :class:`CurvatureResult`.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from ..errors import CurvatureError, InputError
from ..tolerances import TOL
from ..validation import as_faces, as_points, check_choice, check_positive
from . import _geom

METHODS = ("quadric", "cotan")

#: neighbourhoods larger than this are thinned (seeded) for speed; the variance model
#: (and hence the automatic radius and H_std) accounts for it
DEFAULT_MAX_NEIGHBOURS = 400

_TRIU = np.triu_indices(6)


@dataclass(frozen=True, eq=False)
class CurvatureResult:
    """Per-node curvature of a surface and the parameters that produced it.

    Attributes
    ----------
    H : (n,) float
        Signed mean curvature (1/mm); NaN where it could not be estimated.
    h_abs : (n,) float
        ``|H|`` (1/mm).
    k1, k2 : (n,) float
        Principal curvatures (1/mm), ``k1 >= k2``.
    area : (n,) float
        Area weight per node (mm^2): mixed Voronoi areas on meshes, ``pi d_k^2 / k``
        on clouds.
    normals : (n, 3) float
        The oriented unit normals that fix the sign of ``H``.
    boundary : (n,) bool
        Boundary nodes (mesh boundary edges; on clouds the centroid-offset test).
    valid : (n,) bool
        Nodes with a finite estimate.
    H_std : (n,) float
        Model standard deviation of ``H`` from the noise ``noise_mm`` (quadric only,
        NaN for cotan).
    radius_mm : float
        Neighbourhood radius used (NaN for cotan).
    spacing_mm : float
        Sampling spacing h (median nearest-neighbour distance).
    noise_mm : float
        Estimated noise sigma (mm) normal to the surface.
    method : str
    points : (n, 3) float
    faces : (m, 3) int or None
    n_centres : int
        Number of fit centres (quadric).
    neighbours_median : float
        Median neighbour count per fit.
    radius_scan : list of dict
        For an automatic radius: ``radius_mm``, ``bias``, ``std``, ``rmse`` per candidate.
    elapsed_s : float
    warnings : tuple of str
    """

    H: np.ndarray
    h_abs: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    area: np.ndarray
    normals: np.ndarray
    boundary: np.ndarray
    valid: np.ndarray
    H_std: np.ndarray
    radius_mm: float
    spacing_mm: float
    noise_mm: float
    method: str
    points: np.ndarray
    faces: np.ndarray | None = None
    n_centres: int = 0
    neighbours_median: float = float("nan")
    radius_scan: list = field(default_factory=list)
    elapsed_s: float = 0.0
    warnings: tuple = ()

    @property
    def n(self) -> int:
        return len(self.H)

    def summary(self) -> dict:
        """JSON-friendly parameters and diagnostics (no per-node arrays)."""
        return {
            "method": self.method,
            "radius_mm": self.radius_mm,
            "spacing_mm": self.spacing_mm,
            "noise_mm": self.noise_mm,
            "n_nodes": self.n,
            "n_valid": int(self.valid.sum()),
            "n_boundary": int(self.boundary.sum()),
            "n_centres": self.n_centres,
            "neighbours_median": self.neighbours_median,
            "radius_scan": self.radius_scan,
            "elapsed_s": self.elapsed_s,
            "warnings": list(self.warnings),
        }


# ----------------------------------------------------------------------------------
# input handling


def _unpack_surface(surface, normals=None):
    """Return (points, faces or None, normals or None, name) from a Scan or a tuple."""
    name = "surface"
    faces = None
    nrm = None
    if hasattr(surface, "points") and hasattr(surface, "faces"):
        pts = surface.points
        faces = surface.faces
        nrm = getattr(surface, "normals", None)
        src = getattr(surface, "source", None)
        if src is not None:
            name = str(src)
    elif isinstance(surface, tuple):
        if len(surface) != 2:
            raise InputError("surface: expected a Scan, a (points, faces) tuple or an (n, 3) array")
        pts, faces = surface
    else:
        pts = surface
    pts = as_points(pts, f"{name}: points")
    if faces is not None:
        faces = as_faces(faces, len(pts), f"{name}: faces")
        if len(faces) == 0:
            faces = None
    if normals is not None:
        nrm = normals
    if nrm is not None:
        nrm = as_points(nrm, f"{name}: normals")
        if nrm.shape != pts.shape:
            raise InputError(f"{name}: normals: expected shape {pts.shape}, got {nrm.shape}")
        nn = np.linalg.norm(nrm, axis=1)
        if np.any(nn == 0):
            raise InputError(f"{name}: normals: {int((nn == 0).sum())} zero-length normal(s)")
        nrm = nrm / nn[:, None]
    return pts, faces, nrm, name


def _reference_normals(pts, faces, nrm, tree):
    """Oriented normals: given ones, mesh winding, or PCA + spanning-tree orientation."""
    if nrm is not None:
        return nrm
    if faces is not None:
        vn = _geom.mesh_vertex_normals(pts, faces)
        bad = np.linalg.norm(vn, axis=1) == 0
        if bad.any():  # isolated vertices: PCA normal, oriented by the nearest good one
            pn, _ = _geom.pca_normals(pts, tree, k=12)
            good = np.flatnonzero(~bad)
            _, j = cKDTree(pts[good]).query(pts[bad])
            s = np.sign(np.einsum("ij,ij->i", pn[bad], vn[good[j]]))
            vn[bad] = pn[bad] * np.where(s == 0, 1, s)[:, None]
        return vn
    pn, idx = _geom.pca_normals(pts, tree, k=12)
    return _geom.orient_normals(pts, pn, idx)


# ----------------------------------------------------------------------------------
# the batched quadric fit


def _sym6(flat: np.ndarray) -> np.ndarray:
    """(B, 21) upper-triangle sums -> (B, 6, 6) symmetric matrices."""
    M = np.empty((flat.shape[0], 6, 6))
    M[:, _TRIU[0], _TRIU[1]] = flat
    M[:, _TRIU[1], _TRIU[0]] = flat
    return M


def _dot_rows(dT, e, ii):
    """Per-pair dot products ``d_p . e[ii_p]`` with ``dT`` of shape (3, m)."""
    return dT[0] * e[:, 0][ii] + dT[1] * e[:, 1][ii] + dT[2] * e[:, 2][ii]


def _quadric_fits(points, tree, centre_idx, ref_normals, radius, *, correction=True,
                  weight="wendland", want_var=False, min_neighbours=10,
                  block_pairs=400_000, density=None, max_neighbours=None, seed=0):
    """Quadric fits at ``points[centre_idx]``; returns a dict of per-centre arrays.

    Keys: ``H, k1, k2, normal, n_nb, offset, ssr_dof, var_factor, valid`` where
    ``offset`` is the tangential centroid offset / r, ``ssr_dof`` the residual variance
    (uniform-weight estimate: SSR / (sum w - 6) scaled by the weights) and
    ``var_factor`` the standard deviation of H per unit noise sigma (if ``want_var``).
    """
    r = float(radius)
    C = points[centre_idx]
    nc = len(C)
    out = {k: np.full(nc, np.nan) for k in ("H", "k1", "k2", "offset", "ssr_dof", "var_factor")}
    out["normal"] = np.full((nc, 3), np.nan)
    out["n_nb"] = np.zeros(nc)
    if density is None:
        density = _density(points, tree)
    est_nb = max(8.0, density * np.pi * r * r)
    npts = points
    ref_n = ref_normals
    if max_neighbours is not None and est_nb > max_neighbours:
        # thin the neighbour set (seeded): cost per fit bounded, the variance model
        # below sees the thinned set, so H_std stays honest
        keep = np.random.default_rng(seed).random(len(points)) < max_neighbours / est_nb
        npts = points[keep]
        ref_n = ref_normals[keep]
        tree = cKDTree(npts)
        est_nb = float(max_neighbours)
    bsize = int(max(1, min(nc, block_pairs // est_nb)))
    for s0 in range(0, nc, bsize):  # blocks of centres bound the memory, not a per-node loop
        sl = slice(s0, min(nc, s0 + bsize))
        Cb = C[sl]
        nb_ = len(Cb)
        pr = cKDTree(Cb).sparse_distance_matrix(tree, r, output_type="ndarray")
        ii = np.ascontiguousarray(pr["i"])
        jj = np.ascontiguousarray(pr["j"])
        dist = np.ascontiguousarray(pr["v"])
        del pr
        m = len(ii)
        # per-pair arrays are kept as rows (k, m): column access of (m, k) is slow
        dT = npts.T[:, jj] - Cb.T[:, ii]
        if weight == "uniform":
            w = np.ones(m)
        else:
            w = (1.0 - (dist / r) ** 2) ** 2
        ST = sparse.csr_matrix((w, (ii, np.arange(m))), shape=(nb_, m)).T  # (m, B)

        def ssum(rows):  # weighted segment sums of (k, m) rows -> (B, k)
            return np.asarray(rows @ ST).T

        cnt = np.bincount(ii, minlength=nb_).astype(float)
        sw = np.bincount(ii, weights=w, minlength=nb_)
        ok = cnt >= min_neighbours
        # --- pass 0: weighted PCA normal, oriented by the neighbourhood's summed
        # reference normals (robust to single flipped normals on noisy meshes) -------
        swd = np.where(sw > 0, sw, 1)
        mu = ssum(dT) / swd[:, None]
        dd = np.empty((6, m))
        for k, (ka, kb) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
            np.multiply(dT[ka], dT[kb], out=dd[k])
        cv = ssum(dd) / swd[:, None]
        cov = np.empty((nb_, 3, 3))
        for k, (ka, kb) in enumerate(((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))):
            cov[:, ka, kb] = cov[:, kb, ka] = cv[:, k] - mu[:, ka] * mu[:, kb]
        cov[~ok] = np.eye(3)
        nrm = np.linalg.eigh(cov)[1][:, :, 0]
        nref = ssum(ref_n.T[:, jj])
        sgn = np.sign(np.einsum("ij,ij->i", nrm, nref))
        nrm *= np.where(sgn == 0, 1.0, sgn)[:, None]
        # --- pass 1: quadric in the PCA frame; pass 2: in the frame refined by it -----
        e3 = -nrm  # fit axis: H > 0 where the surface bends away from the normal
        phiT = np.empty((6, m))
        prodT = np.empty((21, m))
        for it in range(2):
            e1, e2 = _geom.tangent_frames(e3)
            x = _dot_rows(dT, e1, ii)
            y = _dot_rows(dT, e2, ii)
            z = _dot_rows(dT, e3, ii)
            phiT[0] = 1.0
            np.multiply(x, 1.0 / r, out=phiT[1])
            np.multiply(y, 1.0 / r, out=phiT[2])
            np.multiply(phiT[1], phiT[1], out=phiT[3])
            np.multiply(phiT[1], phiT[2], out=phiT[4])
            np.multiply(phiT[2], phiT[2], out=phiT[5])
            for k, (ka, kb) in enumerate(zip(*_TRIU)):
                np.multiply(phiT[ka], phiT[kb], out=prodT[k])
            M = _sym6(ssum(prodT))
            M[~ok] = np.eye(6)
            M += np.eye(6)[None] * (1e-12 * np.trace(M, axis1=1, axis2=2))[:, None, None]
            b = ssum(phiT * z)
            c = np.linalg.solve(M, b[:, :, None])[:, :, 0]
            if it == 0:
                fx, fy = c[:, 1] / r, c[:, 2] / r
                g = e3 - fx[:, None] * e1 - fy[:, None] * e2
                e3 = g / np.linalg.norm(g, axis=1, keepdims=True)
        nrm = -e3
        off = mu - np.einsum("ij,ij->i", mu, nrm)[:, None] * nrm
        out["offset"][sl] = np.linalg.norm(off, axis=1) / r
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
        res = zc - np.einsum("ji,ij->i", phiT, c[ii])
        ssr = np.bincount(ii, weights=w * res * res, minlength=nb_)
        # effective dof for weighted LS: sum w - tr(hat) ~ sum w - 6 (sum w^2 / sum w ...)
        sw2 = np.bincount(ii, weights=w * w, minlength=nb_)
        neff = sw * sw / np.where(sw2 > 0, sw2, 1)
        with np.errstate(divide="ignore", invalid="ignore"):
            out["ssr_dof"][sl] = np.where(neff > 7, ssr / np.where(sw > 0, sw, 1) * neff / (neff - 6), np.nan)
        fx, fy = c[:, 1] / r, c[:, 2] / r
        fxx, fxy, fyy = 2 * c[:, 3] / r**2, c[:, 4] / r**2, 2 * c[:, 5] / r**2
        g2 = 1 + fx * fx + fy * fy
        H = ((1 + fx * fx) * fyy - 2 * fx * fy * fxy + (1 + fy * fy) * fxx) / (2 * g2**1.5)
        K = (fxx * fyy - fxy * fxy) / (g2 * g2)
        disc = np.sqrt(np.maximum(H * H - K, 0.0))
        if want_var:
            M2 = _sym6(np.asarray(prodT @ sparse.csr_matrix((w * w, (ii, np.arange(m))), shape=(nb_, m)).T).T)
            gv = np.zeros((nb_, 6))
            gv[:, 3] = gv[:, 5] = 1.0 / r**2
            yv = np.linalg.solve(M, gv[:, :, None])[:, :, 0]
            out["var_factor"][sl] = np.sqrt(np.maximum(np.einsum("ni,nij,nj->n", yv, M2, yv), 0))
        H[~ok] = np.nan
        out["H"][sl] = H
        out["k1"][sl] = H + disc
        out["k2"][sl] = H - disc
        out["normal"][sl] = nrm
        out["n_nb"][sl] = cnt
    out["valid"] = np.isfinite(out["H"])
    return out


# ----------------------------------------------------------------------------------
# sampling, noise and the automatic radius


def estimate_noise(points, normals, tree, spacing, *, max_nodes=2000, seed=0) -> float:
    """Noise sigma (mm) normal to the surface from small-radius quadric fits.

    Fits (uniform weights, no bias correction) of radius ``3.5 h`` at up to
    ``max_nodes`` seeded random nodes; sigma^2 is the median of the per-fit residual
    variances ``SSR / (N - 6)``, divided by the median of ``chi2_nu / nu`` (Wilson–
    Hilferty) so it estimates the mean. On noise-free surfaces the estimate is the
    (tiny) cubic model error of the fit.
    """
    n = len(points)
    rng = np.random.default_rng(seed)
    idx = np.sort(rng.choice(n, size=min(n, max_nodes), replace=False))
    r0 = 3.5 * spacing
    fit = _quadric_fits(points, tree, idx, normals, r0, correction=False, weight="uniform",
                        density=_density(points, tree, seed=seed))
    s2 = fit["ssr_dof"]
    good = np.isfinite(s2) & (fit["n_nb"] >= 12)
    if not good.any():
        return float("nan")
    nu = max(float(np.median(fit["n_nb"][good])) - 6.0, 1.0)
    wh = (1 - 2 / (9 * nu)) ** 3
    return float(np.sqrt(np.median(s2[good]) / wh))


def _density(points, tree, *, k=12, max_nodes=2000, seed=0):
    """Points per mm^2: median of ``k / (pi d_k^2)`` over a seeded subsample."""
    n = len(points)
    k = int(min(k, n - 1))
    rng = np.random.default_rng(seed)
    idx = rng.choice(n, size=min(n, max_nodes), replace=False)
    d, _ = tree.query(points[idx], k=k + 1)
    dk = d[:, -1]
    dk = dk[dk > 0]
    return float(np.median(k / (np.pi * dk * dk))) if dk.size else 1.0


def choose_radius(points, tree, normals, spacing, noise, *, boundary=None, correction=True,
                  r_min_factor=4.0, ratio=1.5, r_max=None, n_probe=400, pair_budget=120_000,
                  max_neighbours=DEFAULT_MAX_NEIGHBOURS, seed=0):
    """Radius (mm) of least estimated RMS error of H, and the table of candidates.

    For ``r_k = r_min_factor * h * ratio^k`` up to ``r_max`` (default the smaller of
    60 h and a sixth of the bounding-box diagonal) fits are made at a seeded random
    subsample of interior nodes (fewer at larger radii, at most ``pair_budget`` pairs
    per radius). The variance is the model variance ``(sigma * var_factor)^2``; the
    squared bias at ``r_k`` is estimated from the mean squared change of H between
    ``r_{k-1}`` and ``r_k`` (less the variance difference), scaled by
    ``(r_k^2 / (r_k^2 - r_{k-1}^2))^2`` as for a bias growing like r^2.
    """
    n = len(points)
    rng = np.random.default_rng(seed)
    diag = float(np.linalg.norm(points.max(0) - points.min(0)))
    if r_max is None:
        r_max = min(60.0 * spacing, diag / 6.0)
    r0 = r_min_factor * spacing
    cand = np.arange(n) if boundary is None else np.flatnonzero(~boundary)
    if len(cand) == 0:
        cand = np.arange(n)
    perm = rng.permutation(cand)
    dens = _density(points, tree, seed=seed)
    r0 = max(r0, np.sqrt(30.0 / (np.pi * dens)))
    radii = [r0]
    while radii[-1] * ratio <= r_max:
        radii.append(radii[-1] * ratio)
    Hs, Vs = [], []
    m_prev = None
    for r in radii:
        nb = dens * np.pi * r * r
        if max_neighbours is not None:
            nb = min(nb, max_neighbours)
        m = int(np.clip(pair_budget / nb, 60, n_probe))
        m = min(m, len(perm)) if m_prev is None else min(m, m_prev, len(perm))
        m_prev = m
        idx = perm[:m]
        fit = _quadric_fits(points, tree, idx, normals, r, correction=correction,
                            want_var=True, density=dens, max_neighbours=max_neighbours, seed=seed)
        Hs.append(fit["H"])
        Vs.append((noise * fit["var_factor"]) ** 2)
    scale = np.nanmedian(np.abs(Hs[len(Hs) // 2])) if Hs else np.nan
    b2 = np.zeros(len(radii))
    for k in range(1, len(radii)):
        m = len(Hs[k])
        dH = Hs[k] - Hs[k - 1][:m]
        dv = Vs[k - 1][:m] - Vs[k]
        ok = np.isfinite(dH) & np.isfinite(dv)
        if not ok.any():
            b2[k] = np.inf
            continue
        raw = max(np.mean(dH[ok] ** 2) - np.mean(np.maximum(dv[ok], 0)), 0.0)
        amp = radii[k] ** 2 / (radii[k] ** 2 - radii[k - 1] ** 2)
        b2[k] = raw * amp * amp
    if len(radii) > 1:
        b2[0] = b2[1] * (radii[0] / radii[1]) ** 4
    mse = np.array([b2[k] + np.nanmean(Vs[k]) for k in range(len(radii))])
    best = int(np.nanargmin(mse)) if np.isfinite(mse).any() else 0
    table = [{"radius_mm": float(r), "bias": float(np.sqrt(b2[k])), "std": float(np.sqrt(np.nanmean(Vs[k]))),
              "rmse": float(np.sqrt(mse[k])), "rel_rmse": float(np.sqrt(mse[k]) / scale) if scale else float("nan")}
             for k, r in enumerate(radii)]
    return float(radii[best]), table


# ----------------------------------------------------------------------------------
# public entry point


def estimate_curvature(surface, *, method: str = "quadric", radius: float | None = None,
                       normals=None, noise: float | None = None, correction: bool = True,
                       weight: str = "wendland", centre_spacing: float | None = None,
                       boundary_offset_rel: float | None = None,
                       max_neighbours: int | None = DEFAULT_MAX_NEIGHBOURS, seed: int = 0) -> CurvatureResult:
    """Estimate mean and principal curvatures at every node of a mesh or point cloud.

    Parameters
    ----------
    surface : Scan, (points, faces) tuple, or (n, 3) array_like
        Points in mm; faces ``(m, 3)`` int for a mesh (``None`` / absent for a cloud).
    method : {"quadric", "cotan"}
        ``"quadric"``: robust weighted local quadric fit (meshes and clouds).
        ``"cotan"``: cotangent Laplace–Beltrami (meshes only; noise-sensitive).
    radius : float, optional
        Neighbourhood radius in mm for ``"quadric"``. Default: chosen automatically by
        :func:`choose_radius` (least estimated error, at least 4 h).
    normals : (n, 3) float, optional
        Oriented normals fixing the sign of H (default: the scan's own, the mesh
        winding, or PCA normals oriented over a spanning tree).
    noise : float, optional
        Noise sigma (mm); default estimated from the data.
    correction : bool
        Subtract the quartic Monge term of constant-curvature surfaces (see module doc).
    weight : {"wendland", "uniform"}
    centre_spacing : float, optional
        Spacing (mm) of the fit centres; default ``radius / 4`` (every node when that is
        below the sampling spacing). ``0`` forces a fit at every node.
    boundary_offset_rel : float, optional
        Cloud boundary test threshold (default ``TOL.curv_boundary_offset_rel``).
    max_neighbours : int or None
        Neighbourhoods expected to hold more points are thinned by a seeded random
        subset of the points (cost bound); ``None`` uses every neighbour.
    seed : int
        Seed of the subsamples used for the noise and radius estimates.

    Returns
    -------
    CurvatureResult

    Raises
    ------
    CurvatureError
        Too few points, ``cotan`` on a point cloud, or a degenerate surface.
    InputError
        Invalid arrays or parameters.
    """
    t0 = time.perf_counter()
    method = check_choice(method, METHODS, "method")
    weight = check_choice(weight, ("wendland", "uniform"), "weight")
    pts, faces, nrm, name = _unpack_surface(surface, normals)
    n = len(pts)
    if n < 10:
        raise CurvatureError(f"{name}: {n} points; curvature needs at least 10")
    if radius is not None:
        radius = check_positive(radius, "radius")
    if noise is not None:
        noise = check_positive(noise, "noise", allow_zero=True)
    off_rel = TOL.curv_boundary_offset_rel if boundary_offset_rel is None else float(boundary_offset_rel)
    warn: list[str] = []
    tree = cKDTree(pts)
    spacing = _geom.median_spacing(pts, tree)
    if not spacing > 0:
        raise CurvatureError(f"{name}: all points coincide; no surface to measure")
    ref = _reference_normals(pts, faces, nrm, tree)
    if faces is not None:
        boundary = _geom.mesh_boundary_vertices(faces, n)
        area, cot = _geom.mixed_voronoi_areas(pts, faces)
    else:
        _, idx = tree.query(pts, k=min(32, n))
        boundary = _geom.cloud_boundary(pts, ref, idx, off_rel)
        area = _geom.cloud_areas(pts, tree)
        cot = None
    if noise is None:
        noise = estimate_noise(pts, ref, tree, spacing, seed=seed)
    if method == "cotan":
        if faces is None:
            raise CurvatureError(f"{name}: method 'cotan' needs a triangle mesh; "
                                 f"use method='quadric' for point clouds")
        H, k1, k2 = _cotan(pts, faces, ref, area, cot)
        H[boundary] = np.nan
        k1[boundary] = np.nan
        k2[boundary] = np.nan
        valid = np.isfinite(H)
        return CurvatureResult(
            H=H, h_abs=np.abs(H), k1=k1, k2=k2, area=area, normals=ref, boundary=boundary,
            valid=valid, H_std=np.full(n, np.nan), radius_mm=float("nan"), spacing_mm=spacing,
            noise_mm=float(noise), method=method, points=pts, faces=faces, n_centres=n,
            neighbours_median=float("nan"), elapsed_s=time.perf_counter() - t0, warnings=tuple(warn))

    scan_table: list = []
    if radius is None:
        radius, scan_table = choose_radius(pts, tree, ref, spacing, noise, boundary=boundary,
                                           correction=correction, max_neighbours=max_neighbours,
                                           seed=seed)
    if radius < 2.0 * spacing:
        warn.append(f"radius {radius:.4g} mm is below 2x the sampling spacing "
                    f"({spacing:.4g} mm): fits may be underdetermined")
    cs = radius / 3.0 if centre_spacing is None else float(centre_spacing)
    dens = _density(pts, tree, seed=seed)
    centres = np.arange(n)
    if cs > 0 and cs * cs * dens > 2.0:  # at least ~2 nodes per centre cell
        centres = _geom.voxel_subsample(pts, cs)
    fit = _quadric_fits(pts, tree, centres, ref, radius, correction=correction, weight=weight,
                        want_var=True, density=dens, max_neighbours=max_neighbours, seed=seed)
    # sparse spots (rims, uneven sampling): refit the centres with too few neighbours at
    # 1.5x, 2.25x, 3.4x the radius, so every node gets a (wider, still local) fit
    grown = 0
    for step in range(1, 4):
        bad = np.flatnonzero(~fit["valid"])
        if bad.size == 0:
            break
        sub = _quadric_fits(pts, tree, centres[bad], ref, radius * 1.5**step, correction=correction,
                            weight=weight, want_var=True, density=dens,
                            max_neighbours=max_neighbours, seed=seed)
        got = sub["valid"]
        for key in ("H", "k1", "k2", "offset", "ssr_dof", "var_factor", "n_nb", "normal"):
            fit[key][bad[got]] = sub[key][got]
        fit["valid"][bad[got]] = True
        grown += int(got.sum())
    if grown:
        warn.append(f"{grown} fit(s) had fewer than 10 neighbours within {radius:.4g} mm and "
                    f"used a larger radius (up to {radius * 1.5**3:.4g} mm)")
    if len(centres) == n:
        H, k1, k2 = fit["H"], fit["k1"], fit["k2"]
        vf = fit["var_factor"]
    else:
        good = fit["valid"]
        if not good.any():
            raise CurvatureError(f"{name}: no valid quadric fit at radius {radius:.4g} mm")
        cidx = centres[good]
        ct = cKDTree(pts[cidx])
        kk = min(8, len(cidx))
        dist, j = ct.query(pts, k=kk)
        if kk == 1:
            dist, j = dist[:, None], j[:, None]
        wgt = np.exp(-((dist / cs) ** 2))
        wgt[:, 0] = np.maximum(wgt[:, 0], 1e-300)
        wsum = wgt.sum(axis=1)

        def interp(a):
            return np.einsum("nk,nk->n", wgt, a[good][j]) / wsum

        H, k1, k2, vf = interp(fit["H"]), interp(fit["k1"]), interp(fit["k2"]), interp(fit["var_factor"])
    valid = np.isfinite(H)
    if (~valid).any():
        warn.append(f"{int((~valid).sum())} node(s) without a valid fit (fewer than 10 neighbours "
                    f"within {radius:.4g} mm)")
    for wmsg in warn:
        warnings.warn(f"{name}: {wmsg}", stacklevel=2)
    return CurvatureResult(
        H=H, h_abs=np.abs(H), k1=k1, k2=k2, area=area, normals=ref, boundary=boundary, valid=valid,
        H_std=noise * vf, radius_mm=float(radius), spacing_mm=spacing, noise_mm=float(noise),
        method=method, points=pts, faces=faces, n_centres=len(centres),
        neighbours_median=float(np.median(fit["n_nb"])), radius_scan=scan_table,
        elapsed_s=time.perf_counter() - t0, warnings=tuple(warn))


def _cotan(pts, faces, normals, area, cot):
    """Cotangent-Laplacian H, k1, k2 per vertex (boundary not yet masked)."""
    n = len(pts)
    rows, cols, vals = [], [], []
    for k in range(3):
        a, b = faces[:, (k + 1) % 3], faces[:, (k + 2) % 3]
        rows += [a, b]
        cols += [b, a]
        vals += [cot[:, k], cot[:, k]]
    W = sparse.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(n, n)).tocsr()
    L = sparse.diags(np.asarray(W.sum(axis=1)).ravel()) - W
    Kvec = (L @ pts) / (2.0 * np.where(area > 0, area, np.nan))[:, None]
    H = 0.5 * np.einsum("ij,ij->i", Kvec, normals)
    # Gaussian curvature by the angle defect
    ang = np.arctan2(1.0, cot)  # angle from its cotangent, in (0, pi)
    angsum = np.bincount(faces.ravel(), weights=ang.ravel(), minlength=n)
    KG = (2 * np.pi - angsum) / np.where(area > 0, area, np.nan)
    disc = np.sqrt(np.maximum(H * H - KG, 0.0))
    return H, H + disc, H - disc
