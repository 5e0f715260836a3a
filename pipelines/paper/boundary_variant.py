"""Item bc: Bi3 stiffness with the seam tips clamped instead of the far patch corners."""

from __future__ import annotations

import numpy as np

from wovenscan.geometry import corner_mesh
from wovenscan.solver import distributed_load, linear_solve, linear_stiffness, make_supports, nodal_load, rest_shape, sheet_model

from .convergence import richardson
from .table import Table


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


if __name__ == "__main__":  # python -m pipelines.paper.boundary_variant [--quick] [--out DIR]: item bc alone
    from .run import run_item

    run_item("bc")
