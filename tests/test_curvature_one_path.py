"""One scan, one setting, one number: ``process`` and the standalone commands agree.

The bundled Bi3 woven sample's initial and after-unloading scans are processed as a
curvature + damage scene, then measured by ``wovenscan curvature`` / ``damage``; the
|H|^5%, the radius and P_norm must be the same numbers (not merely close: both run
:func:`wovenscan.curvature.settings.surface_curvature` on the same cleaned points),
and ``regress`` must read the process folder, the standalone results and the
committed baseline under the same dataset names.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from _sample_scene import curvature_scene as _scene

from wovenscan.cli import main
from wovenscan.curvature import regress
from wovenscan.curvature.settings import (DEFAULT_RIBBON_WIDTH, RADIUS_PER_RIBBON_WIDTH,
                                          CurvatureSettings, default_radius)

REPO = Path(__file__).resolve().parents[1]


def test_default_radius_is_the_stated_fraction_of_the_ribbon_width():
    r, src = default_radius()
    assert r == pytest.approx(RADIUS_PER_RIBBON_WIDTH * DEFAULT_RIBBON_WIDTH) == pytest.approx(5.2)
    assert "ribbon width 13 mm" in src
    with pytest.raises(Exception, match="curvature radius"):
        CurvatureSettings(radius=-1.0, radius_source="x")


def test_process_and_standalone_commands_give_one_number(tmp_path, capsys):
    folder = _scene(tmp_path)
    out = tmp_path / "results"
    assert main(["process", str(folder), "--out", str(out), "--no-pictures"]) == 0
    doc = json.loads((out / "metrics.json").read_text())
    proc_ini = doc["metrics"]["curvature[initial]"]
    proc_unl = doc["metrics"]["curvature[unloaded]"]
    proc_dmg = doc["metrics"]["damage[unloaded]"]
    assert proc_ini["radius_mm"] == proc_unl["radius_mm"] == pytest.approx(5.2)
    assert "ribbon width" in proc_ini["radius_source"]

    # the standalone commands find the scene.toml beside the scan and use its settings
    assert main(["curvature", str(folder / "initial.ply"), "--out", str(tmp_path / "c"), "--no-png"]) == 0
    cur = json.loads((tmp_path / "c" / "curvature.json").read_text())
    assert cur["dataset"] == "bi3_woven/initial"
    assert cur["h_abs_top5_mean"] == proc_ini["h_abs_top5_mean"]
    assert cur["area_fraction_above_yield"] == proc_ini["area_fraction_above_yield"]
    assert cur["radius_mm"] == proc_ini["radius_mm"]
    assert cur["settings"] == proc_ini["settings"]
    assert main(["damage", str(folder / "initial.ply"), str(folder / "unloaded.ply"),
                 "--out", str(tmp_path / "d")]) == 0
    dmg = json.loads((tmp_path / "d" / "damage.json").read_text())
    assert dmg["dataset"] == "bi3_woven/damage"
    assert dmg["p_norm"] == proc_dmg["p_norm"]
    assert dmg["radius_mm"] == proc_ini["radius_mm"]

    # regress reads all three alike, under the same dataset names
    from_proc = regress.load_results(out)
    from_cli = regress.load_results(tmp_path / "c")
    from_cli.update(regress.load_results(tmp_path / "d" / "damage.json"))
    for ds in ("bi3_woven/initial", "bi3_woven/damage"):
        for m, v in from_cli[ds].items():
            if m in from_proc[ds]:
                assert from_proc[ds][m] == v, (ds, m)
    base = REPO / "data" / "baselines" / "curvature_samples.json"
    capsys.readouterr()
    assert main(["regress", "--subset", str(base), str(out)]) == 0, capsys.readouterr().out
    assert main(["regress", "--subset", str(base), str(tmp_path / "c" / "curvature.json")]) == 0


def test_manifest_radius_is_used_by_both_paths(tmp_path):
    folder = _scene(tmp_path, ribbons="[prototype.ribbons]\nwidth = 20.0\n")
    assert main(["curvature", str(folder / "initial.ply"), "--out", str(tmp_path / "c"), "--no-png"]) == 0
    cur = json.loads((tmp_path / "c" / "curvature.json").read_text())
    assert cur["radius_mm"] == pytest.approx(8.0) and "ribbon width 20 mm" in cur["radius_source"]
    # an explicit --radius overrides the scene, and says so
    assert main(["curvature", str(folder / "initial.ply"), "--out", str(tmp_path / "e"), "--no-png",
                 "--radius", "6"]) == 0
    cur = json.loads((tmp_path / "e" / "curvature.json").read_text())
    assert cur["radius_mm"] == 6.0 and cur["radius_source"] == "--radius"
