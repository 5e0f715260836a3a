"""Per-node deviation δ between a simulated mesh and a registered scan (DESIGN.md: δ, L̄).

Forward direction (the definition of δ): for every node x of the simulated mesh,
δ(x) = distance from x to the scanned surface, which is

- for a **mesh scan**: the exact float64 point-to-triangle distance
  (:class:`~wovenscan.deviation.distance.MeshDistance`);
- for a **point-cloud scan**: the distance to a local surface model fitted to the scan
  points (:mod:`wovenscan.deviation.cloud_surface`, default a k-nearest quadric patch; its
  error is measured in the tests). Never the distance to the nearest scan point.

Coverage: holes in a scan must not be reported as deviation. A node is *covered* when
the scan has data where the node projects onto it:

- mesh scan: unless the closest point lies on the scan's open boundary (a boundary
  edge or vertex) *and* the offset from the node to it has a tangential component
  (relative to the closest face) larger than ``coverage_radius``; a covered node whose
  closest point is on the rim (with a tangential gap) gets δ from the point-cloud
  surface model fitted to the scan's vertices, which extends the surface across the gap
  (at most ``coverage_radius``) instead of counting the gap as deviation;
- point cloud: the node's foot point on the local model lies within
  ``coverage_radius`` of a scan point, and its neighbourhood is a patch rather than a
  line of points (``spread >= MIN_SPREAD``: nodes far outside the scan's edge).

Uncovered nodes get δ = NaN and are excluded from every statistic. Large deviations
*along the normal* stay covered: only missing data is excluded.

Reverse direction (scan → simulated surface, needs the reference's faces): the exact
distance from every scan point (mesh scans: vertices) to the simulated mesh, with scan
points beyond the simulated surface's boundary excluded (and those just beside it
extended) by the same tangential rule.
The symmetric Hausdorff distance is the larger of the two directed maxima.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import DeviationError, InputError
from ..io.scan import Scan
from ..primitives import boundary_edges, face_normals_areas
from ..validation import as_faces, as_points, check_choice, check_positive, check_surface_points
from .distance import (FEATURE_EDGE_AB, FEATURE_EDGE_BC, FEATURE_EDGE_CA, FEATURE_VERTEX_A,
                       FEATURE_VERTEX_B, FEATURE_VERTEX_C, DistanceResult, MeshDistance)
from .cloud_surface import SURFACE_MODELS, CloudSurface

#: default coverage radius, in median scan-point spacings (clouds) ...
COVERAGE_SPACINGS = 3.0
#: ... or in median scan edge lengths (meshes)
COVERAGE_EDGES = 2.0
#: point clouds: a node's k-neighbourhood must be a patch, not a line (PCA in-plane
#: eigenvalue ratio; a half-disc beside a straight scan edge has about 0.4)
MIN_SPREAD = 0.05


@dataclass(frozen=True, eq=False)
class DeviationResult:
    """Deviation of a simulated mesh from a scanned surface.

    Statistics are over covered nodes and are relative to L̄ (δ/L̄), except ``lbar``
    and ``coverage_radius`` (mm).

    Attributes
    ----------
    delta : (n,) float
        δ per node (mm); NaN where the node is not covered by scan data.
    delta_rel : (n,) float
        δ/L̄ per node; NaN where not covered.
    covered : (n,) bool
    max, mean, rms, p95 : float
        Of δ/L̄ over covered nodes.
    hausdorff : float
        Symmetric Hausdorff distance / L̄ (max of both directed distances); NaN when the
        reverse direction was not computed (no ``reference_faces``).
    hausdorff_forward, hausdorff_reverse : float
        Directed maxima / L̄ (reference → scan, scan → reference).
    coverage : float
        Fraction of nodes covered.
    lbar : float
        L̄ (mm).
    coverage_radius : float
        Radius used for coverage (mm).
    surface_model : str
        ``"mesh"`` (exact) or the point-cloud model (``"quadric"``, ``"plane"``).
    closest : (n, 3) float
        Closest / foot point of each node on the scanned surface.
    reverse_delta : (m,) float or None
        Distance of each scan point to the simulated mesh (mm); NaN where excluded.
    n_nodes, n_covered, n_reverse : int
    warnings : tuple of str
    """

    delta: np.ndarray
    delta_rel: np.ndarray
    covered: np.ndarray
    max: float
    mean: float
    rms: float
    p95: float
    hausdorff: float
    hausdorff_forward: float
    hausdorff_reverse: float
    coverage: float
    lbar: float
    coverage_radius: float
    surface_model: str
    closest: np.ndarray
    reverse_delta: np.ndarray | None = None
    n_nodes: int = 0
    n_covered: int = 0
    n_reverse: int = 0
    warnings: tuple = field(default=())

    def summary(self) -> dict:
        """The JSON summary: statistics in δ/L̄ (``lbar``, ``coverage_radius_mm`` in mm)."""
        return {"lbar": self.lbar, "max": self.max, "mean": self.mean, "rms": self.rms,
                "p95": self.p95, "hausdorff": self.hausdorff,
                "hausdorff_forward": self.hausdorff_forward,
                "hausdorff_reverse": self.hausdorff_reverse, "coverage": self.coverage,
                "n_nodes": self.n_nodes, "n_covered": self.n_covered,
                "n_reverse": self.n_reverse, "coverage_radius_mm": self.coverage_radius,
                "surface_model": self.surface_model}


def boundary_vertex_mask(faces: np.ndarray, n_vertices: int):
    """Boundary edges (used by exactly one face) and their vertices.

    Returns
    -------
    edge_set : set-like sorted (k, 2) int array of boundary edges
    vertex_mask : (n_vertices,) bool
    """
    be = boundary_edges(faces)
    bkeys = be[:, 0] * np.int64(n_vertices) + be[:, 1]
    vmask = np.zeros(n_vertices, bool)
    vmask[be[:, 0]] = True
    vmask[be[:, 1]] = True
    return bkeys, vmask


def on_open_boundary(faces: np.ndarray, n_vertices: int, res: DistanceResult) -> np.ndarray:
    """Whether each closest point lies on the mesh's open boundary (edge or vertex)."""
    bkeys, vmask = boundary_vertex_mask(faces, n_vertices)
    f = faces[res.face]
    feat = res.feature
    out = np.zeros(len(feat), bool)
    for code, col in ((FEATURE_VERTEX_A, 0), (FEATURE_VERTEX_B, 1), (FEATURE_VERTEX_C, 2)):
        m = feat == code
        out[m] = vmask[f[m, col]]
    for code, (i, j) in ((FEATURE_EDGE_AB, (0, 1)), (FEATURE_EDGE_BC, (1, 2)), (FEATURE_EDGE_CA, (2, 0))):
        m = feat == code
        if m.any():
            a, b = np.sort(np.stack([f[m, i], f[m, j]], 1), axis=1).T
            out[m] = np.isin(a * np.int64(n_vertices) + b, bkeys)
    return out


def tangential_offset(points, res: DistanceResult, vertices, faces):
    """Tangential and normal components of ``points - closest`` relative to the closest face.

    Returns
    -------
    tangential : (n,) float
        Length of the component tangent to the face (the full offset for a degenerate face).
    normal : (n,) float
        Absolute normal component (``nan`` for a degenerate face).
    """
    r = points - res.closest
    n, area = face_normals_areas(vertices, faces[res.face])
    ok = area > 0
    rn = np.einsum("ij,ij->i", r, n)
    tang = np.linalg.norm(r - rn[:, None] * n, axis=1)
    tang[~ok] = np.linalg.norm(r[~ok], axis=1)
    rn = np.abs(rn)
    rn[~ok] = np.nan
    return tang, rn


def _as_surface(surface) -> Scan:
    if isinstance(surface, Scan):
        return surface
    if isinstance(surface, tuple) and len(surface) == 2:
        return Scan(points=surface[0], faces=surface[1])
    try:
        return Scan(points=surface)
    except InputError as exc:
        raise InputError(f"surface: expected a Scan, (points, faces) or (n, 3) points ({exc})") from None


def _median_edge(vertices, faces) -> float:
    e = np.concatenate([vertices[faces[:, 1]] - vertices[faces[:, 0]],
                        vertices[faces[:, 2]] - vertices[faces[:, 1]],
                        vertices[faces[:, 0]] - vertices[faces[:, 2]]])
    return float(np.median(np.linalg.norm(e, axis=1)))


def compute_deviation(nodes, surface, *, lbar, coverage_radius=None, reference_faces=None,
                      surface_model: str = "quadric", k: int = 20) -> DeviationResult:
    """Per-node deviation δ of simulated nodes from a (registered) scanned surface.

    Parameters
    ----------
    nodes : (n, 3) float
        Nodes of the simulated mesh (mm), in the scan's (registered) frame.
    surface : Scan, (points, faces) or (m, 3) points
        The registered scan (mm): a mesh (exact distances) or a point cloud (local
        surface model ``surface_model``).
    lbar : float
        L̄ (mm): the mean patch side length of the structure.
    coverage_radius : float, optional
        Coverage radius (mm). Default: ``COVERAGE_SPACINGS`` × the median scan point
        spacing for clouds, ``COVERAGE_EDGES`` × the median scan edge length for meshes.
    reference_faces : (f, 3) int, optional
        Triangles of the simulated mesh; enables the reverse direction and the
        symmetric Hausdorff distance.
    surface_model : {"quadric", "plane"}
        Point-cloud surface model (ignored for mesh scans).
    k : int
        Neighbours per local fit of the point-cloud model.

    Returns
    -------
    DeviationResult

    Notes
    -----
    The scan must be registered and cleaned first (``wovenscan.registration``):
    fixtures left in it (table, plates, clamps) are surfaces like any other, and nodes
    the scanner never saw would be measured against them.

    Raises
    ------
    InputError
        Bad arrays or parameters.
    DeviationError
        No node is covered by scan data (empty overlap: not registered, or cropped away).
    """
    X = as_points(nodes, "nodes")
    L = check_positive(lbar, "lbar")
    scan = _as_surface(surface)
    check_surface_points(scan.points, "scan", faces=scan.faces, error=DeviationError)
    check_choice(surface_model, SURFACE_MODELS, "surface_model")
    warns: list[str] = []
    notes: list[str] = []
    if scan.is_mesh:
        model = "mesh"
        delta, covered, closest, cr = _to_mesh(X, scan.points, scan.faces, coverage_radius,
                                               surface_model, k)
    else:
        model = surface_model
        delta, covered, closest, cr = _to_cloud(X, scan.points, coverage_radius, surface_model, k)
    scan_pts = scan.points
    n_cov = int(covered.sum())
    if n_cov == 0:
        raise DeviationError(
            f"empty overlap: none of the {len(X)} simulated nodes has scan data within "
            f"coverage_radius={cr:.4g} mm (is the scan registered to the reference, or "
            f"cropped away?)")
    delta[~covered] = np.nan
    rel = delta / L
    vals = rel[covered]
    fwd = float(vals.max())
    # reverse direction
    rev = None
    h_rev = float("nan")
    n_rev = 0
    if reference_faces is not None:
        rev, h_rev, n_rev = _reverse(X, reference_faces, scan_pts, cr, L, warns)
    else:
        notes.append("reverse direction not computed (no reference_faces): hausdorff is NaN")
    haus = max(fwd, h_rev) if np.isfinite(h_rev) else float("nan")
    coverage = n_cov / len(X)
    if coverage < 0.5:
        warns.append(f"low coverage: only {100 * coverage:.1f}% of the simulated nodes have scan "
                     f"data within {cr:.4g} mm: δ is reported only there (grey in the map); scan "
                     f"the missing regions or check the registration")
    for w in warns:
        warnings.warn(w, stacklevel=2)
    return DeviationResult(
        delta=delta, delta_rel=rel, covered=covered, max=fwd, mean=float(vals.mean()),
        rms=float(np.sqrt(np.mean(vals ** 2))), p95=float(np.percentile(vals, 95)),
        hausdorff=haus, hausdorff_forward=fwd, hausdorff_reverse=h_rev, coverage=coverage,
        lbar=L, coverage_radius=cr, surface_model=model, closest=closest, reverse_delta=rev,
        n_nodes=len(X), n_covered=n_cov, n_reverse=n_rev, warnings=tuple(warns + notes))


def _to_mesh(X, V, F, coverage_radius, surface_model, k):
    """δ of the nodes ``X`` to a mesh scan: exact distances, the local surface fit beside
    the scan's rim; returns delta, covered, closest points and the coverage radius."""
    if coverage_radius is None:
        coverage_radius = COVERAGE_EDGES * _median_edge(V, F)
    cr = check_positive(coverage_radius, "coverage_radius")
    res = MeshDistance(V, F).query(X)
    delta = res.distance.copy()
    at_rim = on_open_boundary(F, len(V), res)
    tang, nrm = tangential_offset(X, res, V, F)
    covered = ~(at_rim & (tang > cr))
    # nodes just beside a hole or the scan's edge: the distance to the rim would
    # count the tangential gap as deviation; the local surface fit of the scan's
    # vertices (the point-cloud model) extends the surface across the gap instead
    ext = at_rim & covered & (tang > 0)
    if ext.any():
        used = V[np.unique(F)]          # isolated vertices are not surface samples
        if len(used) >= k:
            delta[ext] = CloudSurface(used, model=surface_model, k=k).query(X[ext]).distance
        else:
            ok = ext & np.isfinite(nrm)
            delta[ok] = nrm[ok]
    return delta, covered, res.closest, cr


def _to_cloud(X, P, coverage_radius, surface_model, k):
    """δ of the nodes ``X`` to a point-cloud scan through its local surface model."""
    cloud = CloudSurface(P, model=surface_model, k=k)
    if coverage_radius is None:
        coverage_radius = COVERAGE_SPACINGS * cloud.spacing()
    cr = check_positive(coverage_radius, "coverage_radius")
    cres = cloud.query(X)
    delta = cres.distance.copy()
    covered = (cres.foot_gap <= cr) & (cres.spread >= MIN_SPREAD)
    return delta, covered, cres.foot, cr


def _reverse(X, reference_faces, scan_pts, cr, L, warns):
    """Scan points to the simulated mesh: distances (NaN beyond its rim), the reverse
    Hausdorff distance /L̄ and the number of scan points over the simulated surface."""
    RF = as_faces(reference_faces, len(X), "reference_faces")
    if len(RF) == 0:
        raise InputError("reference_faces: no triangles")
    rres = MeshDistance(X, RF).query(scan_pts)
    rim = on_open_boundary(RF, len(X), rres)
    rtang, rnrm = tangential_offset(scan_pts, rres, X, RF)
    beyond = rim & (rtang > cr)
    rev = rres.distance.copy()
    ext = rim & ~beyond & np.isfinite(rnrm) & (rtang > 0)
    rev[ext] = rnrm[ext]
    rev[beyond] = np.nan
    n_rev = int((~beyond).sum())
    h_rev = float("nan")
    if n_rev:
        h_rev = float(np.nanmax(rev) / L)
    else:
        warns.append("reverse direction: no scan point lies over the simulated surface")
    return rev, h_rev, n_rev
