"""Fuzzing the PLY and text readers: random bytes and mutated valid files either read or
raise ScanIOError (a subclass of it) -- never another exception, never a hang."""

from __future__ import annotations

import os
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wovenscan.errors import ScanIOError
from wovenscan.io import Scan, read_scan, write_scan

#: a single read of these small inputs must finish well within this (seconds)
MAX_SECONDS = 2.0
FUZZ = settings(max_examples=int(os.environ.get("WOVENSCAN_FUZZ_EXAMPLES", "60")), deadline=None,
                derandomize=not os.environ.get("WOVENSCAN_FUZZ_EXAMPLES"),
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _try_read(path: Path, data: bytes):
    path.write_bytes(data)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            s = read_scan(path)
        except ScanIOError:
            s = None
    assert time.perf_counter() - t0 < MAX_SECONDS
    if s is not None:  # whatever was read is a valid scan
        assert s.n_points > 0 and np.isfinite(s.points).all()
        if s.faces is not None:
            assert s.faces.min() >= 0 and s.faces.max() < s.n_points


def _seed_files():
    rng = np.random.default_rng(7)
    s = Scan(points=rng.normal(size=(6, 3)), faces=[[0, 1, 2], [2, 3, 4], [3, 4, 5]],
             normals=rng.normal(size=(6, 3)), colors=rng.random((6, 3)), scalars={"q": rng.random(6)})
    return s


@pytest.fixture(scope="module")
def seeds(tmp_path_factory):
    d = tmp_path_factory.mktemp("seeds")
    s = _seed_files()
    out = {}
    for name, ext, opts in [("ply_bin", "ply", {}), ("ply_be", "ply", {"byte_order": ">"}),
                            ("ply_ascii", "ply", {"binary": False}), ("off", "off", {}),
                            ("obj", "obj", {}), ("csv", "csv", {}), ("xyz", "xyz", {}),
                            ("stl_ascii", "stl", {"binary": False}), ("stl", "stl", {}),
                            ("pcd", "pcd", {"binary": False}), ("npz", "npz", {}),
                            ("npz_raw", "npz", {"compressed": False}), ("vtp", "vtp", {})]:
        out[name] = (ext, write_scan(s, d / f"{name}.{ext}", **opts).read_bytes())
    return out


EXTS = ["ply", "xyz", "csv", "pts", "txt", "off", "obj", "stl", "pcd", "npz", "vtp"]


@FUZZ
@given(data=st.binary(min_size=1, max_size=400), ext=st.sampled_from(EXTS))
def test_random_bytes(tmp_path, data, ext):
    _try_read(tmp_path / f"r.{ext}", data)


@FUZZ
@given(body=st.binary(max_size=300), header=st.lists(st.sampled_from([
    "format ascii 1.0", "format binary_little_endian 1.0", "format binary_big_endian 1.0",
    "element vertex 3", "element vertex 100000000000", "element face 2", "element vertex -1",
    "property float x", "property float y", "property float z", "property uchar red",
    "property list uchar int vertex_indices", "property list float int vertex_indices",
    "property list uint uint vertex_indices", "comment unit furlong", "obj_info x"]), max_size=12))
def test_ply_random_headers(tmp_path, body, header):
    _try_read(tmp_path / "h.ply", ("\n".join(["ply"] + header + ["end_header"]) + "\n").encode() + body)


@FUZZ
@given(name=st.sampled_from(["ply_bin", "ply_be", "ply_ascii", "off", "obj", "csv", "xyz",
                             "stl_ascii", "stl", "pcd", "npz", "npz_raw", "vtp"]),
       cuts=st.lists(st.tuples(st.floats(0, 1), st.sampled_from(["flip", "cut", "insert", "delete", "bom"]),
                               st.integers(0, 255)), min_size=1, max_size=4))
def test_mutated_valid_files(tmp_path, seeds, name, cuts):
    ext, data = seeds[name]
    b = bytearray(data)
    for pos, op, val in cuts:
        if not b:
            break
        i = min(int(pos * len(b)), len(b) - 1)
        if op == "flip":
            b[i] = val
        elif op == "cut":
            del b[i:]
        elif op == "insert":
            b.insert(i, val)
        elif op == "bom":  # a UTF-8 byte-order mark in front (editors add one)
            b[:0] = b"\xef\xbb\xbf"
        else:
            del b[i]
    if not b:
        b = bytearray(b"\n")
    _try_read(tmp_path / f"m.{ext}", bytes(b))


# --- scene.toml ------------------------------------------------------------------------------
_KEYS = ["name", "description", "prototype", "scans", "force_displacement", "analyses", "corner",
         "assembly", "patch_lengths", "woven", "pins", "ribbons", "material", "count", "width",
         "thickness", "gap", "length", "E", "nu", "sigma_y", "file", "state", "displacement", "unit",
         "displacement_column", "force_column", "force_unit", "wanted", "h", "load_cases", "register_x"]
_scalars = st.one_of(st.booleans(), st.integers(-3, 10), st.floats(allow_nan=True, allow_infinity=True),
                     st.sampled_from(["Bi3", "Bi9", "column8", "initial", "loaded", "mm", "x.ply", "", "damage"]))
_values = st.recursive(_scalars, lambda kids: st.one_of(st.lists(kids, max_size=3),
                                                       st.dictionaries(st.sampled_from(_KEYS), kids, max_size=4)),
                       max_leaves=12)


@FUZZ
@given(doc=st.dictionaries(st.sampled_from(_KEYS), _values, max_size=6))
def test_manifest_random_documents(tmp_path, doc):
    from wovenscan.errors import ManifestError
    from wovenscan.io import read_manifest
    from wovenscan.io.toml_writer import dumps_toml

    (tmp_path / "x.ply").write_bytes(b"ply\n")
    try:
        text = dumps_toml(doc)
    except TypeError:
        return  # e.g. a list mixing tables and values: not expressible by the writer
    (tmp_path / "scene.toml").write_text(text)
    try:
        m = read_manifest(tmp_path)
    except ManifestError:
        return
    assert m.prototype.corner or m.prototype.assembly


@FUZZ
@given(data=st.binary(max_size=200))
def test_manifest_random_bytes(tmp_path, data):
    from wovenscan.errors import ManifestError
    from wovenscan.io import read_manifest

    (tmp_path / "scene.toml").write_bytes(data)
    with pytest.raises(ManifestError):
        read_manifest(tmp_path)


# --- depth images (+ intrinsics) --------------------------------------------------------------
@pytest.fixture(scope="module")
def depth_seed(tmp_path_factory):
    cv2 = pytest.importorskip("cv2")
    d = tmp_path_factory.mktemp("depth")
    img = (np.arange(12 * 16, dtype=np.uint16).reshape(12, 16) * 7 + 500).astype(np.uint16)
    assert cv2.imwrite(str(d / "seed.png"), img)
    return (d / "seed.png").read_bytes()


@FUZZ
@given(cuts=st.lists(st.tuples(st.floats(0, 1), st.sampled_from(["flip", "cut", "insert", "delete"]),
                               st.integers(0, 255)), min_size=1, max_size=3),
       intrinsics=st.dictionaries(st.sampled_from(["fx", "fy", "cx", "cy", "depth_scale", "unit",
                                                   "width", "height", "dist", "min_depth", "bogus"]),
                                  st.one_of(st.integers(-2, 20), st.floats(allow_nan=True),
                                            st.sampled_from(["mm", "furlong", ""]),
                                            st.lists(st.floats(-1, 1), max_size=5)), max_size=8),
       bom=st.booleans())
def test_depth_images_and_intrinsics(tmp_path, depth_seed, cuts, intrinsics, bom):
    import json

    b = bytearray(depth_seed)
    for pos, op, val in cuts:
        i = min(int(pos * len(b)), len(b) - 1)
        if op == "flip":
            b[i] = val
        elif op == "cut":
            del b[max(i, 1):]
        elif op == "insert":
            b.insert(i, val)
        else:
            del b[i]
    doc = dict({"fx": 500.0, "fy": 500.0, "cx": 8.0, "cy": 6.0, "depth_scale": 0.1}, **intrinsics)
    (tmp_path / "d.json").write_bytes((b"\xef\xbb\xbf" if bom else b"")
                                      + json.dumps(doc).encode())
    _try_read(tmp_path / "d.png", bytes(b))
