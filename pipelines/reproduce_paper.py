#!/usr/bin/env python
"""Reproduce the paper's simulated results from first principles, with mesh convergence.

Run::

    .venv/bin/python pipelines/reproduce_paper.py [--quick] [--out pipelines/results]
                                                  [--only 1,2,3,...]

Every quantity is computed with the bundled geometry (:mod:`wovenscan.geometry`) and
bar-and-hinge solver (:mod:`wovenscan.solver`) at a sequence of halving mesh sizes
``h`` and reported at the finest one with a Richardson estimate of its discretisation
error (see :func:`richardson`). Nothing is tuned to the paper's numbers: the geometry
is the paper's (five 13 mm Mylar ribbons per group, 65 mm patch sides, t = 0.1905 mm,
E = 4.9 GPa, nu = 0.38), the section properties are DESIGN.md's effective ones.

Outputs under ``--out``: ``paper_table.csv``, ``paper_table.md`` (the table
quantity | paper | wovenscan | mesh h used | estimated discretisation error, with the
notes and the boundary conditions used), ``paper_convergence.csv`` (every level),
``paper_rest_shapes.png``, ``paper_convergence.png``, ``paper_sensitivity.png``,
``paper_details.json``.

Mesh sizes: the corner meshes are ribbon-aligned (every ribbon edge and centreline is
a grid line), so with 13 mm ribbons the coarsest grid has 6.5 mm cells and any h >= 6.5
gives the same mesh; the levels are therefore h = 6.5, 3.25 (quick) and 6.5, 3.25,
1.625 (full).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
import traceback
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

from wovenscan.geometry import assembly_mesh, corner_mesh  # noqa: E402
from wovenscan.geometry.ribbons import DEFAULT_PIN_RADIUS  # noqa: E402
from wovenscan.solver import (distributed_load, linear_solve, linear_stiffness,  # noqa: E402
                              make_supports, nodal_load, rest_shape, sheet_model)

MYLAR = {"E": 4900.0, "nu": 0.38}
#: moduli of the paper's other materials (typical handbook values; the paper does not
#: list them): birch plywood/veneer ~ 10 GPa along the grain, stainless steel 193 GPa
MATERIALS = {"Mylar": (4900.0, 0.38), "wood": (10000.0, 0.30), "steel": (193000.0, 0.29)}


# ================================================================== convergence helpers
def richardson(hs, values, *, assumed_order: float = 1.0) -> dict:
    """Richardson estimate of the discretisation error of the finest level.

    ``Q(h) = Q* + C h^p``: with levels h_k = h_0 / 2^k the last difference
    ``d = Q(h_{-2}) - Q(h_{-1})`` gives the error of the finest level
    ``e = |d| / (2^p - 1)``. With three or more levels the observed order
    ``p = log2(d_{-2} / d_{-1})`` is used when both differences have the same sign and
    it lies in [0.5, 4]; otherwise (two levels, or non-monotone convergence) the
    conservative ``assumed_order`` (1) is used and, for non-monotone sequences, the
    error is the larger of the last two differences.

    Returns
    -------
    dict
        ``value`` (finest), ``error`` (estimated |Q(h_fine) - Q*|), ``order``,
        ``order_source`` ("observed", "assumed" or "non-monotone"), ``extrapolated``,
        ``h`` (finest), ``levels`` [(h, Q)].
    """
    hs = [float(h) for h in hs]
    v = [float(x) for x in values]
    out = {"h": hs[-1], "value": v[-1], "levels": list(zip(hs, v))}
    if len(v) < 2 or not all(math.isfinite(x) for x in v):
        out.update(error=float("nan"), order=float("nan"), order_source="single level",
                   extrapolated=float("nan"))
        return out
    d2 = v[-2] - v[-1]
    p, src = assumed_order, "assumed"
    err = None
    if len(v) >= 3:
        d1 = v[-3] - v[-2]
        if d1 * d2 > 0 and abs(d2) > 0:
            p_obs = math.log2(d1 / d2)
            if 0.5 <= p_obs <= 4.0:
                p, src = p_obs, "observed"
        elif d1 * d2 < 0:
            src = "non-monotone"
            err = max(abs(d1), abs(d2))
    if err is None:
        err = abs(d2) / (2.0 ** p - 1.0)
    out.update(error=float(err), order=float(p), order_source=src,
               extrapolated=float(v[-1] - d2 / (2.0 ** p - 1.0)))
    return out


# ================================================================== shape measures
def vertex_normals(x, faces):
    cr = np.cross(x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]])
    nrm = np.zeros_like(x)
    for c in range(3):
        np.add.at(nrm, faces[:, c], cr)
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    return nrm / np.where(ln > 0, ln, 1.0)


def centre_angle_sum(x, faces, centre) -> float:
    """Sum (deg) of the 3D corner angles of the faces at ``centre`` (the sector angle
    of the solved shape; 360 minus it is the concentrated angle defect)."""
    f = faces[(faces == centre).any(1)]
    k = np.argmax(f == centre, axis=1)
    a = x[f[np.arange(len(f)), k]]
    b = x[f[np.arange(len(f)), (k + 1) % 3]]
    c = x[f[np.arange(len(f)), (k + 2) % 3]]
    u, w = b - a, c - a
    cosang = np.einsum("ij,ij->i", u, w) / (np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1))
    return float(np.degrees(np.arccos(np.clip(cosang, -1, 1))).sum())


def corner_axis(sheet, x) -> np.ndarray:
    """Axis of a corner: centre -> centroid of the far patch corners (cones, n < 4), else
    the centre's vertex normal (flat and saddle-like corners)."""
    n = int(sheet.meta["n"])
    c = x[sheet.centre]
    if n < 4:
        far = np.asarray(sheet.meta["patch_far_corners"])
        d = x[far].mean(0) - c
    else:
        d = vertex_normals(x, sheet.faces)[sheet.centre]
    return d / np.linalg.norm(d)


def local_frame(axis):
    a = np.asarray(axis, float)
    t = np.eye(3)[np.argmin(np.abs(a))]
    e1 = np.cross(a, t)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    return e1, e2, a


def quadric_gaussian_curvature(x, centre, axis, radius) -> float:
    """Gaussian curvature of the least-squares quadric z = a x^2 + b xy + c y^2 + d x +
    e y + f fitted to the vertices within ``radius`` of ``centre`` (the centre vertex
    itself excluded), z along ``axis``: K = (4ac - b^2)/(1 + d^2 + e^2)^2 at the origin.
    A smoothed, finite-patch reading of the curvature *away from* the singular centre."""
    e1, e2, a = local_frame(axis)
    r = x - x[centre]
    dist = np.linalg.norm(r, axis=1)
    sel = (dist > 1e-9) & (dist <= radius)
    p, q, z = r[sel] @ e1, r[sel] @ e2, r[sel] @ a
    A = np.stack([p * p, p * q, q * q, p, q, np.ones_like(p)], axis=1)
    co, *_ = np.linalg.lstsq(A, z, rcond=None)
    aa, bb, cc, dd, ee, _ = co
    return float((4 * aa * cc - bb * bb) / (1 + dd * dd + ee * ee) ** 2)


def height_width(x, axis):
    """(height along ``axis``, width = largest in-plane extent (principal axes))."""
    e1, e2, a = local_frame(axis)
    hgt = float(np.ptp(x @ a))
    P = np.stack([x @ e1, x @ e2], axis=1)
    P = P - P.mean(0)
    _, _, vt = np.linalg.svd(P, full_matrices=False)
    w = float(max(np.ptp(P @ vt[0]), np.ptp(P @ vt[1])))
    return hgt, w


def wave_number(sheet, x, axis, kmax: int = 5) -> tuple[int, float]:
    """Number of waves of the height around the centre: dominant Fourier mode k of the
    height along ``axis`` versus azimuth, for vertices at development radius
    0.4..0.8 L-bar. Returns (k, dominance = |c_k| / sum |c_j|)."""
    r_dev = np.asarray(sheet.meta["vertex_r"])
    L = float(sheet.lbar)
    sel = (r_dev > 0.4 * L) & (r_dev < 0.8 * L)
    e1, e2, a = local_frame(axis)
    rr = x[sel] - x[sheet.centre]
    z = rr @ a
    z = z - z.mean()
    phi = np.arctan2(rr @ e2, rr @ e1)
    amps = np.array([abs(np.mean(z * np.exp(-1j * k * phi))) for k in range(1, kmax + 1)])
    k = int(np.argmax(amps)) + 1
    return k, float(amps[k - 1] / max(amps.sum(), 1e-300))


# ================================================================== item 1: rest shapes
def rest_item(n: int, h: float, *, modes: bool) -> dict:
    """Rest shape of woven Bi_n at mesh size h (and, for n > 4, a mode search: the
    solver's multi-start with k = 2, 3, 4-wave saddle starts, each to convergence)."""
    t0 = time.perf_counter()
    sheet = corner_mesh(n, h=h)
    r = rest_shape(sheet, n_starts=1, waves=(2, 3, 4) if (n > 4 and modes) else None)
    out = {"n": n, "h": h, "n_vertices": sheet.n_vertices, "lbar": float(sheet.lbar)}
    mode_rows = [{"start": c["label"], "energy": float(c["energy"]), "converged": bool(c["converged"]),
                  "waves": int(c["waves"]), "iterations": int(c["iterations"]), "reason": c["reason"]}
                 for c in r.candidates]
    x = r.sheet.vertices
    ax = corner_axis(r.sheet, x)
    hgt, wid = height_width(x, ax)
    K = quadric_gaussian_curvature(x, sheet.centre, ax, 0.5 * sheet.lbar)
    kept = r.modes[0] if r.modes else {"waves": wave_number(r.sheet, x, ax)[0] if n > 4 else 0,
                                       "starts": [mode_rows[0]["start"]]}
    out.update({
        "converged": bool(r.converged), "reason": r.reason, "energy": float(r.energy),
        "max_edge_strain": float(r.max_edge_strain),
        "sector_angle_deg": centre_angle_sum(x, sheet.faces, sheet.centre),
        "K_fit_L2": K * float(sheet.lbar) ** 2,
        "height_over_width": hgt / wid, "height": hgt, "width": wid,
        "mode_start": "/".join(kept["starts"]), "waves": int(kept["waves"]) if n > 4 else 0,
        "modes": mode_rows, "distinct_modes": r.modes,
        "vertices": x, "faces": sheet.faces, "axis": ax, "time_s": time.perf_counter() - t0,
    })
    if n > 4 and modes:
        out["energy_margin_rel"] = float(r.energy_margin)
        out["wave_margin_rel"] = float(r.wave_margin)
    return out


# ================================================================== item 2/3: stiffness
def disc_load_stiffness(sheet, rest, *, material=None, woven=None, radius=None, direction=None,
                        section=None) -> dict:
    """Axial K_0 with the unit load spread uniformly over a small disc around the centre.

    ``linear_stiffness(load="axial", load_model="point", support_radius=0)`` puts P = 1 N
    on the single centre node (and clamps the far corner vertices alone). A point force on a membrane has a logarithmically divergent displacement, so
    that K_0 decreases without limit under refinement (~ 1/log(1/h)); it is a property of
    the mesh, not of the corner. Here the same supports (the n outer patch corners
    clamped) and direction (centre -> centroid of the clamped corners) are used, but the
    load is a uniform traction over the faces within ``radius`` (default L-bar/5 = 13 mm,
    one ribbon width) of the centre, and K_0 = P^2 / (f . u) (P over the load-weighted
    mean displacement), which converges in h.
    """
    x = rest.sheet.vertices
    far = np.asarray(sheet.meta["patch_far_corners"])
    if direction is None:
        d = x[far].mean(0) - x[sheet.centre]
        d = d / np.linalg.norm(d)
    else:
        d = np.asarray(direction, float)
    r0 = 0.2 * float(sheet.lbar) if radius is None else float(radius)
    dist = np.linalg.norm(x - x[sheet.centre], axis=1)
    inside = (dist[sheet.faces] <= r0 * (1 + 1e-9)).all(1)
    if not inside.any():  # disc smaller than the first ring of faces: load that ring
        inside = (sheet.faces == sheet.centre).any(1)
    faces = sheet.faces[inside]
    area = 0.5 * np.linalg.norm(np.cross(x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]]),
                                axis=1).sum()
    f = distributed_load(x, faces, traction=d / area)
    model = sheet_model(sheet, material=material, woven=woven, x=x, section=section)
    lin = linear_solve(model, make_supports(len(x), clamp=far), f)
    return {"k0": 1.0 / float(f @ lin.u), "e_stretch": float(lin.e_stretch),
            "bc": f"clamped (x, y, z fixed) at the {len(far)} outer patch corners; 1 N uniform traction over the "
                  f"{len(faces)} faces within {r0:g} mm of the centre along the axis (centre -> centroid of "
                  f"the clamped corners); K = P^2 / (f . u)"}


def corner_stiffness(n: int, h: float, *, woven: bool, loads=("axial", "bending"), material=None,
                     ribbons=None, extra_pins=0, seed: int = 0, section=None) -> dict:
    """Linear K_0 of Bi_n about its rest shape (one start from the geometry's embedding:
    the multi-start mode search is item 1's; Bi5/Bi6 K_0 depends on the saddle reached,
    see the discussion)."""
    t0 = time.perf_counter()
    sheet = corner_mesh(n, h=h, woven=woven, ribbons=ribbons, extra_pins=extra_pins, seed=seed)
    rest = rest_shape(sheet, material=material, n_starts=1, section=section)
    out = {"n": n, "h": h, "woven": woven, "rest_converged": bool(rest.converged),
           "rest_reason": rest.reason, "n_vertices": sheet.n_vertices, "pins": int(len(sheet.pins))}
    for load in loads:
        # point load on point supports (explicit: the solver's axial default became a disc load
        # with clamped jaws, reported separately as "axial_jaws")
        k = linear_stiffness(sheet, load=load, material=material, rest=rest, load_model="point",
                             support_radius=0.0, section=section)
        out[load] = {"k0": float(k.k0), "e_stretch": float(k.e_stretch), "bc": k.boundary_conditions}
        if load == "axial":
            out["axial_disc"] = disc_load_stiffness(sheet, rest, material=material, woven=woven,
                                                    direction=k.direction, section=section)
            kj = linear_stiffness(sheet, load="axial", material=material, rest=rest, section=section)
            out["axial_jaws"] = {"k0": float(kj.k0), "e_stretch": float(kj.e_stretch),
                                 "bc": "solver default: " + kj.boundary_conditions}
    out["time_s"] = time.perf_counter() - t0
    return out


def corner_stiffness_tips(n: int, h: float, *, woven: bool) -> dict:
    """Bi_n linear stiffness with the *seam tips* clamped instead of the far patch corners.

    The paper clamps the Bi3 "at its three vertices"; whether these are the three seam
    ends (the cube-corner's edges' ends) or the three far patch corners is not said. The
    solver's ``linear_stiffness`` clamps the far corners; this variant (built from the
    lower-level API) clamps the n seam tips, with the same loads: axial = uniform traction
    over the disc of radius L-bar/5 at the centre along centre -> centroid of the clamped
    nodes; bending = 1 N at the middle node of patch P1 along its normal.
    """
    sheet = corner_mesh(n, h=h, woven=woven)
    rest = rest_shape(sheet)
    x = rest.sheet.vertices
    tips = np.asarray(sheet.meta["seam_tips"])
    d = x[tips].mean(0) - x[sheet.centre]
    d /= np.linalg.norm(d)
    model = sheet_model(sheet, woven=woven, x=x)
    sup = make_supports(len(x), clamp=tips)
    r0 = 0.2 * float(sheet.lbar)
    dist = np.linalg.norm(x - x[sheet.centre], axis=1)
    faces = sheet.faces[(dist[sheet.faces] <= r0 * (1 + 1e-9)).all(1)]
    area = 0.5 * np.linalg.norm(np.cross(x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]]),
                                axis=1).sum()
    f = distributed_load(x, faces, traction=d / area)
    lin = linear_solve(model, sup, f)
    out = {"n": n, "h": h, "woven": woven, "rest_converged": bool(rest.converged),
           "axial_disc": {"k0": 1.0 / float(f @ lin.u), "e_stretch": float(lin.e_stretch)}}
    k = linear_stiffness(sheet, load="bending", woven=woven, rest=rest)  # for the load node/direction
    f = nodal_load(len(x), [k.load_node], k.direction)
    lin = linear_solve(model, sup, f)
    out["bending"] = {"k0": 1.0 / float(lin.u.reshape(-1, 3)[k.load_node] @ k.direction),
                      "e_stretch": float(lin.e_stretch)}
    out["bc"] = (f"clamped (x, y, z fixed) at the {len(tips)} seam tips {tips.tolist()}; axial: 1 N uniform "
                 f"traction over the faces within {r0:g} mm of the centre along centre -> centroid of the tips; "
                 f"bending: 1 N at node {k.load_node} (middle of P1) along its normal")
    return out


def item_bc(T: Table, hs, details, log, quick=False):
    runs = {True: [], False: []}
    lv = hs[:2] if quick else hs
    for h in lv:
        for woven in (True, False):
            r = corner_stiffness_tips(3, h, woven=woven)
            runs[woven].append(r)
            log(f"  Bi3 tips-clamped {'woven' if woven else 'cont.'} h={h:g}: K_ax,disc={r['axial_disc']['k0']:.4g} "
                f"(Es {r['axial_disc']['e_stretch']:.3f}) K_b={r['bending']['k0']:.4g} "
                f"(Es {r['bending']['e_stretch']:.3f})")
    for load, pr, pes in (("axial_disc", "≈ 1.5", "82%"), ("bending", "≈ 3.5", "43%")):
        kw = np.array([r[load]["k0"] for r in runs[True]])
        kc = np.array([r[load]["k0"] for r in runs[False]])
        T.add("bc", f"Bi3 {load} K_cont/K_woven, seam tips clamped", pr, richardson(lv, kc / kw), fmt="{:.3f}")
        T.add("bc", f"Bi3 {load} E_stretch (woven), seam tips clamped", pes,
              richardson(lv, [100 * r[load]["e_stretch"] for r in runs[True]]), unit="%", fmt="{:.1f}")
    T.notes.append("BC variant (item bc): " + runs[True][-1]["bc"])
    details["bc_tips"] = runs
    return runs


# ================================================================== column (custom BCs)
def column_stiffness(h: float, *, woven: bool, rest_iter: int = 1000) -> dict:
    """8 x Bi3 column (a closed 130 mm box of 8 Bi3 corners) under axial compression and
    three-point bending, linearised about its self-morphed rest shape.

    Boundary conditions (built here from the solver's lower-level API):
    - axial: every node of the bottom face (z = 0) clamped; a unit load split equally
      over the nodes of the top face (z = 130 mm) along -z; K_0 = P / mean w_top.
    - three-point bending: nodes on the two edges of the face x = 0 at z = 0 and
      z = 130 (the span ends) pinned (x, y, z fixed); a unit load along -x at the node
      nearest the centre of the opposite face x = 130 (mid-span); K_0 = P / u_load.
    """
    t0 = time.perf_counter()
    sheet = assembly_mesh("column8", h=h, woven=woven)
    rest = rest_shape(sheet, max_iter=rest_iter)
    x0 = sheet.vertices
    x = rest.sheet.vertices if rest.converged else x0
    model = sheet_model(sheet, woven=woven, x=x)
    n = len(x)
    tol = 1e-6
    out = {"h": h, "woven": woven, "rest_converged": bool(rest.converged), "rest_reason": rest.reason,
           "n_vertices": n, "linearised_about": "rest shape" if rest.converged else "start (box) geometry"}
    zmin, zmax = x0[:, 2].min(), x0[:, 2].max()
    bottom = np.flatnonzero(np.abs(x0[:, 2] - zmin) < tol)
    top = np.flatnonzero(np.abs(x0[:, 2] - zmax) < tol)
    sup = make_supports(n, clamp=bottom)
    f = nodal_load(n, top, np.array([0, 0, -1.0 / len(top)]))
    lin = linear_solve(model, sup, f)
    w = -lin.u.reshape(-1, 3)[top, 2].mean()
    out["axial"] = {"k0": 1.0 / w, "e_stretch": lin.e_stretch,
                    "bc": f"clamped: all {len(bottom)} nodes of the bottom face z = 0; load 1 N along -z "
                          f"split over the {len(top)} nodes of the top face; K = P / mean(w_top)"}
    xmin, xmax = x0[:, 0].min(), x0[:, 0].max()
    ends = np.flatnonzero((np.abs(x0[:, 0] - xmin) < tol)
                          & ((np.abs(x0[:, 2] - zmin) < tol) | (np.abs(x0[:, 2] - zmax) < tol)))
    face = np.flatnonzero(np.abs(x0[:, 0] - xmax) < tol)
    cen = np.array([xmax, 0.5 * (x0[:, 1].min() + x0[:, 1].max()), 0.5 * (zmin + zmax)])
    node = int(face[np.argmin(np.linalg.norm(x0[face] - cen, axis=1))])
    sup = make_supports(n, clamp=ends)
    f = nodal_load(n, [node], [-1.0, 0, 0])
    lin = linear_solve(model, sup, f)
    u = -lin.u.reshape(-1, 3)[node, 0]
    out["bending"] = {"k0": 1.0 / u, "e_stretch": lin.e_stretch,
                      "bc": f"pinned (x, y, z fixed): the {len(ends)} nodes of the edges x = 0, z = 0 and "
                            f"x = 0, z = 130 (span ends); 1 N along -x at node {node} (centre of the face "
                            f"x = 130, mid-span); K = P / u_load"}
    out["time_s"] = time.perf_counter() - t0
    return out


# ================================================================== table
class Table:
    def __init__(self):
        self.rows = []
        self.levels = []
        self.notes = []

    def add(self, item, quantity, paper, conv_or_value, *, unit="", note="", fmt="{:.4g}"):
        if isinstance(conv_or_value, dict):
            c = conv_or_value
            val, err, h = c["value"], c["error"], c["h"]
            for hh, vv in c["levels"]:
                self.levels.append({"item": item, "quantity": quantity, "h": hh, "value": vv})
            order = c.get("order_source", "")
            if order == "observed":
                order = f"p = {c['order']:.2f} (observed)"
        else:
            val, err, h, order = conv_or_value, float("nan"), float("nan"), ""
        self.rows.append({"item": item, "quantity": quantity, "paper": paper,
                          "wovenscan": val if isinstance(val, str) else fmt.format(val),
                          "h_mm": "" if not math.isfinite(h) else f"{h:g}",
                          "disc_error": "" if not math.isfinite(err) else f"{err:.2g}",
                          "order": order, "unit": unit, "note": note})

    def print(self):
        w = [6, 52, 12, 14, 8, 10]
        hdr = ["item", "quantity", "paper", "wovenscan", "h (mm)", "disc. err"]
        print(" | ".join(s.ljust(k) for s, k in zip(hdr, w)))
        for r in self.rows:
            print(" | ".join(str(s).ljust(k) for s, k in zip(
                [r["item"], r["quantity"], r["paper"], r["wovenscan"], r["h_mm"], r["disc_error"]], w)))

    def merge_previous(self, out: Path, items_run: set, general_notes):
        """Keep the rows (and convergence levels, notes) of items not run this time."""
        prev = out / "paper_table.csv"
        if not prev.exists():
            return []
        with open(prev, newline="") as fh:
            old = [r for r in csv.DictReader(fh) if r["item"] not in items_run]
        lv = out / "paper_convergence.csv"
        if lv.exists():
            with open(lv, newline="") as fh:
                keep = [r for r in csv.DictReader(fh) if r["item"] not in items_run]
            self.levels = [{"item": r["item"], "quantity": r["quantity"], "h": float(r["h"]),
                            "value": float(r["value"])} for r in keep] + self.levels
        md = out / "paper_table.md"
        modes = []
        if md.exists():
            txt = md.read_text()
            import re

            computed = {r["item"] for r in old if r["wovenscan"] != "not computed"}
            own = {n.split(":")[0] for n in self.notes}
            heads = {g[:40] for g in general_notes}
            if "## Notes" in txt:
                for line in txt.split("## Notes", 1)[1].splitlines():
                    note = line[2:]
                    if not line.startswith("- ") or note in general_notes or line.startswith("- Run time") \
                            or note in self.notes or note[:40] in heads:  # (an older version of a general note)
                        continue
                    words = note.split()
                    item = words[1] if len(words) > 1 and words[0] == "Item" else None
                    if item in items_run or (item in computed and re.match(r"Item \S+ \([^)]*\) not computed:", note)):
                        continue  # this run's own notes replace them / the item has results now
                    if note.split(":")[0] in own:
                        continue  # an older version of a note this run wrote
                    self.notes.append(note)
            for line in txt.splitlines():
                if line.startswith("Mode: "):
                    modes.append(line)
        order = {"1": 0, "2": 1, "col": 2, "bc": 3, "3": 4, "4": 5, "5": 6, "6": 7, "7": 8}
        self.rows = sorted(old + self.rows, key=lambda r: order.get(r["item"], 99))
        return [m for m in modes]

    def write(self, out: Path, header: str, mode: str, previous_modes=()):
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "paper_table.csv", "w", newline="") as fh:
            wr = csv.DictWriter(fh, fieldnames=list(self.rows[0]))
            wr.writeheader()
            wr.writerows(self.rows)
        with open(out / "paper_convergence.csv", "w", newline="") as fh:
            wr = csv.DictWriter(fh, fieldnames=["item", "quantity", "h", "value"])
            wr.writeheader()
            wr.writerows(self.levels)
        prev = [m for m in previous_modes if m != f"Mode: `{mode}`." and not m.startswith("Runs in order")]
        order = ["Runs in order (`--only`): each run's items replace the rows an earlier run made for them; "
                 "without `--quick` an item uses all its mesh levels."] if prev else []
        lines = [header, ""] + order + prev + [f"Mode: `{mode}`.", "",
                 "| item | quantity | paper | wovenscan | mesh h used (mm) | estimated discretisation error | order | note |",
                 "|---|---|---|---|---|---|---|---|"]
        for r in self.rows:
            q = r["quantity"] + (f" ({r['unit']})" if r["unit"] else "")
            lines.append(f"| {r['item']} | {q} | {r['paper']} | {r['wovenscan']} | {r['h_mm']} | "
                         f"{r['disc_error']} | {r['order']} | {r.get('note', '')} |")
        lines += ["", "## Where wovenscan differs from the paper, and why", ""] + DISCUSSION
        lines += ["", "## Notes", ""] + [f"- {s}" for s in self.notes]
        (out / "paper_table.md").write_text("\n".join(lines) + "\n")


# ================================================================== items
#: mesh levels per corner (mm). The saddle-like corners' rest shapes cost 10-50x a Bi3's
#: (Newton from the wavy start needs 60-200 iterations), so they get fewer levels.
LEVELS_REST = {
    "full": {2: (6.5, 3.25, 1.625), 3: (6.5, 3.25, 1.625), 4: (6.5, 3.25, 1.625),
             5: (6.5, 3.25), 6: (6.5, 3.25), 7: (6.5,), 8: (6.5,)},
    "quick": {2: (6.5, 3.25), 3: (6.5, 3.25), 4: (6.5, 3.25), 5: (6.5,), 6: (6.5,)},
}
LEVELS_K0NORM = {"full": {2: (6.5, 3.25, 1.625), 3: (6.5, 3.25, 1.625), 5: (6.5, 3.25), 6: (6.5, 3.25)},
                 "quick": {2: (6.5, 3.25), 3: (6.5, 3.25), 5: (6.5,), 6: (6.5,)}}
def item1(T: Table, hs, details, figs, log, quick=False):
    """Rest shapes Bi2..Bi8 (levels per n: LEVELS_REST)."""
    lv = LEVELS_REST["quick" if quick else "full"]
    ns = tuple(n for n in (2, 3, 4, 5, 6, 7, 8) if lv.get(n))
    res = {n: [] for n in ns}
    for n in ns:
        for h in lv[n]:
            # the mode search (other saddle wave numbers) on the coarsest level only
            r = rest_item(n, h, modes=(n > 4 and h == lv[n][0] and not quick))
            res[n].append(r)
            log(f"  Bi{n} h={h:g}: converged={r['converged']} E={r['energy']:.4g} N mm "
                f"sector={r['sector_angle_deg']:.2f} K_fit*L^2={r['K_fit_L2']:.3g} "
                f"H/W={r['height_over_width']:.3f} waves={r['waves']} ({r['time_s']:.1f} s)")
    for n in ns:
        rs = res[n]
        conv = all(r["converged"] for r in rs)
        tag = "" if conv else " (rest shape NOT converged at some level: " + \
            "; ".join(f"h={r['h']:g}: {r['reason']}" for r in rs if not r["converged"]) + ")"
        T.add("1", f"Bi{n} sector angle at the centre, solved 3D shape", f"{n * 90}",
              richardson([r["h"] for r in rs], [r["sector_angle_deg"] for r in rs]), unit="deg", note=tag,
              fmt="{:.2f}")
        sign = {True: "+", False: "-"}
        K = richardson([r["h"] for r in rs], [r["K_fit_L2"] for r in rs])
        kval = K["value"]
        if n == 4:
            paper = "0 (flat)"
        else:
            paper = "> 0 (cone)" if n < 4 else "< 0 (saddle)"
        T.add("1", f"Bi{n} Gaussian curvature away from centre, K·L̄² (quadric fit r ≤ L̄/2)", paper, K,
              fmt="{:+.3g}", note=("sign " + (sign[kval > 0] if abs(kval) > 1e-6 else "0")) + tag)
        T.add("1", f"Bi{n} height / width", "— (pictures only)",
              richardson([r["h"] for r in rs], [r["height_over_width"] for r in rs]), fmt="{:.3f}")
        T.add("1", f"Bi{n} rest-shape energy", "—", richardson([r["h"] for r in rs], [r["energy"] for r in rs]),
              unit="N·mm")
        if n > 4:
            last = rs[-1]
            T.add("1", f"Bi{n} lowest-energy mode (waves around the centre)", "— (saddle-like)",
                  f"{last['waves']}-wave (start {last['mode_start']})")
            for x in rs:
                if "energy_margin_rel" not in x:
                    continue
                starts = ", ".join(f"{m['start']}→{m['waves']}w E={m['energy']:.4g}"
                                   f"{'' if m['converged'] else ' (not converged: ' + m['reason'] + ')'}"
                                   f" [{m['iterations']} it]" for m in x["modes"])
                nd = len(x["distinct_modes"])
                for key, what in (("energy_margin_rel", "next distinct converged state"),
                                  ("wave_margin_rel", "lowest converged state with another wave number")):
                    v = x[key]
                    T.add("1", f"Bi{n} energy margin over the {what}, (E2 − E1)/E1", "—",
                          f"{v:.3g}" if math.isfinite(v) else
                          ("none: no start converged" if nd == 0 else
                           "none: every converged start reached the same state" if nd == 1 else
                           "none: all converged states have the same wave number"),
                          note=f"h={x['h']:g}, {nd} distinct converged state(s); starts: {starts}")
                    T.rows[-1]["h_mm"] = f"{x['h']:g}"
    details["rest_shapes"] = {f"Bi{n}": [{k: v for k, v in r.items() if k not in ("vertices", "faces", "axis")}
                                        for r in res[n]] for n in ns}
    figs["rest"] = {n: res[n][-1] for n in ns}
    return res


def item2(T: Table, hs, details, log):
    """Bi3 woven vs continuous linear stiffness."""
    runs = {True: [], False: []}
    for h in hs:
        for woven in (True, False):
            r = corner_stiffness(3, h, woven=woven)
            runs[woven].append(r)
            log(f"  Bi3 {'woven' if woven else 'cont.'} h={h:g}: K_ax={r['axial']['k0']:.4g} "
                f"(Es {r['axial']['e_stretch']:.3f}) K_bend={r['bending']['k0']:.4g} "
                f"(Es {r['bending']['e_stretch']:.3f}) rest conv={r['rest_converged']} ({r['time_s']:.1f} s)")
    hh = [r["h"] for r in runs[True]]
    for load, pr, pes in (("axial", "≈ 1.5", "82%"), ("axial_disc", "≈ 1.5", "82%"), ("axial_jaws", "≈ 1.5", "82%"),
                          ("bending", "≈ 3.5", "43%")):
        kw = [r[load]["k0"] for r in runs[True]]
        kc = [r[load]["k0"] for r in runs[False]]
        T.add("2", f"Bi3 {load} K_0 woven", "—", richardson(hh, kw), unit="N/mm")
        T.add("2", f"Bi3 {load} K_0 continuous", "—", richardson(hh, kc), unit="N/mm")
        T.add("2", f"Bi3 {load} K_cont/K_woven", pr, richardson(hh, np.array(kc) / np.array(kw)), fmt="{:.3f}")
        T.add("2", f"Bi3 {load} E_stretch (woven)", pes,
              richardson(hh, [100 * r[load]["e_stretch"] for r in runs[True]]), unit="%", fmt="{:.1f}")
        T.add("2", f"Bi3 {load} E_stretch (continuous)", "—",
              richardson(hh, [100 * r[load]["e_stretch"] for r in runs[False]]), unit="%", fmt="{:.1f}")
        T.notes.append(f"Bi3 {load} boundary conditions (solver `linear_stiffness`, finest mesh): "
                       f"{runs[True][-1][load]['bc']}")
    details["bi3_stiffness"] = {"woven": runs[True], "continuous": runs[False]}
    return runs


def item2_column(T: Table, hs, details, log):
    runs = {True: [], False: []}
    for h in hs:
        for woven in (True, False):
            r = column_stiffness(h, woven=woven)
            runs[woven].append(r)
            log(f"  column8 {'woven' if woven else 'cont.'} h={h:g}: K_ax={r['axial']['k0']:.4g} "
                f"(Es {r['axial']['e_stretch']:.3f}) K_3pt={r['bending']['k0']:.4g} "
                f"(Es {r['bending']['e_stretch']:.3f}) about {r['linearised_about']} ({r['time_s']:.1f} s)")
    hh = [r["h"] for r in runs[True]]
    about = "; ".join(f"{'woven' if w else 'cont.'} h={r['h']:g}: {r['linearised_about']} ({r['rest_reason']})"
                      for w in (True, False) for r in runs[w])
    for load in ("axial", "bending"):
        kw = np.array([r[load]["k0"] for r in runs[True]])
        kc = np.array([r[load]["k0"] for r in runs[False]])
        name = "axial" if load == "axial" else "three-point bending"
        T.add("col", f"column8 {name} K_0 woven", "—", richardson(hh, kw), unit="N/mm")
        T.add("col", f"column8 {name} K_cont/K_woven", "< 2 (axial), > axial (bending); Fig. 2e(iii)",
              richardson(hh, kc / kw), fmt="{:.3f}", note=about)
        T.add("col", f"column8 {name} E_stretch (woven)", "Fig. 2e(ii)",
              richardson(hh, [100 * r[load]["e_stretch"] for r in runs[True]]), unit="%", fmt="{:.1f}")
        T.notes.append(f"column8 {name} boundary conditions (built in this script): {runs[True][-1][load]['bc']}")
    details["column8"] = {"woven": runs[True], "continuous": runs[False]}
    return runs


def item3(T: Table, hs, details, log, bi3_runs=None, column_runs=None, quick=False):
    ratios, ratios_disc = {}, {}
    lv = LEVELS_K0NORM["quick" if quick else "full"]
    for n in (2, 3, 5, 6):
        if n == 3 and bi3_runs is not None:
            rw, rc = bi3_runs[True], bi3_runs[False]
        else:
            rw = [corner_stiffness(n, h, woven=True, loads=("axial",)) for h in lv[n]]
            rc = [corner_stiffness(n, h, woven=False, loads=("axial",)) for h in lv[n]]
        for a, b in zip(rw, rc):
            log(f"  Bi{n} h={a['h']:g}: K_ax woven {a['axial']['k0']:.4g} cont {b['axial']['k0']:.4g} "
                f"rest conv {a['rest_converged']}/{b['rest_converged']}")
        conv = all(r["rest_converged"] for r in rw + rc)
        c = richardson([r["h"] for r in rw], [b["axial"]["k0"] / a["axial"]["k0"] for a, b in zip(rw, rc)])
        ratios[f"Bi{n}"] = c
        T.add("3", f"Bi{n} K_0,norm = K_cont/K_woven (axial, point load)", "1..8 (Fig. 2f)", c, fmt="{:.3f}",
              note="" if conv else "a rest shape did not converge at some level")
        cd = richardson([r["h"] for r in rw], [b["axial_disc"]["k0"] / a["axial_disc"]["k0"]
                                               for a, b in zip(rw, rc)])
        ratios_disc[f"Bi{n}"] = cd
        T.add("3", f"Bi{n} K_0,norm = K_cont/K_woven (axial, disc load)", "1..8 (Fig. 2f)", cd, fmt="{:.3f}",
              note="" if conv else "a rest shape did not converge at some level")
        T.notes.append(f"Bi{n} axial load (solver `linear_stiffness`): {rw[-1]['axial']['bc']}")
    if column_runs is not None:
        kw = np.array([r["axial"]["k0"] for r in column_runs[True]])
        kc = np.array([r["axial"]["k0"] for r in column_runs[False]])
        ratios["column8"] = richardson([r["h"] for r in column_runs[True]], kc / kw)
    for label, rat in (("point load", ratios), ("disc load", ratios_disc)):
        if not rat:
            continue
        vals = np.array([c["value"] for c in rat.values()])
        errs = np.array([c["error"] for c in rat.values()])
        T.add("3", f"average K_0,norm of continuous ({', '.join(rat)}), axial {label}", "1.436",
              float(vals.mean()), fmt="{:.3f}")
        T.rows[-1]["disc_error"] = (f"{np.sqrt(np.sum(errs ** 2)) / len(errs):.2g}" if np.isfinite(errs).all()
                                    else "n/a (single-level parts)")
        T.rows[-1]["h_mm"] = ", ".join(sorted({f"{c['h']:g}" for c in rat.values()}))
    details["k0_norm"] = {"point": ratios, "disc": ratios_disc}
    return ratios


def item4(T: Table, hs, details, log, quick=False):
    """Sensitivities of woven Bi3: ribbon density, local pins, material moduli."""
    lv = (6.5,) if quick else (6.5, 3.25)  # quick: one level (no error estimate)
    out = {}
    # --- ribbon density: 5 x 13 mm (paper) vs 10 x 6.5 mm ribbons on the same 65 mm patches
    dens = {}
    # the pins' bonded discs scale with the ribbons (the 3 mm default would reach the bands of 6.5 mm ribbons)
    for label, rib, levels, sec in (("5 x 13 mm", None, lv, None),
                                    ("10 x 6.5 mm", {"count": 10, "width": 6.5}, (3.25,) if quick else (3.25, 1.625),
                                     {"pin_radius": DEFAULT_PIN_RADIUS * 6.5 / 13.0})):
        runs = [corner_stiffness(3, h, woven=True, ribbons=rib, section=sec) for h in levels]
        dens[label] = runs
        for load in ("axial_disc", "bending"):
            T.add("4", f"Bi3 woven {load} K_0, ribbons {label}", "narrower → slightly lower",
                  richardson([r["h"] for r in runs], [r[load]["k0"] for r in runs]), unit="N/mm")
        log(f"  density {label}: " + ", ".join(f"h={r['h']:g} K_ax={r['axial']['k0']:.4g} "
                                               f"K_b={r['bending']['k0']:.4g}" for r in runs))
    out["density"] = dens
    # --- local pins: extra pins per patch at internal crossings
    cont = [corner_stiffness(3, h, woven=False) for h in lv]
    pins = {}
    for k in (0, 2, 6, "all"):
        runs = [corner_stiffness(3, h, woven=True, extra_pins=k) for h in lv]
        pins[str(k)] = runs
        for load in ("axial_disc", "bending"):
            T.add("4", f"Bi3 {load} K_cont/K_woven, extra pins per patch = {k} "
                       f"({runs[-1]['pins']} pin nodes)", "more pins → toward 1",
                  richardson(lv, [c[load]["k0"] / r[load]["k0"] for c, r in zip(cont, runs)]), fmt="{:.3f}")
        log(f"  pins {k}: " + ", ".join(f"h={r['h']:g} K_ax={r['axial']['k0']:.4g} K_b={r['bending']['k0']:.4g}"
                                        for r in runs))
    out["pins"] = pins
    # --- materials
    mats = {}
    for name, (E, nu) in MATERIALS.items():
        mat = {"E": E, "nu": nu}
        rw = [corner_stiffness(3, h, woven=True, material=mat) for h in lv]
        rc = [corner_stiffness(3, h, woven=False, material=mat) for h in lv]
        mats[name] = {"woven": rw, "continuous": rc}
        for load in ("axial_disc", "bending"):
            T.add("4", f"Bi3 {load} K_0 woven / E, {name} (E = {E:g} MPa, ν = {nu})", "—",
                  richardson(lv, [1e3 * r[load]["k0"] / E for r in rw]), unit="N/mm per GPa")
            T.add("4", f"Bi3 {load} K_cont/K_woven, {name}", "same trend for all (Fig. 2f)",
                  richardson(lv, [c[load]["k0"] / r[load]["k0"] for c, r in zip(rc, rw)]), fmt="{:.3f}")
    out["materials"] = mats
    T.notes.append("Materials: a linear model's K_0 is proportional to E (the rest shape does not depend on E), "
                   "so K_0/E and the ratio K_cont/K_woven change only through ν; the paper's material study is about "
                   "plastic damage (P_norm) and measured stiffness, which a linear elastic model cannot show. "
                   "Moduli (not given in the paper): Mylar 4.9 GPa/0.38 (DESIGN.md), wood 10 GPa/0.30, "
                   "stainless steel 193 GPa/0.29 (typical handbook values), same 0.1905 mm thickness for all.")
    T.notes.append("Pins: `corner_mesh(extra_pins=k)` adds k pins per patch at internal ribbon crossings; the "
                   "solver gives every hinge touching a pin the continuous D (bonded layers). Ribbon density: "
                   "10 ribbons of 6.5 mm per group on the same 65 mm patches (more ribbon lines with D/8).")
    details["sensitivity"] = out
    return out


def _rotation_to_z(a):
    """Rotation matrix taking unit vector ``a`` to +z."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(a, z)
    c = float(a @ z)
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def nonlinear_compression(h: float, *, woven: bool, delta: float = 30.0, steps: int = 30) -> dict:
    """Displacement-controlled compression of Bi3 to ``delta`` (mm).

    The rest shape is rotated so its axis (centre -> centroid of the far corners) is +z;
    the far corners are clamped and the centre vertex's z is prescribed (towards the
    supports), its x, y free. Each increment is one call of the solver's
    ``displacement_control`` from the previous state; the reaction at the centre, and the
    largest nodal |H| (cotan estimator) against |H|_yield = sigma_y / (E h_sheet)
    (h_sheet = t woven, 2t continuous; DESIGN.md) are recorded per increment.
    """
    from wovenscan.curvature import estimate_curvature
    from wovenscan.solver import displacement_control

    sheet = corner_mesh(3, h=h, woven=woven)
    rest = rest_shape(sheet)
    x = rest.sheet.vertices
    far = np.asarray(sheet.meta["patch_far_corners"])
    R = _rotation_to_z(x[far].mean(0) - x[sheet.centre])
    xr = (x - x[sheet.centre]) @ R.T
    sh = sheet.with_vertices(xr)
    model = sheet_model(sh, woven=woven, x=xr)
    t = float(sheet.thickness)
    hy = 98.0 / (MYLAR["E"] * (t if woven else 2 * t))
    interior = np.ones(len(xr), bool)
    interior[far] = False
    u = np.zeros(model.n_dof)
    path = {"delta": [0.0], "force": [0.0], "h_abs_max": [], "converged": True}
    first_yield = None
    c = int(sheet.centre)
    for k in range(1, steps + 1):
        d = delta * k / steps
        sup = make_supports(len(xr), clamp=far, prescribed=[(c, 2, d)])
        res = displacement_control(model, sup, n_steps=1, u0=u)
        if not res.converged:
            path["converged"] = False
            path["reason"] = f"at delta = {d:g} mm: {res.reason}"
            break
        u = res.u
        path["delta"].append(d)
        path["force"].append(float(res.path["force"][-1]))
        xs = xr + u.reshape(-1, 3)
        cu = estimate_curvature((xs, sheet.faces), method="cotan")
        hab = np.abs(np.asarray(cu.H))
        bnd = np.asarray(cu.boundary, bool) if getattr(cu, "boundary", None) is not None else np.zeros(len(xs), bool)
        mask = interior & ~bnd
        mask[c] = False  # the apex: a cone's curvature is singular there at any load
        hm = float(hab[mask].max())
        path["h_abs_max"].append(hm)
        if first_yield is None and hm > hy:
            first_yield = d
    F = np.array(path["force"])
    D = np.array(path["delta"])
    imax = int(np.argmax(F))
    limit = D[imax] if imax < len(F) - 1 else float("nan")
    return {"h": h, "woven": woven, "delta": D.tolist(), "force": F.tolist(), "h_abs_max": path["h_abs_max"],
            "H_yield": hy, "first_yield_delta": first_yield, "limit_delta": limit,
            "limit_force": float(F[imax]) if imax < len(F) - 1 else float("nan"),
            "converged": path["converged"], "reason": path.get("reason", "")}


def item7(T: Table, hs, details, log, quick=False):
    runs = {}
    for woven in (True, False):
        r = nonlinear_compression(hs[0], woven=woven, steps=15 if quick else 30)
        runs["woven" if woven else "continuous"] = r
        tag = "woven" if woven else "continuous"
        log(f"  Bi3 {tag} to {r['delta'][-1]:g} mm: F_end={r['force'][-1]:.4g} N, limit at {r['limit_delta']}, "
            f"|H|>|H|_y first at {r['first_yield_delta']} ({'ok' if r['converged'] else r['reason']})")
        T.add("7", f"Bi3 {tag}: force at Δ = {r['delta'][-1]:g} mm (displacement control)", "— (beyond the paper)",
              r["force"][-1], unit="N", note="" if r["converged"] else r["reason"])
        T.rows[-1]["h_mm"] = f"{hs[0]:g}"
        T.add("7", f"Bi3 {tag}: limit point Δ (max force)", "—",
              "none up to the last Δ" if not math.isfinite(r["limit_delta"]) else f"{r['limit_delta']:g} mm "
              f"(F = {r['limit_force']:.4g} N)")
        T.rows[-1]["h_mm"] = f"{hs[0]:g}"
        T.add("7", f"Bi3 {tag}: Δ where max |H| first exceeds |H|_yield = {r['H_yield']:.3g} /mm", "—",
              "never" if r["first_yield_delta"] is None else f"{r['first_yield_delta']:g} mm")
        T.rows[-1]["h_mm"] = f"{hs[0]:g}"
    T.notes.append("Item 7 (single level h = 6.5 mm, no convergence study): centre vertex displaced along the "
                   "corner axis towards the clamped far corners in equal increments with the solver's "
                   "`displacement_control`; |H| from the cotan estimator of `wovenscan.curvature`, boundary "
                   "and apex nodes excluded.")
    details["nonlinear"] = runs
    return runs


# ================================================================== item 5: the woven arm
#: load directions at the arm's end (the x-leg's cap): the paper's "vertical load" (a hanging
#: weight, the support is on top) and its actuation "by pulling a string attached to the end
#: upward and diagonally" (our reading: up and back towards the support, in the arm's plane);
#: the other diagonal and the extreme (eigen-) directions are reported too
ARM_DIRECTIONS = {
    "load (vertical, -z)": (0.0, 0.0, -1.0),
    "actuate (up and back, (-x+z)/sqrt2)": (-1.0, 0.0, 1.0),
    "actuate alt. (up and out, (x+z)/sqrt2)": (1.0, 0.0, 1.0),
}


def _boundary_nodes(faces):
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    ue, cnt = np.unique(e, axis=0, return_counts=True)
    return np.unique(ue[cnt == 1])


def arm_stiffness(levels: int = 2, *, woven: bool = True, max_iter: int = 400, log=None) -> list:
    """Linear stiffness of the woven arm (elbow link without the z-leg's cap) at
    ``levels`` mesh levels h = 6.5, 3.25, ... (each level the uniform refinement of the
    previous one, warm-started from its rest shape).

    Boundary conditions: the open loop where the cap was removed (z = 3 s = 195 mm, the
    end "rigidly connected to a solid cylinder support on top") is clamped (x, y, z
    fixed) at its designed positions both while self-morphing and in the linear analysis.
    Rest shape: energy minimisation (solver ``minimize_energy``) from the geometry's
    folded polycube start with that loop clamped. Loads: a unit force spread uniformly
    over the faces of the far end's cap (the x-leg's cap, x = 4 s = 260 mm), along each
    direction of :data:`ARM_DIRECTIONS` and along x, y, z; K = P^2 / (f . u).
    From the x, y, z solves the 3 x 3 compliance C_ij = f_i . u_j of the cap gives the
    stiffness along any direction, K(d) = 1 / (d^T C d), and the stiffest / softest
    directions (eigenvectors of C).
    """
    from wovenscan.geometry import refine
    from wovenscan.solver import minimize_energy

    design = assembly_mesh("arm", h=6.5, woven=woven)
    sheet = design
    out = []
    for lev in range(levels):
        t0 = time.perf_counter()
        if lev > 0:
            design = refine(design)
            sheet = refine(sheet)          # midpoints of the previous rest shape: warm start
        x0 = design.vertices
        loop = _boundary_nodes(design.faces)
        ztop = x0[:, 2].max()
        loop = loop[np.abs(x0[loop, 2] - ztop) < 1e-6]
        xs = sheet.vertices.copy()
        xs[loop] = x0[loop]
        sheet = sheet.with_vertices(xs)
        model = sheet_model(sheet, woven=woven)
        sup = make_supports(len(xs), clamp=loop)
        res = minimize_energy(model, sup, max_iter=max_iter)
        x = res.x
        t_rest = time.perf_counter() - t0
        h = 6.5 / 2 ** lev
        row = {"h": h, "n_vertices": int(len(x)), "rest_converged": bool(res.converged),
               "rest_reason": res.reason, "rest_iterations": int(res.iterations),
               "rest_energy": float(res.energy), "rest_time_s": t_rest}
        if log:
            log(f"  arm h={h:g} ({len(x)} nodes): rest {res.reason} in {res.iterations} it, "
                f"E={res.energy:.4g} N mm ({t_rest:.0f} s)")
        sheet = sheet.with_vertices(x)
        cap = np.flatnonzero((np.abs(x0[design.faces, 0] - x0[:, 0].max()) < 1e-6).all(1))
        fc = design.faces[cap]
        area = 0.5 * np.linalg.norm(np.cross(x[fc[:, 1]] - x[fc[:, 0]], x[fc[:, 2]] - x[fc[:, 0]]), axis=1).sum()
        for key, xx, pre in (("", x, True), (" [material tangent]", x, False),
                             (" [designed geometry]", x0, False)):
            mr = sheet_model(sheet, woven=woven, x=xx)
            F = [distributed_load(xx, fc, traction=np.eye(3)[i] / area) for i in range(3)]
            U = np.stack([linear_solve(mr, sup, F[i], prestress=pre).u for i in range(3)], axis=1)
            ev = mr.evaluate(u=np.zeros(mr.n_dof), stiffness=True, split=True, geometric=pre)
            Ks, Kb = ev.K_parts["stretch"], ev.K_parts["bend"]
            C = np.array([[float(F[i] @ U[:, j]) for j in range(3)] for i in range(3)])
            C = 0.5 * (C + C.T)
            lam, vec = np.linalg.eigh(C)
            row["compliance" + key] = C.tolist()
            for name, d in list(ARM_DIRECTIONS.items()) + [("stiffest", vec[:, 0]), ("softest", vec[:, -1])]:
                d = np.asarray(d, float) / np.linalg.norm(d)
                u = U @ d
                es, eb = 0.5 * float(u @ (Ks @ u)), 0.5 * float(u @ (Kb @ u))
                row[name + key] = {"k0": 1.0 / float(d @ C @ d), "e_stretch": es / (es + eb),
                                   "direction": d.tolist()}
        row["time_s"] = time.perf_counter() - t0
        row["bc"] = (f"clamped (x, y, z fixed): the {len(loop)} nodes of the open loop z = {ztop:g} mm "
                     f"(support), in self-morphing and in the linear analysis; unit load uniform over the "
                     f"{len(fc)} faces of the end cap x = {x0[:, 0].max():g} mm; K = P^2 / (f . u)")
        if log:
            log("  arm h={:g}: ".format(h) + ", ".join(f"{k}: K={v['k0']:.4g} Es={v['e_stretch']:.3f}"
                                                     for k, v in row.items() if isinstance(v, dict))
                + f" ({row['time_s']:.0f} s)")
        out.append(row)
    return out


def item5(T: Table, hs, details, log, quick=False):
    """The woven arm: K_load/K_actuate and the energy split of both (see arm_stiffness)."""
    runs = arm_stiffness(1 if quick else 2, log=log)
    hh = [r["h"] for r in runs]
    names = list(ARM_DIRECTIONS)
    conv = all(r["rest_converged"] for r in runs)
    tag = "" if conv else "rest shape NOT converged: " + "; ".join(
        f"h={r['h']:g}: {r['rest_reason']}" for r in runs if not r["rest_converged"])
    for key, what in (("", "tangent with the rest state's prestress"), (" [material tangent]", "material tangent"),
                      (" [designed geometry]", "material tangent about the designed (folded) geometry")):
        for name in names + ["stiffest", "softest"]:
            d = np.round(runs[-1][name + key]["direction"], 3).tolist()
            tg = "" if "designed" in key else tag
            T.add("5", f"woven arm K_0, {name}{key}", "—", richardson(hh, [r[name + key]["k0"] for r in runs]),
                  unit="N/mm", note=(tg + f" direction {d}" if name in ("stiffest", "softest") else tg))
            T.add("5", f"woven arm E_stretch, {name}{key}", "S > B (load), B > S (actuate); Fig. 5b",
                  richardson(hh, [100 * r[name + key]["e_stretch"] for r in runs]), unit="%", fmt="{:.1f}")
        for name in names[1:]:
            T.add("5", f"woven arm K_load/K_actuate, actuate = {name}{key}", "≈ 25",
                  richardson(hh, [r[names[0] + key]["k0"] / r[name + key]["k0"] for r in runs]), fmt="{:.3g}",
                  note="" if "designed" in key else tag)
        T.add("5", f"woven arm K_stiffest/K_softest over all end-load directions{key}",
              "— (bound on any direction pair)",
              richardson(hh, [r["stiffest" + key]["k0"] / r["softest" + key]["k0"] for r in runs]), fmt="{:.3g}",
              note=what)
    T.notes.append("Item 5 (arm) boundary conditions (built in this script from `minimize_energy`, "
                   "`make_supports`, `distributed_load`, `linear_solve`): " + runs[-1]["bc"] + ". Geometry: "
                   "`assembly_mesh('arm')` = the elbow link (65 mm Bi3 half-columns, two Bi5 and one Bi4 at the "
                   "bend) with the z-leg's half-column removed; support on top (z up), the x-leg horizontal. "
                   "Levels: h = 6.5 mm and its uniform refinement(s), each warm-started from the previous rest "
                   "shape. Rest: " + "; ".join(f"h={r['h']:g}: {r['n_vertices']} nodes, {r['rest_reason']} in "
                                               f"{r['rest_iterations']} iterations, E = {r['rest_energy']:.4g} N·mm"
                                               for r in runs) + ". K along any direction d from the 3 x 3 cap "
                   "compliance C (unit loads along x, y, z): K = 1/(d^T C d); 'stiffest'/'softest' are C's "
                   "eigenvectors; E_stretch from the stretching/bending parts of the same tangent (with prestress "
                   "the geometric terms can make the stretching part negative). '[material tangent]' rows drop the "
                   "prestress (initial-stress) terms of the self-morphed state; '[designed geometry]' rows "
                   "linearise about the designed folded box geometry (material tangent, the same approximation "
                   "as item 6), i.e. without self-morphing.")
    details["arm"] = runs
    return runs


# ================================================================== item 6: metasurfaces
#: mesh of the design search: one 65 mm ribbon per patch side (a homogenised weave: the
#: whole patch is the two-layer overlap, ribbon lines on the patch edges) on a 32.5 mm grid,
#: and its uniform refinement (16.25 mm) for the error estimate; Surface I is also solved
#: with two 32.5 mm ribbons per side at h = 16.25 mm (the ribbon-model sensitivity)
META_RIBBON, META_H = 65.0, 32.5
#: number of bins of the bending-mode curves across the span
META_BINS = 36


def _target_curves():
    """Target bending modes (Fig. 4c, our reading of its pictures): xi in [0, 1] across
    the span, deflection normalised to 1 at its maximum.

    - "II": flexible about y with the smooth three-point-bending curve of a simply
      supported beam (3 xi - 4 xi^3 for xi <= 1/2, mirrored), almost rigid about x;
    - "III": flexible about y with a piecewise mode, a flat middle third
      (min(1, 3 xi, 3 (1 - xi))), almost rigid about x.
    """
    xi = (np.arange(META_BINS) + 0.5) / META_BINS
    s = np.minimum(xi, 1 - xi)
    return xi, {"II (smooth, flexible about y, rigid about x)": 3 * s - 4 * s ** 3,
                "III (flat middle third, flexible about y, rigid about x)": np.minimum(1.0, 3 * s)}


def _mode_curve(x0, w, axis, L):
    """Mean deflection (along -z) of all nodes in each of META_BINS bins across the span."""
    b = np.clip((x0[:, axis] / L * META_BINS).astype(int), 0, META_BINS - 1)
    cnt = np.bincount(b, minlength=META_BINS)
    return np.bincount(b, weights=w, minlength=META_BINS) / np.maximum(cnt, 1)


def metasurface_bending(sheet, *, woven: bool = True) -> dict:
    """Bending stiffness of a metasurface about x and about y (linear, unit load).

    Bending about y (span along x): every substrate node (z = 0) on the edges x = 0 and
    x = L_x fixed in z (the paper's "nodes fixed in the z direction"), plus x, y at the
    corner (0, 0) and x at (0, L_y) against in-plane rigid motion (the edge x = L_x
    slides: simply supported); a unit load along -z spread equally over the top-most
    node of every row of the centreline x = L_x / 2 (the paper's "uniformly distributed
    centerline load"); K = P^2 / (f . u). Bending about x: the same with x and y swapped.
    The analysis is linearised about the designed geometry (flat substrate, box
    half-columns) with the material tangent (``prestress=False``): see the table notes.
    """
    x = sheet.vertices
    n = len(x)
    L = x.max(0)
    tol = 1e-6
    model = sheet_model(sheet, woven=woven, x=x)
    out = {"n_vertices": int(n)}
    for ax in (0, 1):
        o = 1 - ax
        about = "xy"[o]
        flat = np.abs(x[:, 2]) < tol
        e0 = np.flatnonzero(flat & (np.abs(x[:, ax]) < tol))
        e1 = np.flatnonzero(flat & (np.abs(x[:, ax] - L[ax]) < tol))
        a = int(e0[np.argmin(x[e0, o])])
        b = int(e0[np.argmax(x[e0, o])])
        fix = [(int(i), 2) for i in np.r_[e0, e1]] + [(a, ax), (a, o), (b, ax)]
        sup = make_supports(n, fix=fix)
        xc = 0.5 * L[ax]
        dline = np.abs(x[:, ax] - xc)
        line = np.flatnonzero(dline < dline.min() + tol)
        key = np.round(x[line, o], 6)
        order = np.lexsort((-x[line, 2], key))
        first = np.r_[True, key[order][1:] != key[order][:-1]]
        top = line[order][first]
        f = np.zeros(3 * n)
        f[3 * top + 2] = -1.0 / len(top)
        lin = linear_solve(model, sup, f, prestress=False)
        w = -lin.u.reshape(-1, 3)[:, 2]
        out[about] = {"k0": 1.0 / float(f @ lin.u), "e_stretch": float(lin.e_stretch),
                      "curve": _mode_curve(x, w, ax, L[ax]).tolist(), "load_nodes": int(len(top))}
    return out


def metasurface_task(item: dict) -> dict:
    """One metasurface evaluation (module level so the batch executor can pickle it):
    ``item`` = {"pattern": 0/1 rows, "ribbon": mm, "h": mm, "refine": k}."""
    from wovenscan.geometry import refine

    t0 = time.perf_counter()
    P = np.asarray(item["pattern"], dtype=int)
    sheet = assembly_mesh("metasurface", pattern=P, h=item["h"], woven=True, ribbon_width=item["ribbon"])
    for _ in range(int(item.get("refine", 0))):
        sheet = refine(sheet)
    r = metasurface_bending(sheet)
    r["h"] = item["h"] / 2 ** int(item.get("refine", 0))
    r["ribbon"] = item["ribbon"]
    r["time_s"] = time.perf_counter() - t0
    return r


def metasurface_score(r: dict, target: np.ndarray) -> float:
    """Deviation of a simulated pair of bending modes from a target: both curves scaled
    by the largest deflection about y (the flexible direction), then
    sqrt(mean((w_y - T)^2) + mean(w_x^2)) -- the shape error about y plus the residual
    flexibility about x (the target is rigid about x). 0 = perfect match."""
    wy = np.asarray(r["y"]["curve"])
    wx = np.asarray(r["x"]["curve"])
    s = np.abs(wy).max()
    return float(np.sqrt(np.mean((wy / s - target) ** 2) + np.mean((wx / s) ** 2)))


def _pattern_str(P) -> str:
    return "/".join("".join(str(int(v)) for v in row) for row in np.asarray(P))


def item6(T: Table, hs, details, log, quick=False):
    """Metasurfaces: bending stiffness about x and y of Surface I and of the enumerated
    designs; ranking by similarity of the bending modes to the Fig. 4c targets, run
    through the batch executor (``wovenscan.pipeline.executor.run_tasks``)."""
    from wovenscan.geometry.assembly import SURFACE_I
    from wovenscan.geometry.designs import enumerate_designs
    from wovenscan.pipeline.executor import run_tasks

    xi, targets = _target_curves()
    ds = enumerate_designs(4, 4, shapes="runs", min_size=2, symmetry="d2")
    n_eval = ds.count if not quick else min(ds.count, 12)
    items = [{"pattern": ds.pattern(i).tolist(), "ribbon": META_RIBBON, "h": META_H, "refine": 0}
             for i in range(n_eval)]
    surf = {"pattern": SURFACE_I.tolist(), "ribbon": META_RIBBON, "h": META_H, "refine": 0}
    t0 = time.perf_counter()
    outs = run_tasks(metasurface_task, [surf] + items, workers=2, progress=False)
    t_batch = time.perf_counter() - t0
    failed = [o for o in outs if not o.ok]
    log(f"  metasurfaces: {len(outs)} tasks through run_tasks (2 workers) in {t_batch:.0f} s, "
        f"{len(failed)} failed")
    res = [o.value if o.ok else None for o in outs]
    rs = res[0]
    # refined level (h/2) for Surface I and the three best designs per target: error estimate
    ranking = {}
    for tname, tgt in targets.items():
        sc = [(metasurface_score(r, tgt), i) for i, r in enumerate(res[1:]) if r is not None]
        sc.sort()
        ranking[tname] = sc
    top = sorted({i for sc in ranking.values() for _, i in sc[:3]})
    fine_items = [dict(surf, refine=1)] + [dict(items[i], refine=1) for i in top] + \
        [{"pattern": SURFACE_I.tolist(), "ribbon": META_RIBBON / 2, "h": META_H / 2, "refine": 0}]
    t1 = time.perf_counter()
    fouts = run_tasks(metasurface_task, fine_items, workers=2, progress=False)
    log(f"  metasurfaces: {len(fine_items)} refined tasks in {time.perf_counter() - t1:.0f} s")
    fres = [o.value if o.ok else None for o in fouts]
    fine = {i: fres[1 + k] for k, i in enumerate(top)}
    hh = [META_H, META_H / 2]
    for about in ("x", "y"):
        vals = [rs[about]["k0"]] + ([fres[0][about]["k0"]] if fres[0] else [])
        T.add("6", f"Surface I bending stiffness about {about} (centreline load, edges simply supported)",
              "flexible about x and y (Fig. 4c(i))", richardson(hh[:len(vals)], vals), unit="N/mm",
              note=f"E_stretch {100 * rs[about]['e_stretch']:.2g} %")
    if fres[-1] is not None:
        T.add("6", "Surface I K about y, ribbon model 2 x 32.5 mm per side at h = 16.25 (vs 1 x 65 mm)", "—",
              fres[-1]["y"]["k0"], unit="N/mm")
        T.rows[-1]["h_mm"] = f"{META_H / 2:g}"
    T.add("6", "designs evaluated (4 x 4 runs of >= 2 squares, up to the x/y mirrors)", "99 (paper's reading)",
          f"{len(res) - 1 - sum(r is None for r in res[1:])} of {ds.count} ({ds.count_all} before the mirror "
          f"reduction)")
    kx = np.array([r["x"]["k0"] for r in res[1:] if r is not None])
    ky = np.array([r["y"]["k0"] for r in res[1:] if r is not None])
    T.add("6", "range of K_x/K_y over the designs (about x / about y)", "tailorable (Fig. 4c)",
          f"{(kx / ky).min():.3g} .. {(kx / ky).max():.3g}")
    for tname, sc in ranking.items():
        best_s, bi = sc[0]
        rb, fb = res[1 + bi], fine.get(bi)
        conv = richardson(hh, [best_s, metasurface_score(fb, targets[tname])]) if fb else best_s
        T.add("6", f"best design for target {tname}: mode deviation", "— (Fig. 4c: Surface II / III)", conv,
              fmt="{:.3f}", note=f"design {bi}: {_pattern_str(items[bi]['pattern'])}; K_x/K_y = "
              f"{rb['x']['k0'] / rb['y']['k0']:.3g}; runners-up: " + ", ".join(
                  f"{j} ({s:.3f})" for s, j in sc[1:3]) + "; Surface I: "
              f"{metasurface_score(rs, targets[tname]):.3f}")
        same = all(fine.get(j) for _, j in sc[:3])
        if same:
            fs = sorted((metasurface_score(fine[j], targets[tname]), j) for _, j in sc[:3])
            T.add("6", f"target {tname}: top-3 order unchanged at h = {META_H / 2:g}", "—",
                  "yes" if [j for _, j in fs] == [j for _, j in sc[:3]] else
                  "no: " + ", ".join(f"{j} ({s:.3f})" for s, j in fs))
    T.notes.append(" ".join((
        "Item 6 (metasurfaces): Surface I and every design of `enumerate_designs(4, 4, shapes='runs', "
        "min_size=2, symmetry='d2')` (mirror images in x or y have the same bending responses and scores, since "
        "the supports, loads and targets are mirror-symmetric) as `assembly_mesh('metasurface', pattern=...)` "
        f"(9 x 9 squares of 130 mm, half-columns 65 mm high), evaluated in one batch of "
        f"`wovenscan.pipeline.executor.run_tasks` (2 local workers, {t_batch:.0f} s). Model: woven sections, "
        f"one {META_RIBBON:g} mm ribbon per patch side on a {META_H:g} mm grid (a homogenised weave, chosen for "
        "cost: 1.9e3 nodes instead of 4e4 for the 13 mm ribbons at 6.5 mm), linear analysis about the designed "
        "geometry with the material tangent: the substrate squares are flat and stress-free there, only the "
        "half-column folds differ from a self-morphed state (not computed for cost). "
        + metasurface_bending.__doc__.split("\n\n")[1].replace("\n", " ").replace("    ", " ")
        + " Score: " + metasurface_score.__doc__.split(":", 1)[1].replace("\n", " ").replace("    ", " ")
        + " Targets: " + _target_curves.__doc__.split("pictures):", 1)[1]).split()))
    details["metasurfaces"] = {"surface_I": rs, "surface_I_fine": fres[0], "surface_I_ribbon_32.5": fres[-1],
                               "designs": [{"index": i, "pattern": _pattern_str(it["pattern"]),
                                            **({k: v for k, v in r.items()} if r else {"failed": True})}
                                           for i, (it, r) in enumerate(zip(items, res[1:]))],
                               "fine": {str(i): fine[i] for i in fine},
                               "ranking": {t: [(s, i) for s, i in sc[:10]] for t, sc in ranking.items()},
                               "batch_time_s": t_batch, "failed": [str(o.error) for o in failed]}
    return ranking


# ================================================================== plots
def plot_rest_shapes(rest: dict, path: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = sorted(rest)
    fig = plt.figure(figsize=(4 * ((len(ns) + 1) // 2), 8))
    for i, n in enumerate(ns):
        r = rest[n]
        x, f, ax_ = r["vertices"], r["faces"], r["axis"]
        e1, e2, a = local_frame(ax_ if n < 4 else np.array([0, 0, 1.0]) if abs(ax_[2]) > 0.9 else ax_)
        P = np.stack([x @ e1, x @ e2, x @ a], axis=1)
        P -= P.mean(0)
        ax = fig.add_subplot(2, (len(ns) + 1) // 2, i + 1, projection="3d")
        ax.plot_trisurf(P[:, 0], P[:, 1], f, P[:, 2], cmap="viridis", linewidth=0, antialiased=False)
        lim = np.abs(P).max()
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_zlim(-lim, lim)
        ax.set_title(f"Bi{n} (h = {r['h']:g} mm): {n * 90}°, H/W={r['height_over_width']:.2f}"
                     + (f", {r['waves']}-wave" if n > 4 else ""), fontsize=9)
        ax.set_axis_off()
    fig.suptitle("Self-morphed rest shapes (woven, finest level), colour = height along the axis")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_metasurfaces(ms: dict, path: Path):
    """Best design per Fig. 4c target: its pattern and its bending modes (about y and x,
    scaled by the largest deflection about y) against the target; Surface I in grey."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xi, targets = _target_curves()
    ranking = ms.get("ranking") or {}
    designs = {int(d["index"]): d for d in ms.get("designs", []) if not d.get("failed")}
    names = [t for t in targets if ranking.get(t)]
    if not names:
        return
    fig, axs = plt.subplots(2, len(names), figsize=(5 * len(names), 7), squeeze=False)
    si = ms["surface_I"]
    for j, t in enumerate(names):
        score, bi = ranking[t][0]
        d = designs[int(bi)]
        P = np.array([[int(c) for c in row] for row in d["pattern"].split("/")])
        axs[0, j].imshow(P, cmap="Greys", origin="lower")
        axs[0, j].set_title(f"target {t.split(' ')[0]}: best design {bi} (deviation {score:.3f} at h = {META_H:g} mm)\n"
                            f"K_x/K_y = {d['x']['k0'] / d['y']['k0']:.3g}; 1 = half-column", fontsize=9)
        axs[0, j].set_xlabel("x (squares)")
        axs[0, j].set_ylabel("y (squares)")
        ax = axs[1, j]
        for r, c, lab in ((d, None, "design"), (si, "0.6", "Surface I")):
            sc = max(np.abs(r["y"]["curve"]))
            ax.plot(xi, -np.asarray(r["y"]["curve"]) / sc, "-" if c is None else ":", color=c or "C0",
                    label=f"{lab}: about y")
            ax.plot(xi, -np.asarray(r["x"]["curve"]) / sc, "--" if c is None else "-.", color=c or "C3",
                    label=f"{lab}: about x")
        ax.plot(xi, -targets[t], "k-", lw=2, alpha=0.4, label="target about y (about x: 0)")
        ax.set_xlabel("position across the span ξ")
        ax.set_ylabel("deflection / max deflection about y")
        ax.legend(fontsize=7)
    fig.suptitle("Metasurface search: simulated bending modes vs the Fig. 4c targets (linear, unit centreline load)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_convergence(levels: list, path: Path, keys):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not keys:
        return
    fig, axs = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.6))
    axs = np.atleast_1d(axs)
    for ax, key in zip(axs, keys):
        for q in sorted({r["quantity"] for r in levels if key in r["quantity"]}):
            pts = sorted((r["h"], r["value"]) for r in levels if r["quantity"] == q)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=q.replace(key, "").strip())
        ax.set_xscale("log", base=2)
        ax.invert_xaxis()
        ax.set_xlabel("h (mm)")
        ax.set_title(key, fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ================================================================== main
def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return o.tolist() if o.size < 64 else f"<array {o.shape}>"
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def merge_runs(dirs, out: Path) -> Table:
    """Combine the tables of several runs (each its own ``--out`` folder, e.g. run in
    parallel with different ``--only``) into ``out``: rows, convergence levels, notes,
    modes and details in the order given; each run's mode line says which rows it made."""
    T = Table()
    modes, details = [], {}
    for d in map(Path, dirs):
        with open(d / "paper_table.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        T.rows += rows
        with open(d / "paper_convergence.csv", newline="") as fh:
            T.levels += [{"item": r["item"], "quantity": r["quantity"], "h": float(r["h"]),
                          "value": float(r["value"])} for r in csv.DictReader(fh)]
        txt = (d / "paper_table.md").read_text()
        items = sorted({r["item"] for r in rows}, key=lambda i: ITEM_ORDER.get(i, 99))
        modes += [line[:-1] + f" (items {', '.join(items)})." for line in txt.splitlines()
                  if line.startswith("Mode: ")]
        for line in txt.split("## Notes", 1)[1].splitlines():
            note = " ".join(line[2:].split())
            if line.startswith("- ") and note not in T.notes:
                T.notes.append(note)
        if (d / "paper_details.json").exists():
            details.update(json.loads((d / "paper_details.json").read_text()))
        for png in d.glob("paper_*.png"):
            (out / png.name).write_bytes(png.read_bytes())
    T.rows.sort(key=lambda r: ITEM_ORDER.get(r["item"], 99))
    if "metasurfaces" in details:
        plot_metasurfaces(details["metasurfaces"], out / "paper_metasurfaces.png")
    if T.levels:
        plot_convergence(T.levels, out / "paper_convergence.png",
                         [k for k in ("K_cont/K_woven", "E_stretch (woven)", "K_0 woven") if
                          any(k in r["quantity"] for r in T.levels)])
    import os
    import subprocess

    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        head = "?"
    T.notes.append(f"Merged {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} at commit {head} from "
                   f"{len(dirs)} run folder(s); load average at the merge "
                   f"{', '.join(f'{v:.1f}' for v in os.getloadavg())} (runs on a shared 2-core machine).")
    T.write(out, "# Paper reproduction: simulated quantities vs the paper (Tu & Filipov)",
            "pipelines/reproduce_paper.py --merge-from <the run folders above>",
            [m.replace("Mode: ", "Run: ", 1) for m in modes])
    (out / "paper_details.json").write_text(json.dumps(details, indent=1, default=str))
    return T


ITEM_ORDER = {"1": 0, "2": 1, "col": 2, "bc": 3, "3": 4, "4": 5, "5": 6, "6": 7, "7": 8}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="two mesh levels, fewer cases (< ~3 min)")
    ap.add_argument("--out", default=str(ROOT / "pipelines" / "results"))
    ap.add_argument("--only", default="", help="comma-separated items to run (1,2,col,bc,3,4,5,6,7); the rows of the "
                    "other items already in --out/paper_table.csv are kept")
    ap.add_argument("--merge-from", default="", help="comma-separated --out folders of earlier runs: combine "
                    "their tables into --out (no computation)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.merge_from:
        merge_runs(args.merge_from.split(","), out).print()
        return 0
    quick = args.quick
    hs = (6.5, 3.25) if quick else (6.5, 3.25, 1.625)
    items = set(args.only.split(",")) if args.only else {"1", "2", "col", "bc", "3", "4", "5", "6", "7"}
    if quick and not args.only:  # the assemblies and the nonlinear item run only on request (--only)
        for it in ("col", "5", "6", "7"):
            items.discard(it)
    t_start = time.perf_counter()

    def log(msg):
        print(f"[{time.perf_counter() - t_start:7.1f} s] {msg}", flush=True)

    T = Table()
    details, figs = {"mesh_levels": hs, "mode": "quick" if quick else "full"}, {}
    bi3 = col = None

    def guarded(name, fn, *a):
        log(f"item {name} ...")
        t0 = time.perf_counter()
        try:
            r = fn(*a)
            details.setdefault("times_s", {})[name] = time.perf_counter() - t0
            log(f"item {name} done in {time.perf_counter() - t0:.1f} s")
            return r
        except Exception as exc:  # noqa: BLE001 - report and go on with the other items
            details.setdefault("failures", {})[name] = traceback.format_exc()
            T.add(name, f"item {name}", "", f"FAILED: {type(exc).__name__}: {exc}")
            log(f"item {name} FAILED: {exc}")
            return None

    if "1" in items:
        guarded("1", item1, T, hs, details, figs, log, quick)
    if "2" in items:
        bi3 = guarded("2", item2, T, hs, details, log)
    if "col" in items:
        # the woven column's rest shape needs hundreds of Newton iterations: one level
        # (h = 6.5 mm) with --quick, two (6.5, 3.25 mm) otherwise
        col = guarded("col", item2_column, T, hs[:1] if quick else hs[:2], details, log)
    if "bc" in items:
        guarded("bc", item_bc, T, hs, details, log, quick)
    if "3" in items:
        guarded("3", item3, T, hs, details, log, bi3, col, quick)
    for key, fn in (("4", globals().get("item4")), ("5", globals().get("item5")),
                    ("6", globals().get("item6")), ("7", globals().get("item7"))):
        if key in items and fn is not None:
            guarded(key, fn, T, hs, details, log, quick)
    total = time.perf_counter() - t_start
    T.notes[:0] = NOTES
    T.notes.append(f"Run time {total:.0f} s ({'--quick' if quick else 'full'}), mesh levels h = "
                   f"{', '.join(f'{h:g}' for h in hs)} mm.")
    if "rest" in figs:
        plot_rest_shapes(figs["rest"], out / "paper_rest_shapes.png")
    if "metasurfaces" in details:
        plot_metasurfaces(_jsonable(details["metasurfaces"]), out / "paper_metasurfaces.png")
    if T.levels and not args.only:
        plot_convergence(T.levels, out / "paper_convergence.png",
                         [k for k in ("K_cont/K_woven", "E_stretch (woven)", "K_0 woven") if
                          any(k in r["quantity"] for r in T.levels)])
    cmd = "pipelines/reproduce_paper.py" + (" --quick" if quick else "") + (f" --only {args.only}" if args.only else "")
    prev_modes = T.merge_previous(out, items, NOTES) if args.only else []
    T.write(out, "# Paper reproduction: simulated quantities vs the paper (Tu & Filipov)", cmd, prev_modes)
    dj = out / "paper_details.json"
    merged = {}
    if args.only and dj.exists():
        try:
            merged = json.loads(dj.read_text())
        except ValueError:
            merged = {}
    new = _jsonable(details)
    for key in ("times_s", "failures"):  # per item: this run's entries replace the earlier ones
        per_item = {k: v for k, v in merged.get(key, {}).items() if k not in items}
        per_item.update(new.get(key, {}))
        if key == "failures":  # an earlier failure of an item that has results now is history
            done = {r["item"] for r in T.rows if r["wovenscan"] != "not computed"}
            per_item = {k: v for k, v in per_item.items() if k not in done or k in new.get(key, {})}
        new[key] = per_item
    merged.update(new)
    dj.write_text(json.dumps(merged, indent=1, default=str))
    if T.levels and args.only:
        plot_convergence(T.levels, out / "paper_convergence.png",
                         [k for k in ("K_cont/K_woven", "E_stretch (woven)", "K_0 woven") if
                          any(k in r["quantity"] for r in T.levels)])
    T.print()
    log(f"wrote {out / 'paper_table.md'} ({total:.0f} s)")
    return 0


DISCUSSION = [
    "Numbers quoted here are the committed table's (full mode, finest level).",
    "",
    "0. **What moved with the last model changes, and why.** Three changes, none tuned to the paper: "
    "(a) the woven section has physical extent -- bands about the ribbon lines and seams (D/8, half a "
    "ribbon wide) and pin discs (continuous D, 3 mm radius) are regions of the sheet with area-weighted D "
    "per face, where before they sat on single edges and nodes and faded under refinement; (b) the "
    "continuous counterpart is the paper's measured 0.3556 mm sheet instead of 2t = 0.381 mm (D lower by "
    "(0.3556/0.381)^3 = 0.81); (c) E_stretch is the share of the *material* stiffness (the prestress term "
    "is reported apart), and saddle rest shapes come from the systematic mode search. Effects: the woven "
    "corner is softer in bending (Bi3 K_0 0.690 -> 0.606 N/mm, more D/8 area), the continuous one too "
    "(1.896 -> 1.604, thinner), so the bending ratio moves 2.749 -> 2.645 (seam tips clamped 3.54 -> 3.97); "
    "axial disc 1.119 -> 1.179, axial point 1.066 -> 1.033; woven E_stretch in bending 35.1 -> 28.4 % and "
    "axial (disc) 93.0 -> 87.0 %; the column's axial ratio 2.77 -> 2.95 and three-point bending 2.82 -> "
    "3.31; rest-shape energies drop (Bi3 65.6 -> 37.3, Bi5 76.6 -> 46.2 N·mm: softer bands; Bi7/Bi8 at "
    "6.5 mm 154 -> 58.7 and 142 -> 79.9: lower minima found by the search). The points below were written "
    "for the previous model: where their numbers differ from the table, the table is the current result. "
    "The bending element of the woven corners is still the coupled-hinge triangle; the patch-test-exact "
    "shell triangle (`bending='ebst'`) is not yet their default. Item 5 (the woven arm) was not rerun "
    "with these changes (its h = 3.25 mm level ran past a 20-minute limit): its rows are the previous "
    "model's, including the negative 'E_stretch' of the stiffest direction that the old split (prestress "
    "folded into the shares) could give.",
    "1. **Axial point-load K_0 is mesh-dependent (not a converged quantity).** The solver's "
    "`linear_stiffness(load='axial', load_model='point', support_radius=0)` applies 1 N at the single centre node. A point force on a membrane has "
    "a logarithmically divergent displacement, so K_0 keeps falling under refinement (Bi3 woven 358.7, 317.1, "
    "291.5 N/mm at h = 6.5, 3.25, 1.625; the Richardson 'error' is then only a lower bound). The paper's "
    "bar-and-hinge value is therefore tied to its (unstated) mesh. We add a regularised load (unit traction "
    "over the faces within L̄/5 = 13 mm of the centre, same supports and direction, rows 'axial_disc'), which "
    "is a property of the corner. The rest shape's apex also sharpens under refinement (rest energy of Bi3 "
    "50.1, 57.6, 65.6 N·mm: a cone's bending energy grows like log(L/h) until h reaches the apex core size, "
    "which for a 0.19-0.38 mm sheet is far below any mesh used here).",
    "2. **Bi3 axial K_cont/K_woven ≈ 1.1-1.2 vs the paper's ≈ 1.5.** With the DESIGN.md sections both sheets "
    "have the same membrane stiffness (2t) and only D differs (1/4-1/8). Our axial case is 90-96 % stretching "
    "for the woven corner, so the ratio is necessarily close to 1: if a fraction s of the woven compliance is "
    "stretching and the continuous shell deformed in the same mode with r = 4-8x stiffer bending, the ratio "
    "would be 1/(s + (1-s)/r), at most 1/(0.82 + 0.18/8) = 1.19 even for the paper's own E_stretch = 82 %. "
    "A ratio of 1.5 together with 82 % stretching therefore implies that the paper's woven and continuous "
    "models differ in more than D (e.g. a softer woven membrane or seam/ribbon-line modelling in their N5B8 "
    "model, or differently self-morphed rest shapes) — details only their Supplementary Section S2 would give. "
    "Boundary conditions also matter: the paper clamps the Bi3 'at its three vertices'; we report both the "
    "far patch corners (solver default, items 2/3) and the seam tips (item bc).",
    "3. **Bi3 lateral bending K_cont/K_woven: 2.75 (far corners clamped) and 3.54 (seam tips clamped) vs the "
    "paper's ≈ 3.5**, both converged to about 1-3 %. The paper's value lies within our BC range and matches "
    "the seam-tip reading; the woven E_stretch in bending is 35 % (far corners) or 20 % (tips) vs the paper's "
    "43 %, i.e. the load case is bending-dominated in all three, but the exact split depends on the support "
    "and load-point details the main text does not give (load 'in the middle of a patch': we use the node of "
    "P1 closest to its development centroid, along the surface normal).",
    "4. **Axial E_stretch (woven) 92-96 % vs 82 %**: same cause as (2); ours is even more membrane-dominated, "
    "consistent with its smaller K ratio.",
    "5. **K_0,norm** (item 3): Bi2 and Bi3 give 1.07-1.16 (within 1..8 as the paper says), below the "
    "paper's average 1.436 for the reason in (2); the averages in the table (1.39 with the point load and "
    "the column's 2.77, 1.39 with the disc load) lie near it only through the Bi5/Bi6 rows (see 5b) and the "
    "column (see 6). The "
    "paper's K_0,norm values are *measured* (Fig. 2f, "
    "compression between plates, five samples), so friction, pins, imperfect seams and plate contact also "
    "enter there; a bar-and-hinge linear analysis with the DESIGN.md sections cannot be expected to match "
    "experiment-level numbers without calibration, and none was done.",
    "5b. **Bi5/Bi6 axial K_0,norm is ill-conditioned in this model** (it can even fall below 1, e.g. Bi5 "
    "at h = 3.25: woven 349 vs continuous 285 N/mm, while at 6.5 mm: 248 vs 580). The solver's axial load "
    "acts along centre -> centroid of the clamped far corners; for a 2-wave saddle those corners lie "
    "alternately above and below the centre, so the direction (and which saddle orientation the woven and "
    "the continuous sheet self-morph into) varies between meshes and between the two sheets. The paper "
    "compresses Bi5/Bi6 between plates (contact), which fixes the direction; a faithful comparison needs that "
    "load case (plates/contact or a prescribed direction); `linear_stiffness(load_model='plate')` (a rigid "
    "frictionless plate) now exists but item 3 does not use it yet. The Bi5/Bi6 rows (point load, h = "
    "6.5 / 3.25 mm: Bi5 2.34 / 0.82, Bi6 1.67 / 1.17) and the averages that include them are therefore not a "
    "test of the model.",
    "6. **8 x Bi3 column** (item col, two levels h = 6.5 / 3.25 mm, all four rest shapes converged; a "
    "60-iteration cap once left the woven one unconverged, so the cap is now the solver's 1000) gives woven / "
    "continuous K_0 = 21.48 / 59.58 N/mm axially at 3.25 mm (25.89 / 63.19 at 6.5; E_stretch 79 % / 76 %, "
    "ratio 2.77 +- 0.33) and 0.824 / 2.321 N/mm in three-point bending (E_stretch 74 % / 71 %, ratio "
    "2.82 +- 0.34; 3.15 at 6.5 mm). The axial ratio is "
    "higher than the Bi3's because our axial BC loads the whole top face, whose flat middle (a Bi4-like "
    "face centre) is loaded out of plane; the paper's column BCs (red crosses in Fig. 2e(ii)) are not "
    "specified in the text.",
    "8. **Sensitivities (item 4; the 13 mm ribbons at h = 6.5/3.25 mm, the 6.5 mm ribbons down to 1.625 mm)**. "
    "Ribbon density: 10 x 6.5 mm ribbons on the same patches lower the woven K_0 (axial disc load 364.5 -> "
    "361 N/mm, within its discretisation error of 28 N/mm; bending 0.714 -> 0.663 N/mm): 'slightly lower', "
    "as the paper reports. Pins: the prototype already has 27 split-pin nodes; adding 2, 6 "
    "or all internal crossings moves the bending ratio only between 2.49 and 2.76 and the axial one between "
    "1.21 and 1.25, non-monotonically and within about the discretisation error: in this model a pin only "
    "gives the hinges at one node the continuous D, and it also changes the self-morphed rest shape. The "
    "paper's pin effect (woven-type -> continuum-type behaviour) concerns local ribbon buckling at large "
    "deformation, which a linear analysis cannot show. Materials: K_0/E is the same within 2-3 % for Mylar, "
    "wood and steel and K_cont/K_woven is unchanged (1.21-1.22 axial, 2.76 bending) — the only effect in a "
    "linear elastic model is through ν; the paper's material study is about plastic damage.",
    "9. **Axial K_0 under the disc load is not cleanly convergent either** (non-monotone, error 5-27 N/mm on "
    "370-410 N/mm): the rest shape near the apex keeps changing with h (see 1), and the axial load is "
    "carried right there. The bending case, loaded in the middle of a patch, converges (ratio 2.749 ± 0.005, "
    "observed order 2).",
    "7. **Rest shapes**: signs, sector angles and the Bi4 flat state agree with the paper (cone-like Bi2/Bi3 "
    "with positive global curvature, flat Bi4 with zero energy, saddle-like Bi5/Bi6 with negative curvature "
    "and a 2-wave lowest mode). The paper gives no height/width numbers, only pictures; ours are in the table "
    "and `paper_rest_shapes.png`. The solved sector angle drifts 1-2° from n·90° at the finest levels: the "
    "bars next to the singular apex stretch slightly as the apex sharpens. Bi7/Bi8 were solved at one level "
    "only (cost); their quadric K is near zero because their modes are not 2-wave saddles (a 3-wave monkey "
    "saddle has no quadratic part; the wave counter reads the Bi7 state as 1-wave and Bi8 as 4-wave), so for "
    "them the negative concentrated curvature is shown by the sector angle (> 360°) only. Energy margins: "
    "the alternative k = 3, 4 wave starts of Bi5/Bi6 did not converge within their 80 Newton iterations "
    "(stopped at 2.4-4x the energy of the 2-wave state, see paper_details.json), so no margin over a second "
    "*converged* mode is reported. One earlier run under heavy machine load reported Bi6 (h = 3.25) and Bi7 as "
    "not converged after 200 iterations while this run converged: the solver's Newton path is sensitive at "
    "the margin (a solver-side robustness issue to report).",
    "10. **Item 7 (nonlinear, h = 6.5 mm only)**: the continuous Bi3 reaches Δ = 30 mm with a limit point "
    "(maximum force 492 N at Δ = 24 mm) and its max |H| exceeds |H|_yield = σ_y/(E·2t) already at Δ = 2 mm; "
    "the woven Bi3's displacement control stopped at Δ = 6 mm (Newton step cutting exhausted near 8 mm, "
    "probably the onset of local ribbon buckling, which needs the arc-length solver) with max |H| below its "
    "|H|_yield = σ_y/(E t) up to there. Qualitatively the paper's story (the continuous shell yields early, "
    "the woven one does not), but unconverged in h and incomplete for the woven corner.",
    "11. **Metasurfaces (item 6)**. Surface I (our reading: 16 single half-columns on a 9 x 9 Bi4 sheet) is "
    "equally flexible about x and y (K = 3.74e-4 N/mm each at h = 16.25 mm, Richardson error 6.6e-5 from "
    "4.40e-4 at 32.5 mm; E_stretch < 0.001 %: plate bending of the substrate), as the paper says ('flexible "
    "about both'). The design space of our reading (straight runs of >= 2 squares on the 4 x 4 grid, 434 "
    "designs, 151 up to the x/y mirrors, vs the paper's 99) spans K_x/K_y = 0.029 .. 34.5: the bending "
    "stiffness is tailorable by the pattern, the paper's point. The search for 'flexible about y, almost rigid "
    "about x' with a smooth mode (Surface II's description) picks four full-length runs along y (design 150, "
    "K_x/K_y = 34.5 at 32.5 mm, 38.6 at 16.25 mm; mode deviation 0.031 +- 0.010; top 3 unchanged under "
    "refinement). For the piecewise mode with a flat middle third (Surface III's description) the best is "
    "design 147 (outer runs along y, two shortened inner runs and one run along x; deviation 0.063 +- 0.007); "
    "below it the ranking is within the discretisation error (the runners-up swap under refinement). The "
    "paper's Surfaces II/III are shown only as pictures, so the patterns cannot be compared; its similarity "
    "measure (Supplementary S6C) is not in the main text, ours is defined in the notes. Approximations: "
    "homogenised 65 mm ribbons (the 2 x 32.5 mm model changes Surface I's K by 3.5 %), linear analysis about "
    "the designed geometry (not self-morphed; item 5 shows how much self-morphing can change an assembly's "
    "stiffness), two mesh levels (errors with the assumed order 1).",
    "12. **Woven arm (item 5): the paper's mechanism appears only about the designed geometry.** Linearised "
    "about the designed folded box (material tangent), the vertical load at the end cap is carried by pure "
    "stretching (E_stretch 100 %, K = 167 N/mm at h = 3.25 mm, 171 at 6.5) and both diagonal actuation "
    "readings by bending (E_stretch 0.2-0.5 %, K = 0.96 N/mm): K_load/K_actuate = 174 (178 at 6.5), the same "
    "S-vs-B contrast as the "
    "paper's Fig. 5b but a larger ratio than its 25. The ratio is set by the horizontal component of the "
    "actuation: the cap compliance is soft along x (0.48 N/mm) and stiff vertically and laterally (171 and "
    "127 N/mm at h = 6.5 mm), so K(-z)/K(d) = 3.7, 12, 25, 89, 178 for a pull 5, 10, 15, 30, 45 deg off "
    "the vertical (computed from the same 3 x 3 compliance at h = 6.5 mm; the paper does not give the "
    "string's angle, 'upward and "
    "diagonally'). The self-morphed arm behaves differently: with the support loop clamped, the 90 deg "
    "folds (hinges at rest angle pi: ribbons straight across every fold) relax into rounded edges (rest "
    "energy 889 / 917 N·mm at h = 6.5 / 3.25 mm) and the rounded box is no longer stiff vertically: "
    "K_load = 4.0 / 1.0 N/mm, bending-dominated, softer than every actuation reading (K_load/K_actuate "
    "0.50-0.56 at 3.25 mm), and every direction lies within K_stiffest/K_softest = 5.8 at 6.5 mm and 18.8 "
    "at 3.25 mm (not converged in h: the rounded folds keep sharpening), so no reading of the two directions "
    "gives the paper's 25 with the paper's sense (material tangent about the same state: K_load 1.1 N/mm, "
    "K_stiffest/K_softest 27 at 3.25 mm). The paper's prototype keeps sharp folds (pins at the external crossings, "
    "the rigid support, the cap), and its Fig. 5b frames look box-like, so its analysis is probably closer "
    "to our designed-geometry reading; how the paper self-morphs an assembly with 90 deg folds (fold "
    "hinges with rest angle pi/2 or ribbons free to slide) is in its Supplementary Section S2/S6A, not the "
    "main text. The direction readings (load -z = gravity with the support on top; actuation up and back "
    "(-x+z)/sqrt2 or up and out (x+z)/sqrt2) are ours.",
]

NOTES = [
    "Geometry: paper prototypes (5 ribbons of 13 x 0.1905 mm per group, 65 mm patch sides, dense weave); "
    "material Mylar E = 4900 MPa, nu = 0.38; continuous counterpart 2t = 0.381 mm (DESIGN.md), woven "
    "sections: membrane 2t, bending D/4 on overlaps and D/8 on single layers and ribbon lines.",
    "Discretisation error: Richardson estimate |Q(h) - Q(h/2)| / (2^p - 1) at the finest level, p observed "
    "from three levels where monotone, else p = 1 (conservative); 'non-monotone' uses the larger of the "
    "last two differences.",
    "Rest shapes: self-morphing by energy minimisation from the geometry's isometric start (solver "
    "`rest_shape`, 3-2-1 supports); for n > 4, on the coarsest level, `rest_shape(waves=(2, 3, 4))` also "
    "starts from the corner re-embedded as k = 2, 3, 4-wave saddles (where they can carry the sector), each "
    "run to convergence (up to 1000 Newton iterations, the stop reason recorded); the lowest-energy converged "
    "state is kept, the distinct converged states (energy within 1e-6 relative and same wave number = same "
    "state) are listed, and the margins over the next distinct state and over the lowest state with another "
    "wave number are reported; finer levels use the default start only.",
    "Gaussian curvature 'away from the centre' is the curvature of a least-squares quadric fitted to the "
    "vertices within L̄/2 of the centre (centre excluded): the sheet is developable (K = 0 pointwise away "
    "from the centre in the exact isometric limit), so the sign of the *global* curvature is what the "
    "paper's cone/saddle wording refers to; the sector angle (3D angle sum at the centre) gives the "
    "concentrated defect 360 - n 90 directly.",
]


if __name__ == "__main__":
    sys.exit(main())
