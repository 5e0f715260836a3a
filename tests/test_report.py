"""The report: definitions, numbers grouped by scan, captions that name scan and state
and state the true max, an offline interactive view; opened in a real browser (slow)."""

from __future__ import annotations

import json
import re
import shutil

import numpy as np
import pytest
from _sample_scene import SAMPLE, curvature_scene

from wovenscan.cli import main
from wovenscan.io import read_scan


def test_report_states_definitions_groups_and_true_maxima(tmp_path):
    folder = curvature_scene(tmp_path, truth=True)
    out = tmp_path / "results"
    assert main(["process", str(folder), "--out", str(out), "--no-progress"]) == 0
    page = (out / "report.html").read_text()
    # definitions with their formulas, and the paper
    for sym in ("L̄ = (1/N)", "δ(x) = min", "H = (κ<sub>1</sub> + κ<sub>2</sub>) / 2",
                "|H|<sub>yield</sub> = σ<sub>y</sub> / (E h)", "mean of the top 5 %",
                "P<sub>norm</sub> = | |H|<sup>5%</sup>", "K<sub>0</sub> = dF/dΔ"):
        assert sym in page, sym
    assert "Tu and E. T. Filipov" in page and "Corner Topology Makes Woven Baskets" in page
    assert "Synthetic data." in page  # a truth/ folder beside the scans
    # metrics grouped by scan, with the radius and its source among the parameters
    assert page.index("scan “initial” — state initial") < page.index("scan “unloaded” — state unloaded")
    assert "default: 0.4 x ribbon width 13 mm" in page
    # each |H| map's caption names the scan and gives the true max of its own nodes
    for name in ("initial", "unloaded"):
        assert f"|H| map, scan “{name}” ({name})" in page
        nodes = read_scan(out / "nodes" / f"curvature_{name}.ply")
        true_max = float(np.nanmax(nodes.scalars["h_abs"]))
        m = re.search(rf"\|H\| map, scan “{name}”.*?true max \|H\| = ([0-9.e+-]+) 1/mm", page, re.S)
        assert m and float(m.group(1)) == pytest.approx(true_max, rel=1e-2)
        assert (out / "maps" / f"curvature_{name}.png").stat().st_size > 10_000
    assert (out / "plots" / "histogram_h_abs.png").is_file()
    # strict JSON everywhere, units recorded
    doc = json.loads((out / "metrics.json").read_text(),
                     parse_constant=lambda c: pytest.fail(f"non-standard JSON constant {c}"))
    assert doc["metrics"]["curvature[initial]"]["units"]["h_abs_top5_mean"] == "1/mm"
    assert "comment scalar_h_abs unit 1/mm" in (out / "nodes" / "curvature_initial.ply").read_bytes()[:2000].decode("ascii", "replace")
    # the viewer's library travels with the folder (no network at view time)
    assert (out / "viewer" / "plotly.min.js").stat().st_size > 1_000_000
    assert 'src="viewer/plotly.min.js"' in page and "https://" not in page.split("<h2 id=definitions>")[0]


def test_no_synthetic_note_for_a_lab_scan(tmp_path):
    folder = curvature_scene(tmp_path)
    out = tmp_path / "results"
    assert main(["process", str(folder), "--out", str(out), "--no-progress", "--no-pictures"]) == 0
    assert "Synthetic data." not in (out / "report.html").read_text()


@pytest.mark.slow
def test_report_renders_in_chromium_with_the_mesh_and_no_errors(tmp_path):
    """The whole sample scene (solver included), the results folder moved, then opened."""
    from _browser import Browser, chromium_or_skip

    exe = chromium_or_skip()
    folder = tmp_path / "bi3_woven"
    shutil.copytree(SAMPLE, folder, ignore=shutil.ignore_patterns("results"))
    assert main(["process", str(folder), "--out", str(tmp_path / "results"), "--no-progress"]) == 0
    moved = tmp_path / "elsewhere" / "results"
    moved.parent.mkdir()
    shutil.move(tmp_path / "results", moved)  # the report must work when moved
    n_nodes = read_scan(moved / "nodes" / "rest_shape.ply").n_points
    b = Browser(exe)
    try:
        s = b.open((moved / "report.html").as_uri())
        state = b.wait_for(s, "(() => { const e = document.getElementById('viewer-status');"
                              " return e && e.dataset.state !== 'loading' ? e.dataset.state : ''; })()")
        info = b.evaluate(s, "JSON.stringify(Object.assign({}, document.getElementById('viewer-status').dataset,"
                             " {images: Array.from(document.images).map(i => i.complete && i.naturalWidth > 0),"
                             "  resources: performance.getEntriesByType('resource').map(r => r.name)}))")
        errors = b.errors()
    finally:
        b.close()
    info = json.loads(info)
    assert state == "ok", info
    assert errors == [], errors
    assert int(info["vertices"]) == n_nodes
    assert int(info["ink"]) > 5_000  # the mesh covers part of the rendered view
    assert info["images"] and all(info["images"])
    assert all(r.startswith("file://") for r in info["resources"]), info["resources"]
