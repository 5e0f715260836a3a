"""CLI: ``wovenscan scansim`` then ``wovenscan deviation`` on its output."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from wovenscan.cli import main
from wovenscan.io import Scan, write_scan

R_TRUE, R_REF, LBAR, SIGMA = 30.0, 30.6, 30.0, 0.03


@pytest.fixture(scope="module")
def surfaces(tmp_path_factory):
    d = tmp_path_factory.mktemp("surf")
    true = trimesh.creation.icosphere(5)
    ref = trimesh.creation.icosphere(3)
    write_scan(Scan(points=true.vertices * R_TRUE, faces=true.faces), d / "true.ply")
    write_scan(Scan(points=ref.vertices * R_REF, faces=ref.faces), d / "ref.ply")
    return d


@pytest.mark.parametrize("unit", ["mm", "m"])
def test_scansim_then_deviation(tmp_path, surfaces, capsys, unit):
    sim_dir = tmp_path / "sim"
    rc = main(["scansim", str(surfaces / "true.ply"), "--out", str(sim_dir), "--views", "5",
               "--noise", str(SIGMA), "--points", "20000", "--holes", "2", "--unit", unit, "--seed", "4"]
              + (["--mesh"] if unit == "m" else []))
    assert rc == 0
    truth = json.loads((sim_dir / "truth.json").read_text())
    assert truth["unit"] == unit
    (tmp_path / "transform.json").write_text(json.dumps({"matrix": truth["T_true_from_scan"]}))
    out = tmp_path / "dev"
    rc = main(["deviation", str(surfaces / "ref.ply"), str(sim_dir / "scan.ply"), "--out", str(out),
               "--lbar", str(LBAR), "--unit", unit, "--transform", str(tmp_path / "transform.json"),
               "--no-png"])
    assert rc == 0, capsys.readouterr().err
    doc = json.loads((out / "deviation.json").read_text())
    for key in ("lbar", "max", "mean", "rms", "p95", "hausdorff", "coverage"):
        assert key in doc
    assert doc["lbar"] == LBAR
    offset = (R_REF - R_TRUE) / LBAR          # every reference node lies 0.6 mm outside
    assert abs(doc["mean"] - offset) < SIGMA / LBAR
    assert abs(doc["max"] - offset) < 3 * SIGMA / LBAR
    assert 0.2 < doc["coverage"] < 1.0
    assert (out / "deviation_nodes.ply").is_file() and (out / "deviation_nodes.vtp").is_file()
    assert "max δ/L̄" in capsys.readouterr().out


def test_deviation_cli_errors(tmp_path, surfaces, capsys):
    ref = str(surfaces / "ref.ply")
    rc = main(["deviation", ref, str(surfaces / "true.ply"), "--out", str(tmp_path / "o")])
    assert rc == 2
    assert "error: --lbar: L̄ (mm) is needed: pass --lbar, or put an 'lbar' key in ref.json beside ref.ply" \
        in capsys.readouterr().err
    bad = tmp_path / "t.json"
    bad.write_text(json.dumps({"matrix": [[1, 0, 0], [0, 1, 0]]}))
    rc = main(["deviation", ref, str(surfaces / "true.ply"), "--out", str(tmp_path / "o"),
               "--lbar", "30", "--transform", str(bad)])
    assert rc == 2
    assert f"error: {bad}: 'matrix' must be 4x4 finite numbers, got shape (2, 3)" in capsys.readouterr().err
    # lbar from the sidecar JSON written by `wovenscan simulate rest`
    (surfaces / "ref.json").write_text(json.dumps({"lbar": 30.0}))
    try:
        rc = main(["deviation", ref, str(surfaces / "true.ply"), "--out", str(tmp_path / "o2"), "--no-png"])
        assert rc == 0
        doc = json.loads((tmp_path / "o2" / "deviation.json").read_text())
        assert doc["lbar_source"].endswith("ref.json")
        assert doc["max"] == pytest.approx((R_REF - R_TRUE) / 30.0, abs=0.01)
    finally:
        (surfaces / "ref.json").unlink()
    # empty overlap
    far = tmp_path / "far.ply"
    write_scan(Scan(points=np.array([[1000.0, 0, 0], [1001, 0, 0], [1000, 1, 0]]), faces=[[0, 1, 2]]), far)
    rc = main(["deviation", ref, str(far), "--out", str(tmp_path / "o3"), "--lbar", "30"])
    assert rc == 2
    assert "error: empty overlap: none of the 642 simulated nodes has scan data" in capsys.readouterr().err


def test_scansim_rejects_a_point_cloud(tmp_path, capsys):
    p = tmp_path / "cloud.ply"
    write_scan(Scan(points=np.random.default_rng(0).normal(size=(100, 3)) * 10), p)
    assert main(["scansim", str(p), "--out", str(tmp_path / "s")]) == 2
    assert "SURFACE must be a triangle mesh (it has no faces)" in capsys.readouterr().err
