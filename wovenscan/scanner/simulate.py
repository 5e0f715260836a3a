"""A structured-light scanner simulator: partial views of any triangle surface.

What it models
--------------
- **Views**: pinhole cameras on a sphere around the object looking at its centre
  (``n_views`` azimuths at ``elevation_deg`` above the horizontal plane, or explicit
  ``view_directions``); each view casts a ``resolution`` grid of rays. Ray casting uses
  Open3D's :class:`RaycastingScene` (float32) in coordinates centred on the object;
  every hit is then *refined in float64* onto the plane of the triangle it hit, so the
  noise-free points lie on the true surface to float64 rounding.
- **Depth-dependent noise** along the ray: ``sigma(z) = noise * (z / distance) **
  noise_depth_exponent`` (triangulation error grows with the square of the depth).
- **Dropouts**: random per-point dropouts, grazing-angle loss (incidence beyond
  ``grazing_deg``), and ``holes`` random blobs (radius ``hole_radius``) with no data.
- **Transparent ribbons**: with per-face ``face_labels`` and ``transparent_labels``, hits
  on transparent faces drop out with probability ``transparent_dropout``; colours
  distinguish opaque and transparent ribbons.
- **Fixtures**: a ``table`` plane under the object and compression ``plates`` (two
  square slabs touching the object's lowest and highest points along ``up``), hit by the
  same rays (they occlude the object as real fixtures do).
- **Outliers**: a fraction of points scattered uniformly in the enlarged bounding box.
- **Pose and unit**: a random rigid pose ``T_scan_from_true`` (uniform rotation,
  translation in ``±translation`` plus ``offset``), output unit mm or m.

Everything is seeded (``seed``); the ground truth is returned in :class:`ScanTruth` and
written as ``truth.json`` (+ ``truth.npz`` per-point labels) by
:func:`write_simulated_scan`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.scan import Scan
from ..primitives import face_normals_areas, random_rotation  # noqa: F401 - random_rotation: public here
from ..tolerances import TOL
from ..units import normalize_unit, scale_to_mm
from ..validation import as_faces, as_points, check_positive

#: per-point labels of :attr:`ScanTruth.label`
LABEL_OBJECT, LABEL_TABLE, LABEL_PLATE, LABEL_OUTLIER = 0, 1, 2, 3
LABEL_NAMES = ("object", "table", "plate", "outlier")


@dataclass(frozen=True)
class ScannerConfig:
    """Settings of :func:`simulate_scan` (lengths in mm, angles in degrees).

    Attributes
    ----------
    n_views : int
        Number of views (ignored when ``view_directions`` is given).
    view_directions : tuple of (x, y, z) or None
        Unit vectors from the object centre towards each camera (true frame).
    elevation_deg : float
        Elevation of the default views above the plane normal to ``up``.
    up : (3,) float
        The vertical of the true frame (table normal, load axis of the plates).
    resolution : (int, int) or None
        Rays per view (width, height); default from ``n_points``.
    n_points : int or None
        Target number of surface and fixture points (a random subset of the hits is
        kept when there are more); outliers are added on top.
    distance : float or None
        Camera distance from the object centre; default 3 × the bounding radius.
    noise : float
        Noise standard deviation (mm) along the ray at depth ``distance``.
    noise_depth_exponent : float
        ``sigma(z) = noise * (z / distance) ** noise_depth_exponent``.
    dropout : float
        Probability of losing any one point.
    grazing_deg : float
        Hits whose incidence angle (to the surface normal) exceeds this are lost.
    holes : int
        Number of random blob holes on the object surface.
    hole_radius : float or None
        Hole radius (mm); default 8% of the bounding-box diagonal.
    outliers : float
        Outlier points added, as a fraction of the points kept.
    table, plates : bool
        Add a table plane / two compression plates.
    face_labels : tuple of int or None
        A label per face (e.g. the ribbon of each face).
    transparent_labels : tuple of int
        Labels of transparent faces (they drop out).
    transparent_dropout : float
        Probability that a hit on a transparent face is lost.
    pose : "random", "identity" or a 4x4 nested tuple
        ``T_scan_from_true``.
    translation : float
        Random translation range (± mm per axis).
    offset : (3,) float
        Added to the translation (e.g. 1e6 mm for float32 hard cases).
    unit : {"mm", "m", "cm", "in"}
        Unit of the scan file written by :func:`write_simulated_scan`.
    mesh : bool
        Also triangulate each view's range image (a mesh scan, views not merged;
        ``n_points`` then only sets the resolution, no subsampling). Outliers stay
        isolated vertices.
    mesh_max_edge_factor : float
        A range-image triangle is dropped when an edge exceeds this many pixel
        footprints at its depth (depth discontinuities, grazing surfaces).
    seed : int
    """

    n_views: int = 4
    view_directions: tuple | None = None
    elevation_deg: float = 35.0
    up: tuple = (0.0, 0.0, 1.0)
    resolution: tuple | None = None
    n_points: int | None = 30000
    distance: float | None = None
    noise: float = 0.05
    noise_depth_exponent: float = 2.0
    dropout: float = 0.0
    grazing_deg: float = 80.0
    holes: int = 0
    hole_radius: float | None = None
    outliers: float = 0.0
    table: bool = False
    plates: bool = False
    face_labels: tuple | None = None
    transparent_labels: tuple = ()
    transparent_dropout: float = 0.95
    pose: object = "random"
    translation: float = 100.0
    offset: tuple = (0.0, 0.0, 0.0)
    unit: str = "mm"
    mesh: bool = False
    mesh_max_edge_factor: float = 6.0
    seed: int = 0


@dataclass(frozen=True, eq=False)
class ScanTruth:
    """Ground truth of a simulated scan.

    Attributes
    ----------
    matrix : (4, 4) float
        ``T_scan_from_true`` (mm): maps true-frame points to scan coordinates.
    noise_sigma : float
        ``config.noise`` (mm at depth ``distance``).
    noise_model : str
    unit : str
        Unit of the scan file.
    label : (n,) int
        ``LABEL_OBJECT``, ``LABEL_TABLE``, ``LABEL_PLATE`` or ``LABEL_OUTLIER`` per point.
    face_index : (n,) int
        Object face hit by each point's ray (-1 for fixtures and outliers).
    true_points : (n, 3) float
        Noise-free points (true frame, mm); outliers are their own truth.
    point_sigma : (n,) float
        Noise standard deviation used for each point (mm).
    view : (n,) int
        View index of each point (-1 for outliers).
    camera_positions : (v, 3) float
        Camera centres (true frame, mm).
    hole_centres : (h, 3) float
        Centres of the blob holes (true frame, mm); ``hole_radius`` their radius.
    vertices, faces : the true surface (true frame, mm)
    config : dict
    """

    matrix: np.ndarray
    noise_sigma: float
    noise_model: str
    unit: str
    label: np.ndarray
    face_index: np.ndarray
    true_points: np.ndarray
    point_sigma: np.ndarray
    view: np.ndarray
    camera_positions: np.ndarray
    hole_centres: np.ndarray
    hole_radius: float
    vertices: np.ndarray
    faces: np.ndarray
    config: dict = field(default_factory=dict)

    @property
    def T_scan_from_true(self) -> np.ndarray:
        return self.matrix

    @property
    def T_true_from_scan(self) -> np.ndarray:
        R, t = self.matrix[:3, :3], self.matrix[:3, 3]
        inv = np.eye(4)
        inv[:3, :3] = R.T
        inv[:3, 3] = -R.T @ t
        return inv

    @property
    def is_outlier(self) -> np.ndarray:
        return self.label == LABEL_OUTLIER

    @property
    def is_fixture(self) -> np.ndarray:
        return (self.label == LABEL_TABLE) | (self.label == LABEL_PLATE)

    @property
    def is_object(self) -> np.ndarray:
        return self.label == LABEL_OBJECT


@dataclass(frozen=True, eq=False)
class SimulatedScan:
    """A simulated scan (``scan``: points in mm, scan frame) and its ``truth``."""

    scan: Scan
    truth: ScanTruth


def _unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _basis(up):
    up = _unit(up)
    a = np.array([1.0, 0, 0]) if abs(up[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = _unit(np.cross(up, a))
    e2 = np.cross(up, e1)
    return e1, e2, up


def _box(centre, half, axes):
    """Triangles of an oriented box (8 vertices, 12 faces)."""
    e = [axes[i] * half[i] for i in range(3)]
    s = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                  [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float)
    V = centre + s[:, :1] * e[0] + s[:, 1:2] * e[1] + s[:, 2:] * e[2]
    F = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                  [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    return V, F


def _fixtures(vc, up, cfg, radius):
    """Table quad and plate boxes (centred coordinates). Returns list of (V, F, label)."""
    e1, e2, up = _basis(up)
    h = vc @ up
    lo, hi = float(h.min()), float(h.max())
    out = []
    size = 4.0 * radius
    gap = 1e-3 * radius
    if cfg.plates:
        thick = 0.05 * radius
        centre_xy = vc.mean(0) - (vc.mean(0) @ up) * up
        for level, sgn in ((lo, -1.0), (hi, 1.0)):
            c = centre_xy + (level + sgn * (gap + thick)) * up
            V, F = _box(c, (1.2 * radius, 1.2 * radius, thick), (e1, e2, up))
            out.append((V, F, LABEL_PLATE))
        lo = lo - 2 * (gap + thick)
    if cfg.table:
        z = lo - gap
        c = z * up
        quad = np.array([c - size * e1 - size * e2, c + size * e1 - size * e2,
                         c + size * e1 + size * e2, c - size * e1 + size * e2])
        out.append((quad, np.array([[0, 1, 2], [0, 2, 3]]), LABEL_TABLE))
    return out


def _view_directions(cfg, rng):
    if cfg.view_directions is not None:
        d = _unit(np.asarray(cfg.view_directions, np.float64).reshape(-1, 3))
        return d
    n = int(cfg.n_views)
    if n < 1:
        raise InputError(f"n_views: must be at least 1, got {cfg.n_views!r}")
    e1, e2, up = _basis(cfg.up)
    az = 2 * np.pi * (np.arange(n) / n) + rng.uniform(0, 2 * np.pi)
    el = np.deg2rad(cfg.elevation_deg)
    return (np.cos(el) * (np.cos(az)[:, None] * e1 + np.sin(az)[:, None] * e2)
            + np.sin(el) * up[None, :])


def _pose(cfg, rng):
    if isinstance(cfg.pose, str):
        if cfg.pose == "random":
            T = np.eye(4)
            T[:3, :3] = random_rotation(rng)
            T[:3, 3] = rng.uniform(-cfg.translation, cfg.translation, 3)
        elif cfg.pose == "identity":
            T = np.eye(4)
        else:
            raise InputError(f"pose: unknown value {cfg.pose!r}; use 'random', 'identity' or a 4x4 matrix")
    else:
        T = np.array(cfg.pose, dtype=np.float64)
        if T.shape != (4, 4):
            raise InputError(f"pose: expected a 4x4 matrix, got shape {T.shape}")
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=TOL.rotation_atol) or np.linalg.det(R) <= 0:
            raise InputError("pose: the 3x3 block is not a rotation")
    T = T.copy()
    T[:3, 3] += np.asarray(cfg.offset, np.float64).reshape(3)
    return T


def _range_image_faces(P, PT, LB, VI, PX, cams, w, h, max_edge_per_depth):
    """Triangulate each view's range image: 2x2 pixel blocks whose corners were all kept,
    hit the same kind of geometry and are not split by a depth jump (every edge shorter
    than ``max_edge_per_depth`` x depth). Faces are oriented towards their camera."""
    out = []
    for vi in range(len(cams)):
        sel = np.flatnonzero(VI == vi)
        if sel.size < 3:
            continue
        grid = np.full(w * h, -1, np.int64)
        grid[PX[sel]] = sel
        G = grid.reshape(h, w)
        a, b, c, d = G[:-1, :-1].ravel(), G[:-1, 1:].ravel(), G[1:, :-1].ravel(), G[1:, 1:].ravel()
        tri = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)])
        tri = tri[(tri >= 0).all(1)]
        if not len(tri):
            continue
        tri = tri[(LB[tri] == LB[tri[:, :1]]).all(1)]
        depth = np.linalg.norm(PT[tri] - cams[vi], axis=2).max(1)
        e = np.stack([np.linalg.norm(P[tri[:, i]] - P[tri[:, (i + 1) % 3]], axis=1) for i in range(3)], 1)
        tri = tri[e.max(1) <= max_edge_per_depth * depth]
        n = np.cross(P[tri[:, 1]] - P[tri[:, 0]], P[tri[:, 2]] - P[tri[:, 0]])
        flip = np.einsum("ij,ij->i", n, cams[vi] - P[tri].mean(1)) < 0
        tri[flip] = tri[flip][:, [0, 2, 1]]
        out.append(tri)
    return np.vstack(out) if out else np.zeros((0, 3), np.int64)


@dataclass(eq=False)
class _Hits:
    """Per-point arrays of a simulated scan while it is built (centred true frame).

    ``P`` measured points, ``PT`` true points, ``S`` noise sigma, ``LB`` labels, ``FI``
    object face index (-1 elsewhere), ``VI`` view index, ``PX`` pixel index in the view.
    """

    P: np.ndarray
    PT: np.ndarray
    S: np.ndarray
    LB: np.ndarray
    FI: np.ndarray
    VI: np.ndarray
    PX: np.ndarray

    def select(self, idx) -> "_Hits":
        """The points ``idx`` (a boolean mask or indices), in that order."""
        return _Hits(*(getattr(self, f.name)[idx] for f in fields(self)))

    def __len__(self) -> int:
        return len(self.P)


def simulate_scan(vertices, faces, config: ScannerConfig | None = None, **changes) -> SimulatedScan:
    """Simulate a structured-light scan of the triangle surface ``(vertices, faces)``.

    Parameters
    ----------
    vertices : (nv, 3) float
        The true surface (mm, true frame).
    faces : (m, 3) int
    config : ScannerConfig, optional
    **changes
        Fields of :class:`ScannerConfig` to override.

    Returns
    -------
    SimulatedScan
        ``scan`` (points in mm in the scan frame, colours, ``unit`` = ``config.unit``)
        and its :class:`ScanTruth`.

    Notes
    -----
    Phases: check the configuration, centre the object and place the cameras, build the
    ray-casting scene (object and fixtures), cast every view's rays and refine the hits
    in float64 with depth-dependent noise (:func:`_cast_views`), drop points (grazing
    angles, dropout, transparency, holes; :func:`_drop_points`), subsample, add outliers,
    colour, pose, and triangulate each range image for a mesh. One seeded generator
    draws every random number, in that order.
    """
    from dataclasses import replace

    cfg = config or ScannerConfig()
    if changes:
        cfg = replace(cfg, **changes)
    V = as_points(vertices, "vertices")
    F = as_faces(faces, len(V), "faces")
    unit, noise, labels_face = _check_config(cfg, F)
    rng = np.random.default_rng(cfg.seed)
    used = V[np.unique(F)]
    centre = 0.5 * (used.min(0) + used.max(0))
    vc = V - centre
    radius = float(np.linalg.norm(used - centre, axis=1).max())
    dist = float(cfg.distance) if cfg.distance is not None else 3.0 * radius
    if dist <= radius:
        raise InputError(f"distance: cameras at {dist:g} mm would sit inside the object "
                         f"(bounding radius {radius:g} mm)")
    up = _unit(cfg.up)
    scene = _scene(vc, F, up, cfg, radius)
    dirs_view = _view_directions(cfg, rng)
    w, h = _image_size(cfg, len(dirs_view))
    half = np.arctan(1.1 * radius / np.sqrt(dist ** 2 - radius ** 2))     # half field of view
    hits, cos, cams = _cast_views(scene, dirs_view, w, h, half, dist, up, noise, cfg, rng)
    cams = cams + centre
    diag = float(np.linalg.norm(used.max(0) - used.min(0)))
    hr = float(cfg.hole_radius) if cfg.hole_radius is not None else 0.08 * diag
    hits, holes = _drop_points(hits, cos, cfg, labels_face, hr, rng)
    if cfg.n_points is not None and len(hits) > int(cfg.n_points) and not cfg.mesh:
        hits = hits.select(np.sort(rng.choice(len(hits), size=int(cfg.n_points), replace=False)))
    hits = _add_outliers(hits, float(cfg.outliers), rng)
    if len(hits) == 0:
        raise InputError("simulate_scan: every point was dropped (dropout/holes/transparency too strong)")
    col = _colours(hits, labels_face, cfg, rng)
    T = _pose(cfg, rng)
    # back to the true frame (un-centre), then into the scan frame
    P_true_frame = hits.P + centre
    PT = hits.PT + centre
    faces_out = None
    if cfg.mesh:
        pitch = 2.0 * np.tan(half) / (max(w, h) - 1)
        faces_out = _range_image_faces(P_true_frame, PT, hits.LB, hits.VI, hits.PX, cams, w, h,
                                       float(cfg.mesh_max_edge_factor) * pitch)
    scan = Scan(points=P_true_frame @ T[:3, :3].T + T[:3, 3], faces=faces_out, colors=col, unit=unit)
    truth = ScanTruth(matrix=T, noise_sigma=noise,
                      noise_model=f"sigma(z) = {noise:g} mm * (z / {dist:g} mm)^{cfg.noise_depth_exponent:g} along the ray",
                      unit=unit, label=hits.LB, face_index=hits.FI, true_points=PT, point_sigma=hits.S,
                      view=hits.VI, camera_positions=cams, hole_centres=holes + centre, hole_radius=hr,
                      vertices=V, faces=F, config=_config_record(cfg, labels_face))
    return SimulatedScan(scan=scan, truth=truth)


def _check_config(cfg: ScannerConfig, F):
    """Validate the configuration against the surface; returns the unit, the noise and
    the per-face labels (or None)."""
    if len(F) == 0:
        raise InputError("faces: the surface has no triangles")
    unit = normalize_unit(cfg.unit, "unit")
    noise = check_positive(cfg.noise, "noise", allow_zero=True)
    for name in ("dropout", "transparent_dropout"):
        p = float(getattr(cfg, name))
        if not 0.0 <= p <= 1.0:
            raise InputError(f"{name}: must be a probability in [0, 1], got {p!r}")
    if float(cfg.outliers) < 0:
        raise InputError(f"outliers: must be >= 0, got {cfg.outliers!r}")
    labels_face = None
    if cfg.face_labels is not None:
        labels_face = np.asarray(cfg.face_labels).reshape(-1)
        if len(labels_face) != len(F):
            raise InputError(f"face_labels: expected {len(F)} labels (one per face), got {len(labels_face)}")
    return unit, noise, labels_face


@dataclass(eq=False)
class _Scene:
    """The object and its fixtures as one float64 mesh (``V``, ``F``) with per-face
    labels and object face indices, and Open3D's ray-casting scene of it."""

    V: np.ndarray
    F: np.ndarray
    label: np.ndarray
    object_face: np.ndarray
    rays: object


def _scene(vc, F, up, cfg: ScannerConfig, radius: float) -> _Scene:
    """Combine the centred object and its fixtures (table, plates) into one labelled mesh."""
    import open3d as o3d

    parts = [(vc, F, LABEL_OBJECT)] + _fixtures(vc[np.unique(F)], up, cfg, radius)
    allV, allF, face_lab, face_obj = [], [], [], []
    off = 0
    for Vp, Fp, lab in parts:
        allV.append(Vp)
        allF.append(Fp + off)
        face_lab.append(np.full(len(Fp), lab))
        face_obj.append(np.arange(len(Fp)) if lab == LABEL_OBJECT else np.full(len(Fp), -1))
        off += len(Vp)
    AV, AF = np.vstack(allV), np.vstack(allF)
    rays = o3d.t.geometry.RaycastingScene()
    rays.add_triangles(o3d.core.Tensor(AV.astype(np.float32)), o3d.core.Tensor(AF.astype(np.uint32)))
    return _Scene(V=AV, F=AF, label=np.concatenate(face_lab), object_face=np.concatenate(face_obj), rays=rays)


def _image_size(cfg: ScannerConfig, n_views: int) -> tuple[int, int]:
    """Range-image size ``(w, h)``: the configured resolution, or square images with
    enough rays for ``n_points`` (point clouds cast more rays and subsample; meshes keep
    every hit)."""
    if cfg.resolution is not None:
        w, h = (int(x) for x in cfg.resolution)
        return w, h
    target = int(cfg.n_points or 30000)
    side = int(np.clip(np.sqrt((2.0 if cfg.mesh else 6.0) * target / n_views), 32, 2048))
    return side, side


def _cast_views(scene: _Scene, dirs_view, w: int, h: int, half: float, dist: float, up, noise: float,
                cfg: ScannerConfig, rng):
    """Cast each view's ``w x h`` rays from a camera at ``dist`` (centred frame), refine the
    hits onto their triangles' planes in float64 and add depth-dependent noise along the
    ray. Returns the hits, the |cosine| between ray and surface normal per hit, and the
    camera positions ``(views, 3)`` (centred)."""
    import open3d as o3d

    tx = np.tan(half) * np.linspace(-1, 1, w)
    ty = np.tan(half) * np.linspace(-1, 1, h)
    gx, gy = np.meshgrid(tx, ty, indexing="xy")
    gx, gy = gx.ravel(), gy.ravel()
    AV, AF = scene.V, scene.F
    parts, cos, cams = [], [], []
    for vi, dv in enumerate(dirs_view):
        cam = dist * dv
        cams.append(cam)
        fwd = -dv
        ref = up if abs(fwd @ up) < 0.95 else _basis(up)[0]
        right = _unit(np.cross(fwd, ref))
        upv = np.cross(right, fwd)
        d = _unit(fwd[None, :] + gx[:, None] * right[None, :] + gy[:, None] * upv[None, :])
        rays = np.hstack([np.broadcast_to(cam, d.shape), d]).astype(np.float32)
        ans = scene.rays.cast_rays(o3d.core.Tensor(rays))
        t = ans["t_hit"].numpy()
        prim = ans["primitive_ids"].numpy().astype(np.int64)
        hit = np.isfinite(t)
        if not hit.any():
            continue
        d, prim = d[hit], prim[hit]
        # float64 refinement onto the hit triangle's plane
        a = AV[AF[prim, 0]]
        nrm, _ = face_normals_areas(AV, AF[prim])
        dn = np.einsum("ij,ij->i", nrm, d)
        ok = np.abs(dn) > 1e-12
        tt = np.einsum("ij,ij->i", nrm, a - cam) / np.where(ok, dn, 1.0)
        tt = np.where(ok, tt, t[hit].astype(np.float64))
        p_true = cam + tt[:, None] * d
        sigma = noise * (tt / dist) ** float(cfg.noise_depth_exponent)
        p_noisy = p_true + (rng.normal(size=len(tt)) * sigma)[:, None] * d
        parts.append(_Hits(p_noisy, p_true, sigma, scene.label[prim], scene.object_face[prim],
                           np.full(len(tt), vi), np.flatnonzero(hit)))
        cos.append(np.abs(dn))
    cams = np.array(cams).reshape(-1, 3)
    if not parts:
        raise InputError("simulate_scan: no ray hit the surface (check view_directions/distance)")
    hits = _Hits(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(_Hits)))
    return hits, np.concatenate(cos), cams


def _transparent(hits: _Hits, labels_face, cfg: ScannerConfig) -> np.ndarray:
    """Object points on faces whose label is one of ``cfg.transparent_labels``."""
    return (hits.LB == LABEL_OBJECT) & np.isin(labels_face[np.maximum(hits.FI, 0)],
                                                list(cfg.transparent_labels))


def _drop_points(hits: _Hits, cos, cfg: ScannerConfig, labels_face, hole_radius: float, rng):
    """Drop grazing hits, random dropout, transparent faces (with their own dropout) and
    holes (object points within ``hole_radius`` of ``cfg.holes`` random object points).
    Returns the kept hits and the hole centres (centred frame)."""
    keep = cos >= np.cos(np.deg2rad(cfg.grazing_deg))
    if cfg.dropout > 0:
        keep &= rng.random(len(hits)) >= cfg.dropout
    if labels_face is not None and len(cfg.transparent_labels):
        keep &= ~(_transparent(hits, labels_face, cfg) & (rng.random(len(hits)) < cfg.transparent_dropout))
    centres = np.zeros((0, 3))
    if cfg.holes > 0:
        from scipy.spatial import cKDTree

        obj = np.flatnonzero(hits.LB == LABEL_OBJECT)
        if obj.size:
            centres = hits.PT[rng.choice(obj, size=min(int(cfg.holes), obj.size), replace=False)]
            dmin, _ = cKDTree(centres).query(hits.PT, k=1)
            keep &= ~((hits.LB == LABEL_OBJECT) & (dmin < hole_radius))
    return hits.select(keep), centres


def _add_outliers(hits: _Hits, fraction: float, rng) -> _Hits:
    """Add ``fraction x len(hits)`` uniform outliers in the padded bounding box, then
    shuffle every point."""
    n_out = int(round(fraction * len(hits)))
    if not n_out:
        return hits
    lo, hi = hits.P.min(0), hits.P.max(0)
    pad = 0.1 * (hi - lo)
    O = rng.uniform(lo - pad, hi + pad, size=(n_out, 3))
    out = _Hits(O, O, np.zeros(n_out), np.full(n_out, LABEL_OUTLIER), np.full(n_out, -1),
                np.full(n_out, -1), np.full(n_out, -1))
    both = _Hits(*(np.concatenate([getattr(hits, f.name), getattr(out, f.name)]) for f in fields(_Hits)))
    return both.select(rng.permutation(len(both)))


def _colours(hits: _Hits, labels_face, cfg: ScannerConfig, rng) -> np.ndarray:
    """RGB per point: opaque vs transparent ribbons, fixtures grey, outliers random."""
    col = np.tile([0.85, 0.25, 0.2], (len(hits), 1))
    if labels_face is not None:
        col[_transparent(hits, labels_face, cfg)] = [0.75, 0.85, 0.95]
    col[hits.LB == LABEL_TABLE] = [0.5, 0.5, 0.5]
    col[hits.LB == LABEL_PLATE] = [0.3, 0.3, 0.35]
    col[hits.LB == LABEL_OUTLIER] = rng.random((int((hits.LB == LABEL_OUTLIER).sum()), 3))
    return col


def _config_record(cfg: ScannerConfig, labels_face) -> dict:
    """The configuration as JSON-friendly values (arrays as lists, labels counted)."""
    cdict = asdict(cfg)
    if cfg.face_labels is not None:
        cdict["face_labels"] = f"{len(labels_face)} labels"
    if cfg.view_directions is not None:
        cdict["view_directions"] = np.asarray(cfg.view_directions, float).reshape(-1, 3).tolist()
    cdict["pose"] = cfg.pose if isinstance(cfg.pose, str) else np.asarray(cfg.pose).tolist()
    return cdict


def write_simulated_scan(sim: SimulatedScan, folder, *, name: str = "scan.ply") -> dict:
    """Write the scan (in its configured unit) and its ground truth into ``folder``.

    Files: ``name`` (the scan; PLY without a unit comment when the unit is not mm, as a
    real scanner's file), ``truth.json`` (pose, noise, unit, counts, file names),
    ``truth.npz`` (per-point ``label``, ``face_index``, ``true_points`` (mm, true frame),
    ``point_sigma``, ``view``) and ``true_surface.ply`` (the true surface, mm).

    Returns
    -------
    dict of str -> Path
    """
    from ..files import write_bytes_atomic, write_json_atomic
    from ..io import write_scan
    import io as _io

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tr = sim.truth
    s = 1.0 / scale_to_mm(tr.unit)
    scan = sim.scan
    out_scan = Scan(points=scan.points * s, faces=scan.faces, colors=scan.colors, unit=tr.unit)
    paths = {}
    opts = {"unit_comment": tr.unit == "mm"} if name.endswith(".ply") else {}
    paths["scan"] = write_scan(out_scan, folder / name, **opts)
    paths["true_surface"] = write_scan(Scan(points=tr.vertices, faces=tr.faces), folder / "true_surface.ply")
    buf = _io.BytesIO()
    np.savez_compressed(buf, label=tr.label, face_index=tr.face_index, true_points=tr.true_points,
                        point_sigma=tr.point_sigma, view=tr.view)
    paths["truth_npz"] = write_bytes_atomic(folder / "truth.npz", buf.getvalue())
    counts = {nm: int((tr.label == i).sum()) for i, nm in enumerate(LABEL_NAMES)}
    doc = {
        "simulator": "wovenscan.scanner.simulate_scan",
        "scan_file": name,
        "unit": tr.unit,
        "matrix": tr.matrix.tolist(),
        "T_scan_from_true": tr.matrix.tolist(),
        "T_true_from_scan": tr.T_true_from_scan.tolist(),
        "matrix_units": "mm (apply to points in mm; the scan file is in 'unit')",
        "noise_sigma_mm": tr.noise_sigma,
        "noise_model": tr.noise_model,
        "n_points": int(len(tr.label)),
        "counts": counts,
        "true_surface_file": "true_surface.ply",
        "per_point_file": "truth.npz",
        "camera_positions_mm": tr.camera_positions.tolist(),
        "hole_centres_mm": tr.hole_centres.tolist(),
        "hole_radius_mm": tr.hole_radius,
        "config": tr.config,
    }
    paths["truth"] = write_json_atomic(folder / "truth.json", doc)
    return paths
