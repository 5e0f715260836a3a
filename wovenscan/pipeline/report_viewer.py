"""The report's interactive 3D view: plotly.js, bundled with the plotly package from PyPI.

The simulated rest shape is drawn as a mesh coloured by δ (mm); hovering or clicking a
node reads its δ, δ/L̄ and the |H| of the nearest registered scan point. Each
registered scan can be switched on as a point cloud coloured by |H|. The library file
``plotly.min.js`` is copied from the installed ``plotly`` package into the results
folder (``viewer/``), and the data are written into the page, so the report works
offline and when the folder is moved.

The page records what it drew in ``#viewer-status`` (``data-state="ok"``, the number
of mesh vertices and the non-background pixels of a rendered image; or the error),
which the browser test reads.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

#: at most this many points of each registered scan go into the page
MAX_SCAN_POINTS = 8000
LIBRARY = "viewer/plotly.min.js"


def plotly_library() -> Path | None:
    """The ``plotly.min.js`` shipped inside the installed plotly package, or None."""
    try:
        import plotly
    except ImportError:
        return None
    p = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    return p if p.is_file() else None


def _r(a, digits=6):
    """A JSON-ready list with ``digits`` significant digits, NaN as null."""
    a = np.asarray(a, dtype=np.float64)
    out = np.vectorize(lambda v: float(f"{v:.{digits}g}") if np.isfinite(v) else None,
                       otypes=[object])(a) if a.size else a
    return out.tolist()


def payload(mesh: dict | None, clouds: list[dict]) -> dict:
    """The data drawn: ``mesh`` = {points, faces, delta_mm, delta_rel, h_abs, title};
    ``clouds`` = [{name, points, h_abs}] (registered scans, reference frame)."""
    doc = {"mesh": None, "clouds": []}
    if mesh is not None:
        P = np.asarray(mesh["points"], float)
        doc["mesh"] = {"x": _r(P[:, 0]), "y": _r(P[:, 1]), "z": _r(P[:, 2]),
                       "faces": np.asarray(mesh["faces"], np.int64).T.tolist(),
                       "delta_mm": _r(mesh["delta_mm"], 4), "delta_rel": _r(mesh["delta_rel"], 4),
                       "h_abs": _r(mesh["h_abs"], 4) if mesh.get("h_abs") is not None else None,
                       "title": mesh.get("title", "")}
    rng = np.random.default_rng(0)
    for c in clouds:
        P = np.asarray(c["points"], float)
        h = np.asarray(c["h_abs"], float)
        if len(P) > MAX_SCAN_POINTS:  # seeded subset: a view, not a measurement
            keep = np.sort(rng.choice(len(P), MAX_SCAN_POINTS, replace=False))
            P, h = P[keep], h[keep]
        doc["clouds"].append({"name": c["name"], "x": _r(P[:, 0]), "y": _r(P[:, 1]),
                              "z": _r(P[:, 2]), "h_abs": _r(h, 4), "h_yield": c.get("h_yield")})
    return doc


SCRIPT = r"""
(function () {
  const status = document.getElementById('viewer-status');
  const errors = [];
  window.addEventListener('error', e => { errors.push(String(e.message)); });
  function report(state, extra) {
    status.dataset.state = state;
    status.dataset.errors = errors.length;
    status.textContent = extra;
  }
  try {
    const d = JSON.parse(document.getElementById('viewer-data').textContent);
    const traces = [];
    if (d.mesh) {
      const m = d.mesh;
      const cd = m.delta_mm.map((v, i) => [i, v, m.delta_rel[i], m.h_abs ? m.h_abs[i] : null]);
      traces.push({type: 'mesh3d', name: 'simulated shape, δ', x: m.x, y: m.y, z: m.z,
        i: m.faces[0], j: m.faces[1], k: m.faces[2], intensity: m.delta_mm,
        intensitymode: 'vertex', colorscale: 'Viridis', cmin: 0,
        colorbar: {title: {text: 'δ [mm]'}, x: 1.0}, customdata: cd, showscale: true,
        hovertemplate: 'node %{customdata[0]}<br>δ = %{customdata[1]} mm' +
          '<br>δ/L̄ = %{customdata[2]}<br>|H| = %{customdata[3]} 1/mm' +
          ' (nearest scan point)<extra></extra>'});
    }
    d.clouds.forEach((c, n) => {
      traces.push({type: 'scatter3d', mode: 'markers', name: 'scan ' + c.name + ', |H|',
        x: c.x, y: c.y, z: c.z, visible: d.mesh ? 'legendonly' : true,
        marker: {size: 2, color: c.h_abs, colorscale: 'Viridis', cmin: 0,
                 cmax: c.h_yield || null, showscale: !d.mesh && n === 0,
                 colorbar: {title: {text: '|H| [1/mm]'}}},
        customdata: c.h_abs,
        hovertemplate: 'scan ' + c.name + '<br>|H| = %{customdata} 1/mm<extra></extra>'});
    });
    if (!traces.length) { report('empty', 'nothing to show'); return; }
    const gd = document.getElementById('viewer');
    const layout = {margin: {l: 0, r: 0, t: 30, b: 0}, title: {text: d.mesh ? d.mesh.title : ''},
      scene: {aspectmode: 'data', camera: {eye: {x: 1.3, y: 1.3, z: 1.0}}},
      legend: {x: 0, y: 1}};
    Plotly.newPlot(gd, traces, layout, {responsive: true, displaylogo: false})
      .then(() => {
        gd.on('plotly_click', ev => {
          const p = ev.points[0];
          const pick = document.getElementById('viewer-pick');
          pick.textContent = p.customdata && p.customdata.length ?
            `node ${p.customdata[0]}: δ = ${p.customdata[1]} mm, δ/L̄ = ${p.customdata[2]}, |H| = ${p.customdata[3]} 1/mm` :
            `|H| = ${p.customdata} 1/mm`;
        });
        return Plotly.toImage(gd, {format: 'png', width: 400, height: 300});
      })
      .then(url => new Promise(resolve => {
        const img = new Image();
        img.onload = () => {
          const c = document.createElement('canvas');
          c.width = img.width; c.height = img.height;
          const ctx = c.getContext('2d');
          ctx.drawImage(img, 0, 0);
          const px = ctx.getImageData(0, 0, c.width, c.height).data;
          let ink = 0;
          for (let q = 0; q < px.length; q += 4) {
            if (px[q] < 235 || px[q + 1] < 235 || px[q + 2] < 235) ink++;
          }
          resolve(ink);
        };
        img.src = url;
      }))
      .then(ink => {
        const nv = d.mesh ? d.mesh.x.length : d.clouds[0].x.length;
        status.dataset.vertices = nv;
        status.dataset.ink = ink;
        report(errors.length ? 'error' : 'ok', `drawn: ${nv} vertices`);
      })
      .catch(e => { errors.push(String(e)); report('error', String(e)); });
  } catch (e) { errors.push(String(e)); report('error', String(e)); }
})();
"""


def viewer_html(data: dict) -> str:
    """The viewer's HTML (div, data, script); the library is loaded from :data:`LIBRARY`."""
    text = json.dumps(data, allow_nan=False, separators=(",", ":")).replace("</", "<\\/")
    return (f'<p>Drag to rotate, scroll to zoom; hover or click a node to read δ and |H| '
            f'(the legend switches the registered scans on).</p>\n'
            f'<div id="viewer"></div>\n<p id="viewer-pick"></p>\n'
            f'<p id="viewer-status" data-state="loading">loading…</p>\n'
            f'<script src="{LIBRARY}"></script>\n'
            f'<script type="application/json" id="viewer-data">{text}</script>\n'
            f"<script>{SCRIPT}</script>")


def copy_library(folder: Path) -> bool:
    """Copy plotly.min.js into ``folder/viewer/``; False when plotly is not installed."""
    src = plotly_library()
    if src is None:
        return False
    dst = Path(folder) / LIBRARY
    dst.parent.mkdir(exist_ok=True)
    shutil.copyfile(src, dst)
    return True
