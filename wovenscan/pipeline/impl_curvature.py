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
    met = curvature_metrics(res, E=params["E"], thickness=params["thickness"],
                            sigma_y=params["sigma_y"])
    m = _plain(met)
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
                   "maps": [{"field": "h_abs", "title": "|H| (red: above |H|_yield)",
                             "unit": "|H| (1/mm)", "highlight_above": h_yield
                             if np.isfinite(h_yield) else None,
                             "clim": (0.0, clim_hi) if clim_hi > 0 else None}]})


def damage(inputs: dict, params: dict, ctx) -> StageOutput:
    """P_norm from the initial and unloaded scans' curvature metrics."""
    from ..curvature import damage as _damage

    ini = inputs["initial"].value
    unl = inputs["unloaded"].value
    res = _damage(ini["metrics"], unl["metrics"])
    m = _plain(res)
    m.setdefault("units", {"p_norm": "1"})
    m["summary"] = [{"label": "P_norm (damage)", "value": float(res.p_norm), "unit": "1"}]
    return StageOutput(value=res, metrics=m, warnings=list(getattr(res, "warnings", ()) or ()))
