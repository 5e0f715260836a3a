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
    """Rest shape of woven Bi_n at mesh size h (and, for n > 4, a mode search)."""
    t0 = time.perf_counter()
    sheet = corner_mesh(n, h=h)
    res = rest_shape(sheet, n_starts=1)
    found = [("default", res)]
    if n > 4 and modes:
        # other wave numbers of the saddle start: a mode search over k = 2, 3, 4
        kdef = 2 if n <= 6 else 3
        for k in (2, 3, 4):
            if k == kdef:
                continue
            try:
                s2 = corner_mesh(n, h=h, saddle_k=k)
            except Exception:  # a k-wave start that cannot carry the sector  # noqa: BLE001
                continue
            found.append((f"saddle_k={k}", rest_shape(s2, n_starts=1, max_iter=80)))
    out = {"n": n, "h": h, "n_vertices": sheet.n_vertices, "lbar": float(sheet.lbar)}
    mode_rows = []
    for label, r in found:
        x = r.sheet.vertices
        ax = corner_axis(r.sheet, x)
        k, dom = wave_number(r.sheet, x, ax) if n > 4 else (0, float("nan"))
        mode_rows.append({"start": label, "energy": float(r.energy), "converged": bool(r.converged),
                          "waves": k, "dominance": dom, "reason": r.reason})
    best = min((m for m in zip(found, mode_rows) if m[1]["converged"]), key=lambda m: m[1]["energy"],
               default=(found[0], mode_rows[0]))
    (label, r), mrow = best
    x = r.sheet.vertices
    ax = corner_axis(r.sheet, x)
    hgt, wid = height_width(x, ax)
    K = quadric_gaussian_curvature(x, sheet.centre, ax, 0.5 * sheet.lbar)
    out.update({
        "converged": bool(r.converged), "reason": r.reason, "energy": float(r.energy),
        "max_edge_strain": float(r.max_edge_strain),
        "sector_angle_deg": centre_angle_sum(x, sheet.faces, sheet.centre),
        "K_fit_L2": K * float(sheet.lbar) ** 2,
        "height_over_width": hgt / wid, "height": hgt, "width": wid,
        "mode_start": label, "waves": mrow["waves"], "modes": mode_rows,
        "vertices": x, "faces": sheet.faces, "axis": ax, "time_s": time.perf_counter() - t0,
    })
    if n > 4:
        # energy margin of the lowest-energy mode over the next *distinct* mode found
        conv = [m for m in mode_rows if m["converged"]]
        e_best = mrow["energy"]
        others = [m["energy"] for m in conv if m["waves"] != mrow["waves"]]
        out["next_mode_energy"] = min(others) if others else float("nan")
        out["energy_margin_rel"] = (min(others) - e_best) / e_best if others else float("nan")
    return out


# ================================================================== item 2/3: stiffness
def disc_load_stiffness(sheet, rest, *, material=None, woven=None, radius=None, direction=None) -> dict:
    """Axial K_0 with the unit load spread uniformly over a small disc around the centre.

    The solver's ``linear_stiffness(load="axial")`` puts P = 1 N on the single centre
    node. A point force on a membrane has a logarithmically divergent displacement, so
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
    model = sheet_model(sheet, material=material, woven=woven, x=x)
    lin = linear_solve(model, make_supports(len(x), clamp=far), f)
    return {"k0": 1.0 / float(f @ lin.u), "e_stretch": float(lin.e_stretch),
            "bc": f"clamped (x, y, z fixed) at the {len(far)} outer patch corners; 1 N uniform traction over the "
                  f"{len(faces)} faces within {r0:g} mm of the centre along the axis (centre -> centroid of "
                  f"the clamped corners); K = P^2 / (f . u)"}


def corner_stiffness(n: int, h: float, *, woven: bool, loads=("axial", "bending"), material=None,
                     ribbons=None, extra_pins=0, seed: int = 0) -> dict:
    t0 = time.perf_counter()
    sheet = corner_mesh(n, h=h, woven=woven, ribbons=ribbons, extra_pins=extra_pins, seed=seed)
    rest = rest_shape(sheet, material=material)
    out = {"n": n, "h": h, "woven": woven, "rest_converged": bool(rest.converged),
           "rest_reason": rest.reason, "n_vertices": sheet.n_vertices, "pins": int(len(sheet.pins))}
    for load in loads:
        k = linear_stiffness(sheet, load=load, material=material, rest=rest)
        out[load] = {"k0": float(k.k0), "e_stretch": float(k.e_stretch), "bc": k.boundary_conditions}
        if load == "axial":
            out["axial_disc"] = disc_load_stiffness(sheet, rest, material=material, woven=woven,
                                                    direction=k.direction)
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
def column_stiffness(h: float, *, woven: bool, rest_iter: int = 60) -> dict:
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
            if "## Notes" in txt:
                for line in txt.split("## Notes", 1)[1].splitlines():
                    if line.startswith("- ") and line[2:] not in general_notes and not line.startswith("- Run time") \
                            and line[2:] not in self.notes:
                        self.notes.append(line[2:])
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
        lines = [header, ""] + [m for m in previous_modes if m != f"Mode: `{mode}`."] + [f"Mode: `{mode}`.", "",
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
            r = rest_item(n, h, modes=(n > 4 and h == lv[n][0]))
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
            r = [x for x in rs if "energy_margin_rel" in x and math.isfinite(x.get("energy_margin_rel", float("nan")))]
            last = rs[-1]
            T.add("1", f"Bi{n} lowest-energy mode (waves around the centre)", "— (saddle-like)",
                  f"{last['waves']}-wave (start {last['mode_start']})")
            if r:
                T.add("1", f"Bi{n} energy margin over the next mode, (E2 − E1)/E1", "—",
                      richardson([x["h"] for x in r], [x["energy_margin_rel"] for x in r]), fmt="{:.3g}",
                      note="modes found: " + "; ".join(
                          f"h={x['h']:g}: " + ", ".join(f"{m['start']}→{m['waves']}w E={m['energy']:.4g}"
                                                      f"{'' if m['converged'] else ' (not conv.)'}"
                                                      for m in x["modes"]) for x in r))
            else:
                T.add("1", f"Bi{n} energy margin over the next mode", "—",
                      "no second converged mode",
                      note="starts tried: " + "; ".join(
                          f"h={x['h']:g}: " + ", ".join(f"{m['start']}→{m['waves']}w E={m['energy']:.4g}"
                                                      f"{'' if m['converged'] else ' (not converged)'}"
                                                      for m in x["modes"]) for x in rs if len(x["modes"]) > 1))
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
    for load, pr, pes in (("axial", "≈ 1.5", "82%"), ("axial_disc", "≈ 1.5", "82%"), ("bending", "≈ 3.5", "43%")):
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
    lv = (6.5, 3.25)
    out = {}
    # --- ribbon density: 5 x 13 mm (paper) vs 10 x 6.5 mm ribbons on the same 65 mm patches
    dens = {}
    for label, rib, levels in (("5 x 13 mm", None, lv), ("10 x 6.5 mm", {"count": 10, "width": 6.5},
                                                         (3.25,) if quick else (3.25, 1.625))):
        runs = [corner_stiffness(3, h, woven=True, ribbons=rib) for h in levels]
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


def item5(T: Table, hs, details, log, quick=False):
    T.add("5", "woven arm K_load/K_actuate", "≈ 25", "not computed")
    T.notes.append("Item 5 (arm) not computed: `assembly_mesh('arm')` builds the elbow-without-cap (4441 nodes at "
                   "h = 6.5 mm, folded polycube start), but its self-morphed rest shape (solver `rest_shape`) was "
                   "not obtained in the time available on 2 shared cores, and a linear analysis about the folded "
                   "start is not an equilibrium (90° folds with hinge rest angle π carry unbalanced moments), "
                   "so no K_load/K_actuate is reported rather than a meaningless one.")
    return None


def item6(T: Table, hs, details, log, quick=False):
    T.add("6", "metasurface bending stiffness about x, y; design ranking", "Fig. 4c (qualitative)",
          "not computed")
    T.notes.append("Item 6 (metasurfaces) not computed: Surface I is a 9 x 9 grid of 130 mm Bi4 squares with 16 "
                   "half-columns (~4e4 nodes at the coarsest ribbon-aligned h = 6.5 mm); each design needs a "
                   "self-morphed rest shape before a linear bending analysis, far beyond the time budget, and the "
                   "design enumerator's default reading gives 434 designs, not the paper's 99 "
                   "(`wovenscan.geometry.designs`).")
    return None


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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="two mesh levels, fewer cases (< ~3 min)")
    ap.add_argument("--out", default=str(ROOT / "pipelines" / "results"))
    ap.add_argument("--only", default="", help="comma-separated items to run (1,2,col,bc,3,4,5,6,7); the rows of the "
                    "other items already in --out/paper_table.csv are kept")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    quick = args.quick
    hs = (6.5, 3.25) if quick else (6.5, 3.25, 1.625)
    items = set(args.only.split(",")) if args.only else {"1", "2", "col", "bc", "3", "4", "5", "6", "7"}
    if quick and not args.only:
        items.discard("col")
        items.discard("7")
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
    merged.update(_jsonable(details))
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
    "1. **Axial point-load K_0 is mesh-dependent (not a converged quantity).** The solver's "
    "`linear_stiffness(load='axial')` applies 1 N at the single centre node. A point force on a membrane has "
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
    "5. **K_0,norm average** (item 3) is ≈ 1.1 from our axial cases (all within 1..8 as the paper says), below "
    "the paper's 1.436 for the reason in (2). The paper's K_0,norm values are *measured* (Fig. 2f, "
    "compression between plates, five samples), so friction, pins, imperfect seams and plate contact also "
    "enter there; a bar-and-hinge linear analysis with the DESIGN.md sections cannot be expected to match "
    "experiment-level numbers without calibration, and none was done.",
    "5b. **Bi5/Bi6 axial K_0,norm is ill-conditioned in this model** (it can even fall below 1, e.g. Bi5 "
    "at h = 3.25: woven 349 vs continuous 285 N/mm, while at 6.5 mm: 206 vs 580). The solver's axial load "
    "acts along centre -> centroid of the clamped far corners; for a 2-wave saddle those corners lie "
    "alternately above and below the centre, so the direction (and which saddle orientation the woven and "
    "the continuous sheet self-morph into) varies between meshes and between the two sheets. The paper "
    "compresses Bi5/Bi6 between plates (contact), which fixes the direction; a faithful comparison needs that "
    "load case (plates/contact or a prescribed direction), missing from the solver's `linear_stiffness`. The "
    "Bi5/Bi6 rows and the average that includes them are therefore not a test of the model.",
    "6. **8 x Bi3 column** (item col, not in the committed full run for time): one separate invocation of "
    "this script's `column_stiffness(6.5, woven=...)` (rest shapes converged, single level, so no "
    "discretisation error) gave woven / continuous K_0 = 25.85 / 63.19 N/mm axially (E_stretch 89 % / 72 %, "
    "ratio 2.44) and 0.684 / 2.166 N/mm in three-point bending (E_stretch 75 % / 72 %, ratio 3.17). The "
    "axial ratio is higher than the Bi3's because our axial BC loads the whole top face, whose flat middle "
    "(a Bi4-like face centre) is loaded out of plane; the paper's column BCs (red crosses in Fig. 2e(ii)) "
    "are not specified in the text. Run `--only col` to regenerate these rows.",
    "8. **Sensitivities (item 4, quick levels 6.5/3.25 mm)**. Ribbon density: 10 x 6.5 mm ribbons on the "
    "same patches lower the woven K_0 (axial disc load 364.5 -> 333.2 N/mm, bending 0.714 -> 0.711 N/mm): "
    "'slightly lower', as the paper reports. Pins: the prototype already has 27 split-pin nodes; adding 2, 6 "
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
]

NOTES = [
    "Geometry: paper prototypes (5 ribbons of 13 x 0.1905 mm per group, 65 mm patch sides, dense weave); "
    "material Mylar E = 4900 MPa, nu = 0.38; continuous counterpart 2t = 0.381 mm (DESIGN.md), woven "
    "sections: membrane 2t, bending D/4 on overlaps and D/8 on single layers and ribbon lines.",
    "Discretisation error: Richardson estimate |Q(h) - Q(h/2)| / (2^p - 1) at the finest level, p observed "
    "from three levels where monotone, else p = 1 (conservative); 'non-monotone' uses the larger of the "
    "last two differences.",
    "Rest shapes: self-morphing by energy minimisation from the geometry's isometric start (solver "
    "`rest_shape`, 3-2-1 supports); for n > 4, on the coarsest level, saddle starts with k = 2, 3, 4 waves "
    "(where they can carry the sector; the non-default ones limited to 80 Newton iterations) are tried, the "
    "lowest-energy converged state is kept and the margin to the next distinct mode reported; finer levels "
    "use the default start only.",
    "Gaussian curvature 'away from the centre' is the curvature of a least-squares quadric fitted to the "
    "vertices within L̄/2 of the centre (centre excluded): the sheet is developable (K = 0 pointwise away "
    "from the centre in the exact isometric limit), so the sign of the *global* curvature is what the "
    "paper's cone/saddle wording refers to; the sector angle (3D angle sum at the centre) gives the "
    "concentrated defect 360 - n 90 directly.",
]


if __name__ == "__main__":
    sys.exit(main())
