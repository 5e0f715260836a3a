"""Summary statistics of a scan (what ``wovenscan info`` prints)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..primitives import face_areas
from ..tolerances import TOL
from .scan import Scan


@dataclass(frozen=True)
class MeshTopology:
    """Edge-based topology of a triangle mesh.

    Attributes
    ----------
    n_edges : int
        Distinct undirected edges.
    boundary_edges : int
        Edges used by exactly one face.
    nonmanifold_edges : int
        Edges used by more than two faces.
    watertight : bool
        Every edge is used by exactly two faces (closed, edge-manifold).
    consistently_oriented : bool
        No directed edge is used twice (neighbouring faces agree on orientation).
    components : int
        Connected components of the face graph's vertices (referenced vertices only).
    euler_characteristic : int
        V - E + F over referenced vertices.
    """

    n_edges: int
    boundary_edges: int
    nonmanifold_edges: int
    watertight: bool
    consistently_oriented: bool
    components: int
    euler_characteristic: int


def mesh_topology(faces: np.ndarray, n_vertices: int) -> MeshTopology:
    """Edge-manifold / watertightness check of ``faces (m, 3)`` with numpy.

    Degenerate faces (a repeated index) contribute their distinct edges only.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = np.asarray(faces, dtype=np.int64)
    d = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    d = d[d[:, 0] != d[:, 1]]
    und = np.sort(d, axis=1)
    key = und[:, 0] * np.int64(n_vertices) + und[:, 1]
    _, counts = np.unique(key, return_counts=True)
    dkey = d[:, 0] * np.int64(n_vertices) + d[:, 1]
    _, dcounts = np.unique(dkey, return_counts=True)
    used = np.unique(f)
    adj = coo_matrix((np.ones(len(d)), (d[:, 0], d[:, 1])), shape=(n_vertices, n_vertices))
    ncomp, labels = connected_components(adj, directed=False)
    comps = len(np.unique(labels[used])) if used.size else 0
    return MeshTopology(
        n_edges=int(len(counts)),
        boundary_edges=int((counts == 1).sum()),
        nonmanifold_edges=int((counts > 2).sum()),
        watertight=bool(len(counts) > 0 and np.all(counts == 2)),
        consistently_oriented=bool(np.all(dcounts == 1)),
        components=int(comps),
        euler_characteristic=int(used.size - len(counts) + len(f)),
    )


def duplicate_vertices(points: np.ndarray, tol: float) -> int:
    """Number of points that lie within ``tol`` of a point with a lower index."""
    if tol <= 0:
        return int(len(points) - len(np.unique(points, axis=0)))
    from scipy.spatial import cKDTree

    pairs = cKDTree(points).query_pairs(tol, output_type="ndarray")
    return int(len(np.unique(pairs.max(axis=1)))) if len(pairs) else 0


@dataclass(frozen=True)
class ScanInfo:
    """What ``wovenscan info`` reports; lengths in mm."""

    file: str
    kind: str
    n_points: int
    n_faces: int
    bounds_min: list
    bounds_max: list
    extent: list
    diagonal: float
    unit: str
    unit_guessed: bool
    has_normals: bool
    has_colors: bool
    scalars: list
    duplicate_vertices: int
    duplicate_tolerance: float
    degenerate_faces: int = 0
    unreferenced_vertices: int = 0
    area: float | None = None
    topology: MeshTopology | None = None
    content_hash: str = ""
    warnings: list = field(default_factory=list)

    def as_dict(self) -> dict:
        d = asdict(self)
        d["units"] = {"lengths": "mm", "area": "mm^2"}
        return d


def scan_info(scan: Scan, *, merge_rtol: float | None = None) -> ScanInfo:
    """Counts, bounding box, topology and defects of ``scan``.

    Parameters
    ----------
    scan : Scan
    merge_rtol : float, optional
        Vertices closer than ``merge_rtol * diagonal`` count as duplicates; faces whose area
        is below ``(merge_rtol * diagonal)**2`` (or with a repeated vertex) as degenerate.
        Default :attr:`Tolerances.merge_rtol`.
    """
    rtol = TOL.merge_rtol if merge_rtol is None else float(merge_rtol)
    pts = scan.points
    lo, hi = pts.min(0), pts.max(0)
    diag = float(np.linalg.norm(hi - lo))
    tol = rtol * diag
    degenerate = unref = 0
    area = topo = None
    if scan.is_mesh:
        f = scan.faces
        areas = face_areas(pts, f)
        repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
        degenerate = int((repeated | (areas <= tol * tol)).sum())
        area = float(areas.sum())
        unref = int(len(pts) - len(np.unique(f)))
        topo = mesh_topology(f, len(pts))
    return ScanInfo(
        file=str(scan.source) if scan.source else "",
        kind="mesh" if scan.is_mesh else "point cloud",
        n_points=scan.n_points, n_faces=scan.n_faces,
        bounds_min=lo.tolist(), bounds_max=hi.tolist(), extent=(hi - lo).tolist(), diagonal=diag,
        unit=scan.unit, unit_guessed=scan.unit_guessed,
        has_normals=scan.normals is not None, has_colors=scan.colors is not None,
        scalars=list(scan.scalars), duplicate_vertices=duplicate_vertices(pts, tol),
        duplicate_tolerance=tol, degenerate_faces=degenerate, unreferenced_vertices=unref,
        area=area, topology=topo, content_hash=scan.content_hash, warnings=list(scan.warnings),
    )
