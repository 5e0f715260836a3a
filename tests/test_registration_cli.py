"""``wovenscan register`` end to end on synthetic files with a known pose."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wovenscan.cli import main
from wovenscan.geometry import corner_mesh
from wovenscan.io import Scan, read_scan, write_scan
from wovenscan.registration._common import apply

from _registration_helpers import best_equivalent, random_pose, surface_points


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    d = tmp_path_factory.mktemp("reg")
    m = corner_mesh(3, h=5.0, embedding="folded")
    rng = np.random.default_rng(5)
    p = surface_points(m.vertices, m.faces, 1.0, 0.02, rng)
    P = random_pose(rng, 180.0, 100.0)
    write_scan(Scan(points=apply(P, p)), d / "scan.ply")
    write_scan(Scan(points=m.vertices, faces=m.faces), d / "ref.ply")
    return d, np.linalg.inv(P), m


def test_register_command_writes_transform_and_scan(case):
    d, T_true, m = case
    out = d / "out"
    assert main(["register", str(d / "ref.ply"), str(d / "scan.ply"), "--out", str(out),
                 "--unit", "mm", "--ref-unit", "mm"]) == 0
    doc = json.loads((out / "transform.json").read_text())
    for key in ("matrix", "rmse", "fitness", "converged", "hypotheses"):
        assert key in doc
    M = np.array(doc["matrix"])
    assert M.shape == (4, 4)

    class _R:  # the JSON's matrix and equivalents in the shape best_equivalent expects
        matrix = M
        equivalent_matrices = [np.array(e) for e in doc["equivalent_matrices"]]

    scan = read_scan(d / "scan.ply", unit="mm")
    deg, mm = best_equivalent(_R, T_true, scan.points)
    assert deg < 0.1 and mm < 1e-3 * m.lbar
    reg = read_scan(out / doc["files"]["registered"], unit="mm")
    # the folded Bi3 is the cube corner: facets x = 0, y = 0, z = 0 (0..65 mm)
    assert reg.n_points >= 0.95 * scan.n_points
    assert np.max(np.min(np.abs(reg.points), axis=1)) < 6 * 0.02
    assert doc["hypotheses"]["count"] >= 2 and doc["fitness"] > 0.95


def test_register_command_wrong_unit_is_one_line_exit_2(case, capsys):
    d, _, _ = case
    s = read_scan(d / "scan.ply", unit="mm")
    write_scan(Scan(points=s.points / 1000.0), d / "scan_m.ply")
    out = d / "out_m"
    assert main(["register", str(d / "ref.ply"), str(d / "scan_m.ply"), "--out", str(out),
                 "--unit", "mm", "--ref-unit", "mm"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: register: the scan is about") and "\n" not in err
    assert "--scale" in err and not (out / "transform.json").exists()
