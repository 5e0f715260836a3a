"""PLY reader/writer: round trips, encodings, lists, truncation, the real Stanford scans."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from wovenscan.errors import FormatError, ScanIOError
from wovenscan.io import Scan, ScanWarning, read_scan, write_scan
from wovenscan.io.ply import probe_ply

# float32 storage: relative rounding error is at most 2**-24 of the magnitude
F32_RTOL = 2.0 ** -24


def _scan(rng, n=60, m=40, mesh=True):
    return Scan(points=rng.normal(size=(n, 3)) * 100.0,
                faces=rng.integers(0, n, (m, 3)) if mesh else None,
                normals=rng.normal(size=(n, 3)), colors=rng.random((n, 3)),
                scalars={"delta": rng.random(n), "H abs": rng.normal(size=n)})


@pytest.mark.parametrize("kw", [{}, {"binary": False}, {"byte_order": ">"}],
                         ids=["binary_le", "ascii", "binary_be"])
def test_roundtrip_exact_float64(tmp_path, rng, kw):
    s = _scan(rng)
    p = write_scan(s, tmp_path / "a.ply", **kw)
    r = read_scan(p)
    assert r.unit == "mm" and not r.unit_guessed  # "comment unit mm" written and read
    np.testing.assert_array_equal(r.points, s.points)
    np.testing.assert_array_equal(r.faces, s.faces)
    np.testing.assert_array_equal(r.normals, s.normals)
    assert set(r.scalars) == {"delta", "H_abs"}  # spaces are not allowed in PLY names
    np.testing.assert_array_equal(r.scalars["delta"], s.scalars["delta"])
    np.testing.assert_array_equal(r.scalars["H_abs"], s.scalars["H abs"])
    # colours stored as uchar: within half a step of 1/255
    assert np.abs(r.colors - s.colors).max() <= 0.5 / 255 + 1e-12


def test_roundtrip_float32_precision(tmp_path, rng):
    s = _scan(rng)
    r = read_scan(write_scan(s, tmp_path / "f.ply", precision="float"))
    np.testing.assert_allclose(r.points, s.points, rtol=F32_RTOL, atol=0)
    np.testing.assert_allclose(r.scalars["delta"], s.scalars["delta"], rtol=F32_RTOL, atol=0)
    assert not np.array_equal(r.points, s.points)  # it really was float32


def test_ascii_digits_tolerance(tmp_path, rng):
    s = _scan(rng, mesh=False)
    r = read_scan(write_scan(s, tmp_path / "d.ply", binary=False, ascii_digits=6))
    # 6 significant digits: relative error <= 0.5e-5
    np.testing.assert_allclose(r.points, s.points, rtol=5e-6, atol=0)
    assert r.faces is None


def _write_raw(path, header_lines, body: bytes):
    path.write_bytes(("\n".join(["ply"] + header_lines + ["end_header"]) + "\n").encode() + body)
    return path


def test_polygons_are_fan_triangulated_and_lists_variable(tmp_path):
    # a quad and a triangle (variable list lengths: the slow path)
    hdr = ["format binary_little_endian 1.0", "comment unit cm", "element vertex 5",
           "property float x", "property float y", "property float z",
           "element face 2", "property list uchar int vertex_indices"]
    verts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], "<f4").tobytes()
    faces = struct.pack("<B4i", 4, 0, 1, 2, 3) + struct.pack("<B3i", 3, 1, 4, 2)
    r = read_scan(_write_raw(tmp_path / "q.ply", hdr, verts + faces))
    np.testing.assert_array_equal(r.faces, [[0, 1, 2], [0, 2, 3], [1, 4, 2]])
    assert r.unit == "cm"
    np.testing.assert_array_equal(r.points[4], [20.0, 0, 0])  # cm -> mm


def test_ascii_variable_lists_and_extra_elements(tmp_path):
    hdr = ["format ascii 1.0", "element vertex 4", "property double x", "property double y",
           "property double z", "property uchar red", "property uchar green", "property uchar blue",
           "property float quality", "element range_grid 3", "property list uchar int vertex_indices",
           "element face 1", "property list uchar int vertex_index"]
    body = ("0 0 0 255 0 0 1.5\n1 0 0 0 255 0 2.5\n0 1 0 0 0 255 3.5\n1 1 1 0 0 0 4.5\n"
            "0\n1 2\n0\n4 0 1 3 2\n").encode()
    r = read_scan(_write_raw(tmp_path / "a.ply", hdr, body), unit="mm")
    np.testing.assert_array_equal(r.faces, [[0, 1, 3], [0, 3, 2]])
    np.testing.assert_array_equal(r.colors[:3], np.eye(3))
    np.testing.assert_array_equal(r.scalars["quality"], [1.5, 2.5, 3.5, 4.5])


def test_truncated_binary_ply_names_file_and_element(tmp_path, rng):
    s = _scan(rng, n=100, m=50)
    p = write_scan(s, tmp_path / "t.ply")
    data = p.read_bytes()
    p.write_bytes(data[:-7])  # cut into the face element
    with pytest.raises(ScanIOError, match=r"t\.ply: truncated PLY file: element 'face' declares 50 rows "
                                          r"but the file ends after 49"):
        read_scan(p)
    p.write_bytes(data[: len(data) // 3])  # cut into the vertex element
    with pytest.raises(ScanIOError, match=r"t\.ply: truncated PLY file: element 'vertex' declares 100 rows"):
        read_scan(p)


def test_truncated_ascii_ply(tmp_path):
    p = _write_raw(tmp_path / "a.ply", ["format ascii 1.0", "element vertex 3", "property float x",
                                         "property float y", "property float z"], b"0 0 0\n1 1 1\n")
    with pytest.raises(ScanIOError, match=r"a\.ply: truncated PLY file: element 'vertex' declares 3 rows "
                                          r"of 3 values but only 6 values remain"):
        read_scan(p, unit="mm")


def test_header_errors(tmp_path):
    p = tmp_path / "h.ply"
    p.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n")
    with pytest.raises(ScanIOError, match=r"h\.ply: PLY header has no 'end_header' line"):
        read_scan(p)
    _write_raw(p, ["format ascii 1.0", "element vertex 1", "property flaot x"], b"1\n")
    with pytest.raises(FormatError, match=r"h\.ply: PLY header line 4: unknown property type 'flaot'"):
        read_scan(p)
    _write_raw(p, ["format ascii 1.0", "element vertex 1", "property float x", "property float y"], b"1 2\n")
    with pytest.raises(FormatError, match=r"h\.ply: PLY vertex element has no scalar property 'z'"):
        read_scan(p)
    _write_raw(p, ["format ascii 1.0", "element vertex 1", "property float x", "property float y",
                   "property float z"], b"1 2 zz\n")
    with pytest.raises(FormatError, match=r"h\.ply: PLY ascii data value 2 is not a number"):
        read_scan(p)
    p.write_bytes(b"plx\nformat ascii 1.0\nend_header\n")
    with pytest.raises(FormatError, match=r"h\.ply: not a PLY file"):
        read_scan(p)


def test_probe_reads_header_only(tmp_path, rng):
    s = _scan(rng, n=33, m=12)
    p = write_scan(s, tmp_path / "p.ply")
    assert probe_ply(p) == {"n_points": 33, "n_faces": 12, "encoding": "binary_little_endian"}


def test_write_is_atomic_on_failure(tmp_path, rng):
    s = _scan(rng)
    p = write_scan(s, tmp_path / "keep.ply")
    before = p.read_bytes()
    with pytest.raises(FormatError, match=r"byte_order must be '<' or '>'"):
        write_scan(s, p, byte_order="x")
    assert p.read_bytes() == before
    assert sorted(x.name for x in tmp_path.iterdir()) == ["keep.ply"]


# --- real data -----------------------------------------------------------------------------
@pytest.mark.shared_data
def test_bunny_range_scan(bunny_dir):
    with pytest.warns(ScanWarning, match=r"bun000\.ply: no unit given; guessed 'm'"):
        s = read_scan(bunny_dir / "scans" / "bun000.ply")
    assert s.n_points == 40256 and not s.is_mesh
    assert s.unit == "m" and s.unit_guessed
    assert any("guessed 'm'" in w for w in s.warnings)
    # first vertex of the file: "-0.06325 0.0359793 0.0420873" (metres) -> mm, float32 storage
    np.testing.assert_allclose(s.points[0], [-63.25, 35.9793, 42.0873], rtol=1e-6)


@pytest.mark.shared_data
def test_bunny_reconstruction_matches_trimesh(bunny_dir):
    trimesh = pytest.importorskip("trimesh")
    path = bunny_dir / "reconstruction" / "bun_zipper.ply"
    s = read_scan(path, unit="m")
    assert (s.n_points, s.n_faces) == (35947, 69451)
    assert not s.unit_guessed and s.warnings == ()
    assert set(s.scalars) == {"confidence", "intensity"}
    ref = trimesh.load(path, process=False)  # an independent PLY reader
    np.testing.assert_array_equal(s.points, np.asarray(ref.vertices, np.float64) * 1000.0)
    np.testing.assert_array_equal(s.faces, np.asarray(ref.faces))


@pytest.mark.parametrize("face_body", [
    "7 4 0 1 3 2 0.5\n9 3 0 1 2 1.5\n",  # one row per line (vectorized path)
    "7 4 0 1 3 2 0.5 9 3 0 1 2 1.5\n",  # rows sharing a line (row walk)
], ids=["lines", "walk"])
def test_ascii_face_rows_with_scalars_around_the_list(tmp_path, face_body):
    hdr = ["format ascii 1.0", "element vertex 4", "property float x", "property float y", "property float z",
           "element face 2", "property uchar flag", "property list uchar int vertex_indices",
           "property float w"]
    p = _write_raw(tmp_path / "s.ply", hdr, ("0 0 0\n1 0 0\n0 1 0\n1 1 0\n" + face_body).encode())
    r = read_scan(p, unit="mm")
    np.testing.assert_array_equal(r.faces, [[0, 1, 3], [0, 3, 2], [0, 1, 2]])


@pytest.mark.shared_data
def test_bunny_round_trip_binary_and_probe(bunny_dir, tmp_path):
    s = read_scan(bunny_dir / "reconstruction" / "bun_zipper.ply", unit="m")
    for name, opts in (("b.ply", {}), ("a.ply", {"binary": False}), ("b.npz", {}), ("b.vtp", {})):
        r = read_scan(write_scan(s, tmp_path / name, **opts))
        assert r.unit == "mm" and not r.unit_guessed
        np.testing.assert_array_equal(r.points, s.points)
        np.testing.assert_array_equal(r.faces, s.faces)
        for k in ("confidence", "intensity"):
            np.testing.assert_array_equal(r.scalars[k], s.scalars[k])
    assert probe_ply(bunny_dir / "scans" / "bun000.ply") == {"n_points": 40256, "n_faces": None,
                                                             "encoding": "ascii"}


@pytest.mark.slow
@pytest.mark.shared_data
def test_all_bunny_files_match_open3d(bunny_dir):
    o3d = pytest.importorskip("open3d")
    files = sorted((bunny_dir / "scans").glob("*.ply")) + sorted((bunny_dir / "reconstruction").glob("*.ply"))
    assert len(files) >= 10
    for f in files:
        s = read_scan(f, unit="m")
        assert s.n_points == probe_ply(f)["n_points"]
        ref = np.asarray(o3d.io.read_point_cloud(str(f)).points) * 1000.0  # open3d keeps ascii as double
        assert ref.shape == s.points.shape, f.name
        # we keep the declared float32 precision: difference within float32 rounding
        np.testing.assert_allclose(s.points, ref, rtol=F32_RTOL, atol=1e-12, err_msg=f.name)
