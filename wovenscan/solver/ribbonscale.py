"""The paper's ribbon-scale N5B8 model of a corner: one quad panel per ribbon crossing.

Tu & Filipov simulate their corners with a bar-and-hinge model whose panels are the
ribbon crossings (13 mm squares for the prototypes), without pins. This module builds
that discretisation as a named alternative to the refined triangle model
(``linear_stiffness(..., model="n5b8-ribbon")``, ``wovenscan simulate stiffness
--model n5b8-ribbon``):

- mesh: :func:`ribbon_scale_sheet` -- :func:`~wovenscan.geometry.mesh.corner_quad_mesh`
  on the grid of ribbon edges only (one panel per crossing, a centre node per panel);
- elements and calibration: MERLIN2's N5B8 (:func:`~wovenscan.solver.inputs.merlin_n5b8`,
  Liu & Paulino 2018) with the effective section (DESIGN.md): bars of thickness
  t_eff,axial = 2t, panel bending (the spoke hinges) with h = ∛2·t (two ribbons overlap
  in every crossing) and fold hinges on the panel edges -- the lines between parallel
  ribbons and the seams, where one layer is cut -- with h = t; the panel hinges take the
  linear law (MERLIN2's super-linear one has no stiffness at a flat panel). The continuous
  counterpart uses its thickness (:func:`~wovenscan.solver.sheetmodel.continuous_thickness`)
  everywhere.
- rest metric: bar rest lengths from the flat development of every panel, all hinge
  rest angles π (ribbons straight across lines and seams); the calibration reads the
  panel geometry of the exactly isometric folded embedding where one exists (n = 3..6).
"""

from __future__ import annotations

import time

import numpy as np

from ..errors import SolverError
from ..geometry.sheet import SheetMesh
from ..tolerances import TOL
from .model import BarSet, HingeSet, Model, coerce_material
from .sheetmodel import WovenSection, continuous_thickness

MODEL_NAME = "n5b8-ribbon"


def ribbon_scale_sheet(n, *, woven: bool = True, **kwargs) -> SheetMesh:
    """Ribbon-scale N5B8 mesh of a Bi_n corner: one panel per ribbon crossing.

    ``kwargs`` go to :func:`~wovenscan.geometry.mesh.corner_quad_mesh` (patch lengths,
    ribbons, embedding); ``h`` defaults to the widest ribbon so that every crossing is
    one panel.
    """
    from ..geometry import corner_quad_mesh
    from ..geometry.corner import Corner

    corner = n if isinstance(n, Corner) else Corner.build(n, patch_lengths=kwargs.pop("patch_lengths", None),
                                                          ribbons=kwargs.pop("ribbons", None), woven=woven)
    h = kwargs.pop("h", max(g.width for g in corner.groups))
    return corner_quad_mesh(corner, h=h, woven=woven, centrelines=False, **kwargs)


def _panels(sheet: SheetMesh):
    P = sheet.meta.get("n5b8") if isinstance(sheet.meta, dict) else None
    if P is None:
        raise SolverError("sheet: the n5b8-ribbon model needs an N5B8 corner mesh (corner_quad_mesh / "
                          "ribbon_scale_sheet) with meta['n5b8']")
    return np.asarray(P["panels"], np.int64), np.asarray(P["panel_centres"], np.int64), np.asarray(P["panel_uv"])


def _calibration_nodes(sheet: SheetMesh, n_grid: int) -> np.ndarray:
    from ..geometry.mesh import _FOLDED, _folded_points

    meta = sheet.meta
    n = int(meta.get("n", 0))
    if n in _FOLDED and "vertex_uv" in meta:
        return _folded_points(n, np.asarray(meta["vertex_patch"])[:n_grid], np.asarray(meta["vertex_uv"])[:n_grid])
    return sheet.vertices[:n_grid]


def _rest_lengths(bars, q, cid, quv, n_all):
    """Development length of every bar (panel edges and spokes) from the panel frames."""
    cuv = quv.mean(axis=1)
    nxt = [1, 2, 3, 0]
    a = np.concatenate([q.ravel(), q.ravel()])
    b = np.concatenate([q[:, nxt].ravel(), np.repeat(cid, 4)])
    L = np.concatenate([np.linalg.norm(quv[:, nxt] - quv, axis=2).ravel(),
                        np.linalg.norm(quv - cuv[:, None], axis=2).ravel()])
    key = np.minimum(a, b) * n_all + np.maximum(a, b)
    uk, first = np.unique(key, return_index=True)
    bk = bars.min(1) * n_all + bars.max(1)
    pos = np.searchsorted(uk, bk)
    if np.any(pos >= len(uk)) or np.any(uk[np.minimum(pos, len(uk) - 1)] != bk):
        raise SolverError("n5b8-ribbon: a bar is neither a panel edge nor a spoke")
    return L[first[pos]]


def n5b8_ribbon_model(sheet: SheetMesh, *, material=None, woven: bool | None = None, section=None) -> Model:
    """Calibrated ribbon-scale N5B8 model of ``sheet`` (module docstring).

    The model's nodes are the sheet's vertices (grid nodes, then one centre per panel,
    in the sheet's order); ``x0`` is the sheet's embedding.
    """
    from .inputs import merlin_n5b8

    mat = coerce_material(material)
    sec = WovenSection.coerce(section)
    woven = sheet.woven if woven is None else bool(woven)
    q, cid, quv = _panels(sheet)
    n_grid = sheet.n_vertices - len(q)
    if not np.array_equal(cid, n_grid + np.arange(len(q))):
        raise SolverError("n5b8-ribbon: panel centres must follow the grid vertices in panel order")
    t = float(sheet.thickness)
    if woven:
        ts = {"bars": 2.0 * t, "bend": np.cbrt(2.0) * t, "fold": t}
        rule = "woven: bars 2t, panel bending cbrt(2) t, folds t"
    else:
        hc, rule = continuous_thickness(t, sec.continuous)
        ts = {"bars": hc, "bend": hc, "fold": hc}
    X = _calibration_nodes(sheet, n_grid)
    parts = {k: merlin_n5b8(X, list(q), E=mat.E, nu=mat.nu, t=v) for k, v in ts.items()}
    mb, mh, mf = parts["bars"], parts["bend"], parts["fold"]
    Nb = len(mb.meta["merlin"]["bend"])
    L = _rest_lengths(mb.bars.nodes, q, cid, quv, sheet.n_vertices)
    bars = BarSet(mb.bars.nodes, L, mat.E * mb.bars.area * L, mb.bars.area, "green", "ogden")
    k = np.concatenate([mh.hinges.k[:Nb], mf.hinges.k[Nb:]])
    hg = mb.hinges
    # panel bending with the linear law: MERLIN2's super-linear law has a zero tangent at
    # Δθ = 0 (floored at 0.001 k), which turns every flat panel of the self-morphed state
    # into a near-mechanism for the linear analysis that K_0 is
    law = np.where(hg.kind == 0, 0, hg.law)
    hinges = HingeSet(hg.nodes, np.full(len(hg.nodes), np.pi), k, law=law, theta1=hg.theta1,
                      theta2=hg.theta2, kind=hg.kind)
    meta = {"model": MODEL_NAME, "woven": woven, "t": t, "thicknesses": ts, "section_rule": rule,
            "E": mat.E, "nu": mat.nu, "n_panels": int(len(q)), "Ls": mb.meta["Ls"], "pins": 0,
            "lbar": float(sheet.lbar)}
    if not woven:
        meta.update({"continuous_thickness": ts["bars"], "continuous_thickness_rule": rule})
    return Model(sheet.vertices, bars=bars, hinges=hinges, meta=meta)


def _starts(sheet: SheetMesh):
    """Start shapes: the sheet's embedding and, for n = 3..6, the exactly isometric
    folded one (the coarse panels make the rest state fold sharply near the centre, and
    a start on the far side of that fold can end in a crumpled local minimum: Bi3 woven
    from the cone start 24.3 N·mm, from the folded start 2.1 N·mm)."""
    from ..geometry.mesh import _FOLDED, _folded_points

    out = [("embedding", sheet.vertices)]
    meta = sheet.meta
    n = int(meta.get("n", 0))
    if n in _FOLDED and "vertex_uv" in meta and len(meta["vertex_uv"]) == sheet.n_vertices:
        out.append(("folded", _folded_points(n, np.asarray(meta["vertex_patch"]), np.asarray(meta["vertex_uv"]))))
    return out


def n5b8_ribbon_rest(sheet: SheetMesh, model: Model, *, tol=TOL, max_iter: int = 1000):
    """Self-morphed rest shape of the ribbon-scale model (3-2-1 supports), the lowest-
    energy converged state over the starts of :func:`_starts`, as a
    :class:`~wovenscan.solver.corner_analysis.RestShapeResult` (``candidates`` lists every start)."""
    from .corner_analysis import RestShapeResult, supports_321
    from .solve import make_supports, minimize_energy

    t0 = time.perf_counter()
    best, candidates = None, []
    for label, X in _starts(sheet):
        m = model.with_x0(X)
        clamp, fix, text = supports_321(X, sheet.centre)
        res = minimize_energy(m, make_supports(m.n_nodes, clamp=clamp, fix=fix), tol=tol, max_iter=max_iter)
        candidates.append({"label": label, "energy": res.energy, "converged": res.converged,
                           "iterations": res.iterations, "reason": res.reason})
        if best is None or (res.converged, -res.energy) > (best[0].converged, -best[0].energy):
            best = (res, text, label)
    res, text, label = best
    l_rest = model.bars.rest
    l_now = np.linalg.norm(res.x[model.bars.nodes[:, 0]] - res.x[model.bars.nodes[:, 1]], axis=1)
    strain = float(np.max(np.abs(l_now - l_rest) / l_rest))
    return RestShapeResult(sheet=sheet.with_vertices(res.x), energy=res.energy, energy_parts=res.energy_parts,
                           iterations=res.iterations,
                           residual=float(res.residual_history[-1]) if res.residual_history else float("nan"),
                           max_seam_gap=0.0, max_seam_strain=float("nan"), max_edge_strain=strain,
                           converged=res.converged, reason=f"{res.reason} (start: {label})", supports=text,
                           candidates=candidates, lbar=float(sheet.lbar), time_s=time.perf_counter() - t0)
