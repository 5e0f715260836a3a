"""The text of ``report.html``: definitions, prototype, metrics by scan, figures, viewer.

Pure string building from the metrics document and the list of figures; no I/O. The
definitions follow ``DESIGN.md`` and the paper they come from (Tu & Filipov, "Corner
Topology Makes Woven Baskets into Stiff, yet Resilient Metamaterials").
"""

from __future__ import annotations

import html
import math

E = html.escape

PAPER = ("G. W. Tu and E. T. Filipov, “Corner Topology Makes Woven Baskets into Stiff, yet "
         "Resilient Metamaterials”, Deployable and Reconfigurable Structures Laboratory, "
         "University of Michigan")

DEFINITIONS = [
    ("L̄", "L̄ = (1/N) Σ<sub>i,j</sub> L<sub>i,j</sub>",
     "the mean of all patch side lengths L<sub>i,j</sub> of the structure (mm)."),
    ("δ", "δ(x) = min<sub>y ∈ S<sub>scan</sub></sub> ‖x − y‖",
     "for each node x of the simulated rest shape, the distance to the registered scanned "
     "surface S<sub>scan</sub> (the directed Hausdorff distance per node), in mm and as "
     "δ/L̄; reported with its max, mean, RMS and 95th percentile. The Hausdorff distance is "
     "the larger of max<sub>x</sub> δ(x) and the same distance from the scan to the "
     "simulation. Nodes with no scan point within the coverage radius are left out "
     "(grey in the maps)."),
    ("|H|", "H = (κ<sub>1</sub> + κ<sub>2</sub>) / 2",
     "the mean curvature at each node from its principal curvatures κ<sub>1</sub>, "
     "κ<sub>2</sub> (1/mm), estimated by a weighted quadric fit over a neighbourhood of "
     "radius r (stated under Prototype); the metrics use its magnitude |H|."),
    ("|H|<sub>yield</sub>", "|H|<sub>yield</sub> = σ<sub>y</sub> / (E h)",
     "a sheet of bending thickness h bent to curvature κ has surface strain κh/2 and yields "
     "at κ<sub>y</sub> = 2σ<sub>y</sub>/(E h); singly curved, H = κ/2. h = t for woven "
     "ribbons, 2t for the continuous shell, so |H|<sub>yield,woven</sub> = "
     "2 |H|<sub>yield,cont</sub>. Nodes above it are red in the |H| maps."),
    ("|H|<sup>5%</sup>", "|H|<sup>5%</sup> = mean of the top 5 % of nodal |H| values",
     "over the surface (⌈0.05 n⌉ nodes); its uncertainty combines a bootstrap over nodes "
     "with the estimator's noise model."),
    ("P<sub>norm</sub>", "P<sub>norm</sub> = | |H|<sup>5%</sup><sub>after unloading</sub> − "
     "|H|<sup>5%</sup><sub>initial</sub> | / |H|<sup>5%</sup><sub>initial</sub>",
     "the permanent change of curvature concentration, a damage measure (woven prototypes "
     "typically below 1, continuous ones above 4 in the paper)."),
    ("K<sub>0</sub>", "K<sub>0</sub> = dF/dΔ of the straight line fitted for Δ ≤ Δ<sub>lin</sub>",
     "the initial stiffness: slope of the force–displacement data in the linear range "
     "(Δ<sub>lin</sub> = 10 mm by default), from the test record and from the solver's "
     "linear analysis of the simulated rest shape (N/mm)."),
]


def fmt(v, unc=None, digits: int = 4) -> str:
    """``v`` (± ``unc``) with sensible precision: two significant digits of the
    uncertainty and the value to the same decimal, else ``digits`` significant digits."""
    if v is None or isinstance(v, bool) or not isinstance(v, (int, float)):
        return E("—" if v is None else str(v))
    if not math.isfinite(v):
        return "—"
    if isinstance(v, int):
        return f"{v:,}"
    if unc is not None and isinstance(unc, (int, float)) and math.isfinite(unc) and unc > 0:
        dec = max(0, 1 - int(math.floor(math.log10(unc))))
        if dec <= 12:
            return f"{v:.{dec}f} ± {unc:.{dec}f}"
    return f"{v:.{digits}g}"


def _row(label, value, unit="", note=""):
    return (f"<tr><td>{label}</td><td class=num>{value}</td><td>{E(unit)}</td>"
            f"<td class=note>{note}</td></tr>")


def scan_rows(scan: dict, m: dict) -> list[str]:
    """Rows of one scan: curvature, registration and deviation metrics where present."""
    rows = []
    cur = m.get(f"curvature[{scan['name']}]")
    if cur:
        rows += [
            _row("|H|<sup>5%</sup>", fmt(cur.get("h_abs_top5_mean"), cur.get("h_abs_top5_std")), "1/mm"),
            _row("median |H|", fmt(cur.get("h_abs_median")), "1/mm"),
            _row("area above |H|<sub>yield</sub>", fmt(_pct(cur.get("area_fraction_above_yield")), digits=3),
                 "%", f"|H|<sub>yield</sub> = {fmt(cur.get('h_yield'))} 1/mm"),
            _row("scan noise σ (normal)", fmt(cur.get("noise_mm"), digits=3), "mm"),
            _row("points used", fmt(cur.get("n_used")), ""),
        ]
    reg = m.get(f"register[{scan['name']}]")
    if reg:
        rows += [_row("registration RMSE", fmt(reg.get("rmse"), digits=3), "mm",
                      f"{fmt(reg.get('rmse_rel'), digits=3)} L̄"),
                 _row("registration fitness", fmt(reg.get("fitness"), digits=3), "1")]
    dev = m.get(f"deviation[{scan['name']}]")
    if dev:
        lb = dev.get("lbar") or float("nan")
        for key, label in (("max", "max δ"), ("mean", "mean δ"), ("rms", "RMS δ"),
                           ("p95", "95th percentile δ"), ("hausdorff", "Hausdorff distance")):
            rel = dev.get(key)
            mm = rel * lb if isinstance(rel, (int, float)) and rel is not None else None
            rows.append(_row(label, fmt(mm, digits=3), "mm", f"δ/L̄ = {fmt(rel, digits=3)}"))
        rows.append(_row("coverage", fmt(_pct(dev.get("coverage")), digits=4), "%",
                         f"{fmt(dev.get('n_covered'))} of {fmt(dev.get('n_nodes'))} nodes within "
                         f"{fmt(dev.get('coverage_radius_mm'), digits=3)} mm of the scan"))
    return rows


def _pct(x):
    return None if x is None else 100.0 * x


def scene_rows(m: dict) -> list[str]:
    rows = []
    for nid, d in m.items():
        if nid.startswith("damage["):
            note = E(d.get("note", "")) + (" " + E("; ".join(d.get("flags", [])))
                                           if not d.get("meaningful", True) else "")
            rows.append(_row(f"P<sub>norm</sub> ({E(nid[7:-1])} vs initial)",
                             fmt(d.get("p_norm"), d.get("p_norm_std")), "1", note))
    fd = m.get("force_displacement") or {}
    for nid, d in m.items():
        if nid.startswith("stiffness["):
            load = d.get("load", nid[10:-1])
            rows.append(_row(f"K<sub>0</sub> simulated ({E(str(load))})", fmt(d.get("k0")), "N/mm",
                             f"E<sub>stretch</sub> share {fmt(_pct(d.get('e_stretch')), digits=3)} %"))
            if "k0_simulated_over_measured" in d:
                rows.append(_row(f"K<sub>0</sub> simulated / measured ({E(str(load))})",
                                 fmt(d["k0_simulated_over_measured"]), "1"))
    for c in (m.get("compression") or {}).get("versus_measured", []):
        rows.append(_row(f"{E(c['quantity'])}: simulated path | measured",
                         f"{fmt(c['simulated'])} | {fmt(c['measured'])}", E(c["unit"]),
                         "the [test] set-up simulated, against the scene's record"))
    if fd:
        rows.append(_row("K<sub>0</sub> measured", fmt(fd.get("k0")), "N/mm",
                         f"line fit for Δ ≤ {fmt(fd.get('linear_range'))} mm, "
                         f"R² = {fmt(fd.get('r2'), digits=4)}"))
        rows.append(_row("energy dissipated", fmt(fd.get("energy_dissipated")), "N·mm"))
        rows.append(_row("permanent set", fmt(fd.get("permanent_set")), "mm"))
    return rows


def prototype_rows(proto: dict, m: dict) -> list[str]:
    p = (proto or {}).get("prototype") or proto or {}
    rows = []
    kind = p.get("corner") or p.get("assembly")
    if kind:
        rows.append(_row("topology", E(str(kind)), "", "woven" if p.get("woven") else "continuous"))
    if p.get("patch_lengths"):
        rows.append(_row("patch side lengths L<sub>i,j</sub>", E(str(p["patch_lengths"])), "mm"))
    rib = p.get("ribbons") or {}
    for k, label, unit in (("count", "ribbons per group", ""), ("width", "ribbon width", "mm"),
                           ("thickness", "ribbon thickness t", "mm"), ("length", "ribbon length", "mm")):
        if rib.get(k) is not None:
            rows.append(_row(label, fmt(rib[k]), unit))
    mat = p.get("material") or {}
    for k, label, unit in (("E", "Young's modulus E", "MPa"), ("nu", "Poisson ratio ν", "1"),
                           ("sigma_y", "yield stress σ<sub>y</sub>", "MPa")):
        if mat.get(k) is not None:
            rows.append(_row(label, fmt(mat[k]), unit))
    lbar = next((d.get("lbar") for d in m.values() if isinstance(d, dict) and d.get("lbar")), None)
    if lbar:
        rows.append(_row("L̄", fmt(lbar), "mm"))
    cur = next((d for k, d in m.items() if k.startswith("curvature[")), None)
    if cur and "radius_mm" in cur:
        rows.append(_row("curvature radius r", fmt(cur["radius_mm"]), "mm", E(cur.get("radius_source", ""))))
        rows.append(_row("|H|<sub>yield</sub>", fmt(cur.get("h_yield")), "1/mm"))
    return rows


def _figure(p: dict) -> str:
    cap = E(p["title"])
    if p.get("caption"):
        cap += " — " + E(p["caption"])
    if p.get("data"):
        cap += f' (<a href="{E(p["data"])}">data</a>)'
    return (f'<figure><a href="{E(p["file"])}"><img src="{E(p["file"])}" alt="{E(p["title"])}">'
            f"</a><figcaption>{cap}</figcaption></figure>")


CSS = """
body { font-family: sans-serif; margin: 2em; max-width: 1200px; color: #222; line-height: 1.4; }
table { border-collapse: collapse; margin: 0.5em 0 1.5em; }
td, th { border: 1px solid #ccc; padding: 3px 8px; vertical-align: top; }
th { background: #f0f0f0; text-align: left; } td.num { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
td.note { color: #555; font-size: 90%; } tr.group td { background: #e8eef6; font-weight: bold; }
figure { display: inline-block; margin: 0.5em; vertical-align: top; max-width: 560px; }
figcaption { font-size: 90%; } img { max-width: 540px; border: 1px solid #ddd; }
.warn li { color: #a40; } .synthetic { background: #fff4d6; border: 1px solid #e0b84c; padding: 0.6em 1em; }
dl.defs dt { font-weight: bold; margin-top: 0.6em; } dl.defs dd { margin-left: 1.5em; }
.formula { font-family: serif; font-size: 110%; }
#viewer { width: 100%; height: 640px; border: 1px solid #ddd; }
"""


def page(doc: dict, figures: list[dict], viewer_html: str, synthetic_note: str) -> str:
    """The whole page."""
    m = doc["metrics"]
    scene = doc["scene"]
    proto = (scene.get("prototype") or {})
    title = " ".join(str(x) for x in (proto.get("corner") or proto.get("assembly") or "scene",
                                      "woven" if proto.get("woven") else "continuous"))
    defs = "\n".join(f"<dt>{name}</dt><dd><span class=formula>{formula}</span>: {text}</dd>"
                     for name, formula, text in DEFINITIONS)
    body = []
    for s in scene.get("scans", []):
        rows = scan_rows(s, m)
        if rows:
            disp = f", Δ = {fmt(s['displacement'])} mm" if s.get("displacement") is not None else ""
            body.append(f"<tr class=group><td colspan=4>scan “{E(s['name'])}” — state "
                        f"{E(str(s.get('state')))}{disp}</td></tr>")
            body += rows
    srows = scene_rows(m)
    if srows:
        body.append("<tr class=group><td colspan=4>scene</td></tr>")
        body += srows
    table = "\n".join(body) or "<tr><td colspan=4>(no metrics)</td></tr>"
    warn = "\n".join(f"<li>{E(w)}</li>" for w in doc["warnings"]) or "<li>none</li>"
    figs = "\n".join(_figure(p) for p in figures)
    files = "\n".join(f'<li><a href="{E(f)}">{E(f)}</a></li>' for f in doc["files"])
    stages = "\n".join(
        f"<tr><td>{E(k)}</td><td><code>{E(v['key'][:12])}</code></td>"
        f"<td>{'computed' if v.get('computed') else 'reused'}</td>"
        f"<td class=num>{'' if v.get('seconds') is None else format(v['seconds'], '.2f')}</td></tr>"
        for k, v in doc["provenance"]["stages"].items())
    inputs = "\n".join(f"<tr><td>{E(k)}</td><td><code>{E(v[:16])}</code></td></tr>"
                       for k, v in doc["provenance"]["inputs"].items())
    prov = doc["provenance"]
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>wovenscan report: {E(scene['name'])}</title>
<style>{CSS}</style></head><body>
<h1>{E(scene['name'])} — {E(title)}</h1>
<p>{E(scene.get('description') or '')}</p>
<p>Analyses: {E(', '.join(doc['analyses']))}. wovenscan {E(prov['package_version'])},
written {E(prov['created_utc'])}. Every number below is in <a href="metrics.json">metrics.json</a>.</p>
{synthetic_note}
<h2 id=metrics>Results by scan</h2>
<table><tr><th>quantity</th><th>value</th><th>unit</th><th>note</th></tr>
{table}
</table>
<h2 id=warnings>Warnings</h2><ul class=warn>{warn}</ul>
<h2 id=prototype>Prototype and parameters</h2>
<table><tr><th>parameter</th><th>value</th><th>unit</th><th>note</th></tr>
{''.join(prototype_rows(scene, m))}
</table>
<h2 id=figures>Maps and plots</h2>
{figs or '<p>(no pictures: run without --no-pictures)</p>'}
<h2 id=viewer-section>Interactive view</h2>
{viewer_html}
<h2 id=definitions>Definitions</h2>
<dl class=defs>{defs}</dl>
<p>Reference: {E(PAPER)}.</p>
<h2 id=files>Files</h2><ul>{files}</ul>
<h2 id=provenance>Provenance</h2>
<table><tr><th>input</th><th>sha256</th></tr>{inputs}</table>
<table><tr><th>stage</th><th>cache key</th><th>this run</th><th>seconds (when computed)</th></tr>{stages}</table>
</body></html>
"""


SYNTHETIC = ("<p class=synthetic><b>Synthetic data.</b> These scans were made by wovenscan's "
             "scanner simulator from the solver's own shapes (the rest shape and the simulated "
             "load–unload path's; with noise, holes and "
             "outliers; ground truth in <code>truth/</code>), so scan and simulation agree by "
             "construction: the numbers test the pipeline, not the model or a prototype.</p>")
