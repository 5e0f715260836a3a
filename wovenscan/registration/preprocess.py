"""Scan preprocessing: cleaning, downsampling, normals and fixture removal.

Every step is switched on or off in :class:`PreprocessConfig`, reports how many points it
removed and why (:class:`PreprocessStep`), and works on copies: the input is never changed.
Lengths are millimetres; ``"auto"`` lengths are fractions of the object's size (the
reference's bounding-box diagonal when a reference is given, else the scan's).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InputError, RegistrationError
from ..io.scan import Scan
from ..validation import check_choice, check_positive, check_surface_points
from ._common import apply, diagonal, estimate_normals, o3d_cloud, open3d_single_threaded, pca_frame

_ORIENT = ("centroid", "camera", "tangent", "none")


@dataclass(frozen=True)
class PreprocessConfig:
    """Which preprocessing steps run, with their parameters (mm unless stated).

    Attributes
    ----------
    drop_duplicates : bool
        Remove points closer than ``duplicate_rtol`` x size to an earlier point.
    duplicate_rtol : float
    crop_box : (2, 3) array_like or None
        Keep only points inside ``[min, max]`` (scan coordinates, mm).
    statistical_outliers : bool
        open3d ``remove_statistical_outlier(stat_neighbors, stat_std_ratio)``.
    stat_neighbors, stat_std_ratio : int, float
    radius_outliers : bool
        open3d ``remove_radius_outlier(radius_min_points, radius)``.
    radius : float or "auto"
        ``"auto"`` = size / 50.
    radius_min_points : int
    voxel : float, "auto" or None
        Voxel-grid downsampling; ``"auto"`` = size / 250; ``None`` keeps the resolution.
    normals : bool
        Estimate normals (ball of ``normal_radius``; ``"auto"`` = 3 x mean spacing).
    normal_orientation : {"centroid", "camera", "tangent", "none"}
        ``centroid`` points away from the centroid, ``camera`` towards ``camera``,
        ``tangent`` uses open3d ``orient_normals_consistent_tangent_plane``.
    camera : (3,) array_like or None
    remove_planes : bool
        RANSAC plane segmentation (open3d ``segment_plane``, seeded) of up to
        ``max_planes`` dominant planes (table, compression plates). A plane is removed
        only when it holds at least ``plane_min_fraction`` of the points and the object
        is not planar itself: with a reference, nothing is removed if the reference is
        planar, nor a plane no larger than the reference's own largest flat facet;
        without one, a plane holding more than ``plane_max_fraction`` of the points is
        taken to be the object.
    plane_distance : float or "auto"
        RANSAC inlier distance; ``"auto"`` = size / 200.
    plane_min_fraction, plane_max_fraction : float
    plane_flatness : float
        A plane candidate counts only when the RMS distance of its inliers is below
        ``plane_flatness x plane_distance`` (a flat fixture, not a band of a curved object).
    max_planes : int
    reference_distance : float, "auto" or None
        With a reference and an initial pose, remove points farther than this from the
        reference (clamps, fixtures); ``"auto"`` = size / 20.
    seed : int
    """

    drop_duplicates: bool = True
    duplicate_rtol: float = 1e-9
    crop_box: object = None
    statistical_outliers: bool = True
    stat_neighbors: int = 20
    stat_std_ratio: float = 3.0
    radius_outliers: bool = False
    radius: object = "auto"
    radius_min_points: int = 4
    voxel: object = None
    normals: bool = True
    normal_radius: object = "auto"
    normal_orientation: str = "centroid"
    camera: object = None
    remove_planes: bool = True
    plane_distance: object = "auto"
    plane_min_fraction: float = 0.15
    plane_flatness: float = 0.15
    plane_max_fraction: float = 0.85
    max_planes: int = 3
    reference_distance: object = "auto"
    seed: int = 0

    def replaced(self, **changes) -> "PreprocessConfig":
        return replace(self, **changes)


@dataclass(frozen=True)
class PreprocessStep:
    """One preprocessing step: its name, points before/after, and why points went."""

    name: str
    n_before: int
    n_after: int
    reason: str
    params: dict = field(default_factory=dict)

    @property
    def removed(self) -> int:
        return self.n_before - self.n_after

    def as_dict(self) -> dict:
        return {"name": self.name, "n_before": self.n_before, "n_after": self.n_after,
                "removed": self.removed, "reason": self.reason, "params": self.params}


@dataclass(frozen=True, eq=False)
class PreprocessResult:
    """Result of :func:`preprocess`.

    Attributes
    ----------
    scan : Scan
        The cleaned scan (a new object; always a point cloud with normals when
        ``config.normals``).
    report : list of PreprocessStep
    kept : (n_kept,) int or None
        Indices into the input points of the kept points (``None`` after voxel
        downsampling, which makes new points).
    planes : list of (4,) float
        Removed planes ``a x + b y + c z + d = 0`` (unit normal).
    size : float
        The object size (mm) used to scale the ``"auto"`` parameters.
    warnings : list of str
    """

    scan: Scan
    report: list
    kept: np.ndarray | None
    planes: list
    size: float
    warnings: list

    @property
    def removed(self) -> int:
        return sum(s.removed for s in self.report)


def _auto(value, default: float, name: str) -> float:
    if isinstance(value, str):
        if value != "auto":
            raise InputError(f"PreprocessConfig.{name}: expected a length in mm or 'auto', got {value!r}")
        return default
    return check_positive(value, f"PreprocessConfig.{name}")


def _as_scan(scan) -> tuple[Scan, int]:
    """Coerce to a Scan, dropping non-finite rows of raw arrays (counted)."""
    if isinstance(scan, Scan):
        return scan, 0
    try:
        arr = np.array(scan, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as exc:
        raise InputError(f"scan: cannot be read as a float array ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise InputError(f"scan: expected shape (n, 3), got {arr.shape}")
    good = np.isfinite(arr).all(1)
    if not good.any():
        raise InputError(f"scan: no finite points ({len(arr)} rows, all NaN/inf)")
    return Scan(points=arr[good]), int((~good).sum())


def _subset(scan: Scan, idx: np.ndarray) -> Scan:
    return replace(scan, points=scan.points[idx], faces=None,
                   normals=None if scan.normals is None else scan.normals[idx],
                   colors=None if scan.colors is None else scan.colors[idx],
                   scalars={k: v[idx] for k, v in scan.scalars.items()}, content_hash="")


def _planarity(pts: np.ndarray, dist: float) -> float:
    """Fraction of points within ``dist`` of their best-fit (PCA) plane."""
    c, ax, _ = pca_frame(pts)
    return float(np.mean(np.abs((pts - c) @ ax[:, 2]) <= dist))


def _largest_facet_extent(ref_pts: np.ndarray, dist: float, seed: int) -> float:
    import open3d as o3d

    o3d.utility.random.seed(int(seed))
    pc = o3d_cloud(ref_pts)
    _, inl = pc.segment_plane(float(dist), 3, 1000)
    p = ref_pts[np.asarray(inl)]
    if len(p) < 3:
        return 0.0
    return _extent(p)


def _extent(p: np.ndarray) -> float:
    """Rotation-invariant size of a patch: twice the largest distance to its centroid."""
    return float(2.0 * np.sqrt(np.max(np.sum((p - p.mean(0)) ** 2, axis=1))))


@open3d_single_threaded
def preprocess(scan, config: PreprocessConfig | None = None, *, reference: Scan | None = None,
               initial=None) -> PreprocessResult:
    """Clean a scan for registration; never changes ``scan``.

    Parameters
    ----------
    scan : Scan or (n, 3) array_like
        Raw arrays may hold NaN/inf rows (dropped and reported).
    config : PreprocessConfig, optional
    reference : Scan, optional
        The shape the scan will be registered to: sets the object size for ``"auto"``
        parameters, decides whether the object is planar (plane removal), and, with
        ``initial``, lets clamps/fixtures be removed by distance to it.
    initial : (4, 4) array_like, optional
        Coarse ``T_ref_from_scan`` (e.g. from a first :func:`register`).

    Returns
    -------
    PreprocessResult
    """
    cfg, s, n_nan = _validated(scan, config)
    report = [PreprocessStep("drop_nonfinite", s.n_points + n_nan, s.n_points, "NaN or inf coordinates")]
    size = diagonal(reference.points) if reference is not None else diagonal(s.points)
    size = max(size, 1e-12)
    sel = _Selection(s.n_points, report)
    P = s.points
    if cfg.drop_duplicates:
        _drop_duplicates(sel, P, cfg, size)
    if cfg.crop_box is not None:
        _crop(sel, P, cfg)
    _drop_outliers(sel, P, cfg, size)
    planes = _remove_planes(sel, P, cfg, size, reference) if cfg.remove_planes else []
    if reference is not None and initial is not None and cfg.reference_distance is not None:
        _drop_far_from_reference(sel, P, cfg, size, reference, initial)
    out, kept = _subset(s, sel.idx), sel.idx
    if cfg.voxel is not None:
        out, kept = _downsample(out, s, cfg, size, report), None
    if cfg.normals and out.n_points >= 3:
        out = _with_normals(out, cfg, size, report)
    return PreprocessResult(scan=out, report=report, kept=kept, planes=planes, size=size, warnings=[])


def _validated(scan, config) -> tuple[PreprocessConfig, Scan, int]:
    """The configuration checked, the scan as a Scan, and the number of non-finite rows dropped."""
    cfg = config or PreprocessConfig()
    if not isinstance(cfg, PreprocessConfig):
        raise InputError(f"config: expected a PreprocessConfig, got {type(cfg).__name__}")
    check_choice(cfg.normal_orientation, _ORIENT, "PreprocessConfig.normal_orientation")
    s, n_nan = _as_scan(scan)
    check_surface_points(s.points, f"scan {s.source or ''}".strip(), error=RegistrationError)
    return cfg, s, n_nan


class _Selection:
    """The input rows still kept (``idx``) and the report of the steps that removed the others."""

    def __init__(self, n: int, report: list):
        self.idx = np.arange(n)
        self.report = report

    def keep(self, mask, name, reason, **params):
        nb = len(self.idx)
        self.idx = self.idx[mask]
        self.report.append(PreprocessStep(name, nb, len(self.idx), reason, params))
        if len(self.idx) == 0:
            raise RegistrationError(f"preprocess: step {name!r} removed all {nb} points ({reason}); "
                                    f"empty scan after this step")


def _drop_duplicates(sel: _Selection, P, cfg: PreprocessConfig, size: float):
    q = np.round((P[sel.idx] - P.min(0)) / (cfg.duplicate_rtol * size)).astype(np.int64)
    _, first = np.unique(q, axis=0, return_index=True)
    m = np.zeros(len(sel.idx), bool)
    m[first] = True
    sel.keep(m, "drop_duplicates", "coincident with an earlier point",
             tolerance_mm=cfg.duplicate_rtol * size)


def _crop(sel: _Selection, P, cfg: PreprocessConfig):
    box = np.asarray(cfg.crop_box, dtype=np.float64)
    if box.shape != (2, 3):
        raise InputError(f"PreprocessConfig.crop_box: expected [[xmin, ymin, zmin], [xmax, ymax, zmax]], "
                         f"got shape {box.shape}")
    pp = P[sel.idx]
    sel.keep(np.all((pp >= box[0]) & (pp <= box[1]), axis=1), "crop_box", "outside the crop box",
             box=box.tolist())


def _drop_outliers(sel: _Selection, P, cfg: PreprocessConfig, size: float):
    """open3d's statistical and radius outlier filters, each where switched on."""
    if cfg.statistical_outliers and len(sel.idx) > cfg.stat_neighbors + 1:
        _, inl = o3d_cloud(P[sel.idx]).remove_statistical_outlier(int(cfg.stat_neighbors),
                                                                  float(cfg.stat_std_ratio))
        m = np.zeros(len(sel.idx), bool)
        m[np.asarray(inl, dtype=np.int64)] = True
        sel.keep(m, "statistical_outliers",
                 f"mean distance to {cfg.stat_neighbors} neighbours above mean + {cfg.stat_std_ratio} std",
                 neighbors=cfg.stat_neighbors, std_ratio=cfg.stat_std_ratio)
    if cfg.radius_outliers:
        r = _auto(cfg.radius, size / 50.0, "radius")
        _, inl = o3d_cloud(P[sel.idx]).remove_radius_outlier(int(cfg.radius_min_points), float(r))
        m = np.zeros(len(sel.idx), bool)
        m[np.asarray(inl, dtype=np.int64)] = True
        sel.keep(m, "radius_outliers", f"fewer than {cfg.radius_min_points} neighbours within {r:.4g} mm",
                 radius_mm=r, min_points=cfg.radius_min_points)


def _remove_planes(sel: _Selection, P, cfg: PreprocessConfig, size: float, reference) -> list:
    """Remove up to ``max_planes`` dominant planes (RANSAC) that are fixtures, not the object;
    returns the removed planes."""
    dist = _auto(cfg.plane_distance, size / 200.0, "plane_distance")
    skip = None
    facet = 0.0
    if reference is not None:
        if _planarity(reference.points, dist) >= cfg.plane_max_fraction:
            skip = "reference is planar: planes are the object, none removed"
        else:
            facet = _largest_facet_extent(reference.points, dist, cfg.seed)
    planes = []
    for k in range(int(cfg.max_planes)):
        if skip or len(sel.idx) < 10:
            break
        found, skip = _plane_candidate(sel.idx, P, cfg, dist, k, reference, facet)
        if found is None:
            break
        model, inl, frac, extent = found
        m = np.ones(len(sel.idx), bool)
        m[inl] = False
        planes.append(np.asarray(model, dtype=np.float64))
        sel.keep(m, f"remove_plane_{k}",
                 f"within {dist:.4g} mm of a dominant plane holding {frac:.0%} of the points "
                 f"(table / compression plate)", plane=list(map(float, model)), distance_mm=dist,
                 extent_mm=extent)
    if skip:
        sel.report.append(PreprocessStep("remove_planes", len(sel.idx), len(sel.idx), skip))
    return planes


def _plane_candidate(idx, P, cfg: PreprocessConfig, dist: float, k: int, reference, facet: float):
    """RANSAC plane ``k`` of the kept points ``P[idx]``.

    Returns ``((model, inliers, fraction, extent), None)`` for a fixture to remove, or
    ``(None, reason)`` when the search stops (``reason`` None: too few inliers).
    """
    import open3d as o3d

    o3d.utility.random.seed(int(cfg.seed) + k)
    model, inl = o3d_cloud(P[idx]).segment_plane(float(dist), 3, 1000)
    inl = np.asarray(inl, dtype=np.int64)
    frac = len(inl) / len(idx)
    if frac < cfg.plane_min_fraction:
        return None, None
    if frac > cfg.plane_max_fraction:
        return None, (f"the dominant plane holds {frac:.0%} of the remaining points: the object "
                      f"looks planar, kept")
    # a real plane's inliers sit within the noise of it; a curved band cut out of
    # the object by the same slab spreads over the whole slab (RMS ~ dist / sqrt 3)
    pin = P[idx[inl]]
    thick = float(np.sqrt(np.mean((pin @ np.asarray(model[:3]) + model[3]) ** 2)))
    if thick > cfg.plane_flatness * dist:
        return None, (f"plane {k} candidate is a curved band (inlier RMS {thick:.3g} mm > "
                      f"{cfg.plane_flatness:g} x {dist:.3g} mm): part of the object, kept")
    extent = _extent(pin)
    if reference is not None and extent <= 1.2 * facet:
        return None, (f"plane {k} (extent {extent:.4g} mm) is no larger than the reference's largest "
                      f"flat facet ({facet:.4g} mm): kept as part of the object")
    return (model, inl, frac, extent), None


def _drop_far_from_reference(sel: _Selection, P, cfg: PreprocessConfig, size: float, reference, initial):
    """Remove points farther than ``reference_distance`` from the reference posed by ``initial``."""
    from scipy.spatial import cKDTree

    dmax = _auto(cfg.reference_distance, size / 20.0, "reference_distance")
    T = np.asarray(initial, dtype=np.float64).reshape(4, 4)
    rc = reference.points.mean(0)
    rp = reference.points - rc
    if reference.is_mesh:
        from ._common import sample_mesh

        rp, _ = sample_mesh(rp, reference.faces, dmax / 4.0, np.random.default_rng(cfg.seed))
    d, _ = cKDTree(rp).query(apply(T, P[sel.idx]) - rc, distance_upper_bound=dmax, workers=-1)
    sel.keep(np.isfinite(d), "remove_far_from_reference",
             f"farther than {dmax:.4g} mm from the reference after coarse alignment (clamps, fixtures)",
             distance_mm=dmax)


def _downsample(out: Scan, s: Scan, cfg: PreprocessConfig, size: float, report: list) -> Scan:
    """Voxel-grid downsampling (centroids): new points, so the kept indices are lost."""
    v = _auto(cfg.voxel, size / 250.0, "voxel")
    pc = o3d_cloud(out.points, out.normals).voxel_down_sample(float(v))
    nb = out.n_points
    nrm = np.asarray(pc.normals).copy() if out.normals is not None else None
    out = Scan(points=np.asarray(pc.points).copy(), normals=nrm, unit=s.unit, source=s.source)
    report.append(PreprocessStep("voxel_downsample", nb, out.n_points,
                                 f"merged into {v:.4g} mm voxels (centroids)", {"voxel_mm": v}))
    return out


def _with_normals(out: Scan, cfg: PreprocessConfig, size: float, report: list) -> Scan:
    """Normals estimated in a ball (``"auto"``: 3 x the mean spacing) and oriented."""
    from scipy.spatial import cKDTree

    if isinstance(cfg.normal_radius, str):
        _auto(cfg.normal_radius, 1.0, "normal_radius")
        dd, _ = cKDTree(out.points).query(out.points[:: max(1, out.n_points // 2000)], k=2)
        r = 3.0 * max(float(np.mean(dd[:, 1])), 1e-9 * size)
    else:
        r = check_positive(cfg.normal_radius, "PreprocessConfig.normal_radius")
    if cfg.normal_orientation == "camera" and cfg.camera is None:
        raise InputError("PreprocessConfig.camera: normal_orientation='camera' needs a camera position")
    n = estimate_normals(out.points, r, orient=cfg.normal_orientation, camera=cfg.camera)
    out = replace(out, normals=n)
    report.append(PreprocessStep("normals", out.n_points, out.n_points,
                                 f"estimated in a {r:.4g} mm ball, oriented by {cfg.normal_orientation}",
                                 {"radius_mm": r, "orientation": cfg.normal_orientation}))
    return out
