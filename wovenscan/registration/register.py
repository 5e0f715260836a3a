"""Scan -> reference registration: robust global initialisation plus float64 ICP.

Pipeline of :func:`register` (all in centred float64 coordinates: the scan's and the
reference's centroids are subtracted before anything is handed to open3d, so absolute
offsets of 1e6 mm cost no precision):

1. **Unit check**: the ratio of RMS radii of reference and scan; a ratio beyond
   ``TOL.reg_scale_ratio_max`` means a unit mix-up (metres declared as mm gives about
   1000) and raises, unless ``estimate_scale`` is set.
2. **Hypotheses**: FPFH + RANSAC (open3d, seeded, repeated ``n_ransac`` times) and
   PCA-frame alignments with the four proper sign flips (plus in-plane turns where the
   reference has two equal principal variances -- a 3-fold corner, a disc).
3. **Coarse refinement** of every hypothesis by open3d point-to-plane ICP with a Tukey
   kernel on the coarse clouds, then ranking by the truncated residual
   ``sqrt(mean(min(d, tau)^2))`` (a trimmed residual: points without a partner count tau).
4. **Fine refinement** of the best few by our float64 robust point-to-plane Gauss-Newton
   (:mod:`.icp`), coarse-to-fine correspondence distances; the best by truncated residual
   wins. Degenerate directions (eigenvalues of the Gauss-Newton Hessian) are reported and
   never moved (a flat sheet's in-plane sliding is not invented).
5. **Diagnostics**: fitness, inlier RMSE, overlap, a similarity-scale estimate, the
   reference's rotational symmetries and the symmetric-equivalent poses; a result below
   the quality thresholds raises :class:`~wovenscan.errors.RegistrationError`.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError, RegistrationError
from ..io.scan import Scan
from ..primitives import face_areas
from ..tolerances import TOL, Tolerances
from ..validation import as_points, check_choice, check_positive, check_surface_points
from ._common import (open3d_single_threaded, apply, axis_angle_matrix, diagonal, estimate_normals, homogeneous,
                      o3d_cloud, pca_frame, rms_radius, rotation_angle, sample_mesh, voxel_down)
from .icp import _log_rot, describe_degenerate, resolve_degenerate, robust_point_to_plane

#: unit factors a gross size ratio is snapped to when ``estimate_scale`` is on
_UNIT_HINTS = {1000.0: "a scan in m read as mm", 100.0: "a scan in dm read as mm",
               25.4: "a scan in inches read as mm", 10.0: "a scan in cm read as mm",
               0.1: "a scan in mm read as cm", 1 / 25.4: "a scan in mm read as inches",
               0.01: "a scan in mm read as dm", 0.001: "a scan in mm read as m"}
_UNIT_RATIOS = tuple(_UNIT_HINTS)


@dataclass(frozen=True)
class RegistrationConfig:
    """Parameters of :func:`register` (lengths in mm; ``"auto"`` scales with the reference).

    Attributes
    ----------
    voxel : float or "auto"
        Fine working resolution; ``"auto"`` = reference diagonal / 150.
    coarse_voxel : float or "auto"
        Resolution of the global search; ``"auto"`` = reference diagonal / 40.
    n_ransac : int
        Independent FPFH+RANSAC runs (seeds ``seed, seed+1, ...``).
    ransac_iterations : int
    ransac_confidence : float
    pca_hypotheses : bool
        Add the PCA-frame hypotheses (4 sign flips, in-plane turns where degenerate).
    inplane_steps : int
        In-plane turns per sign flip when two principal variances are equal.
    n_refine : int
        Number of best coarse hypotheses refined at the fine resolution.
    refine_ratio : float
        Only hypotheses whose coarse truncated residual is within this factor of the
        best one's are refined further.
    consensus : int
        Stop trying further hypotheses once this many independent ones (fitness >= 0.8)
        agree after coarse refinement (within 2 degrees and one coarse voxel); ``0``
        tries them all. The skipped ones are not listed in ``hypotheses``.
    max_iter : int
        Gauss-Newton iterations per fine stage.
    fit_distance : float or "auto"
        A scan point "has a correspondence" when its nearest reference point is closer
        than this; ``"auto"`` = 2.5 x voxel. The inlier RMSE must stay below
        ``tol.reg_max_rmse_fit`` x this (and ``tol.max_rmse_rel`` x L̄ or the diagonal): a
        scan that truly deviates from its reference by more (a prototype against its
        simulated shape) needs a larger value, e.g. 0.1 L̄.
    crop_distance : float, "auto" or None
        After the global search, drop scan points farther than this from the reference
        (clamps, fixtures) before the final refinement; ``"auto"`` = 5 x voxel.
    estimate_scale : bool
        Estimate a similarity (isotropic scale) and apply it (``matrix`` then has scale);
        a gross unit ratio (1000, 25.4, ...) is applied first.
    init : (4, 4) array_like or None
        A known initial ``T_ref_from_scan``: skip the global search.
    lbar : float or None
        L̄ (mm); the RMSE threshold is ``TOL.max_rmse_rel * lbar`` (else x diagonal).
    on_degenerate : {"warn", "raise"}
    symmetry_check : bool
        Detect the reference's rotational symmetries (reported; poses equivalent under
        them are equally good).
    seed : int
    tol : Tolerances
    """

    voxel: object = "auto"
    coarse_voxel: object = "auto"
    n_ransac: int = 3
    ransac_iterations: int = 20000
    ransac_confidence: float = 0.999
    pca_hypotheses: bool = True
    inplane_steps: int = 6
    n_refine: int = 3
    refine_ratio: float = 1.5
    consensus: int = 2
    max_iter: int = 30
    fit_distance: object = "auto"
    crop_distance: object = None
    estimate_scale: bool = False
    init: object = None
    lbar: object = None
    on_degenerate: str = "warn"
    symmetry_check: bool = True
    seed: int = 0
    tol: Tolerances = TOL

    def replaced(self, **changes) -> "RegistrationConfig":
        return replace(self, **changes)


@dataclass(frozen=True)
class Hypothesis:
    """Summary of one initial pose tried."""

    source: str
    score_initial: float
    score_coarse: float
    score_fine: float | None
    fitness_coarse: float
    angle_to_best_deg: float | None = None

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True, eq=False)
class RegistrationResult:
    """Result of :func:`register`.

    Attributes
    ----------
    matrix : (4, 4) float
        ``T_ref_from_scan``: ``p_ref = R @ p_scan + t`` (includes scale when estimated).
    rmse : float
        Inlier RMS point-to-plane residual (mm) over scan points within ``fit_distance``.
    fitness : float
        Fraction of (downsampled) scan points with a reference point within ``fit_distance``.
    overlap : float
        Fraction of the (downsampled) reference with a scan point within ``fit_distance``.
    iterations : int
        Total ICP iterations (coarse open3d + fine Gauss-Newton).
    hypotheses : list of Hypothesis
    converged : bool
        The final Gauss-Newton refinement met its convergence test.
    scale : float
        Similarity scale diagnostic (estimated from the final pose; applied only when
        ``estimate_scale``); about 1 for a scan in the right unit.
    unit_ratio : float
        Gross size ratio (reference / scan RMS radius) measured before registration.
    degenerate_directions : list of dict
        Pose directions the point-to-plane data do not determine (``kind`` rotation /
        translation / mixed, ``axis`` in the centred reference frame, ``eigenvalue_rel``),
        each with ``resolved_by_boundary`` (the outline pins it: point-to-point alignment
        was applied along it) and ``boundary_bound`` (a conservative bound: a step this
        large either way breaks the outline match; ``inf`` when unresolved, in which case
        that component is the initial estimate, not a measurement). Empty when the pose is
        fully determined.
    hessian_eigenvalues : (6,) float
        Relative eigenvalues of the final Gauss-Newton Hessian (ascending).
    symmetries : list of dict
        Rotational symmetries found in the reference (axis, order, residual).
    equivalent_matrices : list of (4, 4) float
        ``matrix`` composed with each symmetry: equally good poses.
    voxel, coarse_voxel, fit_distance : float
        Resolutions used (mm).
    n_points : int
        Scan points used in the fine refinement.
    time_s : float
    warnings : list of str
    timings : dict
        Seconds per phase: ``global_s`` (reference preparation unless prepared, scan
        downsampling, FPFH+RANSAC and PCA hypotheses with their coarse ICP),
        ``fine_s``, ``final_s`` (final refinement, boundary, scale).
    """

    matrix: np.ndarray
    rmse: float
    fitness: float
    overlap: float
    iterations: int
    hypotheses: list
    converged: bool
    scale: float
    unit_ratio: float
    degenerate_directions: list
    hessian_eigenvalues: np.ndarray
    symmetries: list
    equivalent_matrices: list
    voxel: float
    coarse_voxel: float
    fit_distance: float
    n_points: int
    time_s: float
    warnings: list = field(default_factory=list)
    timings: dict = field(default_factory=dict)

    @property
    def n_hypotheses(self) -> int:
        return len(self.hypotheses)

    @property
    def well_posed(self) -> bool:
        return not self.degenerate_directions

    def as_dict(self) -> dict:
        """JSON-ready summary (``matrix`` as 4 rows)."""
        return {
            "matrix": self.matrix.tolist(), "rmse": self.rmse, "fitness": self.fitness,
            "overlap": self.overlap, "converged": self.converged, "iterations": self.iterations,
            "hypotheses": {"count": self.n_hypotheses, "tried": [h.as_dict() for h in self.hypotheses]},
            "scale": self.scale, "unit_ratio": self.unit_ratio,
            "degenerate_directions": self.degenerate_directions,
            "hessian_eigenvalues": self.hessian_eigenvalues.tolist(),
            "symmetries": self.symmetries,
            "equivalent_matrices": [m.tolist() for m in self.equivalent_matrices],
            "voxel_mm": self.voxel, "coarse_voxel_mm": self.coarse_voxel,
            "fit_distance_mm": self.fit_distance, "n_points": self.n_points,
            "time_s": self.time_s, "timings": dict(self.timings), "warnings": list(self.warnings),
            "units": {"matrix": "mm", "rmse": "mm", "voxel_mm": "mm"},
        }


@dataclass(eq=False)
class PreparedReference:
    """A reference made ready for many registrations (see :func:`prepare_reference`).

    All point arrays are centred at ``centre`` (float64).
    """

    centre: np.ndarray
    size: float
    voxel: float
    coarse_voxel: float
    fine: np.ndarray
    fine_normals: np.ndarray
    coarse: np.ndarray
    coarse_normals: np.ndarray
    coarse_fpfh: object
    fine_tree: object
    coarse_tree: object
    axes: np.ndarray
    variances: np.ndarray
    rms: float
    symmetries: list
    config: RegistrationConfig

    @property
    def symmetry_summaries(self) -> list:
        return [d for d, _ in self.symmetries]

    @property
    def symmetry_transforms(self) -> list:
        return [G for _, group in self.symmetries for G in group]


def _same_pose(A, B, tol_t, tol_deg=2.0) -> bool:
    return (rotation_angle(A[:3, :3] @ B[:3, :3].T) < np.radians(tol_deg)
            and float(np.linalg.norm(A[:3, 3] - B[:3, 3])) < tol_t)


def replace_ir(old, new):
    """Keep the degeneracy analysis of ``old`` (before boundary resolution) with ``new``'s pose."""
    new.degenerate = old.degenerate
    new.hessian_eigenvalues = old.hessian_eigenvalues
    new.hessian_eigenvectors = old.hessian_eigenvectors
    return new


def _length(value, default: float, name: str) -> float:
    if isinstance(value, str):
        if value != "auto":
            raise InputError(f"RegistrationConfig.{name}: expected a length in mm or 'auto', got {value!r}")
        return default
    return check_positive(value, f"RegistrationConfig.{name}")


def _fpfh(pts, normals, voxel):
    import open3d as o3d

    pc = o3d_cloud(pts, normals)
    f = o3d.pipelines.registration.compute_fpfh_feature(
        pc, o3d.geometry.KDTreeSearchParamHybrid(radius=5.0 * voxel, max_nn=100))
    return pc, f


def _truncated(tree, pts, tau):
    d, _ = tree.query(pts, distance_upper_bound=tau, workers=-1)
    ok = np.isfinite(d)
    dd = np.where(ok, d, tau)
    return float(np.sqrt(np.mean(dd * dd))) / tau, float(ok.mean())


def _detect_symmetries(coarse, tree, fine, fine_normals, axes, variances, tau, voxel,
                       steps=(2, 3, 4, 5, 6, 8)):
    """Rotational symmetries of a centred cloud about its principal axes.

    A candidate turn (by 2 pi / k about a principal axis) counts when the turned coarse
    cloud stays within ``tau`` of the fine cloud (truncated residual <= 0.35 tau). Finite
    symmetries are then refined by ICP of the cloud onto itself, so the returned
    transforms are exact up to noise (principal axes of a sampled cloud are not).

    Returns
    -------
    list of (dict, list of (4, 4) float)
        Per symmetry: a JSON-ready summary and the non-identity transforms of its group
        (centred coordinates).
    """
    out = []
    for a in range(3):
        others = [variances[b] for b in range(3) if b != a]
        equal = abs(others[0] - others[1]) <= 0.05 * max(others)
        ks = steps if equal else (2,)
        found = []
        for k in ks:
            R = axis_angle_matrix(axes[:, a], 2 * np.pi / k)
            s, _ = _truncated(tree, coarse @ R.T, tau)
            if s <= 0.35:
                found.append((k, s))
        if not found:
            continue
        if len(found) >= 4 and equal:
            group = [homogeneous(axis_angle_matrix(axes[:, a], 2 * np.pi * j / 6), np.zeros(3))
                     for j in range(1, 6)]
            out.append(({"axis": axes[:, a].tolist(), "order": 0, "continuous": True,
                         "residual_rel": max(s for _, s in found)}, group))
            continue
        k, s = max(found)
        sub = fine[:: max(1, len(fine) // 4000)]
        ir = robust_point_to_plane(sub, tree, fine, fine_normals,
                                   homogeneous(axis_angle_matrix(axes[:, a], 2 * np.pi / k), np.zeros(3)),
                                   max_dist=tau, c_min=voxel / 2, max_iter=30, rtol=1e-9,
                                   degenerate_rel=1e-3)
        S = ir.matrix
        w = _log_rot(S[:3, :3])
        axis = w / max(np.linalg.norm(w), 1e-300)
        if axis @ axes[:, a] < 0:
            axis = -axis
        group, G = [], np.eye(4)
        for _ in range(1, k):
            G = S @ G
            group.append(G.copy())
        out.append(({"axis": axis.tolist(), "order": int(k), "continuous": False, "residual_rel": s,
                     "angle_deg": float(np.degrees(np.linalg.norm(w)))}, group))
    return out


@open3d_single_threaded
def prepare_reference(reference, config: RegistrationConfig | None = None) -> PreparedReference:
    """Sample, downsample and index a reference (mesh or cloud) once for many scans."""
    from scipy.spatial import cKDTree

    cfg = config or RegistrationConfig()
    ref = _coerce(reference, "reference")
    centre = ref.points.mean(0)
    P = ref.points - centre
    size = max(diagonal(P), 1e-12)
    voxel = _length(cfg.voxel, size / 150.0, "voxel")
    cvox = _length(cfg.coarse_voxel, size / 40.0, "coarse_voxel")
    rng = np.random.default_rng(cfg.seed)
    if ref.is_mesh:
        # area-uniform samples with their exact face normals (no averaging across creases)
        pts, nrm = sample_mesh(P, ref.faces, voxel / 2.0, rng)
        pts, nrm = pts[len(P):], nrm[len(P):]
        if len(pts) < 100:
            pts, nrm = sample_mesh(P, ref.faces, np.sqrt(_mesh_area(P, ref.faces) / 1000.0), rng)
        fine, fine_n = pts, nrm
    else:
        pts, nrm = voxel_down(P, ref.normals, voxel / 2.0)
        if nrm is None:
            nrm = estimate_normals(pts, 2.5 * voxel, orient="centroid")
        fine, fine_n = pts, nrm
    coarse, _ = voxel_down(pts, None, cvox)
    coarse_n = estimate_normals(coarse, 2.5 * cvox, orient="centroid")
    _, fpfh = _fpfh(coarse, coarse_n, cvox)
    _, axes, var = pca_frame(fine)
    fine_tree = cKDTree(fine)
    coarse_tree = cKDTree(coarse)
    syms = (_detect_symmetries(coarse, fine_tree, fine, fine_n, axes, var, 2.0 * voxel, voxel)
            if cfg.symmetry_check else [])
    return PreparedReference(centre=centre, size=size, voxel=voxel, coarse_voxel=cvox, fine=fine,
                             fine_normals=fine_n, coarse=coarse, coarse_normals=coarse_n,
                             coarse_fpfh=fpfh, fine_tree=fine_tree, coarse_tree=coarse_tree,
                             axes=axes, variances=var, rms=rms_radius(fine), symmetries=syms,
                             config=cfg)


def _mesh_area(v, f) -> float:
    return float(face_areas(v, f).sum())


def _coerce(obj, name) -> Scan:
    if isinstance(obj, Scan):
        return obj
    if hasattr(obj, "vertices") and hasattr(obj, "faces"):
        return Scan(points=np.asarray(obj.vertices), faces=np.asarray(obj.faces))
    return Scan(points=as_points(obj, name))


def _pca_hypotheses(scan_c, ref: PreparedReference, steps: int):
    _, ax_s, _ = pca_frame(scan_c)
    out = []
    v = ref.variances
    turn_axis = None
    for a in range(3):
        others = [v[b] for b in range(3) if b != a]
        if abs(others[0] - others[1]) <= 0.05 * max(others):
            turn_axis = a
    for signs in ((1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)):
        R0 = ref.axes @ np.diag(signs) @ ax_s.T
        turns = range(steps) if (turn_axis is not None and steps > 1) else range(1)
        for j in turns:
            R = R0
            if j:
                R = axis_angle_matrix(ref.axes[:, turn_axis], 2 * np.pi * j / steps) @ R0
            tag = "pca" + "".join("+" if s > 0 else "-" for s in signs) + (f"@{360 * j // steps}deg" if j else "")
            out.append((tag, homogeneous(R, np.zeros(3))))
    return out


@dataclass
class _Candidate:
    """One pose hypothesis through the search (centred coordinates)."""

    source: str
    matrix: np.ndarray
    score_initial: float
    score_coarse: float
    fitness_coarse: float
    score_fine: float | None = None


@open3d_single_threaded
def register(scan, reference, config: RegistrationConfig | None = None) -> RegistrationResult:
    """Register ``scan`` onto ``reference``; return ``T_ref_from_scan`` with diagnostics.

    Parameters
    ----------
    scan : Scan or (n, 3) array_like
        Points in mm (preprocess first to remove tables/outliers; the robust kernel
        tolerates a few percent of outliers).
    reference : Scan, SheetMesh-like (``vertices``, ``faces``), (m, 3) array_like or PreparedReference
        The target shape, mesh or point cloud, mm. A :class:`PreparedReference` fixes the
        resolutions (``voxel``, ``coarse_voxel``) and the symmetries it was prepared with.
    config : RegistrationConfig, optional
        Default: the prepared reference's config, else ``RegistrationConfig()``.

    Returns
    -------
    RegistrationResult

    Raises
    ------
    RegistrationError
        Unit mismatch (gross scale ratio), empty overlap after cropping, or a best pose
        below the quality thresholds (``tol.min_fitness``, ``tol.max_rmse_rel``).

    Notes
    -----
    The phases (module docstring): centre the scan and check its unit
    (:func:`_centre_scan`), downsample, draw hypotheses lazily
    (:func:`_hypotheses`) and refine each on the coarse clouds until enough agree
    (:func:`_coarse_search`), refine the best few on the fine clouds
    (:func:`_fine_refine`), crop and refine once more, resolving degenerate directions by
    the outline (:func:`_final_refine`), check the similarity scale, measure the quality
    and accept or reject (:func:`_quality`, :func:`_accept`).
    """
    t0 = time.perf_counter()
    cfg = config or (reference.config if isinstance(reference, PreparedReference) else RegistrationConfig())
    if not isinstance(cfg, RegistrationConfig):
        raise InputError(f"config: expected a RegistrationConfig, got {type(cfg).__name__}")
    check_choice(cfg.on_degenerate, ("warn", "raise"), "RegistrationConfig.on_degenerate")
    ref = reference if isinstance(reference, PreparedReference) else prepare_reference(reference, cfg)
    sc = _coerce(scan, "scan")
    check_surface_points(sc.points, f"scan {sc.source or ''}".strip(), error=RegistrationError)
    warns: list[str] = []
    voxel, cvox = ref.voxel, ref.coarse_voxel
    fit_d = _length(cfg.fit_distance, 2.5 * voxel, "fit_distance")
    S, c_s, ratio, s0 = _centre_scan(sc.points, ref, cfg, warns)
    fineS, _ = voxel_down(S, None, voxel)
    coarseS, _ = voxel_down(S, None, cvox)
    if len(coarseS) < 10 or len(fineS) < 10:
        raise RegistrationError(f"register: the scan has too few points at the working resolution "
                                f"({len(coarseS)} at {cvox:.4g} mm)")
    tm = {}
    cands, n_tried, iters = _coarse_search(_hypotheses(cfg, ref, S, coarseS, c_s, s0), coarseS, ref, cfg)
    tm["global_s"] = time.perf_counter() - t0
    rng = np.random.default_rng(cfg.seed)
    T, it = _fine_refine(cands, fineS, ref, cfg, rng, fit_d)
    iters += it
    tm["fine_s"] = time.perf_counter() - t0 - sum(tm.values())
    pts_final = _crop(T, fineS, ref, cfg)
    T, ir, degenerate, it = _final_refine(pts_final, T, ref, cfg)
    iters += it
    scale = _scale_diagnostic(pts_final, T, ir, ref, cfg, rng, s0, warns)
    tm["final_s"] = time.perf_counter() - t0 - sum(tm.values())
    fitness, rmse, overlap = _quality(T, pts_final, ref, fit_d)
    _report_degenerate(degenerate, cfg, warns)
    _accept(fitness, rmse, ref, cfg, fit_d, n_tried)
    # --- back to absolute coordinates ---------------------------------------------------
    Cr = homogeneous(np.eye(3), ref.centre)
    Cs = np.diag([s0] * 3 + [1.0]) @ homogeneous(np.eye(3), -c_s)
    return RegistrationResult(
        matrix=Cr @ T @ Cs, rmse=rmse, fitness=fitness, overlap=overlap, iterations=iters,
        hypotheses=_summaries(cands, T), converged=bool(ir.converged), scale=float(scale),
        unit_ratio=float(ratio), degenerate_directions=degenerate,
        hessian_eigenvalues=ir.hessian_eigenvalues.copy(), symmetries=ref.symmetry_summaries,
        equivalent_matrices=[Cr @ G @ T @ Cs for G in ref.symmetry_transforms], voxel=voxel,
        coarse_voxel=cvox, fit_distance=fit_d, n_points=len(pts_final),
        time_s=time.perf_counter() - t0, warnings=warns, timings=tm)


def _centre_scan(points, ref: PreparedReference, cfg: RegistrationConfig, warns: list):
    """Centre the scan and check its size against the reference's (a unit mismatch).

    Returns the centred (and, with ``estimate_scale``, pre-scaled) points, the scan's
    centroid, the gross RMS size ratio and the pre-scale ``s0``.
    """
    c_s = points.mean(0)
    S = points - c_s
    rs = rms_radius(S)
    ratio = ref.rms / max(rs, 1e-300)
    s0 = 1.0
    rmax = cfg.tol.reg_scale_ratio_max
    if not (1.0 / rmax <= ratio <= rmax):
        what = "smaller" if ratio > 1 else "larger"
        hint = min(_UNIT_RATIOS, key=lambda u: abs(np.log(ratio / u)))
        if not cfg.estimate_scale:
            raise RegistrationError(
                f"register: the scan is about {max(ratio, 1 / ratio):.4g}x {what} than the reference "
                f"(RMS radius {rs:.4g} mm vs {ref.rms:.4g} mm; scale ≈ {ratio:.4g}, nearest unit factor "
                f"{hint:.4g}: {_UNIT_HINTS[hint]}?): read the scan with the right unit (CLI --unit) "
                f"or pass estimate_scale=True (CLI --scale)")
        s0 = hint if abs(np.log(ratio / hint)) < np.log(1.3) else ratio
        warns.append(f"scan pre-scaled by {s0:.6g} (gross size ratio {ratio:.4g})")
        S = S * s0
    return S, c_s, ratio, s0


def _hypotheses(cfg: RegistrationConfig, ref: PreparedReference, S, coarseS, c_s, s0):
    """Pose hypotheses ``(tag, T)`` in centred coordinates, drawn lazily (a RANSAC draw
    costs as much as refining it, so agreeing draws can end the search early): the
    given initial pose alone, else FPFH-RANSAC draws and the PCA-frame candidates."""
    import open3d as o3d

    if cfg.init is not None:
        Ti = np.asarray(cfg.init, dtype=np.float64).reshape(4, 4)
        # centred: p_ref_c = T (p_scan) - c_r, p_scan = p_c/s0 + c_s
        yield "init", (homogeneous(np.eye(3), -ref.centre) @ Ti @ homogeneous(np.eye(3), c_s)
                       @ np.diag([1 / s0] * 3 + [1]))
        return
    reg = o3d.pipelines.registration
    cvox = ref.coarse_voxel
    coarseS_n = estimate_normals(coarseS, 2.5 * cvox, orient="centroid")
    src_pc, src_f = _fpfh(coarseS, coarseS_n, cvox)
    tgt_pc = o3d_cloud(ref.coarse, ref.coarse_normals)
    for k in range(int(cfg.n_ransac)):
        o3d.utility.random.seed(int(cfg.seed) + k)
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            res = reg.registration_ransac_based_on_feature_matching(
                src_pc, tgt_pc, src_f, ref.coarse_fpfh, True, 1.5 * cvox,
                reg.TransformationEstimationPointToPoint(False), 3,
                [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
                 reg.CorrespondenceCheckerBasedOnDistance(1.5 * cvox)],
                reg.RANSACConvergenceCriteria(int(cfg.ransac_iterations), float(cfg.ransac_confidence)))
        yield f"ransac#{k}", np.asarray(res.transformation).copy()
    if cfg.pca_hypotheses:
        yield from _pca_hypotheses(S, ref, int(cfg.inplane_steps))


def _coarse_search(hypotheses, coarseS, ref: PreparedReference, cfg: RegistrationConfig):
    """Refine each hypothesis on the coarse clouds (Open3D Tukey point-to-plane ICP at two
    widths) until ``cfg.consensus`` of them agree; returns the candidates sorted by
    their coarse score, the number tried and the ICP iterations spent."""
    import open3d as o3d

    reg = o3d.pipelines.registration
    cvox = ref.coarse_voxel
    src_c = o3d_cloud(coarseS)
    tgt_c = o3d_cloud(ref.coarse, ref.coarse_normals)
    tau_c = 2.0 * cvox
    iters = 0
    cands: list[_Candidate] = []
    for tag, T in hypotheses:
        s_init, _ = _truncated(ref.coarse_tree, apply(T, coarseS), tau_c)
        Tr = T
        for dist in (3.0 * cvox, 1.5 * cvox):
            est = reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=dist))
            r = reg.registration_icp(src_c, tgt_c, dist, Tr, est, reg.ICPConvergenceCriteria(1e-6, 1e-6, 15))
            Tr = np.asarray(r.transformation).copy()
            iters += 15
        s_c, f_c = _truncated(ref.coarse_tree, apply(Tr, coarseS), tau_c)
        cands.append(_Candidate(tag, Tr, s_init, s_c, f_c))
        if cfg.consensus and len(cands) >= cfg.consensus:
            # independent hypotheses that agree after refinement: stop the search
            best_c = min(cands, key=lambda h: h.score_coarse)
            agree = [h for h in cands if h.fitness_coarse >= 0.8 and _same_pose(h.matrix, best_c.matrix, cvox)]
            if len(agree) >= cfg.consensus:
                break
    n_tried = len(cands)
    cands.sort(key=lambda h: h.score_coarse)
    return cands, n_tried, iters


def _fine_refine(cands: list, fineS, ref: PreparedReference, cfg: RegistrationConfig, rng, fit_d: float):
    """Refine the best few distinct candidates on a 3000-point subsample of the fine scan
    with the robust float64 ICP; returns the best pose by fine score and the iterations."""
    cvox, voxel = ref.coarse_voxel, ref.voxel
    chosen: list[_Candidate] = []
    for h in cands:
        if len(chosen) >= int(cfg.n_refine) or h.score_coarse > cfg.refine_ratio * cands[0].score_coarse:
            break
        if any(rotation_angle(h.matrix[:3, :3] @ c.matrix[:3, :3].T) < np.radians(2.0)
               and np.linalg.norm(h.matrix[:3, 3] - c.matrix[:3, 3]) < cvox for c in chosen):
            continue
        chosen.append(h)
    subS = fineS[rng.permutation(len(fineS))[:3000]]
    best, iters = None, 0
    for h in chosen:
        T = h.matrix
        for dist, cmin in ((1.5 * cvox, cvox / 4), (3.0 * voxel, voxel / 2)):
            ir = robust_point_to_plane(subS, ref.fine_tree, ref.fine, ref.fine_normals, T,
                                       max_dist=dist, c_min=cmin, max_iter=15, rtol=1e-5,
                                       degenerate_rel=cfg.tol.reg_degenerate_rel)
            T = ir.matrix
            iters += ir.iterations
        s_f, _ = _truncated(ref.fine_tree, apply(T, subS), fit_d)
        h.score_fine = s_f
        if best is None or s_f < best[0]:
            best = (s_f, T)
    return best[1], iters


def _crop(T, fineS, ref: PreparedReference, cfg: RegistrationConfig):
    """The fine scan points within ``crop_distance`` of the reference (clamps and
    fixtures dropped), or all of them when no crop is asked for."""
    if cfg.crop_distance is None:
        return fineS
    cd = _length(cfg.crop_distance, 5.0 * ref.voxel, "crop_distance")
    d, _ = ref.fine_tree.query(apply(T, fineS), distance_upper_bound=cd, workers=-1)
    keep = np.isfinite(d)
    if keep.sum() < 10:
        raise RegistrationError(
            f"register: empty overlap after cropping: {int(keep.sum())} of {len(fineS)} scan points "
            f"lie within crop_distance {cd:.4g} mm of the reference after coarse alignment")
    return fineS[keep]


def _icp(pts, T, ref: PreparedReference, cfg: RegistrationConfig, *, max_iter: int, estimate_scale: bool):
    """The robust ICP of the final phases (width 3 voxels, the configured tolerances)."""
    tol, voxel = cfg.tol, ref.voxel
    return robust_point_to_plane(pts, ref.fine_tree, ref.fine, ref.fine_normals, T,
                                 max_dist=3.0 * voxel, c_min=voxel / 2, max_iter=max_iter,
                                 rtol=tol.icp_rtol, degenerate_rel=tol.reg_degenerate_rel,
                                 estimate_scale=estimate_scale)


def _final_refine(pts, T, ref: PreparedReference, cfg: RegistrationConfig):
    """Final ICP on every kept point; directions the surface leaves free are moved by the
    outline where it pins them (:func:`resolve_degenerate`) and refined once more.

    Returns the pose, the last ICP result, the degenerate directions (each with
    ``resolved_by_boundary`` and a ``boundary_bound``) and the iterations.
    """
    voxel = ref.voxel
    ir = _icp(pts, T, ref, cfg, max_iter=cfg.max_iter, estimate_scale=cfg.estimate_scale)
    T, iters = ir.matrix, ir.iterations
    degenerate = describe_degenerate(ir)
    if not degenerate:
        return T, ir, degenerate, iters
    T2, resolved, unc, it2 = resolve_degenerate(pts, ref.fine_tree, ref.fine, ir, max_dist=3.0 * voxel,
                                                fit_dist=voxel, min_drop=cfg.tol.reg_boundary_drop)
    iters += it2
    for g, rs, u in zip(degenerate, resolved, unc):
        g["resolved_by_boundary"] = bool(rs)
        # conservative bound of the outline fix: a step this large either way visibly breaks
        # the outline match (mm along a translation, degrees about a rotation)
        g["boundary_bound"] = (float(np.degrees(u / ir.length)) if g["kind"] == "rotation"
                               else float(u))
        g["boundary_bound_unit"] = "deg" if g["kind"] == "rotation" else "mm"
    if not resolved.any():
        return T2, ir, degenerate, iters
    ir2 = _icp(pts, T2, ref, cfg, max_iter=cfg.max_iter, estimate_scale=cfg.estimate_scale)
    return ir2.matrix, replace_ir(ir, ir2), degenerate, iters + ir2.iterations


def _scale_diagnostic(pts, T, ir, ref: PreparedReference, cfg: RegistrationConfig, rng, s0: float,
                      warns: list) -> float:
    """Similarity scale of the final pose (estimated, or checked on a subsample: a
    diagnostic, never applied unless ``estimate_scale``); warns when far from 1."""
    tol = cfg.tol
    if cfg.estimate_scale:
        scale = ir.scale * s0
    else:
        sub = pts[rng.permutation(len(pts))[:3000]]
        scale = _icp(sub, T, ref, cfg, max_iter=6, estimate_scale=True).scale
    if not np.isfinite(scale):  # a diagnostic only (never applied): nothing to act on
        logging.getLogger(__name__).info(
            "register: similarity scale check skipped: the surface is self-similar (a cone "
            "about its apex, a plane), so scale trades off against translation")
    elif abs(scale - 1.0) > tol.reg_scale_rtol:
        warns.append(f"similarity scale diagnostic {scale:.6g} differs from 1 by more than "
                     f"{tol.reg_scale_rtol:g}: check the scan's unit / scanner calibration")
    return scale


def _quality(T, pts, ref: PreparedReference, fit_d: float):
    """Fitness (fraction of scan points within ``fit_d``), inlier point-to-plane RMSE and
    overlap (fraction of the reference covered, on at most 20000 of its samples)."""
    from scipy.spatial import cKDTree

    X = apply(T, pts)
    d, idx = ref.fine_tree.query(X, distance_upper_bound=fit_d, workers=-1)
    ok = np.isfinite(d)
    fitness = float(ok.mean())
    rp = np.einsum("ij,ij->i", X[ok] - ref.fine[idx[ok]], ref.fine_normals[idx[ok]])
    rmse = float(np.sqrt(np.mean(rp**2))) if ok.any() else float("inf")
    dr, _ = cKDTree(X).query(ref.fine[:: max(1, len(ref.fine) // 20000)], distance_upper_bound=fit_d,
                             workers=-1)
    return fitness, rmse, float(np.isfinite(dr).mean())


def _report_degenerate(degenerate: list, cfg: RegistrationConfig, warns: list) -> None:
    """Say which directions the surface leaves free and which the outline fixed; those
    left free warn (or raise with ``on_degenerate="raise"``)."""
    if not degenerate:
        return
    unresolved = [g for g in degenerate if not g["resolved_by_boundary"]]
    msg = ("register: the surface does not fix the pose along " +
           ", ".join(f"{g['kind']} {np.round(g['axis'], 3).tolist()}" for g in degenerate) +
           " (relative Hessian eigenvalues " +
           ", ".join(f"{g['eigenvalue_rel']:.2g}" for g in degenerate) + "); " +
           (f"{len(degenerate) - len(unresolved)} of them fixed by the outline (boundary), "
            if len(unresolved) < len(degenerate) else "") +
           (f"{len(unresolved)} left at the initial estimate (not determined)" if unresolved
            else "all fixed by the outline"))
    if not unresolved:  # the outline fixed it: the pose is determined, nothing to act on
        logging.getLogger(__name__).info(msg)
        return
    msg += ("; deviations along it are not measured (the pose there is the initial "
            "guess): scan more of the outline or pass the pose (--matrix)")
    warns.append(msg)
    if cfg.on_degenerate == "raise":
        raise RegistrationError(msg)
    warnings.warn(msg, stacklevel=4)  # register's caller (through the open3d wrapper)


def _accept(fitness: float, rmse: float, ref: PreparedReference, cfg: RegistrationConfig, fit_d: float,
            n_tried: int) -> None:
    """Reject a best pose below the quality thresholds (a wrong object, too little
    overlap or a wrong unit)."""
    tol = cfg.tol
    scale_len = float(cfg.lbar) if cfg.lbar else ref.size
    rmse_max = min(tol.max_rmse_rel * scale_len, tol.reg_max_rmse_fit * fit_d)
    if fitness < tol.min_fitness or not np.isfinite(rmse) or rmse > rmse_max:
        raise RegistrationError(
            f"register: registration rejected: fitness {fitness:.3f} (min {tol.min_fitness:g}: fraction "
            f"of scan points within fit_distance {fit_d:.4g} mm of the reference), inlier RMSE "
            f"{rmse:.4g} mm (max {rmse_max:.4g} mm), best of {n_tried} hypotheses: wrong object, "
            f"too little overlap or wrong unit? (a scan expected to deviate more from its reference "
            f"needs a larger fit_distance)")


def _summaries(cands: list, T) -> list:
    """One :class:`Hypothesis` per candidate, with its angle to the chosen pose."""
    Rb = T[:3, :3] / np.cbrt(np.linalg.det(T[:3, :3]))
    return [Hypothesis(source=h.source, score_initial=h.score_initial, score_coarse=h.score_coarse,
                       score_fine=h.score_fine, fitness_coarse=h.fitness_coarse,
                       angle_to_best_deg=float(np.degrees(rotation_angle(h.matrix[:3, :3] @ Rb.T))))
            for h in cands]
