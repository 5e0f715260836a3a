"""Stage implementations: curvature maps and metrics, damage index P_norm."""

from __future__ import annotations

import logging

from ..curvature.settings import NODE_FIELDS
from .graph import StageOutput


def curvature(inputs: dict, params: dict, ctx) -> StageOutput:
    """|H| per point of the preprocessed scan, |H|^5% and the yield areas.

    ``params`` is a :class:`~wovenscan.curvature.settings.CurvatureSettings` as a dict
    (the planner's :func:`~wovenscan.curvature.settings.settings_from_manifest`); the
    standalone ``wovenscan curvature`` command runs the same
    :func:`~wovenscan.curvature.settings.surface_curvature`.
    """
    from ..curvature.settings import CurvatureSettings, surface_curvature

    scan = inputs["scan"].value
    sc = surface_curvature(scan, CurvatureSettings.from_dict(params))
    res, met = sc.result, sc.metrics
    m = sc.record()
    h_yield = float(met.h_yield)
    m["summary"] = [
        {"label": "|H|^5% (mean of top 5%)", "value": float(met.h_abs_top5_mean), "unit": "1/mm",
         "uncertainty": float(met.h_abs_top5_std)},
        {"label": "median |H|", "value": float(met.h_abs_median), "unit": "1/mm"},
        {"label": "|H|_yield", "value": h_yield, "unit": "1/mm"},
        {"label": "area fraction above yield", "value": float(met.area_fraction_above_yield),
         "unit": "1"},
        {"label": "curvature radius", "value": float(res.radius_mm), "unit": "mm"},
    ]
    warn = list(res.warnings or ())
    return StageOutput(
        value={"result": res, "metrics": met}, metrics=m, warnings=warn,
        artifacts={"fields": {"points": res.points, "faces": res.faces,
                              "scalars": sc.node_scalars(), "units": dict(NODE_FIELDS)}})


def damage(inputs: dict, params: dict, ctx) -> StageOutput:
    """P_norm from the initial and unloaded scans' curvature metrics (no recomputation).

    Raises (through the stage) when |H|^5%_initial is too small for the ratio to mean
    anything (DESIGN.md, "Bad input").
    """
    from ..curvature.damage import NOT_SIGNIFICANT, p_norm_from_metrics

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
    notes = [f for f in flags if f.startswith(NOT_SIGNIFICANT)]
    for f in notes:  # a finding about the prototype, not something to fix
        logging.getLogger(__name__).info("damage: %s", f[len(NOT_SIGNIFICANT):])
    if notes:
        m["note"] = notes[0][len(NOT_SIGNIFICANT):]
    return StageOutput(value=m, metrics=m, warnings=[f for f in flags if f not in notes])
