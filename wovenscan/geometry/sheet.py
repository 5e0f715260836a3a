"""The solver-ready sheet mesh: the interface between geometry and the solver.

A :class:`SheetMesh` is a conforming triangle mesh of a woven (or continuous) sheet with

- a 3D embedding (``vertices``: an initial or solved shape, mm),
- its *rest metric*: every face's corner coordinates in the flat development of the
  patch it lies in (``face_uv``), so rest edge lengths and rest angles are exact even
  where the 3D embedding is not isometric (a cone, a saddle start),
- tags the solver needs to assign section properties: the patch of every face, the
  weave region of every face and the edges that lie on the lines between parallel
  ribbons (where only one ribbon layer carries bending), pins, the centre vertex.

Region codes (per face): :data:`REGION_GAP` (no material), :data:`REGION_SINGLE`
(one ribbon layer), :data:`REGION_OVERLAP` (two ribbons overlap). A continuous sheet
has every face :data:`REGION_OVERLAP` and no ribbon-line edges, with ``woven=False``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..materials import MYLAR_THICKNESS
from ..validation import as_faces, as_points

REGION_GAP = 0
REGION_SINGLE = 1
REGION_OVERLAP = 2


@dataclass(frozen=True, eq=False)
class SheetMesh:
    """Triangle mesh of a sheet with its flat rest metric and weave tags.

    Attributes
    ----------
    vertices : (n, 3) float
        3D positions, mm.
    faces : (m, 3) int
        Vertex indices, counter-clockwise in the development (normal = +w of the patch).
    face_uv : (m, 3, 2) float
        Development coordinates (mm) of each face's three corners.
    face_patch : (m,) int
        Patch index of each face (0..n_patches-1; -1 where not applicable).
    face_region : (m,) int
        One of ``REGION_GAP``, ``REGION_SINGLE``, ``REGION_OVERLAP``.
    ribbon_line_edges : (k, 2) int
        Sorted vertex pairs of mesh edges lying on a line between two parallel ribbons.
    centre : int
        Index of the centre vertex shared by all patches, or -1.
    pins : (p,) int
        Vertices where split pins (or extra local pins) sit.
    thickness : float
        Ribbon thickness t (mm); a continuous sheet has thickness 2t and ``woven=False``
        but ``thickness`` still records t.
    woven : bool
    lbar : float
        Mean patch side length L̄ (mm) of the structure.
    meta : dict
        Free-form description (topology, h, patch lengths, ...).
    face_ribbons : (m, 2) int or None
        Global ribbon ids covering each face, the ribbon on top first (plain-weave
        parity); -1 where no ribbon. ``meta["ribbons"]`` maps an id to its group and
        index. None for sheets built without ribbon bookkeeping.
    """

    vertices: np.ndarray
    faces: np.ndarray
    face_uv: np.ndarray
    face_patch: np.ndarray
    face_region: np.ndarray
    ribbon_line_edges: np.ndarray
    centre: int = -1
    pins: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    thickness: float = MYLAR_THICKNESS
    woven: bool = True
    lbar: float = float("nan")
    meta: dict = field(default_factory=dict)
    face_ribbons: np.ndarray | None = None

    def __post_init__(self):
        v = as_points(self.vertices, "SheetMesh.vertices")
        f = as_faces(self.faces, len(v), "SheetMesh.faces")
        m = len(f)
        uv = np.array(self.face_uv, dtype=np.float64).reshape(m, 3, 2)
        fp = np.array(self.face_patch, dtype=np.int64).reshape(m)
        fr = np.array(self.face_region, dtype=np.int64).reshape(m)
        rl = np.array(self.ribbon_line_edges, dtype=np.int64).reshape(-1, 2)
        rl = np.sort(rl, axis=1)
        pins = np.array(self.pins, dtype=np.int64).reshape(-1)
        for name, val in (("vertices", v), ("faces", f), ("face_uv", uv), ("face_patch", fp),
                          ("face_region", fr), ("ribbon_line_edges", rl), ("pins", pins)):
            object.__setattr__(self, name, val)
        if self.face_ribbons is not None:
            object.__setattr__(self, "face_ribbons",
                               np.array(self.face_ribbons, dtype=np.int64).reshape(m, 2))

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    def with_vertices(self, vertices) -> "SheetMesh":
        """Return a copy with a new 3D embedding (rest metric and tags unchanged)."""
        return replace(self, vertices=as_points(vertices, "vertices"))
