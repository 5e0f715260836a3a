"""Stage implementations on scans: load, preprocess, register, deviation.

Each function has the stage signature ``fn(inputs, params, ctx) -> StageOutput``;
heavy modules are imported inside the functions.
"""

from __future__ import annotations

import numpy as np

from .graph import StageOutput


def load(inputs: dict, params: dict, ctx) -> StageOutput:
    """Read ``inputs["file"]`` with :func:`wovenscan.io.read_scan` (in mm)."""
    import warnings

    from ..io import read_scan

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the Scan carries them in .warnings
        scan = read_scan(inputs["file"], unit=params.get("unit"))
    m = {"n_points": scan.n_points, "n_faces": scan.n_faces, "unit": scan.unit,
         "unit_guessed": bool(scan.unit_guessed), "content_hash": scan.content_hash,
         "bounds": scan.bounds(), "units": {"bounds": "mm"}}
    return StageOutput(value=scan, metrics=m, warnings=list(scan.warnings))


def _preprocess_config(params: dict):
    from ..registration import PreprocessConfig

    # a corner's patches are (near-)planar and hold ~1/n of the points each: plane
    # removal (tables, plates) would cut them away, so it is off unless asked for
    cfg = PreprocessConfig(remove_planes=bool(params.get("remove_planes", False)),
                           seed=int(params.get("seed", 0)))
    return cfg


def preprocess_scan(scan, params: dict | None = None):
    """:func:`wovenscan.registration.preprocess` with the scene's ``preprocess_*`` options.

    The one preprocessing of ``process`` and of the standalone ``curvature`` and
    ``damage`` commands (which pass no options), so both see the same points.
    """
    from ..registration import preprocess as _pre

    return _pre(scan, _preprocess_config(params or {}))


def preprocess(inputs: dict, params: dict, ctx) -> StageOutput:
    """Clean the loaded scan with :func:`wovenscan.registration.preprocess`."""
    scan = inputs["scan"].value
    res = preprocess_scan(scan, params)
    steps = [s.as_dict() for s in res.report]
    m = {"n_points_in": scan.n_points, "n_points_out": res.scan.n_points, "steps": steps}
    m["summary"] = []
    removed = scan.n_points - res.scan.n_points
    if removed:
        m["summary"].append({"label": "points removed by preprocessing", "value": removed,
                             "unit": ""})
    return StageOutput(value=res.scan, metrics=m, warnings=list(res.warnings))


def _reference_scan(rest_value):
    """The simulated rest shape as a mesh :class:`~wovenscan.io.Scan`."""
    from ..io import Scan

    sheet = rest_value["sheet"]
    return Scan(points=sheet.vertices, faces=sheet.faces)


def register(inputs: dict, params: dict, ctx) -> StageOutput:
    """Register the preprocessed scan onto the simulated rest shape."""
    from ..registration import RegistrationConfig, register as _reg

    scan = inputs["scan"].value
    rest = inputs["rest"].value
    sheet = rest["sheet"]
    cfg = RegistrationConfig(lbar=float(sheet.lbar), seed=int(params.get("seed", 0)))
    res = _reg(scan, sheet, cfg)
    registered = scan.transformed(res.matrix)
    m = {"matrix": np.asarray(res.matrix), "rmse": float(res.rmse), "fitness": float(res.fitness),
         "overlap": float(getattr(res, "overlap", np.nan)), "iterations": int(res.iterations),
         "converged": bool(res.converged), "scale": float(res.scale),
         "rmse_rel": float(res.rmse) / float(sheet.lbar),
         "units": {"rmse": "mm", "matrix": "mm (T_ref_from_scan)", "rmse_rel": "1 (/L_bar)"}}
    m["summary"] = [{"label": "registration RMSE / L̄", "value": m["rmse_rel"], "unit": "1"},
                    {"label": "registration fitness", "value": m["fitness"], "unit": "1"}]
    return StageOutput(value={"scan": registered, "matrix": np.asarray(res.matrix)}, metrics=m,
                       warnings=list(res.warnings))


def deviation(inputs: dict, params: dict, ctx) -> StageOutput:
    """δ per simulated node to the registered scan (``compute_deviation``)."""
    from ..deviation import compute_deviation
    from ..deviation.output import NODE_UNITS, deviation_scan

    reg = inputs["registered"].value
    rest = inputs["rest"].value
    sheet = rest["sheet"]
    res = compute_deviation(sheet.vertices, reg["scan"], lbar=float(sheet.lbar),
                            coverage_radius=params.get("coverage_radius"),
                            reference_faces=sheet.faces)
    nodes = deviation_scan(res, sheet.vertices, sheet.faces)  # the names `deviation` writes
    m = dict(res.summary())
    rel = "1 (delta/L_bar)"
    m["units"] = {"max": rel, "mean": rel, "rms": rel, "p95": rel, "hausdorff": "1 (/L_bar)",
                  "hausdorff_forward": "1 (/L_bar)", "hausdorff_reverse": "1 (/L_bar)",
                  "coverage": "1", "lbar": "mm", "coverage_radius_mm": "mm"}
    m["summary"] = [
        {"label": "max δ/L̄", "value": m["max"], "unit": "1"},
        {"label": "mean δ/L̄", "value": m["mean"], "unit": "1"},
        {"label": "RMS δ/L̄", "value": m["rms"], "unit": "1"},
        {"label": "95th percentile δ/L̄", "value": m["p95"], "unit": "1"},
        {"label": "Hausdorff / L̄", "value": m["hausdorff"], "unit": "1"},
        {"label": "coverage", "value": m["coverage"], "unit": "1"},
    ]
    warn = list(getattr(res, "warnings", []) or [])
    return StageOutput(
        value=res, metrics=m, warnings=warn,
        artifacts={"fields": {"points": sheet.vertices, "faces": sheet.faces,
                              "scalars": dict(nodes.scalars), "units": dict(NODE_UNITS)}})
