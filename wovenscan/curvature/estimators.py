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
    the neighbourhood. Each fit is one compiled (numba) pass over the centre's neighbours
    in a uniform grid that builds the weighted moments and solves the 6x6 normal
    equations by a small Cholesky (:mod:`._kernels`); a batched numpy version (sparse
    segment sums over (centre, neighbour) pairs, ``tests/_curvature_reference.py``)
    agrees with it to rounding. ``degree=3`` fits a cubic jet (10 coefficients)
    instead, which removes the bias of curvature gradients in one-sided (rim)
    neighbourhoods at the cost of variance. Weights are the
    Wendland-type ``(1 - (d/r)^2)^2``.

    On large inputs fits are made at *fit centres*, a voxel subsample of spacing
    ``r / 4`` (every node when that leaves under ~2 nodes per centre), and carried
    to every node by Gaussian-weighted interpolation from the nearest centres; the
    fitted field is smooth on the scale ``r`` so this costs little accuracy. Neighbourhoods
    expected to hold more than ``max_neighbours`` (3000) points use a seeded random subset
    of the points; with both, the work is bounded independently of ``r``.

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
from dataclasses import dataclass, field, fields

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree

from ..errors import CurvatureError, InputError
from ..tolerances import TOL
from ..validation import as_faces, as_points, check_choice, check_positive, check_surface_points
from . import _geom

METHODS = ("quadric", "cotan")

#: neighbourhoods expected to hold more points than this are thinned to a seeded random
#: subset, which bounds the cost of one fit independently of the radius; the variance
#: model (and so the automatic radius and H_std) sees the thinned set. The value trades
#: the variance of H (which falls as 1/n) against the cost of a fit (linear in n): at
#: 3000 the thinning's variance is small beside the bias at the radii the automatic
#: choice picks (``pipelines/bench_curvature.py`` runs a 200 cap beside the default,
#: table in ``pipelines/results/curvature_bench.md``)
DEFAULT_MAX_NEIGHBOURS = 3000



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
    timings : dict
        CPU seconds (``time.process_time``) per phase of the quadric estimator.
    n_one_sided_wide : int
        Fit centres at open edges that kept a wider (``one_sided_grow``) fit (a cubic
        jet when ``rim_degree`` is 3).
    rim_degree : int or None
        Degree of those rim refits (``None``: the same as ``degree``).
    degree : int
        Height-fit degree (2 quadric, 3 cubic jet; 0 for cotan).
    max_neighbours : int or None
        The neighbourhood cap used (thinning above it).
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
    timings: dict = field(default_factory=dict)
    n_one_sided_wide: int = 0
    degree: int = 2
    max_neighbours: int | None = None
    rim_degree: int | None = None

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
            "n_one_sided_wide": self.n_one_sided_wide,
            "degree": self.degree,
            "rim_degree": self.rim_degree,
            "max_neighbours": self.max_neighbours,
            "neighbours_median": self.neighbours_median,
            "radius_scan": self.radius_scan,
            "elapsed_s": self.elapsed_s,
            "timings_cpu_s": dict(self.timings),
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


def _reference_normals(pts, faces, nrm, tree, knn=None, closed=None):
    """Oriented normals: given ones, mesh winding, or PCA + spanning-tree orientation.

    ``knn`` : optional ``(n, k >= 12)`` neighbour indices (self first) to reuse;
    ``closed`` : whether the mesh has no boundary edge, when known.
    """
    if nrm is not None:
        return nrm
    if faces is not None:
        vn = _geom.mesh_vertex_normals(pts, faces, closed=closed)
        bad = np.linalg.norm(vn, axis=1) == 0
        if bad.any():  # isolated vertices: PCA normal, oriented by the nearest good one
            pn, _ = _geom.pca_normals(pts, tree, k=12)
            good = np.flatnonzero(~bad)
            _, j = cKDTree(pts[good]).query(pts[bad])
            s = np.sign(np.einsum("ij,ij->i", pn[bad], vn[good[j]]))
            vn[bad] = pn[bad] * np.where(s == 0, 1, s)[:, None]
        return vn
    pn, idx = _geom.pca_normals(pts, tree, k=12, idx=None if knn is None else knn[:, :12])
    return _geom.orient_normals(pts, pn, idx)


# ----------------------------------------------------------------------------------
# the batched quadric fit


#: fitted tangent-plane tilt (|grad f|) above which a fit is repeated in the refined frame
_REFINE_TILT = 0.01
#: tangential centroid offset / r above which a neighbourhood counts as one-sided
#: (0 for a full disc, about 0.35 for a half disc with the Wendland weights)
_ONE_SIDED_OFFSET = 0.1


@dataclass(eq=False)
class QuadricFits:
    """Per-centre results of the local height fits (:func:`_quadric_fits`), ``(c,)`` each.

    Attributes
    ----------
    H, k1, k2 : (c,) float
        Mean and principal curvatures (1/mm), NaN where the fit failed.
    ssr_dof : (c,) float
        Weighted residual variance (SSR / sum w, times n_eff / (n_eff - p)), with
        ``want_residual``.
    var_factor : (c,) float
        Standard deviation of H per unit noise sigma, with ``want_var`` (else NaN).
    offset : (c,) float
        Tangential offset of the neighbourhood's weighted centroid over the radius
        (0 for a full disc; large in one-sided rim neighbourhoods).
    n_nb : (c,) float
        Neighbours used.
    normal : (c, 3) float
        Fitted unit normals.
    valid : (c,) bool
        Finite ``H``.

    Item access by name (``fits["H"]``) is kept for the callers that used the mapping
    this replaces.
    """

    H: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    ssr_dof: np.ndarray
    var_factor: np.ndarray
    offset: np.ndarray
    n_nb: np.ndarray
    normal: np.ndarray
    valid: np.ndarray

    def __getitem__(self, key: str) -> np.ndarray:
        return getattr(self, key)

    def keys(self) -> tuple:
        return tuple(f.name for f in fields(self))

    def take(self, rows: np.ndarray, other: "QuadricFits", mask: np.ndarray, keys) -> None:
        """Overwrite ``rows[mask]`` of the fields ``keys`` with ``other``'s ``mask`` rows."""
        for key in keys:
            getattr(self, key)[rows[mask]] = getattr(other, key)[mask]


def _quadric_fits(points, tree, centre_idx, ref_normals, radius, *, correction=True,
                  weight="wendland", want_var=False, min_neighbours=10, density=None,
                  max_neighbours=None, want_residual=False, seed=0, degree=2):
    """Quadric fits at ``points[centre_idx]`` (:class:`QuadricFits`).

    Runs the compiled per-centre kernel of :mod:`wovenscan.curvature._kernels` over a
    uniform grid (no pair arrays), with the initial PCA frame from every neighbour. The
    batched numpy version of the same arithmetic, which the tests compare it with, is
    ``tests/_curvature_reference.py:quadric_fits_numpy``.
    """
    from .._parallel import num_threads
    from . import _kernels

    r = float(radius)
    C = np.ascontiguousarray(points[centre_idx])
    if density is None:
        density = _density(points, tree)
    est_nb = max(8.0, density * np.pi * r * r)
    npts, ref_n = points, ref_normals
    if max_neighbours is not None and est_nb > max_neighbours:
        # the same seeded thinning as the reference
        keep = np.random.default_rng(seed).random(len(points)) < max_neighbours / est_nb
        npts, ref_n = points[keep], ref_normals[keep]
    order, start, lo, dims, size = _kernels.build_grid(npts, r, max(4 * len(npts), 1 << 16))
    PA, PB, MA, MB, MI = _kernels.basis(int(degree))
    est = min(est_nb, len(npts))
    res = _kernels.fit_centres(C, np.ascontiguousarray(npts[order]), np.ascontiguousarray(ref_n[order]),
                               start, r, weight == "uniform", bool(correction), bool(want_var),
                               bool(want_residual), int(min_neighbours), _REFINE_TILT,
                               PA, PB, MA, MB, MI, lo, dims, float(size), int(1.5 * est) + 32,
                               threads=num_threads())
    cols = {k: np.ascontiguousarray(res[:, j]) for j, k in enumerate(_kernels.COLS[:7])}
    if not want_var:
        cols["var_factor"][:] = np.nan
    return QuadricFits(**cols, normal=np.ascontiguousarray(res[:, 7:10]), valid=np.isfinite(cols["H"]))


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
    fit = _quadric_fits(points, tree, idx, normals, r0, correction=False, weight="uniform", want_residual=True,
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
                  r_min_factor=4.0, ratio=1.5, r_max=None, n_probe=300, pair_budget=80_000,
                  max_neighbours=DEFAULT_MAX_NEIGHBOURS, seed=0, degree=2):
    """Radius (mm) of least estimated RMS error of H, and the table of candidates.

    For ``r_k = r_min_factor * h * ratio^k`` (at least ~30 neighbours) up to ``r_max``
    (default a sixth of the bounding-box diagonal) fits are made at a seeded random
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
        r_max = diag / 6.0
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
    Hs, Vs, thinned = [], [], []
    m_prev = None
    for r in radii:
        nb = dens * np.pi * r * r
        thinned.append(max_neighbours is not None and nb > max_neighbours)
        if max_neighbours is not None:
            nb = min(nb, max_neighbours)
        m = int(np.clip(pair_budget / nb, 60, n_probe))
        m = min(m, len(perm)) if m_prev is None else min(m, m_prev, len(perm))
        m_prev = m
        idx = perm[:m]
        fit = _quadric_fits(points, tree, idx, normals, r, correction=correction,
                            want_var=True, density=dens, max_neighbours=max_neighbours, seed=seed,
                            degree=degree)
        Hs.append(fit["H"])
        Vs.append((noise * fit["var_factor"]) ** 2)
    scale = np.nanmedian(np.abs(Hs[len(Hs) // 2])) if Hs else np.nan
    b2 = np.zeros(len(radii))
    for k in range(1, len(radii)):
        m = len(Hs[k])
        dH = Hs[k] - Hs[k - 1][:m]
        # variance of the difference: nested neighbourhoods (no thinning) share their
        # points, var(dH) ~ var_{k-1} - var_k; thinned ones use independent subsets
        if thinned[k] or thinned[k - 1]:
            dv = Vs[k - 1][:m] + Vs[k]
        else:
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


class _Ticker:
    """CPU time per phase: ``tick("name")`` closes the phase that ran since the last tick."""

    def __init__(self):
        self.times: dict = {}
        self._t = time.process_time()

    def __call__(self, name: str) -> None:
        t = time.process_time()
        self.times[name] = self.times.get(name, 0.0) + (t - self._t)
        self._t = t


def estimate_curvature(surface, *, method: str = "quadric", radius: float | None = None,
                       normals=None, noise: float | None = None, correction: bool = True,
                       weight: str = "wendland", centre_spacing: float | None = None,
                       boundary_offset_rel: float | None = None,
                       max_neighbours: int | None = DEFAULT_MAX_NEIGHBOURS,
                       one_sided_grow: float = 1.5, degree: int = 2, rim_degree: int | None = 3,
                       seed: int = 0) -> CurvatureResult:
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
        Spacing (mm) of the fit centres; default ``radius / 4`` (every node when that
        leaves under ~2 nodes per centre). ``0`` forces a fit at every node.
    boundary_offset_rel : float, optional
        Cloud boundary test threshold (default ``TOL.curv_boundary_offset_rel``).
    max_neighbours : int or None
        Neighbourhoods expected to hold more points are thinned by a seeded random
        subset of the points (cost bound); ``None`` uses every neighbour.
    one_sided_grow : float
        Fits whose neighbourhood centroid is offset tangentially by more than
        ``_ONE_SIDED_OFFSET`` x r (open edges) are repeated at ``one_sided_grow`` x r;
        the wider fit is kept where its model variance is lower and it agrees with the
        narrow fit within 2 standard deviations. ``1`` disables it.
    rim_degree : {3, None}
        With ``degree=2``: those one-sided fits are instead repeated as cubic jets at
        ``one_sided_grow`` x r and the jet replaces the quadric wherever it is valid. A
        quadric fitted over a half disc is biased by the curvature *gradient* (odd terms
        of the height function that a full disc averages out); the jet fits them, and
        the wider radius pays for most of its extra variance. It helps where curvature
        varies along the rim (saddles, creases) and costs a little variance where it
        does not (a cylinder). ``None`` keeps quadrics at the rim.
    degree : {2, 3}
        Height-function degree: 2 (quadric, default) or 3 (cubic jet, 10 coefficients:
        removes the gradient bias everywhere, at the cost of variance, so the
        automatic radius grows).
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
    method, weight = _check_options(method, weight, degree, rim_degree)
    pts, faces, nrm, name = _unpack_surface(surface, normals)
    if len(pts) < 10:
        raise CurvatureError(f"{name}: {len(pts)} points; curvature needs at least 10")
    radius = None if radius is None else check_positive(radius, "radius")
    noise = None if noise is None else check_positive(noise, "noise", allow_zero=True)
    tick = _Ticker()
    surf = _prepare_surface(pts, faces, nrm, name, boundary_offset_rel, tick)
    if noise is None:
        noise = estimate_noise(surf.points, surf.normals, surf.tree, surf.spacing, seed=seed)
    if method == "cotan":
        return _cotan_result(surf, noise, t0)
    tick("noise")
    warn: list[str] = []
    scan_table: list = []
    if radius is None:
        radius, scan_table = choose_radius(surf.points, surf.tree, surf.normals, surf.spacing, noise,
                                           boundary=surf.boundary, correction=correction,
                                           max_neighbours=max_neighbours, seed=seed, degree=degree)
    tick("radius")
    if radius < 2.0 * surf.spacing:
        warn.append(f"radius {radius:.4g} mm is below 2x the sampling spacing "
                    f"({surf.spacing:.4g} mm): fits may be underdetermined")
    cs = radius / 4.0 if centre_spacing is None else float(centre_spacing)
    dens = _density(surf.points, surf.tree, seed=seed)
    centres = _fit_centres(surf.points, cs, dens)
    tick("centres")
    fit, n_wide = _fit_at_centres(surf, centres, dens, radius, noise, warn, correction=correction,
                                  weight=weight, max_neighbours=max_neighbours, seed=seed,
                                  degree=degree, rim_degree=rim_degree, one_sided_grow=one_sided_grow)
    tick("fits")
    H, k1, k2, vf = _carry_to_nodes(surf, fit, centres, cs, radius)
    tick("interpolation")
    valid = np.isfinite(H)
    if (~valid).any():
        warn.append(f"{int((~valid).sum())} node(s) without a valid fit (fewer than 10 neighbours "
                    f"within {radius:.4g} mm)")
    for wmsg in warn:
        warnings.warn(f"{surf.name}: {wmsg}", stacklevel=2)
    return CurvatureResult(
        H=H, h_abs=np.abs(H), k1=k1, k2=k2, area=surf.area, normals=surf.normals, boundary=surf.boundary,
        valid=valid, H_std=noise * vf, radius_mm=float(radius), spacing_mm=surf.spacing,
        noise_mm=float(noise), method=method, points=surf.points, faces=surf.faces,
        n_centres=len(centres), neighbours_median=float(np.median(fit.n_nb)), radius_scan=scan_table,
        timings=tick.times, n_one_sided_wide=n_wide, degree=int(degree), max_neighbours=max_neighbours,
        rim_degree=None if rim_degree is None else max(int(degree), int(rim_degree)),
        elapsed_s=time.perf_counter() - t0, warnings=tuple(warn))


def _fit_at_centres(surf, centres, dens, radius, noise, warn, *, correction, weight,
                    max_neighbours, seed, degree, rim_degree, one_sided_grow):
    """Local fits at every centre, regrown where too sparse and refitted (wider, or as
    cubic jets) where one-sided; returns the fits and the number refitted wider."""
    def fits(idx, r, deg=degree):
        return _quadric_fits(surf.points, surf.tree, centres[idx], surf.normals, r, correction=correction,
                             weight=weight, want_var=True, density=dens, max_neighbours=max_neighbours,
                             seed=seed, degree=deg)

    fit = fits(slice(None), radius)
    _grow_sparse_fits(fit, fits, radius, warn)
    n_wide = 0
    if one_sided_grow and one_sided_grow > 1:
        deg_rim = degree if rim_degree is None else max(degree, int(rim_degree))
        n_wide = _refit_one_sided(fit, fits, radius * one_sided_grow, deg_rim, deg_rim > degree, noise)
    return fit, n_wide


def _check_options(method, weight, degree, rim_degree):
    """Validate the choices of :func:`estimate_curvature`; returns ``method, weight``."""
    method = check_choice(method, METHODS, "method")
    if degree not in (2, 3):
        raise InputError(f"degree: expected 2 (quadric) or 3 (cubic jet), got {degree!r}")
    if rim_degree not in (None, 2, 3):
        raise InputError(f"rim_degree: expected 3 (cubic jet), 2 or None, got {rim_degree!r}")
    return method, check_choice(weight, ("wendland", "uniform"), "weight")


@dataclass(eq=False)
class _Surface:
    """A surface ready for curvature estimation: points and their index and spacing, the
    oriented normals, boundary and area weights per node, the cotangents of a mesh."""

    points: np.ndarray
    faces: np.ndarray | None
    name: str
    tree: cKDTree
    spacing: float
    normals: np.ndarray
    boundary: np.ndarray
    area: np.ndarray
    cot: np.ndarray | None


def _prepare_surface(pts, faces, nrm, name, boundary_offset_rel, tick) -> _Surface:
    """Index the points, check they span a surface, and find the oriented normals, the
    boundary and the node areas (on clouds one k-NN query serves all three)."""
    n = len(pts)
    off_rel = TOL.curv_boundary_offset_rel if boundary_offset_rel is None else float(boundary_offset_rel)
    tree = cKDTree(pts)
    spacing = _geom.median_spacing(pts, tree)
    if not spacing > 0:
        raise CurvatureError(f"{name}: all points coincide; no surface to measure")
    check_surface_points(pts, name, faces=faces, error=CurvatureError)  # few distinct, a line
    tick("tree+spacing")
    knn_d = knn = None
    if faces is None:
        knn_d, knn = tree.query(pts, k=min(32, n))
    bedges = _geom.mesh_boundary_edges(faces) if faces is not None else None
    ref = _reference_normals(pts, faces, nrm, tree, knn,
                             closed=None if bedges is None else len(bedges) == 0)
    tick("normals")
    if faces is not None:
        boundary = _geom.mesh_boundary_vertices(faces, n, edges=bedges)
        area, cot = _geom.mixed_voronoi_areas(pts, faces)
    else:
        boundary = _geom.cloud_boundary(pts, ref, knn, off_rel, knn_d)
        kk = min(12, knn_d.shape[1] - 1)
        area = np.pi * knn_d[:, kk] ** 2 / max(kk, 1)
        cot = None
    tick("boundary+areas")
    return _Surface(points=pts, faces=faces, name=name, tree=tree, spacing=spacing, normals=ref,
                    boundary=boundary, area=area, cot=cot)


def _cotan_result(surf: _Surface, noise: float, t0: float) -> CurvatureResult:
    """The cotangent-Laplacian estimate (meshes only; boundary vertices NaN)."""
    if surf.faces is None:
        raise CurvatureError(f"{surf.name}: method 'cotan' needs a triangle mesh; "
                             f"use method='quadric' for point clouds")
    n = len(surf.points)
    H, k1, k2 = _cotan(surf.points, surf.faces, surf.normals, surf.area, surf.cot)
    for a in (H, k1, k2):
        a[surf.boundary] = np.nan
    return CurvatureResult(
        H=H, h_abs=np.abs(H), k1=k1, k2=k2, area=surf.area, normals=surf.normals, boundary=surf.boundary,
        valid=np.isfinite(H), H_std=np.full(n, np.nan), radius_mm=float("nan"), spacing_mm=surf.spacing,
        noise_mm=float(noise), method="cotan", points=surf.points, faces=surf.faces, n_centres=n,
        neighbours_median=float("nan"), elapsed_s=time.perf_counter() - t0, warnings=(),
        degree=0, max_neighbours=None)


def _fit_centres(pts, spacing: float, density: float) -> np.ndarray:
    """Indices of the fit centres: a voxel subsample of edge ``spacing`` where that leaves
    at least ~2 nodes per cell, else every node."""
    if spacing > 0 and spacing * spacing * density > 2.0:
        return _geom.voxel_subsample(pts, spacing)
    return np.arange(len(pts))


def _grow_sparse_fits(fit: QuadricFits, fits, radius: float, warn: list) -> None:
    """Sparse spots (rims, uneven sampling): refit the centres with too few neighbours at
    1.5x, 2.25x, 3.4x the radius, so every node gets a (wider, still local) fit."""
    grown = 0
    for step in range(1, 4):
        bad = np.flatnonzero(~fit.valid)
        if bad.size == 0:
            break
        sub = fits(bad, radius * 1.5**step)
        fit.take(bad, sub, sub.valid, ("H", "k1", "k2", "ssr_dof", "var_factor", "n_nb", "normal", "offset"))
        fit.valid[bad[sub.valid]] = True
        grown += int(sub.valid.sum())
    if grown:
        warn.append(f"{grown} fit(s) had fewer than 10 neighbours within {radius:.4g} mm and "
                    f"used a larger radius (up to {radius * 1.5**3:.4g} mm): |H| there is smoothed "
                    f"over the wider neighbourhood; scan denser or set a larger curvature radius")


def _refit_one_sided(fit: QuadricFits, fits, radius: float, degree: int, jet: bool, noise: float) -> int:
    """One-sided neighbourhoods (open edges) hold fewer points and fit worse: refit them at
    ``radius`` (and ``degree``). A jet (``jet``) removes a bias, so it is taken wherever it
    is valid; a same-degree wider fit is kept where its model variance is smaller and it
    agrees with the narrow one within 2 standard deviations (no bias detected). Returns
    the number of centres that kept the wider fit."""
    cand = np.flatnonzero(fit.valid & (fit.offset > _ONE_SIDED_OFFSET))
    if not cand.size:
        return 0
    sub = fits(cand, radius, degree)
    if jet:
        take = sub.valid
    else:
        vs = fit.var_factor[cand]
        agree = np.abs(sub.H - fit.H[cand]) <= 2.0 * noise * vs
        take = sub.valid & (sub.var_factor < vs) & agree
    fit.take(cand, sub, take, ("H", "k1", "k2", "var_factor", "n_nb", "normal"))
    return int(take.sum())


def _carry_to_nodes(surf: _Surface, fit: QuadricFits, centres, spacing: float, radius: float):
    """``H, k1, k2, var_factor`` per node: the fits themselves where every node is a
    centre, else Gaussian-weighted interpolation from the valid centres."""
    if len(centres) == len(surf.points):
        return fit.H, fit.k1, fit.k2, fit.var_factor
    good = fit.valid
    if not good.any():
        raise CurvatureError(f"{surf.name}: no valid quadric fit at radius {radius:.4g} mm")
    vals = np.stack([fit[k][good] for k in ("H", "k1", "k2", "var_factor")], 1)
    return tuple(_interpolate(surf.points, surf.points[centres[good]], vals, spacing).T)


def _interpolate(points, sites, values, scale, k=8):
    """Values ``(m, nv)`` at ``sites`` carried to ``points``: Gaussian weights
    ``exp(-(d / scale)^2)`` over the ``k`` nearest sites (compiled grid search)."""
    from .._parallel import num_threads
    from . import _kernels

    order, start, lo, dims, size = _kernels.build_grid(sites, 2.0 * scale, max(8 * len(sites), 1 << 12))
    return _kernels.knn_interpolate(points, np.ascontiguousarray(sites[order]),
                                    np.ascontiguousarray(values[order]), start, lo, dims, float(size),
                                    int(k), float(scale), threads=num_threads())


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
