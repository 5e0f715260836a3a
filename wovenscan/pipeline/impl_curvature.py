"""Stage implementations: curvature maps and metrics, damage index P_norm."""

from __future__ import annotations

import dataclasses

import numpy as np

from .graph import StageOutput


def _plain(obj) -> dict:
    """A metrics dataclass as a JSON-ready dict (arrays dropped if large)."""
    out = {}
    items = dataclasses.asdict(obj).items() if dataclasses.is_dataclass(obj) else dict(obj).items()
    for k, v in items:
        if isinstance(v, np.ndarray):
            if v.size > 16:
                continue
            v = v.tolist()
        out[k] = v
    return out


def curvature(inputs: dict, params: dict, ctx) -> StageOutput:
    """|H| per point of the preprocessed scan, |H|^5% and the yield areas."""
    from ..curvature import curvature_metrics, estimate_curvature

    scan = inputs["scan"].value
    res = estimate_curvature(scan, method=params.get("method", "quadric"),
                             radius=params.get("radius"))
    # thickness is the ribbon thickness t; the bending thickness is t (woven) or 2t
    met = curvature_metrics(res, E=params["E"], thickness=params["thickness"],
                            sigma_y=params["sigma_y"], woven=bool(params.get("woven", True)))
    m = met.to_dict() if hasattr(met, "to_dict") else _plain(met)
    m = _plain(m)
    m.update({"method": res.method, "radius_mm": float(res.radius_mm),
              "noise_mm": float(res.noise_mm), "n_points": int(len(res.H))})
    m.setdefault("units", {})
    m["units"] = dict({k: "1/mm" for k in m if k.startswith("h_")}, **m["units"],
                      radius_mm="mm", noise_mm="mm")
    h_yield = float(getattr(met, "h_yield", np.nan))
    m["summary"] = [
        {"label": "|H|^5% (mean of top 5%)", "value": float(met.h_abs_top5_mean), "unit": "1/mm"},
        {"label": "median |H|", "value": float(getattr(met, "h_abs_median", np.nan)),
         "unit": "1/mm"},
        {"label": "|H|_yield", "value": h_yield, "unit": "1/mm"},
        {"label": "area fraction above yield",
         "value": float(getattr(met, "area_fraction_above_yield", np.nan)), "unit": "1"},
        {"label": "curvature radius", "value": float(res.radius_mm), "unit": "mm"},
    ]
    h_abs = np.asarray(res.h_abs, dtype=np.float64)
    above = (h_abs > h_yield).astype(np.float64) if np.isfinite(h_yield) else np.zeros_like(h_abs)
    pts = getattr(res, "points", None)
    pts = scan.points if pts is None else pts
    faces = getattr(res, "faces", None)
    warn = list(getattr(res, "warnings", ()) or ()) + list(getattr(met, "warnings", ()) or ())
    clim_hi = max(float(np.nanpercentile(h_abs, 99.5)) if h_abs.size else 0.0,
                  1.2 * h_yield if np.isfinite(h_yield) else 0.0)
    return StageOutput(
        value={"result": res, "metrics": met}, metrics=m, warnings=warn,
        artifacts={"fields": {"points": pts, "faces": faces,
                              "scalars": {"H": np.asarray(res.H, dtype=np.float64),
                                          "h_abs": h_abs, "above_yield": above}},
                   # ASCII titles: VTK's bundled font has no Greek letters
                   "maps": [{"field": "h_abs", "title": f"abs(H), red: above H_yield = {h_yield:.3g} 1/mm",
                             "unit": "abs(H) 1/mm", "highlight_above": h_yield
                             if np.isfinite(h_yield) else None,
                             "clim": (0.0, clim_hi) if clim_hi > 0 else None}]})


def damage(inputs: dict, params: dict, ctx) -> StageOutput:
    """P_norm from the initial and unloaded scans' curvature metrics (no recomputation).

    Raises (through the stage) when |H|^5%_initial is too small for the ratio to mean
    anything (DESIGN.md, "Bad input").
    """
    from ..curvature.damage import p_norm_from_metrics

    ini = inputs["initial"].value["metrics"]
    unl = inputs["unloaded"].value["metrics"]
    p, pstd, meaningful, flags = p_norm_from_metrics(
        ini, unl, min_rel_initial=params.get("pnorm_min_rel_initial"), on_flat="raise")
    m = {"p_norm": p, "p_norm_std": pstd, "meaningful": meaningful, "flags": list(flags),
         "h_abs_top5_initial": float(ini.h_abs_top5_mean),
         "h_abs_top5_unloaded": float(unl.h_abs_top5_mean), "h_yield": float(ini.h_yield),
         "units": {"p_norm": "1", "p_norm_std": "1", "h_abs_top5_initial": "1/mm",
                   "h_abs_top5_unloaded": "1/mm", "h_yield": "1/mm"}}
    m["summary"] = [{"label": "P_norm (damage)", "value": p, "unit": "1"},
                    {"label": "P_norm standard uncertainty", "value": pstd, "unit": "1"}]
    return StageOutput(value=m, metrics=m, warnings=list(flags))
