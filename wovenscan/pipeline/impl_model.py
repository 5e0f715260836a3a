"""Stage implementations on the simulated side: rest shape (adaptive h), linear stiffness.

Only these stages import :mod:`wovenscan.solver` (inside the functions), so a scene
that needs no simulated shape never imports it.
"""

from __future__ import annotations

import numpy as np

from .graph import StageOutput


def build_sheet(proto: dict, h: float, *, seed: int = 0):
    """The solver mesh of the prototype at mesh size ``h`` (mm)."""
    from .. import geometry

    ribbons = proto.get("ribbons") or None
    if proto.get("corner"):
        n = int(str(proto["corner"])[2:])
        return geometry.corner_mesh(n, h=h, woven=bool(proto.get("woven", True)),
                                    patch_lengths=proto.get("patch_lengths"), ribbons=ribbons,
                                    seed=seed)
    return geometry.assembly_mesh(proto.get("assembly"), h=h, woven=bool(proto.get("woven", True)),
                                  seed=seed)


def prolong(coarse, fine) -> np.ndarray:
    """The coarse sheet's shape carried onto the fine sheet's vertices
    (:func:`wovenscan.geometry.transfer.prolong`, imported when first needed)."""
    from ..geometry.transfer import prolong as transfer

    return transfer(coarse, fine)


def _solve(proto: dict, h: float, params: dict, *, start=None, log: list | None = None):
    """Rest shape at mesh size ``h``; with ``start`` (a solved coarser sheet) one
    modified-Newton solve from that shape carried onto the new mesh (its mode is kept;
    ``rest_shape(start=...)``), else the solver's default search."""
    import time

    from .. import solver

    t0 = time.perf_counter()
    sheet = build_sheet(proto, h, seed=int(params.get("seed", 0)))
    kw = {"seed": int(params.get("seed", 0)), "material": proto.get("material")}
    if start is not None and params.get("n_starts") is None:
        kw["start"] = start
    elif start is not None:  # the multi-start path asked for: one start, the prolonged shape
        sheet = sheet.with_vertices(prolong(start, sheet))
        kw["n_starts"] = 1
    elif params.get("n_starts") is not None:
        kw["n_starts"] = int(params["n_starts"])
    res = solver.rest_shape(sheet, **kw)
    if log is None:
        return res
    log.append({"h": float(h), "seconds": time.perf_counter() - t0,
                "n_vertices": int(sheet.n_vertices),
                "iterations": int(getattr(res, "iterations", -1)),
                "n_starts": int(kw.get("n_starts") or len(getattr(res, "candidates", ()) or [0])),
                "method": getattr(res, "method", ""),
                "start": "prolonged from the coarser level" if start is not None
                else "solver default starts", "converged": bool(res.converged)})
    return res


def _k0(rest, load, material) -> float:
    from .. import solver

    return float(solver.linear_stiffness(rest.sheet, load=load, material=material, rest=rest).k0)


def rest_shape(inputs: dict, params: dict, ctx) -> StageOutput:
    """Self-morphed rest shape on the coarsest mesh meeting the scene's tolerance.

    With ``params["h"]`` the mesh size is fixed (no estimate). Otherwise the levels
    ``h0, h0/2, ...`` (``h0 = h_max`` or L̄/10, at most ``max_levels``, default 2 to keep a
    scene within a minute) are solved until the Richardson estimate of
    the discretisation error of the requested quantity meets its tolerance: the shape
    (max node-to-surface distance /L̄ against ``deviation_tolerance``) for validation,
    K_0 (relative, against ``stiffness_tolerance``) for stiffness-only scenes.
    """
    proto = params["prototype"]
    warnings: list[str] = []
    adaptive = quantity = None
    solves: list[dict] = []  # every solve: h, seconds, iterations, starts
    if params.get("h") is not None:
        h = float(params["h"])
        from ..solver.meshsize import check_mesh_size  # refused before a hopeless solve

        warnings += check_mesh_size(h, lambda hh: build_sheet(proto, hh),
                                    name="[analyses] h").warnings
        rest = _solve(proto, h, params, log=solves)
    else:
        adaptive, quantity = _adaptive_rest(proto, params, solves)
        h, rest = adaptive.h, adaptive.value
        warnings += adaptive.warnings
    sheet = rest.sheet
    if not bool(getattr(rest, "converged", True)):
        warnings.append(f"rest shape did not converge (residual {getattr(rest, 'residual', np.nan):.3g})")
    m = _rest_metrics(h, rest, adaptive, quantity, solves)
    r = np.linalg.norm(sheet.vertices - sheet.vertices.mean(0), axis=1)
    return StageOutput(value={"sheet": sheet, "result": rest, "h": h}, metrics=m,
                       warnings=warnings,
                       artifacts={"fields": {"points": sheet.vertices, "faces": sheet.faces,
                                             "scalars": {"radius": r}},
                                  "timings": {f"solve h={d['h']:g} mm": d["seconds"]
                                              for d in solves}})


def _adaptive_rest(proto: dict, params: dict, solves: list):
    """The levels ``h0, h0/2, ...`` solved until the requested quantity's error estimate
    meets its tolerance; returns the AdaptiveResult and the quantity's name."""
    from ..deviation.shape import shape_distance
    from ..geometry.adaptive import choose_mesh_size

    lbar = float(build_sheet(proto, 20.0).lbar)
    h0 = float(params.get("h_max") or lbar / 10.0)
    memo: dict = {}
    carry = params.get("prolong", True)

    def evaluate(hh):
        # finer levels start from the finest coarser level solved so far (its mode
        # carried over, one start); the coarsest level tries the solver's starts
        if hh not in memo:
            coarser = [k for k in memo if k > hh]
            start = memo[min(coarser)].sheet if (carry and coarser) else None
            memo[hh] = _solve(proto, hh, params, start=start, log=solves)
        return memo[hh]

    if params.get("target") == "stiffness":
        load = params.get("load") or "axial"
        load = load[0] if isinstance(load, (list, tuple)) else load
        mat = proto.get("material")
        k_memo: dict = {}

        def k_of(r):
            if id(r) not in k_memo:
                k_memo[id(r)] = _k0(r, load, mat)
            return k_memo[id(r)]

        adaptive = choose_mesh_size(
            evaluate, lambda a, b: abs(k_of(a) - k_of(b)) / abs(k_of(b)),
            h0=h0, tol=float(params.get("stiffness_tolerance") or 0.05),
            max_levels=int(params.get("max_levels") or 2))
        return adaptive, "K_0 (relative)"
    adaptive = choose_mesh_size(evaluate, lambda a, b: shape_distance(a.sheet, b.sheet),
                                h0=h0, tol=float(params.get("deviation_tolerance") or 0.01),
                                max_levels=int(params.get("max_levels") or 2))
    return adaptive, "shape (max node distance / L̄)"


def _rest_metrics(h: float, rest, adaptive, quantity, solves: list) -> dict:
    sheet = rest.sheet
    m = {"h": h, "n_vertices": int(sheet.n_vertices), "n_faces": int(sheet.n_faces),
         "lbar": float(sheet.lbar), "energy": float(getattr(rest, "energy", np.nan)),
         "iterations": int(getattr(rest, "iterations", -1)),
         "residual": float(getattr(rest, "residual", np.nan)),
         "max_seam_gap": float(getattr(rest, "max_seam_gap", np.nan)),
         "converged": bool(getattr(rest, "converged", True)),
         "adaptive": None if adaptive is None else dict(adaptive.to_dict(), quantity=quantity),
         "solves": [{k: v for k, v in d.items() if k != "seconds"} for d in solves],
         "units": {"h": "mm", "lbar": "mm", "energy": "N*mm", "residual": "N",
                   "max_seam_gap": "mm"}}
    m["summary"] = [{"label": "solver mesh size h", "value": h, "unit": "mm"},
                    {"label": "L̄", "value": m["lbar"], "unit": "mm"},
                    {"label": "rest-shape energy", "value": m["energy"], "unit": "N*mm"}]
    if adaptive is not None:
        m["summary"].append({"label": f"estimated discretisation error ({quantity})",
                             "value": adaptive.estimate, "unit": "1"})
    return m


def stiffness(inputs: dict, params: dict, ctx) -> StageOutput:
    """Linear stiffness K_0 and energy split of the rest shape for one load case."""
    from .. import solver

    rest = inputs["rest"].value
    res = solver.linear_stiffness(rest["sheet"], load=params["load"], material=params.get("material"),
                                  rest=rest["result"])
    m = {"load": params["load"], "k0": float(res.k0), "e_stretch": float(res.e_stretch),
         "e_bend": float(res.e_bend), "h": float(rest["h"]),
         "boundary_conditions": str(getattr(res, "boundary_conditions", "")),
         "units": {"k0": "N/mm", "e_stretch": "1", "e_bend": "1", "h": "mm"}}
    m["summary"] = [{"label": f"K_0 simulated ({params['load']})", "value": m["k0"], "unit": "N/mm"},
                    {"label": f"E_stretch ({params['load']})", "value": m["e_stretch"], "unit": "1"}]
    return StageOutput(value=res, metrics=m, warnings=list(getattr(res, "warnings", ()) or ()))
