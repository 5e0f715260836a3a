"""Corner stiffness runs shared by items 2, 3 and 4: K_0 of Bi_n about its rest shape under
the load models of the solver (point, disc, jaws, rigid plate)."""

from __future__ import annotations

import time

import numpy as np

from wovenscan.geometry import corner_mesh
from wovenscan.solver import distributed_load, linear_solve, linear_stiffness, make_supports, rest_shape, sheet_model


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
            # the test's set-up (K_0,norm uses it for every corner): clamp jaws at the vertices,
            # a bonded frictionless rigid plate on the apex region
            kp = linear_stiffness(sheet, load="axial", material=material, rest=rest, load_model="plate",
                                  section=section)
            out["axial_plate"] = {"k0": float(kp.k0), "e_stretch": float(kp.e_stretch),
                                  "bc": kp.boundary_conditions}
    out["time_s"] = time.perf_counter() - t0
    return out


