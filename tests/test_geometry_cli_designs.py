"""Metasurface design enumerator and the corner / assembly commands."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from wovenscan.cli import main
from wovenscan.errors import InputError
from wovenscan.geometry import metasurface
from wovenscan.geometry.designs import design_counts, enumerate_designs


def brute_force_runs(N, M):
    """Independent count: every subset of grid edges (connections between neighbouring
    squares) such that no square has both a horizontal and a vertical connection and
    every square has one (straight runs >= 2, nothing isolated)."""
    h = [(i, j) for i in range(N) for j in range(M - 1)]
    v = [(i, j) for i in range(N - 1) for j in range(M)]
    edges = [("h",) + e for e in h] + [("v",) + e for e in v]
    count = 0
    for mask in range(1 << len(edges)):
        hor = np.zeros((N, M), bool)
        ver = np.zeros((N, M), bool)
        for k, (d, i, j) in enumerate(edges):
            if mask >> k & 1:
                if d == "h":
                    hor[i, j] = hor[i, j + 1] = True
                else:
                    ver[i, j] = ver[i + 1, j] = True
        if not (hor & ver).any() and (hor | ver).all():
            count += 1
    return count


@pytest.mark.parametrize("N,M", [(2, 2), (2, 3), (3, 3), (3, 4)])
def test_run_partitions_match_brute_force(N, M):
    assert enumerate_designs(N, M).count == brute_force_runs(N, M)


def test_documented_counts_for_the_4x4_grid():
    got = {(r["shapes"], r["symmetry"]): r["count"] for r in design_counts(4, 4)}
    assert got[("runs", "none")] == 434
    assert got[("runs", "d4")] == 76
    assert got[("runs", "d2")] == 151
    assert got[("rectangles", "none")] == 1208


def test_symmetry_classes_are_orbits():
    d = enumerate_designs(3, 3)
    d4 = enumerate_designs(3, 3, symmetry="d4")
    # Burnside: count = mean number of designs fixed by each of the 8 symmetries
    ops = [lambda a: a, lambda a: a[::-1], lambda a: a[:, ::-1], lambda a: a[::-1, ::-1],
           lambda a: a.T, lambda a: a.T[::-1], lambda a: a.T[:, ::-1], lambda a: a.T[::-1, ::-1]]

    def same(a, b):  # same partition (labels may differ)
        return all(len(np.unique(b[a == k])) == 1 for k in np.unique(a))

    fixed = sum(sum(same(lab, op(lab)) for lab in d.labels) for op in ops)
    assert d4.count == fixed // 8 and fixed % 8 == 0


def test_design_pattern_builds_a_valid_metasurface():
    d = enumerate_designs(2, 2)
    for k in range(d.count):
        P = d.pattern(k)
        assert P.shape == (5, 5)
        asm = metasurface(P)
        assert sum(u.corner.n == 3 for u in asm.units) == 4 * len(asm.meta["half_columns"])
    with pytest.raises(InputError, match="symmetry: 'd4' needs a square grid, got 2 x 3"):
        enumerate_designs(2, 3, symmetry="d4")


def test_corner_command_writes_mesh_and_summary(tmp_path, capsys):
    rc = main(["corner", "bi3", "--out", str(tmp_path), "--h", "6.5", "--formats", "vtp,ply,obj"])
    assert rc == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["n"] == 3 and s["lbar"] == 65.0 and s["n_elements"] == 3 * 10 * 10 * 2
    assert s["centre_angle_sum_deg"] == pytest.approx(270.0, abs=1e-10)
    assert sum(s["region_areas"].values()) == pytest.approx(3 * 65.0 ** 2)
    assert {"bi3_woven.vtp", "bi3_woven.ply", "bi3_woven.obj"} <= {p.name for p in tmp_path.iterdir()}
    assert main(["corner", "bi5", "--continuous", "--out", str(tmp_path / "c"), "--h", "13"]) == 0
    s5 = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert s5["woven"] is False and s5["shell_thickness"] == pytest.approx(0.381)
    assert s5["centre_angle_defect_deg"] == pytest.approx(-90.0, abs=1e-10)


def test_corner_command_errors_are_one_line(tmp_path, capsys):
    rc = main(["corner", "bi3", "--out", str(tmp_path), "--patch-lengths", "65,60;65,65;65,65"])
    assert rc == 2
    err = capsys.readouterr().err
    assert err == ("error: patch_lengths: incompatible seam of Bi3: S3 (P3-P1): L_{3,1} = 65 mm "
                   "but L_{1,2} = 60 mm (the compatibility condition needs L_{i,1} = L_{i+1,2})\n")
    assert not (tmp_path / "summary.json").exists()
    assert main(["corner", "bi9", "--out", str(tmp_path)]) == 2


def test_assembly_command(tmp_path):
    assert main(["assembly", "column8", "--out", str(tmp_path), "--h", "13"]) == 0
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["n_units"] == 8 and s["assembly"]["unit_counts"] == {"Bi3": 8}
    assert s["total_area"] == pytest.approx(8 * 3 * 65.0 ** 2)
    assert main(["assembly", "metasurface", "--pattern", "000;010;000", "--out",
                 str(tmp_path / "m"), "--h", "13"]) == 0
    assert main(["assembly", "column8", "--upper-side", "60", "--out", str(tmp_path / "x")]) == 2
