"""CLI: ``wovenscan info``, ``init``, ``check`` (exit codes, one-line errors, JSON)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wovenscan.cli import main
from wovenscan.io import Scan, write_scan
from wovenscan.io.scaninfo import mesh_topology, scan_info


def _octahedron() -> Scan:
    """A closed, consistently oriented octahedron (V=6, E=12, F=8, Euler characteristic 2)."""
    p = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float) * 10
    f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    return Scan(points=p, faces=f, scalars={"k": np.arange(6.0)})


@pytest.mark.parametrize("cmd", ["info", "init", "check"])
def test_help(cmd, capsys):
    assert main([cmd, "--help"]) == 0
    assert "usage: wovenscan " + cmd in capsys.readouterr().out


def test_topology_of_closed_and_open_meshes():
    s = _octahedron()
    t = mesh_topology(s.faces, 6)
    assert (t.n_edges, t.boundary_edges, t.nonmanifold_edges, t.euler_characteristic) == (12, 0, 0, 2)
    assert t.watertight and t.consistently_oriented and t.components == 1
    # remove a face: 3 boundary edges; flip a face: inconsistent orientation
    t = mesh_topology(s.faces[1:], 6)
    assert not t.watertight and t.boundary_edges == 3 and t.euler_characteristic == 1
    flipped = s.faces.copy()
    flipped[0] = flipped[0, ::-1]
    t = mesh_topology(flipped, 6)
    assert t.watertight and not t.consistently_oriented
    # a fin: three faces on one edge
    t = mesh_topology(np.vstack([s.faces, [[0, 2, 6]]]), 7)
    assert t.nonmanifold_edges == 1 and t.boundary_edges == 2 and not t.watertight


def test_info_counts_duplicates_and_degenerates():
    s = _octahedron()
    pts = np.vstack([s.points, s.points[:2]])  # vertices 6, 7 duplicate 0, 1
    faces = np.vstack([s.faces, [[0, 6, 2], [0, 1, 6], [3, 3, 4]]])  # zero area, collinear, repeated
    info = scan_info(Scan(points=pts, faces=faces))
    assert info.duplicate_vertices == 2
    assert info.degenerate_faces == 3
    assert info.unreferenced_vertices == 1  # vertex 7
    assert np.isclose(info.area, 8 * np.sqrt(3) / 4 * (10 * np.sqrt(2)) ** 2)  # 8 equilateral faces


@pytest.mark.parametrize("ext", ["ply", "stl", "obj", "off", "npz", "vtp", "csv", "xyz", "pcd"])
def test_info_json_every_format(tmp_path, ext, capsys):
    s = _octahedron()
    p = write_scan(s, tmp_path / f"o.{ext}")
    assert main(["info", str(p), "--json", "--unit", "mm"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n_points"] == 6 and d["unit"] == "mm" and d["unit_guessed"] is False
    np.testing.assert_array_equal(d["bounds_min"], [-10, -10, -10])
    np.testing.assert_array_equal(d["bounds_max"], [10, 10, 10])
    if ext in ("ply", "stl", "obj", "off", "npz", "vtp"):
        assert d["kind"] == "mesh" and d["n_faces"] == 8
        assert d["topology"]["watertight"] is True and d["topology"]["euler_characteristic"] == 2
    else:
        assert d["kind"] == "point cloud" and d["topology"] is None


def test_info_text_and_guessed_unit(tmp_path, capsys):
    p = tmp_path / "small.xyz"
    p.write_text("0 0 0\n0.1 0.2 0.3\n")
    assert main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    assert "unit:       m (guessed from the bounding box)" in out
    assert "bbox max:   (100, 200, 300) mm" in out
    assert f"warning:    {p}: no unit given; guessed 'm'" in out


def test_info_errors_are_one_line_exit_2(tmp_path, capsys):
    p = tmp_path / "e.ply"
    p.write_bytes(b"")
    assert main(["info", str(p)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {p}: empty file (0 bytes)\n"
    assert main(["info", str(tmp_path / "x.abc")]) == 2
    assert capsys.readouterr().err.startswith(f"error: {tmp_path / 'x.abc'}: file not found")
    q = write_scan(_octahedron(), tmp_path / "o.ply")
    assert main(["info", str(q), "--unit", "furlong"]) == 2
    assert "unknown unit 'furlong'" in capsys.readouterr().err


@pytest.mark.shared_data
def test_info_on_stanford_bunny(bunny_dir, capsys):
    assert main(["info", str(bunny_dir / "scans" / "bun000.ply"), "--json", "--unit", "m"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert (d["kind"], d["n_points"], d["n_faces"]) == ("point cloud", 40256, 0)
    assert main(["info", str(bunny_dir / "reconstruction" / "bun_zipper.ply"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert (d["kind"], d["n_points"], d["n_faces"]) == ("mesh", 35947, 69451)
    assert d["unit"] == "m" and d["unit_guessed"] is True
    assert d["scalars"] == ["confidence", "intensity"]
    # the zipper bunny is open at its base: not watertight
    assert d["topology"]["watertight"] is False and d["topology"]["boundary_edges"] > 0


def test_init_then_check(tmp_path, rng, capsys):
    d = tmp_path / "bi3_woven"
    d.mkdir()
    s = Scan(points=rng.random((50, 3)) * 60)
    write_scan(s, d / "initial.ply")
    write_scan(s, d / "loaded_5mm.ply")
    assert main(["init", str(d)]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"wrote {d / 'scene.toml'}: 2 scan(s), force-displacement table: no")
    before = (d / "scene.toml").read_text()
    # never overwrite without --force
    assert main(["init", str(d)]) == 2
    assert capsys.readouterr().err == (f"error: {d / 'scene.toml'}: already exists; not overwritten "
                                       f"(use --force to replace it)\n")
    assert (d / "scene.toml").read_text() == before
    assert main(["init", str(d), "--force"]) == 0
    capsys.readouterr()
    assert main(["check", str(d)]) == 0
    out = capsys.readouterr().out
    assert "prototype:  Bi3, woven" in out and "[ok] initial: scan (initial), ply" in out
    assert "50 points" in out and out.rstrip().endswith("ok: 2 file(s) checked")
    assert main(["check", str(d), "--json"]) == 0
    j = json.loads(capsys.readouterr().out)
    assert j["ok"] is True and [f["n_points"] for f in j["files"]] == [50, 50]


def test_check_errors_exit_2(tmp_path, capsys):
    d = tmp_path / "s"
    d.mkdir()
    assert main(["check", str(d)]) == 2
    assert "scene.toml: not found" in capsys.readouterr().err
    (d / "scene.toml").write_text('[prototype]\ncorner = "Bi3"\n[[scans]]\nfile = "gone.ply"\nstate = "initial"\n')
    assert main(["check", str(d)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "scan file 'gone.ply' not found" in err
    (d / "gone.ply").write_bytes(b"ply\nformat ascii 1.0\nend_header\n")
    assert main(["check", str(d)]) == 2
    out, err = capsys.readouterr()
    assert "[ERROR] gone: scan (initial)" in out and "PLY file has no 'vertex' element" in err


def test_info_on_depth_image_and_pts(tmp_path, capsys):
    import cv2

    depth = np.zeros((6, 8), np.uint16)
    depth[1:5, 2:6] = 1000  # 16 valid pixels at 1000 mm
    cv2.imwrite(str(tmp_path / "d.tif"), depth)
    (tmp_path / "d.json").write_text('{"fx": 100, "fy": 100, "cx": 3.5, "cy": 2.5, "depth_scale": 1.0}')
    assert main(["info", str(tmp_path / "d.tif"), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n_points"] == 16 and d["unit"] == "mm" and not d["unit_guessed"] and d["format"] == "depth"
    assert d["bounds_min"][2] == d["bounds_max"][2] == 1000.0
    # columns 2..5 -> x = (col - 3.5) * 1000 / 100 in [-15, 15]
    assert d["bounds_min"][0] == -15.0 and d["bounds_max"][0] == 15.0
    (tmp_path / "p.pts").write_text("3\n0 0 0 1 255 0 0\n10 0 0 2 0 255 0\n0 10 0 3 0 0 255\n")
    assert main(["info", str(tmp_path / "p.pts"), "--json", "--unit", "cm"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["n_points"] == 3 and d["has_colors"] and d["scalars"] == ["intensity"]
    assert d["bounds_max"] == [100.0, 100.0, 0.0]
