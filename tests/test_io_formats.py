"""Every registered format: round trips (write -> read) and reader specifics against
hand-written files with known content."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from wovenscan.errors import FormatError, ScanIOError
from wovenscan.io import FORMATS, Scan, ScanWarning, read_scan, write_scan
from wovenscan.io.depth import depth_to_points

F32_RTOL = 2.0 ** -24  # float32 storage (binary STL)
COLOR_U8_ATOL = 0.5 / 255 + 1e-12  # colours stored as 8-bit


def _mesh(rng, n=80, m=60):
    return Scan(points=rng.normal(size=(n, 3)) * 50.0 + 10.0,
                faces=np.stack([rng.permutation(n)[:3] for _ in range(m)]),
                normals=rng.normal(size=(n, 3)), colors=rng.random((n, 3)),
                scalars={"delta": rng.random(n), "H": rng.normal(size=n)})


def test_registry_lists_every_format():
    assert set(FORMATS) >= {"ply", "stl", "obj", "off", "pcd", "xyz", "pts", "csv", "npz", "vtp", "depth"}
    assert FORMATS.extensions()[".txt"] == "xyz"
    with pytest.raises(FormatError, match=r"unknown format 'plx' \(did you mean 'ply'\?\)"):
        FORMATS["plx"]


# (extension, writer options, what survives: points tolerance, faces, normals, colours, scalars)
ROUND_TRIPS = [
    ("ply", {}, "exact", True, "exact", "u8", True),
    ("ply", {"binary": False}, "exact", True, "exact", "u8", True),
    ("npz", {}, "exact", True, "exact", "exact", True),
    ("vtp", {}, "exact", True, "exact", "u8", True),
    ("vtp", {"binary": False}, "exact", True, "exact", "u8", True),
    ("csv", {}, "exact", False, "exact", "exact", True),
    ("pcd", {}, "exact", False, "exact", "u8", True),
    ("pcd", {"binary": False}, "exact", False, "exact", "u8", True),
    ("obj", {}, "exact", True, "exact", "exact", False),
    ("off", {}, "exact", True, None, None, False),
    ("xyz", {}, "exact", False, None, None, False),
]


@pytest.mark.parametrize("ext,opts,ptol,faces,normals,colors,scalars", ROUND_TRIPS,
                         ids=[f"{r[0]}{'-' + '-'.join(f'{k}={v}' for k, v in r[1].items()) if r[1] else ''}"
                              for r in ROUND_TRIPS])
def test_round_trip(tmp_path, rng, ext, opts, ptol, faces, normals, colors, scalars):
    s = _mesh(rng)
    p = write_scan(s, tmp_path / f"s.{ext}", **opts)
    r = read_scan(p, unit="mm")
    np.testing.assert_array_equal(r.points, s.points)
    if faces:
        np.testing.assert_array_equal(r.faces, s.faces)
    if normals == "exact":
        np.testing.assert_array_equal(r.normals, s.normals)
    if colors == "exact":
        np.testing.assert_array_equal(r.colors, s.colors)
    elif colors == "u8":
        assert np.abs(r.colors - s.colors).max() <= COLOR_U8_ATOL
    if scalars:
        assert set(r.scalars) == {"delta", "H"}
        for k in s.scalars:
            np.testing.assert_array_equal(r.scalars[k], s.scalars[k])


def test_files_written_by_wovenscan_state_their_unit(tmp_path, rng):
    s = _mesh(rng)
    for ext in ("ply", "npz", "vtp", "csv", "obj", "xyz"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")  # no unit-guess warning
            r = read_scan(write_scan(s, tmp_path / f"u.{ext}"))
        assert r.unit == "mm" and not r.unit_guessed, ext


@pytest.mark.parametrize("binary", [True, False])
def test_stl_round_trip_merges_corners(tmp_path, rng, binary):
    # a closed tetrahedron: 4 vertices, 4 faces; STL stores 12 corners
    pts = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10]], float) + rng.random(3)
    faces = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    s = Scan(points=pts, faces=faces)
    r = read_scan(write_scan(s, tmp_path / "t.stl", binary=binary), unit="mm")
    assert r.n_points == 4 and r.n_faces == 4
    # same triangles (vertex order of the file may differ): compare corner coordinates
    got = np.sort(r.points[r.faces].reshape(4, -1), axis=0)
    want = np.sort(pts[faces].reshape(4, -1), axis=0)
    if binary:
        np.testing.assert_allclose(got, want, rtol=F32_RTOL, atol=0)
    else:
        np.testing.assert_array_equal(got, want)


def test_stl_truncated_and_point_cloud(tmp_path, rng):
    s = Scan(points=rng.random((5, 3)), faces=[[0, 1, 2], [2, 3, 4]])
    p = write_scan(s, tmp_path / "t.stl")
    p.write_bytes(p.read_bytes()[:-10])
    with pytest.raises(ScanIOError, match=r"t\.stl: truncated binary STL: header declares 2 triangles "
                                          r"\(184 bytes\) but the file has 174 bytes"):
        read_scan(p)
    with pytest.raises(FormatError, match=r"STL stores triangles only; this scan is a point cloud"):
        write_scan(Scan(points=rng.random((5, 3))), tmp_path / "c.stl")


def _written_and_read(path, text: str):
    """``text`` written to ``path`` and read back in mm: ``(path, scan)``."""
    path.write_text(text)
    return path, read_scan(path, unit="mm")


def test_obj_polygons_negative_indices_and_vertex_colours(tmp_path):
    _, r = _written_and_read(tmp_path / "q.obj",
                             "# quad + triangle\nv 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 1 1 0 0 0 1\nv 0 1 0 1 1 1\n"
                             "vn 0 0 1\nf 1//1 2//1 3//1 4//1\nf -4 -2 -1\n")
    np.testing.assert_array_equal(r.faces, [[0, 1, 2], [0, 2, 3], [0, 2, 3]])
    np.testing.assert_array_equal(r.colors, [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]])
    np.testing.assert_array_equal(r.normals, np.tile([0, 0, 1.0], (4, 1)))


def _textured_obj(tmp_path, write_texture=True):
    import cv2

    # texture: red = column / (w-1) * 255, green = (h-1-row) / (h-1) * 255 (so G ~ v), blue = 0
    h, w = 64, 128
    col = np.arange(w)[None, :].repeat(h, 0)
    row = np.arange(h)[:, None].repeat(w, 1)
    rgb = np.stack([col / (w - 1), (h - 1 - row) / (h - 1), np.zeros((h, w))], -1)
    img16 = np.round(rgb * 65535).astype(np.uint16)
    if write_texture:
        cv2.imwrite(str(tmp_path / "tex.png"), img16[:, :, ::-1])  # OpenCV writes BGR
    (tmp_path / "m.mtl").write_text("newmtl skin\nKd 1 1 1\nmap_Kd tex.png\n")
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.25, 0.75]])
    lines = ["mtllib m.mtl", "v 0 0 0", "v 1 0 0", "v 1 1 0", "v 0 1 0"]
    lines += [f"vt {u} {v}" for u, v in uv]
    lines += ["usemtl skin", "f 1/1 2/2 3/3", "f 1/1 3/3 4/4"]
    (tmp_path / "t.obj").write_text("\n".join(lines) + "\n")
    return tmp_path / "t.obj", uv


def test_obj_texture_colours_sampled_at_uv(tmp_path):
    p, uv = _textured_obj(tmp_path)
    r = read_scan(p, unit="mm")
    # analytic texture: R = u, G = v (bilinear interpolation of a linear ramp is exact)
    want = np.column_stack([uv[:, 0], uv[:, 1], np.zeros(4)])
    np.testing.assert_allclose(r.colors, want, atol=2.0 / 65535)


def test_obj_missing_texture_warns_and_has_no_colours(tmp_path):
    p, _ = _textured_obj(tmp_path, write_texture=False)
    with pytest.warns(ScanWarning, match=r"t\.obj: texture 'tex\.png' of material 'skin' not found"):
        r = read_scan(p, unit="mm")
    assert r.colors is None and r.n_faces == 2
    assert any("tex.png" in w for w in r.warnings)


def test_off_polygons_and_colours(tmp_path):
    p, r = _written_and_read(tmp_path / "a.off",
                             "COFF\n# comment\n5 2 0\n0 0 0 255 0 0\n1 0 0 0 255 0\n1 1 0 0 0 255\n0 1 0 0 0 0\n"
                             "2 0 0 1 1 1\n4 0 1 2 3\n3 1 4 2\n")
    np.testing.assert_array_equal(r.faces, [[0, 1, 2], [0, 2, 3], [1, 4, 2]])
    np.testing.assert_array_equal(r.colors[:3], np.eye(3))
    p.write_text("OFF\n4 1 0\n0 0 0\n1 0 0\n")
    with pytest.raises(ScanIOError, match=r"a\.off: truncated OFF file: 4 vertices declared, 2 lines remain"):
        read_scan(p)


def test_pcd_packed_rgb_and_organized_nan(tmp_path):
    # ascii PCD as PCL writes it: rgb packed into a float's bits
    rgb = np.array([(255 << 16) | (128 << 8) | 1, 0], dtype=np.uint32).view(np.float32)
    p = tmp_path / "a.pcd"
    p.write_text("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z rgb intensity\nSIZE 4 4 4 4 4\nTYPE F F F F F\n"
                 "COUNT 1 1 1 1 1\nWIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3\nDATA ascii\n"
                 f"1 2 3 {float(rgb[0])!r} 7\nnan nan nan 0 0\n4 5 6 {float(rgb[1])!r} 8\n")
    with pytest.warns(ScanWarning, match=r"1 NaN points \(missing in an organized PCD\) dropped"):
        r = read_scan(p, unit="mm")
    np.testing.assert_array_equal(r.points, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_allclose(r.colors[0], [1.0, 128 / 255, 1 / 255])
    np.testing.assert_array_equal(r.scalars["intensity"], [7, 8])
    # binary, truncated
    s = Scan(points=np.ones((10, 3)))
    q = write_scan(s, tmp_path / "b.pcd")
    q.write_bytes(q.read_bytes()[:-5])
    with pytest.raises(ScanIOError, match=r"b\.pcd: truncated PCD file: 10 points need 240 bytes, 235 present"):
        read_scan(q)


def test_point_lists(tmp_path):
    (tmp_path / "a.xyz").write_text("# scan\n0 0 0\n1 2 3\n")
    assert read_scan(tmp_path / "a.xyz", unit="m").points[1].tolist() == [1000, 2000, 3000]
    # 6 columns of integers 0..255: colours; of unit vectors: normals
    (tmp_path / "c.txt").write_text("0 0 0 255 0 0\n1 1 1 0 255 10\n")
    r = read_scan(tmp_path / "c.txt", unit="mm")
    assert r.normals is None and np.allclose(r.colors[1], [0, 1, 10 / 255])
    (tmp_path / "n.txt").write_text("0 0 0 0 0 1\n1 1 1 0.6 0.8 0\n")
    r = read_scan(tmp_path / "n.txt", unit="mm")
    assert r.colors is None and np.allclose(r.normals[1], [0.6, 0.8, 0])
    # PTS: count line, x y z intensity r g b
    (tmp_path / "p.pts").write_text("2\n0 0 0 -5 255 255 255\n1 0 0 7 0 0 0\n")
    r = read_scan(tmp_path / "p.pts", unit="mm")
    assert r.scalars["intensity"].tolist() == [-5, 7] and r.colors[0].tolist() == [1, 1, 1]
    # CSV with header, any column order, extra columns as scalars, semicolons
    (tmp_path / "h.csv").write_text("quality;Z;y;x\n0.5;3;2;1\n0.25;6;5;4\n")
    r = read_scan(tmp_path / "h.csv", unit="mm")
    np.testing.assert_array_equal(r.points, [[1, 2, 3], [4, 5, 6]])
    assert r.scalars["quality"].tolist() == [0.5, 0.25]
    (tmp_path / "bad.csv").write_text("x,y,z\n1,2,3\n4,5\n")
    with pytest.raises(FormatError, match=r"bad\.csv: data line 2 has 2 columns, expected 3"):
        read_scan(tmp_path / "bad.csv", unit="mm")


def test_depth_image_back_projection(tmp_path):
    import cv2

    # a fronto-parallel plane at 800 mm (raw 4000 counts * 0.2 mm): every point has z = 800
    h, w = 48, 64
    depth = np.full((h, w), 4000, np.uint16)
    depth[:5, :7] = 0  # no data
    cv2.imwrite(str(tmp_path / "d.png"), depth)
    K = {"fx": 500.0, "fy": 520.0, "cx": 31.5, "cy": 23.5, "depth_scale": 0.2, "unit": "mm"}
    (tmp_path / "d.json").write_text(json.dumps(K))
    r = read_scan(tmp_path / "d.png")
    assert r.n_points == h * w - 35 and not r.unit_guessed
    np.testing.assert_array_equal(r.points[:, 2], 800.0)
    row, col = r.scalars["pixel_row"], r.scalars["pixel_col"]
    np.testing.assert_allclose(r.points[:, 0], (col - 31.5) * 800.0 / 500.0, rtol=1e-15, atol=1e-12)
    np.testing.assert_allclose(r.points[:, 1], (row - 23.5) * 800.0 / 520.0, rtol=1e-15, atol=1e-12)
    # with zero distortion, the OpenCV undistortion path gives the same points
    pts_d, _ = depth_to_points(depth, {**K, "dist": [0.0, 0.0, 0.0, 0.0]})
    np.testing.assert_allclose(pts_d, r.points, atol=1e-9)
    # TIFF + TOML intrinsics under the shared name, metres
    cv2.imwrite(str(tmp_path / "e.tif"), depth)
    (tmp_path / "intrinsics.toml").write_text('fx = 500.0\nfy = 520.0\ncx = 31.5\ncy = 23.5\n'
                                              'depth_scale = 0.0002\nunit = "m"\n')
    r2 = read_scan(tmp_path / "e.tif")
    np.testing.assert_allclose(r2.points, r.points, rtol=1e-12)


def test_depth_image_without_intrinsics(tmp_path):
    import cv2

    cv2.imwrite(str(tmp_path / "x.png"), np.ones((4, 4), np.uint16))
    with pytest.raises(ScanIOError, match=r"x\.png: depth image needs an intrinsics file"):
        read_scan(tmp_path / "x.png")
    (tmp_path / "x.json").write_text('{"fx": 1, "fy": 1, "cx": 0, "cy": 0, "depth_scale": 1, "width": 5}')
    with pytest.raises(ScanIOError, match=r"x\.png: image width is 4 pixels but x\.json says 5$"):
        read_scan(tmp_path / "x.png")
    (tmp_path / "x.json").write_text('{"fx": 1, "fy": 1, "cx": 0, "cy": 0, "depth_scale": 1, "unit": "mmm"}')
    with pytest.raises(ScanIOError, match=r"x\.json: intrinsics unit: unknown unit 'mmm' \(did you mean 'mm'\?\)"):
        read_scan(tmp_path / "x.png")
    (tmp_path / "x.json").write_text('{"fx": 1, "fy": 1, "cx": 0, "cy": 0, "depth_scal": 1}')
    with pytest.raises(ScanIOError, match=r"x\.json: unknown intrinsics key 'depth_scal' "
                                          r"\(did you mean 'depth_scale'\?\)"):
        read_scan(tmp_path / "x.png")


def test_npz_rejects_pickles_and_bad_shapes(tmp_path):
    np.savez(tmp_path / "o.npz", points=np.array([object()] * 3, dtype=object))
    with pytest.raises(FormatError, match=r"o\.npz: \.npz contains an unreadable array"):
        read_scan(tmp_path / "o.npz")
    np.savez(tmp_path / "s.npz", points=np.zeros((4, 2)))
    with pytest.raises(FormatError, match=r"s\.npz: \.npz array 'points' must be numeric \(n, 3\)"):
        read_scan(tmp_path / "s.npz")


@pytest.mark.parametrize("face", ["f 1/1/1 2/2/1 3/3/1", "f 1/1 2/2 3/3", "f 1//1 2//1 3//1", "f 1/1/ 2/2/ 3/3/",
                                  "f 1 2/2 3//1"])
def test_obj_face_corner_forms(tmp_path, face):
    _, r = _written_and_read(tmp_path / "c.obj", f"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\n{face}\n")
    np.testing.assert_array_equal(r.faces, [[0, 1, 2]])
    if "//1" in face and " 1 " not in face:
        np.testing.assert_array_equal(r.normals, np.tile([0, 0, 1.0], (3, 1)))


def test_obj_bad_face_names_the_line(tmp_path):
    p = tmp_path / "b.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 x3\n")
    with pytest.raises(FormatError, match=r"b\.obj: line 5: bad face \(its vertex indices must be integers\)"):
        read_scan(p, unit="mm")


@pytest.mark.parametrize("ext", ["ply", "npz", "vtp", "csv", "xyz", "obj"])
def test_write_in_another_unit(tmp_path, rng, ext):
    s = Scan(points=rng.random((10, 3)) * 100.0, faces=[[0, 1, 2]])
    p = write_scan(s, tmp_path / f"m.{ext}", unit="m")
    r = read_scan(p)  # the file states its unit: no guess
    assert r.unit == "m" and not r.unit_guessed
    np.testing.assert_allclose(r.points, s.points, rtol=1e-15)
    raw = read_scan(p, unit="mm")  # the numbers in the file are metres
    np.testing.assert_allclose(raw.points, s.points / 1000.0, rtol=1e-15)
