"""Regression of curvature metrics against stored baselines.

Baseline file (JSON)::

    {
      "format": "wovenscan-metrics-baseline",
      "version": 1,
      "description": "...",
      "datasets": {
        "<dataset>": {
          "source": "how the values were produced",
          "metrics": {
            "h_abs_top5_mean": {"value": 0.0201, "rtol": 0.02, "atol": 0.0},
            "p_norm": {"value": 0.41, "atol": 0.05}
          }
        }
      }
    }

A metric passes when ``|result - value| <= atol + rtol * |value|`` (``rtol`` defaults to
``TOL.regress_rtol``, ``atol`` to 0). A metric of the baseline missing from the results
fails; metrics only in the results are listed as "new" and do not fail.

Results may be given as

- a file of the same layout, whose metric entries are numbers or ``{"value": x}``;
- a single result file (``curvature.json`` / ``damage.json`` written by the CLI): its
  top-level numeric keys are the metrics, the dataset is its ``"dataset"`` key or, when
  absent, the name of the folder holding it;
- a ``process`` results folder or its ``metrics.json``: each ``curvature[<scan>]``
  stage gives dataset ``<scene>/<scan>``, each ``damage[<scan>]`` stage
  ``<scene>/damage`` (``<scene>/damage[<scan>]`` when the scene has several unloaded
  scans), the names the standalone commands give a scan of a scene;
- a folder: every ``curvature.json`` / ``damage.json`` / ``metrics.json`` below it,
  dataset = its ``"dataset"`` key or the relative folder (metrics of the files of one
  folder are merged).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from ..errors import RegressionError
from ..files import write_json_atomic
from ..tolerances import TOL

FORMAT = "wovenscan-metrics-baseline"
RESULT_FILES = ("curvature.json", "damage.json", "metrics.json")


@dataclass(frozen=True)
class MetricSpec:
    value: float
    rtol: float
    atol: float


@dataclass(frozen=True)
class Drift:
    """One row of a regression report."""

    dataset: str
    metric: str
    baseline: float
    value: float
    abs_drift: float
    rel_drift: float
    atol: float
    rtol: float
    status: str  # "ok", "drift", "missing", "new"

    @property
    def failed(self) -> bool:
        return self.status in ("drift", "missing")


@dataclass(frozen=True)
class RegressionReport:
    rows: list
    baseline_path: str
    results_path: str

    @property
    def passed(self) -> bool:
        return not any(r.failed for r in self.rows)

    @property
    def n_failed(self) -> int:
        return sum(r.failed for r in self.rows)

    def table(self) -> str:
        """Plain-text table of every metric and its drift."""
        head = ("dataset", "metric", "baseline", "result", "abs drift", "rel drift", "tolerance", "status")
        body = []
        for r in self.rows:
            tol = f"{r.atol:.3g}+{r.rtol:.3g}*|b|" if math.isfinite(r.atol) else "-"
            body.append((r.dataset, r.metric, _fmt(r.baseline), _fmt(r.value), _fmt(r.abs_drift),
                         _pct(r.rel_drift), tol, r.status.upper() if r.failed else r.status))
        widths = [max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)]
        lines = ["  ".join(h.ljust(w) for h, w in zip(head, widths)),
                 "  ".join("-" * w for w in widths)]
        lines += ["  ".join(c.ljust(w) for c, w in zip(b, widths)) for b in body]
        lines.append(f"{len(self.rows)} metric(s), {self.n_failed} failed: "
                     f"{'PASS' if self.passed else 'FAIL'}")
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"passed": self.passed, "n_failed": self.n_failed, "baseline": self.baseline_path,
                "results": self.results_path,
                "rows": [r.__dict__ | {"failed": r.failed} for r in self.rows]}


def _fmt(x) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.6g}"


def _pct(x) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:+.3g}%"


def _number(x, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise RegressionError(f"{where}: expected a number, got {x!r}")
    return float(x)


def _read_json(path: Path, what: str):
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RegressionError(f"{path}: {what} file not found") from None
    except OSError as exc:
        raise RegressionError(f"{path}: cannot read {what} file ({exc})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise RegressionError(f"{path}: malformed JSON in {what} file (line {exc.lineno}: {exc.msg})") from None


def load_baseline(path) -> dict:
    """Read and validate a baseline file -> ``{dataset: {metric: MetricSpec}}``."""
    path = Path(path)
    data = _read_json(path, "baseline")
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise RegressionError(f"{path}: not a baseline file (expected \"format\": \"{FORMAT}\")")
    ds = data.get("datasets")
    if not isinstance(ds, dict) or not ds:
        raise RegressionError(f"{path}: baseline has no \"datasets\" table")
    out = {}
    for name, entry in ds.items():
        mets = entry.get("metrics") if isinstance(entry, dict) else None
        if not isinstance(mets, dict) or not mets:
            raise RegressionError(f"{path}: dataset {name!r} has no \"metrics\" table")
        specs = {}
        for mname, spec in mets.items():
            where = f"{path}: {name}.{mname}"
            if not isinstance(spec, dict) or "value" not in spec:
                raise RegressionError(f"{where}: expected {{\"value\": x, \"rtol\": ..., \"atol\": ...}}")
            unknown = set(spec) - {"value", "rtol", "atol", "unit", "note"}
            if unknown:
                raise RegressionError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
            rtol = _number(spec.get("rtol", TOL.regress_rtol), where + ".rtol")
            atol = _number(spec.get("atol", 0.0), where + ".atol")
            if rtol < 0 or atol < 0:
                raise RegressionError(f"{where}: tolerances must be non-negative")
            specs[mname] = MetricSpec(_number(spec["value"], where + ".value"), rtol, atol)
        out[str(name)] = specs
    return out


def _numeric_metrics(d: dict, where: str) -> dict:
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and "value" in v:
            v = v["value"]
        if isinstance(v, bool):
            continue
        if isinstance(v, (int, float)):
            out[k] = float(v)
    return out


def _process_metrics(data: dict, where: str) -> dict | None:
    """Datasets of a ``process`` ``metrics.json`` (None when ``data`` is not one)."""
    mets, scene = data.get("metrics"), data.get("scene")
    if not isinstance(mets, dict) or not isinstance(scene, dict) or "name" not in scene:
        return None
    name = str(scene["name"])
    damages = [k for k in mets if k.startswith("damage[")]
    out = {}
    for nid, m in mets.items():
        if not isinstance(m, dict) or not nid.endswith("]"):
            continue
        stage, _, arg = nid[:-1].partition("[")
        if stage == "curvature":
            out[f"{name}/{arg}"] = _numeric_metrics(m, f"{where}: {nid}")
        elif stage == "damage":
            ds = f"{name}/damage" if len(damages) == 1 else f"{name}/damage[{arg}]"
            out[ds] = _numeric_metrics(m, f"{where}: {nid}")
    return out


def _result_file(f: Path, default_name: str) -> dict:
    data = _read_json(f, "results")
    if not isinstance(data, dict):
        raise RegressionError(f"{f}: expected a JSON object")
    proc = _process_metrics(data, str(f))
    if proc is not None:
        return proc
    if "datasets" in data:
        ds = data["datasets"]
        if not isinstance(ds, dict):
            raise RegressionError(f"{f}: \"datasets\" must be a table")
        out = {}
        for name, entry in ds.items():
            mets = entry.get("metrics", entry) if isinstance(entry, dict) else None
            if not isinstance(mets, dict):
                raise RegressionError(f"{f}: dataset {name!r}: expected a table of metrics")
            out[str(name)] = _numeric_metrics(mets, f"{f}: {name}")
        return out
    return {str(data.get("dataset") or default_name): _numeric_metrics(data, str(f))}


def load_results(path) -> dict:
    """Read results (file or folder, see module doc) -> ``{dataset: {metric: value}}``."""
    path = Path(path)
    if not path.is_dir():
        return _result_file(path, path.parent.name)
    out: dict = {}
    files = sorted(p for name in RESULT_FILES for p in path.rglob(name))
    if not files:
        raise RegressionError(f"{path}: no {', '.join(RESULT_FILES)} below this folder")
    for f in files:
        rel = f.parent.relative_to(path).as_posix()
        for name, mets in _result_file(f, rel if rel != "." else path.name).items():
            out.setdefault(name, {}).update(mets)
    return out


def compare(baseline, results, *, subset: bool = False) -> RegressionReport:
    """Compare results to a baseline (paths or already-loaded dicts).

    ``subset=True`` compares only the baseline datasets that appear in the results
    (otherwise a dataset absent from the results fails as "missing").
    """
    bpath = str(baseline) if isinstance(baseline, (str, Path)) else "<baseline>"
    rpath = str(results) if isinstance(results, (str, Path)) else "<results>"
    base = load_baseline(baseline) if isinstance(baseline, (str, Path)) else baseline
    res = load_results(results) if isinstance(results, (str, Path)) else results
    if subset and not set(base) & set(res):
        raise RegressionError(f"{rpath}: none of its datasets ({', '.join(sorted(res)) or 'none'}) "
                              f"is in the baseline {bpath}")
    rows = []
    for ds, specs in base.items():
        if subset and ds not in res:
            continue
        got = res.get(ds, {})
        for m, spec in specs.items():
            if m not in got or not math.isfinite(got[m]):
                rows.append(Drift(ds, m, spec.value, float("nan"), float("nan"), float("nan"),
                                  spec.atol, spec.rtol, "missing"))
                continue
            v = got[m]
            ad = abs(v - spec.value)
            rd = (v - spec.value) / abs(spec.value) if spec.value != 0 else (0.0 if v == 0 else math.inf)
            ok = ad <= spec.atol + spec.rtol * abs(spec.value)
            rows.append(Drift(ds, m, spec.value, v, ad, rd, spec.atol, spec.rtol, "ok" if ok else "drift"))
        for m in sorted(set(got) - set(specs)):
            rows.append(Drift(ds, m, float("nan"), got[m], float("nan"), float("nan"),
                              float("nan"), float("nan"), "new"))
    return RegressionReport(rows, bpath, rpath)


def make_baseline(results: dict, *, rtol: float | dict | None = None, atol: float | dict = 0.0,
                  metrics=None, description: str = "", sources: dict | None = None) -> dict:
    """Baseline document from ``{dataset: {metric: value}}``.

    ``rtol`` / ``atol`` may be numbers or ``{metric: tol}`` maps; ``metrics`` selects
    the metrics kept (default all).
    """
    def pick(t, m, default):
        if isinstance(t, dict):
            return float(t.get(m, default))
        return float(default if t is None else t)

    ds = {}
    for name, mets in results.items():
        keep = {m: v for m, v in mets.items() if metrics is None or m in metrics}
        ds[name] = {"source": (sources or {}).get(name, ""),
                    "metrics": {m: {"value": v, "rtol": pick(rtol, m, TOL.regress_rtol),
                                    "atol": pick(atol, m, 0.0)} for m, v in keep.items()}}
    return {"format": FORMAT, "version": 1, "description": description, "datasets": ds}


def write_baseline(path, doc: dict):
    return write_json_atomic(path, doc)


# ----------------------------------------------------------------------------------
# the analytic suite: reproducible results for surfaces with exact curvature

#: (dataset name, surface, n, noise_rel, seed, representation)
ANALYTIC_SUITE = (
    ("sphere_r50_n8000_noise0.001_mesh", "sphere", 8000, 1e-3, 1, "mesh"),
    ("cylinder_r50_n8000_noise0.001_cloud", "cylinder", 8000, 1e-3, 2, "cloud"),
    ("torus_60_20_n8000_noise0.001_mesh", "torus", 8000, 1e-3, 3, "mesh"),
    ("saddle_a50_n8000_noise0.001_mesh", "saddle", 8000, 1e-3, 4, "mesh"),
    ("sphere_r50_n8000_noise0_mesh_cotan", "sphere", 8000, 0.0, 5, "mesh-cotan"),
)

#: metrics kept in the analytic baselines
SUITE_METRICS = ("h_abs_top5_mean", "h_abs_top5_mean_area", "h_abs_median",
                 "area_fraction_above_yield", "radius_mm", "noise_mm", "true_h_abs_top5_mean",
                 "true_h_abs_median")


def analytic_suite_results(suite=ANALYTIC_SUITE, *, h_yield: float = 0.015) -> tuple[dict, dict]:
    """Run the estimators on :data:`ANALYTIC_SUITE`; ``(results, sources)``.

    ``h_yield`` (1/mm) is a fixed threshold of the order of the surfaces' curvatures
    (1/50 mm) but not equal to any constant one, so the area fraction above it is stable.
    """
    import numpy as np

    from . import surfaces
    from .estimators import estimate_curvature
    from .metrics import curvature_metrics, top_mean

    out, src = {}, {}
    for name, surf, n, noise, seed, rep in suite:
        s = surfaces.make_surface(surf, n, noise_rel=noise, seed=seed)
        method = "cotan" if rep.endswith("cotan") else "quadric"
        data = s.points if rep == "cloud" else (s.points, s.faces)
        res = estimate_curvature(data, method=method, seed=seed)
        m = curvature_metrics(res, h_yield=h_yield, n_bootstrap=0, exclude_boundary=(method == "cotan"))
        out[name] = {
            "h_abs_top5_mean": m.h_abs_top5_mean, "h_abs_top5_mean_area": m.h_abs_top5_mean_area,
            "h_abs_median": m.h_abs_median, "area_fraction_above_yield": m.area_fraction_above_yield,
            "radius_mm": res.radius_mm if method == "quadric" else 0.0, "noise_mm": res.noise_mm,
            "true_h_abs_top5_mean": top_mean(np.abs(s.H)), "true_h_abs_median": float(np.median(np.abs(s.H))),
        }
        src[name] = (f"wovenscan.curvature.surfaces.make_surface({surf!r}, {n}, noise_rel={noise}, "
                     f"seed={seed}) as {rep}; estimate_curvature(method={method!r}, seed={seed}); "
                     f"h_yield={h_yield}")
    return out, src


#: metrics kept in the sample-data baselines, with (rtol, atol)
SAMPLE_TOLERANCES = {
    "h_abs_top5_mean": (0.03, 0.0), "h_abs_top5_mean_area": (0.03, 0.0), "h_abs_median": (0.03, 0.0),
    "area_fraction_above_yield": (0.0, 0.01), "h_yield": (1e-9, 0.0), "radius_mm": (0.01, 0.0),
    "noise_mm": (0.05, 0.0), "p_norm": (0.0, 0.05),
}


def samples_results(root) -> tuple[dict, dict]:
    """Curvature and damage metrics of the bundled sample scenes under ``root``.

    For every folder with a ``scene.toml``, exactly what ``wovenscan process`` computes
    for its initial and unloaded scans: each scan read, cleaned
    (:func:`~wovenscan.pipeline.impl_scan.preprocess_scan` with the scene's options) and
    measured by :func:`~wovenscan.curvature.settings.surface_curvature` with the scene's
    :func:`~wovenscan.curvature.settings.settings_from_manifest` (one radius for every
    scan), and P_norm from the two whole surfaces' |H|^5%. Datasets:
    ``<folder>/<scan>`` and ``<folder>/damage``, the names :func:`load_results` gives
    a ``process`` results folder. Returns ``(results, sources)``; the sources record the
    scan files' SHA-256.
    """
    from ..files import file_hash
    from ..io import read_manifest, read_scan
    from ..pipeline.impl_scan import preprocess_scan
    from .damage import p_norm_from_metrics
    from .settings import settings_from_manifest, surface_curvature

    root = Path(root)
    out, src = {}, {}
    for scene in sorted(root.glob("*/scene.toml")):
        man = read_manifest(scene.parent)
        byst = {e.state: e for e in man.scans}
        if "initial" not in byst or "unloaded" not in byst:
            continue
        settings = settings_from_manifest(man)
        pre = {k: v for k, v in (man.options or {}).items() if k.startswith("preprocess_")}
        name = scene.parent.name
        mets = {}
        for state in ("initial", "unloaded"):
            e = byst[state]
            scan = preprocess_scan(read_scan(e.file, unit=e.unit), pre).scan
            sc = surface_curvature(scan, settings)
            met = mets[state] = sc.metrics
            out[f"{name}/{e.name}"] = {
                "h_abs_top5_mean": met.h_abs_top5_mean, "h_abs_top5_mean_area": met.h_abs_top5_mean_area,
                "h_abs_median": met.h_abs_median, "area_fraction_above_yield": met.area_fraction_above_yield,
                "h_yield": met.h_yield, "radius_mm": sc.result.radius_mm, "noise_mm": sc.result.noise_mm}
            rel = Path(e.file).resolve().relative_to(root.resolve().parent).as_posix()
            src[f"{name}/{e.name}"] = f"{rel} sha256={file_hash(e.file)}"
        p, pstd, _, _ = p_norm_from_metrics(mets["initial"], mets["unloaded"],
                                            min_rel_initial=(man.options or {}).get("pnorm_min_rel_initial"),
                                            on_flat="flag")
        out[f"{name}/damage"] = {"p_norm": p}
        src[f"{name}/damage"] = (f"P_norm of the whole initial and unloaded surfaces "
                                 f"(wovenscan process), p_norm_std={pstd:.3g}; "
                                 f"radius {settings.radius_mm:g} mm ({settings.radius_source})")
    return out, src


def _main(argv=None) -> int:  # python -m wovenscan.curvature.regress --write-analytic PATH
    import argparse

    p = argparse.ArgumentParser(prog="python -m wovenscan.curvature.regress")
    p.add_argument("--write-analytic", metavar="PATH", help="write the analytic-suite baseline to PATH")
    p.add_argument("--write-samples", metavar="PATH", help="write the sample-data baseline to PATH")
    p.add_argument("--samples", metavar="DIR", default="data/samples", help="sample scenes (default data/samples)")
    a = p.parse_args(argv)
    if a.write_samples:
        res, src = samples_results(a.samples)
        rtol = {m: t[0] for m, t in SAMPLE_TOLERANCES.items()}
        atol = {m: t[1] for m, t in SAMPLE_TOLERANCES.items()}
        doc = make_baseline(res, rtol=rtol, atol=atol, sources=src,
                            description="Curvature/damage metrics of the bundled sample scenes; regenerate "
                                        "with python -m wovenscan.curvature.regress --write-samples PATH "
                                        "(after the samples change)")
        write_baseline(a.write_samples, doc)
    if not a.write_analytic:
        return 0
    res, src = analytic_suite_results()
    tol = {"h_abs_top5_mean": 0.02, "h_abs_top5_mean_area": 0.02, "h_abs_median": 0.02,
           "radius_mm": 0.01, "noise_mm": 0.05, "true_h_abs_top5_mean": 1e-9, "true_h_abs_median": 1e-9,
           "area_fraction_above_yield": 0.0}
    atol = {"area_fraction_above_yield": 0.02, "radius_mm": 1e-6}
    doc = make_baseline(res, rtol=tol, atol=atol, sources=src,
                        description="Curvature metrics of seeded analytic surfaces "
                                    "(wovenscan.curvature.regress.ANALYTIC_SUITE); regenerate with "
                                    "python -m wovenscan.curvature.regress --write-analytic PATH")
    write_baseline(a.write_analytic, doc)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(_main())
