"""JSON-ready summaries of sheet meshes (used by the CLI and the pipeline)."""

from __future__ import annotations

import math

import numpy as np

from .mesh import uv_areas
from .sheet import SheetMesh


def angle_sums(sheet: SheetMesh) -> np.ndarray:
    """``(n,)`` sum of the rest (development) angles of the faces around every vertex."""
    uv = sheet.face_uv
    ang = np.empty((len(uv), 3))
    for c in range(3):
        a = uv[:, (c + 1) % 3] - uv[:, c]
        b = uv[:, (c + 2) % 3] - uv[:, c]
        ang[:, c] = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.sum(a * b, axis=1))
    s = np.zeros(sheet.n_vertices)
    np.add.at(s, sheet.faces.ravel(), ang.ravel())
    return s


def sheet_summary(sheet: SheetMesh) -> dict:
    """n / name, L_bar, patch lengths, node and element counts, region areas, checks."""
    m = sheet.meta
    area = uv_areas(sheet.face_uv)
    out = {
        "kind": m.get("kind"),
        "name": m.get("topology", m.get("name")),
        "woven": sheet.woven,
        "h": m.get("h"),
        "element": m.get("element", "tri"),
        "lbar": sheet.lbar,
        "thickness": sheet.thickness,
        "shell_thickness": sheet.thickness if sheet.woven else 2 * sheet.thickness,
        "n_nodes": sheet.n_vertices,
        "n_elements": sheet.n_faces,
        "n_pins": int(len(sheet.pins)),
        "n_ribbon_line_edges": int(len(sheet.ribbon_line_edges)),
        "face_counts": m.get("face_counts"),
        "region_areas": m.get("region_areas"),
        "total_area": float(area.sum()),
        "units": {"length": "mm", "area": "mm^2", "angle": "deg"},
    }
    if m.get("kind") == "corner":
        sums = angle_sums(sheet)
        out.update({
            "n": m["n"], "patch_lengths": m["patch_lengths"], "seam_lengths": m["seam_lengths"],
            "centre_angle_sum_deg": math.degrees(float(sums[sheet.centre])),
            "centre_angle_defect_deg": math.degrees(2 * math.pi - float(sums[sheet.centre])),
            "embedding": m.get("embedding"),
        })
    else:
        out.update({"n_units": m.get("n_units"), "units_detail": m.get("units"),
                    "n_joints": len(m.get("joints", [])), "start_max_strain": m.get("start_max_strain")})
    return out
