"""Item 7: displacement-controlled compression of Bi3 (nonlinear path, yield onset)."""

from __future__ import annotations

import math

import numpy as np

from wovenscan.geometry import corner_mesh
from wovenscan.solver import make_supports, rest_shape, sheet_model

from .common import MYLAR
from .table import Table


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


if __name__ == "__main__":  # python -m pipelines.paper.compression [--quick] [--out DIR]: item 7 alone
    from .run import run_item

    run_item("7")
