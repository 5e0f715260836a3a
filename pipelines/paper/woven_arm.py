"""Item 5: the woven arm, K_load / K_actuate and the energy split of both."""

from __future__ import annotations

import time

import numpy as np

from wovenscan.geometry import assembly_mesh
from wovenscan.solver import distributed_load, linear_solve, make_supports, sheet_model

from .convergence import richardson
from .table import Table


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


if __name__ == "__main__":  # python -m pipelines.paper.woven_arm [--quick] [--out DIR]: item 5 alone
    from .run import run_item

    run_item("5")
