"""Item col: the 8 x Bi3 column under axial compression and three-point bending."""

from __future__ import annotations

import time

import numpy as np

from wovenscan.geometry import assembly_mesh
from wovenscan.solver import (line_nodes, plane_nodes, plate_compression, rest_shape, sheet_model,
                              three_point_bending)

from .convergence import richardson
from .table import Table


def column_stiffness(h: float, *, woven: bool, rest_iter: int = 1000) -> dict:
    """8 x Bi3 column (a closed 130 mm box of 8 Bi3 corners) under axial compression and
    three-point bending, linearised about its self-morphed rest shape.

    Set-ups on physical regions (:mod:`wovenscan.solver.setups`), regions picked on the
    start box and kept on the rest shape:

    - axial: bonded frictionless rigid plates on the two end faces (z = 0 fixed, z = 130
      driven by -delta): every node of a face shares the plate's normal displacement and
      slides freely across it; K_0 = plate force / delta.
    - three-point bending: frictionless line supports (u_x = 0) on the edges x = 0,
      z = 0 and x = 0, z = 130 (the span ends), a 1 N line load along -x on the line
      x = 130, z = 65 (mid-span, lumped by tributary length); K_0 = P^2 / (f . u).
    """
    t0 = time.perf_counter()
    sheet = assembly_mesh("column8", h=h, woven=woven)
    rest = rest_shape(sheet, max_iter=rest_iter)
    x0 = sheet.vertices
    x = rest.sheet.vertices if rest.converged else x0
    model = sheet_model(sheet, woven=woven, x=x)
    out = {"h": h, "woven": woven, "rest_converged": bool(rest.converged), "rest_reason": rest.reason,
           "n_vertices": len(x), "linearised_about": "rest shape" if rest.converged else "start (box) geometry"}
    lo, hi = x0.min(0), x0.max(0)
    ax = plate_compression(model, top=plane_nodes(x0, 2, hi[2]), bottom=plane_nodes(x0, 2, lo[2]), axis=2)
    ey = np.array([0.0, 1.0, 0.0])
    bend = three_point_bending(
        model, supports=[line_nodes(x0, [lo[0], 0.0, lo[2]], ey), line_nodes(x0, [lo[0], 0.0, hi[2]], ey)],
        load_nodes=line_nodes(x0, [hi[0], 0.0, 0.5 * (lo[2] + hi[2])], ey), normal=0, line_direction=ey)
    for key, r in (("axial", ax), ("bending", bend)):
        out[key] = {"k0": r.k0, "e_stretch": r.e_stretch, "bc": r.boundary_conditions,
                    "imbalance": r.imbalance, "rigid_reaction": r.rigid_reaction}
    out["time_s"] = time.perf_counter() - t0
    return out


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
        T.add("col", f"column8 {name} K_0 continuous", "—", richardson(hh, kc), unit="N/mm")
        T.add("col", f"column8 {name} K_cont/K_woven", "< 2 (axial), > axial (bending); Fig. 2e(iii)",
              richardson(hh, kc / kw), fmt="{:.3f}", note=about)
        T.add("col", f"column8 {name} E_stretch (woven)", "Fig. 2e(ii)",
              richardson(hh, [100 * r[load]["e_stretch"] for r in runs[True]]), unit="%", fmt="{:.1f}")
        T.add("col", f"column8 {name} force balance, max |sum of reactions + load| / P", "0 (equilibrium)",
              max(r[load]["imbalance"] for w in (True, False) for r in runs[w]), fmt="{:.1e}",
              note="also the largest reaction at the rigid-mode restraint / P: "
                   f"{max(r[load]['rigid_reaction'] for w in (True, False) for r in runs[w]):.1e}")
        T.notes.append(f"column8 {name} boundary conditions (`wovenscan.solver.setups`, finest mesh): "
                       f"{runs[True][-1][load]['bc']}")
    details["column8"] = {"woven": runs[True], "continuous": runs[False]}
    return runs


if __name__ == "__main__":  # python -m pipelines.paper.column [--quick] [--out DIR]: item col alone
    from .run import run_item

    run_item("col")
