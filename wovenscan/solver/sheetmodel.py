"""Bar-and-hinge model of a woven or continuous sheet (effective section properties).

Effective section properties (DESIGN.md, paper Fig. 2e), with ribbon thickness t:

- stretching: Y = E·t_eff,axial with t_eff,axial = 2t for woven *and* continuous sheets
  (CST-coupled bars of thickness 2t on every face);
- bending, continuous: D = E(2t)³/(12(1−ν²)) everywhere;
- bending, woven: h = ∛2·t on faces where two ribbons overlap (D = ¼ of continuous),
  h = t on single-layer (and gap) faces and on the ``ribbon_line_edges`` (lines between
  parallel ribbons, D = ⅛ of continuous). A hinge takes the mean D of its two faces,
  or the ribbon-line value where its edge lies on a ribbon line;
- pins (woven, optional): split pins bond the layers locally, so hinges on edges
  touching a pin vertex get the continuous D.

Hinge rest angles are π (the rest metric is the flat development ``face_uv`` of each
patch, and ribbons continue straight across seams); bar rest lengths come from
``face_uv``.
"""

from __future__ import annotations

import numpy as np

from ..errors import SolverError
from ..geometry.sheet import REGION_OVERLAP, SheetMesh
from .model import Model, bending_modulus, coerce_material, model_from_mesh


def sheet_model(sheet: SheetMesh, *, material=None, woven: bool | None = None, strain: str = "engineering",
                hinge_law: str = "linear", pins: bool = True, x=None, bending: str = "plate") -> Model:
    """Build the calibrated model of a :class:`SheetMesh`.

    Parameters
    ----------
    sheet : SheetMesh
    material : SectionMaterial, object with ``E``/``nu``, dict or None (Mylar)
    woven : bool or None
        Override ``sheet.woven`` (e.g. the continuous counterpart of a woven mesh).
    strain : {"engineering", "green"}
        Edge strain measure of the membrane.
    hinge_law : {"linear", "enhanced"}
    pins : bool
        Stiffen hinges at pin vertices (woven only).
    x : (n, 3) float, optional
        Reference coordinates (default ``sheet.vertices``).
    """
    if not isinstance(sheet, SheetMesh):
        raise SolverError(f"sheet: expected a SheetMesh, got {type(sheet).__name__}")
    mat = coerce_material(material)
    E, nu = mat.E, mat.nu
    t = float(sheet.thickness)
    if not np.isfinite(t) or t <= 0:
        raise SolverError(f"sheet.thickness: must be a positive ribbon thickness (mm), got {t!r}")
    woven = sheet.woven if woven is None else bool(woven)
    m = sheet.n_faces
    if m == 0:
        raise SolverError("sheet: the mesh has no faces")
    h_mem = 2.0 * t
    D_cont = float(bending_modulus(E, nu, 2.0 * t))
    D_overlap = float(bending_modulus(E, nu, np.cbrt(2.0) * t))
    D_single = float(bending_modulus(E, nu, t))
    if woven:
        D_face = np.where(sheet.face_region == REGION_OVERLAP, D_overlap, D_single)
    else:
        D_face = np.full(m, D_cont)
    rl = sheet.ribbon_line_edges
    pin_nodes = sheet.pins if pins else np.zeros(0, np.int64)

    def override(edges, De):
        if not woven:
            return De
        De = De.copy()
        n = sheet.n_vertices
        if len(rl):
            key = edges[:, 0] * n + edges[:, 1]
            on = np.isin(key, rl[:, 0] * n + rl[:, 1])
            De[on] = D_single
        if len(pin_nodes):
            at_pin = np.isin(edges, pin_nodes).any(1)
            De[at_pin] = D_cont
        return De

    x0 = sheet.vertices if x is None else x
    meta = {"woven": woven, "t": t, "t_membrane": h_mem, "D_continuous": D_cont, "D_overlap": D_overlap,
            "D_single": D_single, "pins": int(len(pin_nodes)), "lbar": float(sheet.lbar)}
    return model_from_mesh(x0, sheet.faces, sheet.face_uv, E=E, nu=nu, h_membrane=h_mem, D_face=D_face,
                           D_edge_override=override, strain=strain, hinge_law=hinge_law, meta=meta,
                           bending=bending)
