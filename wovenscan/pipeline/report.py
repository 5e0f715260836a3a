"""The report stage: ``results/`` with metrics.json, per-node files, maps, plots, HTML.

The whole results folder is built in a temporary folder next to it and swapped in by
rename at the end (:func:`atomic_folder`), so a failed or interrupted run leaves the
previous results byte-identical.

Stage outputs feed the report through :class:`~wovenscan.pipeline.graph.StageOutput`:

- ``metrics``: JSON-ready numbers (with ``units``), copied into ``metrics.json``; an
  optional ``summary`` list of ``{"label", "value", "unit"}`` rows goes into the
  report's summary table;
- ``artifacts["fields"]``: ``{"points", "faces", "scalars": {name: (n,)}}``
  written as PLY (named vertex scalars) and VTK ``.vtp``;
- ``artifacts["maps"]``: ``[{"field", "title", "unit", "highlight_above", "clim"}]``
  rendered as PNG maps of those fields;
- ``artifacts["plots"]``: ``[{"kind": "force_displacement", "result": ...}]``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import html
import os
import platform
import shutil
import tempfile
import threading
from pathlib import Path
from typing import Iterator

import numpy as np

from .. import __version__
from ..files import default_mode, to_json
from .graph import StageOutput


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike) -> Iterator[Path]:
    """Yield an empty temporary folder next to ``path``; swap it in on success.

    On success the old folder (if any) is renamed aside, the new one renamed onto
    ``path``, and the old one removed. On an exception the temporary folder is removed
    and ``path`` is untouched.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-", dir=path.parent))
    try:
        yield tmp
        os.chmod(tmp, default_mode(directory=True))  # mkdtemp's 0700 -> what mkdir gives
        old = None
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old-", dir=path.parent))
            os.rmdir(old)
            os.replace(path, old)
        try:
            os.replace(tmp, path)
        except OSError:
            if old is not None:  # put the previous results back
                os.replace(old, path)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def _safe(node_id: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in node_id).strip("_")


def _rel(p: Path, root: Path) -> str:
    return p.relative_to(root).as_posix()


def _write_fields(art: dict, node_id: str, tmp: Path, warnings: list) -> list[str]:
    """Per-node PLY (via wovenscan.io) and VTP (via pyvista) files."""
    from ..io import Scan

    files = []
    name = _safe(node_id)
    scan = Scan(points=art["points"], faces=art.get("faces"),
                scalars={k: np.asarray(v, dtype=np.float64) for k, v in art["scalars"].items()})
    (tmp / "nodes").mkdir(exist_ok=True)
    try:
        from ..io import write_scan

        p = tmp / "nodes" / f"{name}.ply"
        write_scan(scan, p)
        files.append(_rel(p, tmp))
    except ImportError:
        warnings.append(f"{node_id}: wovenscan.io.write_scan unavailable; no PLY written")
    try:
        import pyvista as pv

        pts = scan.points
        if scan.is_mesh:
            f = scan.faces
            mesh = pv.PolyData(pts, np.hstack([np.full((len(f), 1), 3), f]).ravel())
        else:
            mesh = pv.PolyData(pts)
        for k, v in scan.scalars.items():
            mesh.point_data[k] = v
        p = tmp / "nodes" / f"{name}.vtp"
        mesh.save(str(p), binary=True)
        files.append(_rel(p, tmp))
    except Exception as exc:  # pyvista missing/broken: the PLY carries the same data
        warnings.append(f"{node_id}: VTP not written ({type(exc).__name__}: {exc})")
    return files


#: VTK rendering is not thread-safe: one picture at a time per process (Dask threads)
_RENDER_LOCK = threading.Lock()


def _write_maps(art: dict, maps: list, node_id: str, tmp: Path, warnings: list) -> list[dict]:
    from ..render import render_scalar_map

    out = []
    (tmp / "maps").mkdir(exist_ok=True)
    for m in maps:
        field = m["field"]
        p = tmp / "maps" / f"{_safe(node_id)}_{_safe(field)}.png"
        try:
            with _RENDER_LOCK:
                render_scalar_map(art["points"], art["scalars"][field], p, faces=art.get("faces"),
                                  title=m.get("title", ""), scalar_bar_title=m.get("unit", ""),
                                  clim=m.get("clim"), highlight_above=m.get("highlight_above"))
            out.append({"file": _rel(p, tmp), "title": m.get("title", field),
                        "caption": m.get("caption", "")})
        except Exception as exc:  # a picture is not worth failing a run for
            warnings.append(f"{node_id}: map {field!r} not rendered ({type(exc).__name__}: {exc})")
    return out


def _write_plots(plots: list, node_id: str, tmp: Path, warnings: list) -> list[dict]:
    out = []
    (tmp / "plots").mkdir(exist_ok=True)
    for pl in plots:
        if pl.get("kind") == "force_displacement":
            from .forcedisp import plot_force_displacement

            p = tmp / "plots" / f"{_safe(node_id)}.png"
            plot_force_displacement(pl["result"], p, title=pl.get("title", ""))
            out.append({"file": _rel(p, tmp), "title": pl.get("title", "Force–displacement"),
                        "caption": pl.get("caption", "")})
            csvp = tmp / "plots" / f"{_safe(node_id)}.csv"
            r = pl["result"]
            np.savetxt(csvp, np.column_stack([r.displacement, r.force]), delimiter=",",
                       header="displacement_mm,force_N", comments="", fmt="%.9g")
            out[-1]["data"] = _rel(csvp, tmp)
        else:
            warnings.append(f"{node_id}: unknown plot kind {pl.get('kind')!r}")
    return out


def _fmt(v) -> str:
    if isinstance(v, (float, np.floating)):
        if not np.isfinite(v):
            return str(v)
        return f"{v:.4g}"
    return html.escape(str(v))


def _figure(p: dict) -> str:
    e = html.escape
    cap = e(p["title"])
    if p.get("caption"):
        cap += " — " + e(p["caption"])
    if p.get("data"):
        cap += f' (<a href="{e(p["data"])}">data</a>)'
    return (f'<figure><a href="{e(p["file"])}"><img src="{e(p["file"])}" alt="{e(p["title"])}">'
            f"</a><figcaption>{cap}</figcaption></figure>")


def _html(doc: dict, pictures: list[dict], summary: list[dict]) -> str:
    e = html.escape
    rows = "\n".join(
        f"<tr><td>{e(r['label'])}</td><td class=num>{_fmt(r['value'])}</td>"
        f"<td>{e(str(r.get('unit', '')))}</td><td class=src>{e(r.get('stage', ''))}</td></tr>"
        for r in summary) or "<tr><td colspan=4>(no metrics)</td></tr>"
    warn = "\n".join(f"<li>{e(w)}</li>" for w in doc["warnings"]) or "<li>none</li>"
    pics = "\n".join(_figure(p) for p in pictures)
    files = "\n".join(f"<li><a href=\"{e(f)}\">{e(f)}</a></li>" for f in doc["files"])
    stages = "\n".join(
        f"<tr><td>{e(k)}</td><td><code>{e(v['key'][:12])}</code></td>"
        f"<td>{'computed' if v.get('computed') else 'reused'}</td>"
        f"<td class=num>{'' if v.get('seconds') is None else format(v['seconds'], '.2f')}</td></tr>"
        for k, v in doc["provenance"]["stages"].items())
    inputs = "\n".join(f"<tr><td>{e(k)}</td><td><code>{e(v[:16])}</code></td></tr>"
                       for k, v in doc["provenance"]["inputs"].items())
    proto = doc["scene"].get("prototype") or {}
    title = " ".join(str(x) for x in (proto.get("corner") or proto.get("assembly") or "scene",
                                      "woven" if proto.get("woven") else "continuous"))
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>wovenscan report: {e(doc['scene']['name'])}</title>
<style>
body {{ font-family: sans-serif; margin: 2em; max-width: 1100px; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1.5em; }}
td, th {{ border: 1px solid #ccc; padding: 3px 8px; }}
th {{ background: #f0f0f0; }} td.num {{ text-align: right; font-family: monospace; }}
td.src {{ color: #777; font-size: 85%; }}
figure {{ display: inline-block; margin: 0.5em; vertical-align: top; }}
img {{ max-width: 500px; border: 1px solid #ddd; }}
.warn li {{ color: #a40; }}
</style></head><body>
<h1>{e(doc['scene']['name'])} — {e(title)}</h1>
<p>Analyses: {e(', '.join(doc['analyses']))}. wovenscan {e(doc['provenance']['package_version'])},
written {e(doc['provenance']['created_utc'])}. Numbers: <a href="metrics.json">metrics.json</a>.</p>
<h2>Summary</h2>
<table><tr><th>quantity</th><th>value</th><th>unit</th><th>stage</th></tr>
{rows}
</table>
<h2>Warnings</h2><ul class=warn>{warn}</ul>
<h2>Pictures</h2>
{pics or '<p>(none)</p>'}
<h2>Files</h2><ul>{files}</ul>
<h2>Provenance</h2>
<table><tr><th>input</th><th>sha256</th></tr>{inputs}</table>
<table><tr><th>stage</th><th>cache key</th><th>this run</th><th>seconds (when computed)</th></tr>{stages}</table>
</body></html>
"""


def _timing(node, so, ctx) -> dict:
    """``seconds`` (wall time of the stage when it was computed: in this run, or the
    cached entry's record) and the stage's own finer ``timings``, where known."""
    secs = (ctx.hooks.get("seconds") or {}).get(node.id)
    out = {}
    if secs is None and ctx.hooks.get("cache") is not None:
        secs = ctx.hooks["cache"].meta(node).get("seconds")
        if secs is not None:
            out["seconds_cached_run"] = True
    if secs is not None:
        out["seconds"] = float(secs)
    fine = ((so.artifacts or {}).get("timings") if so is not None else None)
    if fine:
        out["timings"] = {str(k): float(v) for k, v in fine.items()}
    return out


def report(inputs: dict, params: dict, ctx) -> StageOutput:
    """Write the results folder atomically; return the metrics document.

    Parameters
    ----------
    inputs : dict of node id -> StageOutput
        Every other node of the plan.
    params : dict
        ``analyses``, ``scene`` (prototype), ``scans``, ``options``.
    ctx : RunContext
    """
    out = Path(ctx.out_dir)
    folder = Path(ctx.folder)
    nodes = ctx.nodes
    computed = set(ctx.hooks.get("computed", ()))
    warnings: list[str] = []
    metrics: dict = {}
    summary: list[dict] = []
    for nid, so in inputs.items():
        m = dict(so.metrics)
        for row in m.pop("summary", []):
            summary.append(dict(row, stage=nid))
        metrics[nid] = m
        warnings.extend(f"{nid}: {w}" for w in so.warnings)
    fd = metrics.get("force_displacement")
    for nid, m in metrics.items():  # simulated vs measured K_0 where both exist
        if nid.startswith("stiffness[") and fd and np.isfinite(fd.get("k0", np.nan)) and fd["k0"]:
            ratio = m["k0"] / fd["k0"]
            m["k0_simulated_over_measured"] = ratio
            summary.append({"label": f"K_0 simulated / measured ({m.get('load', '')})",
                            "value": ratio, "unit": "1", "stage": nid})
    src = {}
    for n in nodes.values():
        for name, path in n.sources.items():
            p = Path(path)
            try:
                label = p.resolve().relative_to(folder.resolve()).as_posix()
            except ValueError:
                label = str(p)
            src[label] = n.source_hashes.get(name, "")
    report_node = nodes.get("report")
    doc = {
        "scene": {"name": folder.name, "folder": str(folder), "prototype": params.get("scene"),
                  "scans": params.get("scans", [])},
        "analyses": list(params.get("analyses", [])),
        "summary": summary,
        "metrics": metrics,
        "warnings": warnings,
        "files": [],
        "provenance": {
            "package_version": __version__,
            "python": platform.python_version(),
            "created_utc": _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
            "inputs": src,
            "parameters": params.get("options", {}),
            "stages": {n.id: dict({"stage": n.stage.name, "key": n.key, "params": n.params,
                                   "computed": n.id in computed},
                                  **_timing(n, inputs.get(n.id), ctx))
                       for n in nodes.values() if n.id != "report"},
            "report_key": report_node.key if report_node is not None else "",
        },
    }
    pictures_on = bool(params.get("pictures", True))
    with atomic_folder(out) as tmp:
        pictures: list[dict] = []
        files: list[str] = []
        for nid, so in inputs.items():
            art = so.artifacts or {}
            if "fields" in art:
                files += _write_fields(art["fields"], nid, tmp, warnings)
                if pictures_on and art.get("maps"):
                    pictures += _write_maps(art["fields"], art["maps"], nid, tmp, warnings)
            if art.get("plots"):
                pictures += _write_plots(art["plots"], nid, tmp, warnings)
        files += [p["file"] for p in pictures] + [p["data"] for p in pictures if p.get("data")]
        doc["files"] = sorted(set(files)) + ["metrics.json", "report.html"]
        doc["warnings"] = warnings
        (tmp / "metrics.json").write_text(to_json(doc), encoding="utf-8")
        (tmp / "report.html").write_text(_html(doc, pictures, summary), encoding="utf-8")
        hook = ctx.hooks.get("before_swap")
        if hook is not None:  # tests: simulate an interruption after writing, before swap
            hook(tmp)
        from .scene import REPORT_KEY_FILE

        (tmp / REPORT_KEY_FILE).write_text((report_node.key if report_node else "") + "\n")
    return StageOutput(value={"metrics": doc}, metrics={})
