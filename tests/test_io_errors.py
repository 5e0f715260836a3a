"""Bad input: each case raises our error type with a message naming the file and problem."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wovenscan.errors import FormatError, ScanIOError, UnitError
from wovenscan.io import Scan, read_scan, write_scan
from wovenscan.io.core import probe_scan


@pytest.mark.parametrize("ext", ["ply", "stl", "obj", "off", "pcd", "xyz", "csv", "npz", "vtp", "png"])
def test_empty_file(tmp_path, ext):
    p = tmp_path / f"empty.{ext}"
    p.write_bytes(b"")
    with pytest.raises(ScanIOError, match=rf"^{p}: empty file \(0 bytes\)$"):
        read_scan(p)


def test_missing_file(tmp_path):
    with pytest.raises(ScanIOError, match=r"nope\.ply: file not found$"):
        read_scan(tmp_path / "nope.ply")


def test_truncated_binary_ply(tmp_path, rng):
    p = write_scan(Scan(points=rng.random((10, 3))), tmp_path / "cut.ply")
    p.write_bytes(p.read_bytes()[:-1])
    with pytest.raises(ScanIOError, match=rf"^{p}: truncated PLY file: element 'vertex' declares 10 rows "
                                          r"but the file ends after 9 \(bytes missing\)$"):
        read_scan(p)


@pytest.mark.parametrize("bad,kind", [(np.nan, "NaN"), (np.inf, "inf"), (-np.inf, "inf")])
@pytest.mark.parametrize("ext", ["ply", "xyz", "npz", "csv"])
def test_nan_inf_coordinates(tmp_path, bad, kind, ext):
    pts = np.arange(15, dtype=float).reshape(5, 3)
    p = tmp_path / f"nan.{ext}"
    if ext == "npz":
        pts[3, 1] = bad
        np.savez(p, points=pts)
    elif ext == "ply":
        txt = "\n".join(" ".join(repr(x) for x in r) for r in pts.tolist())
        txt = txt.replace("10.0", {np.nan: "nan"}.get(bad, "inf" if bad > 0 else "-inf"), 1)
        p.write_text("ply\nformat ascii 1.0\nelement vertex 5\nproperty double x\nproperty double y\n"
                     f"property double z\nend_header\n{txt}\n")
    else:
        sep = "," if ext == "csv" else " "
        rows = [sep.join(repr(x) for x in r) for r in pts.tolist()]
        rows[3] = rows[3].replace("10.0", {np.nan: "nan"}.get(bad, "inf" if bad > 0 else "-inf"))
        p.write_text(("x,y,z\n" if ext == "csv" else "") + "\n".join(rows) + "\n")
    with pytest.raises(ScanIOError, match=rf"^{p}: 1 of 5 points have NaN/inf coordinates "
                                          rf"\({kind} first at point 3\)$"):
        read_scan(p, unit="mm")


@pytest.mark.parametrize("ext", ["ply", "npz", "xyz", "csv", "obj", "off"])
def test_zero_points(tmp_path, ext):
    p = tmp_path / f"zero.{ext}"
    if ext == "ply":
        p.write_text("ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
                     "property float z\nend_header\n")
    elif ext == "npz":
        np.savez(p, points=np.zeros((0, 3)))
    elif ext == "csv":
        p.write_text("x,y,z\n")
    elif ext == "obj":
        p.write_text("# no vertices\ng empty\n")
    elif ext == "off":
        p.write_text("OFF\n0 0 0\n")
    else:
        p.write_text("# only a comment\n")
    with pytest.raises(ScanIOError, match=rf"^{p}: (zero points|no data lines \(only blanks or comments\)|"
                                          r"zero points \(a header but no data lines\))$"):
        read_scan(p, unit="mm")


def test_zero_valid_depth_pixels(tmp_path):
    import cv2

    cv2.imwrite(str(tmp_path / "z.png"), np.zeros((4, 4), np.uint16))
    (tmp_path / "z.json").write_text('{"fx": 1, "fy": 1, "cx": 0, "cy": 0, "depth_scale": 1}')
    with pytest.raises(ScanIOError, match=r"z\.png: zero points$"):
        read_scan(tmp_path / "z.png")


@pytest.mark.parametrize("ext", ["ply", "obj", "off", "npz"])
def test_face_index_out_of_range(tmp_path, ext):
    p = tmp_path / f"f.{ext}"
    pts = "0 0 0\n1 0 0\n0 1 0\n1 1 0\n"
    if ext == "ply":
        p.write_text("ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\n"
                     "property float z\nelement face 2\nproperty list uchar int vertex_indices\n"
                     f"end_header\n{pts}3 0 1 2\n3 1 2 7\n")
        msg = r"face 1 has a vertex index out of range \(indices 0\.\.7, 4 vertices\)"
    elif ext == "obj":
        p.write_text("".join(f"v {ln}\n" for ln in pts.splitlines()) + "f 1 2 3\nf 2 3 8\n")
        msg = r"face 1 has a vertex index out of range \(index 8, 4 vertices\)"
    elif ext == "off":
        p.write_text(f"OFF\n4 2 0\n{pts}3 0 1 2\n3 1 2 7\n")
        msg = r"face 1 has a vertex index out of range \(indices 0\.\.7, 4 vertices\)"
    else:
        np.savez(p, points=np.zeros((4, 3)), faces=np.array([[0, 1, 2], [1, 2, -1]]))
        msg = r"face 1 has a vertex index out of range \(indices -1\.\.2, 4 vertices\)"
    with pytest.raises(ScanIOError, match=rf"^{p}: {msg}$"):
        read_scan(p, unit="mm")


def test_unknown_extension(tmp_path):
    p = tmp_path / "scan.plz"
    p.write_text("x")
    with pytest.raises(FormatError, match=rf"^{p}: unknown extension '\.plz' \(did you mean '\.ply'\?\); "
                                          r"known extensions: \.asc \.csv .*\.xyz$"):
        read_scan(p)
    with pytest.raises(FormatError, match=r"^.*scan\.plz: unknown extension '\.plz'"):
        probe_scan(p)
    with pytest.raises(FormatError, match=r"out\.pts: format 'pts' cannot be written; formats that can: "):
        write_scan(Scan(points=np.zeros((1, 3))), tmp_path / "out.pts")


def test_unknown_unit(tmp_path, rng):
    p = write_scan(Scan(points=rng.random((4, 3))), tmp_path / "u.ply")
    with pytest.raises(UnitError, match=rf"^{p}: unit: unknown unit 'mmm' \(did you mean 'mm'\?\); "
                                        r"use one of mm, cm, m, in$"):
        read_scan(p, unit="mmm")
    with pytest.raises(UnitError, match=r"unknown unit 'feet'"):
        read_scan(p, unit="feet")


def test_unit_conversion_and_guess(tmp_path, rng):
    pts = rng.random((20, 3))  # diagonal < 5: guessed as metres
    np.savez(tmp_path / "g.npz", points=pts)
    with pytest.warns(UserWarning, match=r"g\.npz: no unit given; guessed 'm' from the bounding-box diagonal"):
        s = read_scan(tmp_path / "g.npz")
    assert s.unit_guessed and s.unit == "m"
    np.testing.assert_array_equal(s.points, pts * 1000.0)
    for unit, scale in (("mm", 1.0), ("cm", 10.0), ("m", 1000.0), ("in", 25.4), ("inches", 25.4)):
        s = read_scan(tmp_path / "g.npz", unit=unit)
        assert not s.unit_guessed and s.warnings == ()
        np.testing.assert_array_equal(s.points, pts * scale)


def test_garbage_in_known_extensions(tmp_path):
    p = tmp_path / "g.npz"
    p.write_bytes(b"not a zip archive at all")
    with pytest.raises(ScanIOError, match=r"g\.npz: (not a readable \.npz archive|malformed npz file)"):
        read_scan(p)
    q = tmp_path / "g.vtp"
    q.write_bytes(b"\x00\x01garbage")
    with pytest.raises(FormatError, match=r"g\.vtp: not a VTK XML PolyData file"):
        read_scan(q)
    r = tmp_path / "g.png"
    r.write_bytes(b"\x89PNG garbage")
    (tmp_path / "g.json").write_text('{"fx": 1, "fy": 1, "cx": 0, "cy": 0, "depth_scale": 1}')
    with pytest.raises(ScanIOError, match=r"g\.png: OpenCV cannot decode the image"):
        read_scan(r)


def test_open3d_failed_read_never_leaks(tmp_path):
    """open3d only logs a failed read and returns a cloud anyway (empty or garbage); the
    readers here do not use open3d, and a broken file raises."""
    import wovenscan.io as wio

    src = "".join(p.read_text() for p in Path(wio.__file__).parent.glob("*.py"))
    assert "open3d" not in src.replace("open3d returns", "")
    p = tmp_path / "bad.ply"
    p.write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\n"
                  b"property float y\nproperty float z\nend_header\n" + b"\x00" * 10)
    with pytest.raises(ScanIOError, match=r"bad\.ply: truncated PLY file: element 'vertex' declares 100 rows "
                                          r"but the file ends after 0"):
        read_scan(p)
