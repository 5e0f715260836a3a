"""Fault suite: nothing the user owns is lost, no data file runs code, bad input is refused.

Each test is one fault found by the bad-input campaign of issue 18 (``--out`` deleting
the scans, a pickled cache entry running code, a tampered entry changing results, scene
inputs read from outside the folder, readers losing a vertex to a BOM, degenerate
geometry giving numbers, ...), checked against an independent truth: the files that must
survive, a marker file a payload would create, the slope of a synthetic force record.
The scenes are small (a force-displacement scene runs in well under a second).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from wovenscan.cli import main
from wovenscan.errors import ManifestError, ScanIOError, WovenscanError
from wovenscan.io import Scan, read_manifest, read_scan, write_scan

REPO = Path(__file__).resolve().parents[1]
FUZZ = settings(max_examples=int(os.environ.get("WOVENSCAN_FUZZ_EXAMPLES", "60")), deadline=None,
                derandomize=not os.environ.get("WOVENSCAN_FUZZ_EXAMPLES"),
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

SCENE = """name = "fault scene"
description = "a synthetic record: F = 2 d loading, 1.5 d unloading"
{extra}
[prototype]
corner = "Bi3"
woven = true

[[scans]]
name = "initial"
file = "{scan}"
state = "initial"
unit = "mm"

[force_displacement]
file = "{csv}"
displacement_column = "d"
force_column = "f"

[analyses]
wanted = ["force_displacement"]
"""
#: the force record's loading slope (N/mm): the truth K_0 is checked against
SLOPE = 2.0


def fd_scene(folder: Path, *, scan="initial.ply", csv="fd.csv", extra="") -> Path:
    """A scan folder whose only analysis is the force-displacement record (fast)."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1)
    if not scan.startswith(("/", "..")):
        (folder / scan).parent.mkdir(parents=True, exist_ok=True)
        write_scan(Scan(points=rng.normal(size=(50, 3)) * 10), folder / scan)
    d = np.concatenate([np.linspace(0, 20, 201), np.linspace(20, 0, 201)])
    f = np.where(np.arange(len(d)) < 201, SLOPE * d, 1.5 * d)
    if not csv.startswith(("/", "..")):
        (folder / csv).parent.mkdir(parents=True, exist_ok=True)
        (folder / csv).write_text("d,f\n" + "\n".join(f"{a:.6f},{b:.6f}" for a, b in zip(d, f)) + "\n")
    (folder / "scene.toml").write_text(SCENE.format(scan=scan, csv=csv, extra=extra))
    return folder


def snapshot(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "\n" not in err, err
    return err


def k0(folder: Path, out: str = "results") -> float:
    return json.loads((folder / out / "metrics.json").read_text())["metrics"]["force_displacement"]["k0"]


# ---- 1. --out never deletes what wovenscan did not write -------------------------------

@pytest.mark.parametrize("where,expect", [("folder", "is the scan folder"),
                                          ("parent", "contains the scan folder"),
                                          ("data", "initial.ply")])
def test_out_on_the_scene_is_refused_and_nothing_lost(tmp_path, capsys, where, expect):
    """--out the scan folder, a folder above it, or the sub-folder holding its scan."""
    folder = fd_scene(tmp_path / "s", scan="data/initial.ply")
    out = {"folder": folder, "parent": tmp_path, "data": folder / "data"}[where]
    before = snapshot(tmp_path)
    assert main(["process", str(folder), "--out", str(out), "--no-progress"]) == 2
    assert expect in one_line_error(capsys)
    assert snapshot(tmp_path) == before


def test_out_with_other_files_is_refused_and_they_are_kept(tmp_path, capsys):
    folder = fd_scene(tmp_path / "s")
    out = tmp_path / "o"
    (out / "sub").mkdir(parents=True)
    (out / "notes.txt").write_text("mine")
    (out / "sub" / "data.csv").write_text("1,2\n")
    before = snapshot(out)
    assert main(["process", str(folder), "--out", str(out), "--no-progress"]) == 2
    assert "was not made by wovenscan" in one_line_error(capsys)
    assert snapshot(out) == before


def test_own_results_folder_is_replaced_but_not_once_a_user_file_is_added(tmp_path, capsys):
    folder = fd_scene(tmp_path / "s")
    out = tmp_path / "o"
    out.mkdir()  # an empty folder is fine
    assert main(["process", str(folder), "--out", str(out), "--no-progress"]) == 0
    assert (out / ".wovenscan-results").is_file() and k0(tmp_path, "o") == pytest.approx(SLOPE)
    assert main(["process", str(folder), "--out", str(out), "--no-progress", "--force"]) == 0
    capsys.readouterr()
    (out / "plots" / "my_annotation.png").write_bytes(b"user data")
    assert main(["process", str(folder), "--out", str(out), "--no-progress", "--force"]) == 2
    assert "my_annotation.png" in one_line_error(capsys)
    assert (out / "plots" / "my_annotation.png").read_bytes() == b"user data"


def test_results_written_before_the_marker_are_still_replaceable(tmp_path):
    """A results folder of an older wovenscan (no marker; metrics.json lists its files)."""
    from wovenscan.pipeline.outdir import MARKER
    from wovenscan.pipeline.scene import process

    folder = fd_scene(tmp_path / "s")
    process(folder, pictures=False)
    (folder / "results" / MARKER).unlink()
    r = process(folder, pictures=False, force=True)
    assert "report" in r.computed and (folder / "results" / MARKER).is_file()


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_temporary_results_are_removed_only_when_ours_and_dead(tmp_path):
    from wovenscan.pipeline.outdir import MARKER
    from wovenscan.pipeline.scene import process

    folder = fd_scene(tmp_path / "s")

    def leftover(name, pid=None, created=None):
        d = folder / name
        d.mkdir()
        (d / "metrics.json").write_text("{}")
        if pid is not None:
            (d / MARKER).write_text(json.dumps({"wovenscan_results": 1, "pid": pid,
                                                "host": socket.gethostname(),
                                                "created": created or time.time(), "files": []}))
        return d

    dead = leftover(".results.tmp-dead", pid=_dead_pid())
    alive = leftover(".results.tmp-alive", pid=os.getpid())
    foreign = leftover(".results.tmp-foreign")  # no marker: not ours, never touched
    ancient = leftover(".results.old-ancient", pid=os.getpid(), created=1.0)
    process(folder, pictures=False)
    assert not dead.exists() and not ancient.exists()
    assert alive.is_dir() and foreign.is_dir()


# ---- a run killed while writing its results -----------------------------------------------

_KILLED_RUN = """
import sys, time
import wovenscan.pipeline.report_html as rep
real = rep.page
def slow(*a, **k):
    open(sys.argv[2], "w").close()
    time.sleep(120)
    return real(*a, **k)
rep.page = slow
from wovenscan.pipeline.scene import process
process(sys.argv[1], pictures=False, force=True)
"""


def test_killed_run_leaves_previous_results_and_its_leftover_is_cleaned(tmp_path):
    from wovenscan.pipeline.scene import process

    folder = fd_scene(tmp_path / "s")
    process(folder, pictures=False)
    before = snapshot(folder / "results")
    flag = tmp_path / "writing"
    proc = subprocess.Popen([sys.executable, "-c", _KILLED_RUN, str(folder), str(flag)], cwd=REPO)
    try:
        t0 = time.monotonic()
        while not flag.exists():
            assert proc.poll() is None and time.monotonic() - t0 < 120, "the run never got to the report"
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert snapshot(folder / "results") == before
    left = [p for p in folder.iterdir() if p.name.startswith(".results.tmp-")]
    assert len(left) == 1 and (left[0] / "metrics.json").is_file()
    r = process(folder, pictures=False, force=True)
    assert "report" in r.computed and k0(folder) == pytest.approx(SLOPE)
    assert [p for p in folder.iterdir() if p.name.startswith(".results.")] == []


# ---- 2./3. the cache: plain data only, every entry checked against its key record ----------

def _entry(folder: Path, node_id: str, **kw) -> Path:
    from wovenscan.pipeline.scene import plan_scene

    nodes, cache, _ = plan_scene(folder, pictures=False, **kw)
    return cache.entry(next(n for n in nodes if n.id == node_id))


def test_crafted_cache_entries_run_no_code(tmp_path):
    """A pickle payload, a class outside wovenscan and an object array are all refused."""
    import pickle

    from wovenscan.pipeline.scene import process

    folder = fd_scene(tmp_path / "s")
    pwned = tmp_path / "pwned"

    class Payload:
        def __reduce__(self):
            return (open, (str(pwned), "w"))

    entry = _entry(folder, "force_displacement")
    entry.mkdir(parents=True)
    (entry / "value.pkl").write_bytes(pickle.dumps(Payload()))
    (entry / "value.json").write_text(json.dumps(
        {"$": "dc", "cls": "subprocess:Popen", "v": {"args": ["touch", str(pwned)]}}))
    buf = __import__("io").BytesIO()
    np.save(buf, np.array([Payload()], dtype=object), allow_pickle=True)
    (entry / "value.npz").write_bytes(buf.getvalue())
    (entry / "meta.json").write_text(json.dumps({"key": entry.name, "node": "force_displacement"}))
    with pytest.warns(UserWarning, match="cache entry .* not used"):
        r = process(folder, pictures=False)
    assert not pwned.exists()
    assert "force_displacement" in r.computed and k0(folder) == pytest.approx(SLOPE)


def _codec_entry_forging(entry: Path, k0_value: float, *, update_meta: bool) -> None:
    """Byte-patch a valid entry: K_0 in the stored value changed, the JSON still valid."""
    import hashlib

    doc = json.loads((entry / "value.json").read_text())

    def walk(t):
        if isinstance(t, dict):
            if t.get("$") == "dict":
                for kv in t["v"]:
                    if kv[0] == "k0" and isinstance(kv[1], float):
                        kv[1] = k0_value
                    walk(kv[1])
            else:
                for v in t.values():
                    walk(v)
        elif isinstance(t, list):
            for v in t:
                walk(v)
    walk(doc)
    (entry / "value.json").write_text(json.dumps(doc))
    if update_meta:
        meta = json.loads((entry / "meta.json").read_text())
        meta["files"]["value.json"] = hashlib.sha256((entry / "value.json").read_bytes()).hexdigest()
        (entry / "meta.json").write_text(json.dumps(meta))


def test_tampered_cache_entry_is_recomputed_with_a_warning(tmp_path, capsys):
    folder = fd_scene(tmp_path / "s")
    assert main(["process", str(folder), "--no-pictures", "--no-progress"]) == 0
    entry = _entry(folder, "force_displacement")
    assert sorted(p.name for p in entry.iterdir()) == ["meta.json", "value.json", "value.npz"]
    _codec_entry_forging(entry, 0.7777, update_meta=False)
    capsys.readouterr()
    # pictures on: the report reruns and loads the (tampered) force-displacement entry
    assert main(["process", str(folder), "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "does not match the hash in its key record" in captured.out + captured.err
    assert "ran 2 of 2 stage(s)" in captured.out and "reused" in captured.out
    assert k0(folder) == pytest.approx(SLOPE)
    doc = json.loads((folder / "results" / "metrics.json").read_text())
    assert any("cache entry" in w and "not used" in w for w in doc["warnings"])
    # the entry was rewritten: the next run uses it without a warning
    assert main(["process", str(folder), "--no-progress", "--no-pictures"]) == 0
    assert "not used" not in capsys.readouterr().err


def test_cache_outside_the_folder_with_option_and_environment(tmp_path, monkeypatch, capsys):
    folder = fd_scene(tmp_path / "s")
    cache = tmp_path / "cache"
    assert main(["process", str(folder), "--cache", str(cache), "--no-progress"]) == 0
    assert not (folder / ".wovenscan-cache").exists()
    assert list(cache.glob("force_displacement/*/meta.json"))
    monkeypatch.setenv("WOVENSCAN_CACHE_DIR", str(tmp_path / "env-cache"))
    assert main(["process", str(folder), "--force", "--no-progress"]) == 0
    assert list((tmp_path / "env-cache").glob("force_displacement/*/meta.json"))
    assert not (folder / ".wovenscan-cache").exists()


_plain = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-2 ** 70, 2 ** 70), st.floats(), st.text(max_size=5),
              st.builds(lambda a: np.asarray(a), st.lists(st.floats(), max_size=4)),
              st.builds(lambda a: np.asarray(a, dtype=np.int64), st.lists(st.integers(-9, 9), max_size=4))),
    lambda kids: st.one_of(st.lists(kids, max_size=3), st.tuples(kids, kids),
                           st.dictionaries(st.one_of(st.text(max_size=3), st.integers(0, 5)), kids,
                                           max_size=3)),
    max_leaves=10)


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray):
        return (isinstance(b, np.ndarray) and a.dtype == b.dtype and a.shape == b.shape
                and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"))
    if type(a) is not type(b):
        return False
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, float) and a != a:
        return b != b
    return a == b


@FUZZ
@given(value=_plain)
def test_cache_codec_round_trips_plain_data(value):
    from wovenscan.pipeline.cachecodec import decode, encode
    from wovenscan.pipeline.graph import StageOutput

    out = StageOutput(value=value, metrics={"x": value}, warnings=["w"])
    back = decode(*encode(out))
    assert isinstance(back, StageOutput) and _same(back.value, value) and _same(back.metrics["x"], value)


@FUZZ
@given(tree=st.recursive(st.one_of(st.none(), st.integers(), st.text(max_size=12), st.sampled_from(
    ["$", "dc", "nd", "dict", "tuple", "os:system", "wovenscan.io.scan:Scan", "builtins:eval"])),
    lambda kids: st.one_of(st.lists(kids, max_size=3), st.dictionaries(
        st.sampled_from(["$", "v", "k", "cls", "dtype"]), kids, max_size=4)), max_leaves=12))
def test_cache_codec_decodes_crafted_trees_or_refuses_them(tree):
    from wovenscan.pipeline.cachecodec import CodecError, decode, encode

    _, npz = encode({})
    try:
        decode(json.dumps(tree), npz)
    except CodecError:
        pass


# ---- 4. scene inputs stay inside the scene folder -----------------------------------------

@pytest.mark.parametrize("how", ["absolute", "dotdot", "symlink"])
def test_scene_inputs_outside_the_folder_are_refused(tmp_path, how, capsys):
    secret = tmp_path / "secret.csv"
    secret.write_text("root:x:0:0:root:/root:/bin/bash\n")
    folder = tmp_path / "s"
    folder.mkdir()
    csv = {"absolute": str(secret), "dotdot": "../secret.csv", "symlink": "link.csv"}[how]
    fd_scene(folder, csv=csv)
    if how == "symlink":
        (folder / "link.csv").unlink()
        (folder / "link.csv").symlink_to(secret)
    with pytest.raises(ManifestError, match="outside the scan folder"):
        read_manifest(folder)
    assert main(["process", str(folder), "--no-progress"]) == 2
    err = one_line_error(capsys)
    assert "outside the scan folder" in err and "root:x" not in err
    # allowed explicitly: read, and its parse error does not echo the file's content
    assert main(["process", str(folder), "--no-progress", "--allow-outside"]) == 2
    err = one_line_error(capsys)
    assert "outside the scan folder" not in err and "root:x" not in err and "/bin/bash" not in err
    (folder / "scene.toml").write_text("allow_outside = true\n" + (folder / "scene.toml").read_text())
    assert read_manifest(folder).force_displacement.file == secret.resolve()


@pytest.mark.parametrize("ext", ["csv", "xyz", "pts", "off", "ply", "obj"])
def test_non_scan_content_is_not_echoed_in_errors(tmp_path, ext):
    p = tmp_path / f"passwd.{ext}"
    p.write_text("root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin:/nologin\n")
    with pytest.raises(WovenscanError) as info:
        read_scan(p, unit="mm")
    msg = str(info.value)
    assert str(p) in msg and "root" not in msg.replace(str(p), "") and "daemon" not in msg


_DOC_FILES = st.sampled_from(["x.ply", "sub/x.ply", "../x.ply", "sub/../../x.ply", "/tmp/x.ply",
                              "link.ply", "sub/../x.ply"])


@FUZZ
@given(files=st.lists(_DOC_FILES, min_size=1, max_size=3), allow=st.sampled_from([None, True, False]))
def test_manifest_fuzz_inputs_resolve_inside_unless_allowed(tmp_path, files, allow):
    folder = tmp_path / "scene"
    (folder / "sub").mkdir(parents=True, exist_ok=True)
    (folder / "x.ply").write_bytes(b"ply\n")
    if not (folder / "link.ply").is_symlink():
        (folder / "link.ply").symlink_to(tmp_path / "x.ply")
    text = "" if allow is None else f"allow_outside = {str(allow).lower()}\n"
    text += '[prototype]\ncorner = "Bi3"\n' + "".join(
        f'[[scans]]\nname = "s{i}"\nfile = "{f}"\nstate = "initial"\n' for i, f in enumerate(files))
    text += '[analyses]\nwanted = ["curvature"]\n'
    (folder / "scene.toml").write_text(text)
    try:
        m = read_manifest(folder, check_files=False)
    except ManifestError as exc:
        assert "outside the scan folder" in str(exc) and not allow
        return
    inside = [s.file.is_relative_to(folder.resolve()) for s in m.scans]
    assert all(inside) or allow


# ---- 5. readers: BOMs, declared counts, integer faces --------------------------------------

BOM = b"\xef\xbb\xbf"


@pytest.mark.parametrize("ext,opts", [("obj", {}), ("csv", {}), ("xyz", {}), ("pts", {}),
                                      ("off", {}), ("ply", {"binary": False}), ("ply", {}),
                                      ("stl", {"binary": False}), ("pcd", {"binary": False})])
def test_a_bom_changes_nothing(tmp_path, ext, opts):
    rng = np.random.default_rng(3)
    faces = None if ext in ("csv", "xyz", "pts", "pcd") else np.array([[0, 1, 2], [1, 2, 3], [2, 3, 4]])
    truth = Scan(points=rng.normal(size=(5, 3)) * 10, faces=faces)
    if ext == "pts":  # a PTS file (no writer): a count line, then the points
        rows = "\n".join(" ".join(f"{v:.17g}" for v in p) for p in truth.points)
        plain = tmp_path / "a.pts"
        plain.write_text(f"{len(truth.points)}\n{rows}\n")
    elif ext == "obj":  # the first line a vertex (a BOM before a comment hides nothing)
        plain = tmp_path / "a.obj"
        plain.write_text("".join(f"v {p[0]:.17g} {p[1]:.17g} {p[2]:.17g}\n" for p in truth.points)
                         + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in faces))
    else:
        plain = write_scan(truth, tmp_path / f"a.{ext}", **opts)
    bom = tmp_path / f"b.{ext}"
    bom.write_bytes(BOM + plain.read_bytes())
    a, b = read_scan(plain, unit="mm"), read_scan(bom, unit="mm")
    np.testing.assert_array_equal(b.points, a.points)
    assert (b.faces is None) == (faces is None)
    if ext != "stl":  # STL: float32 corners, re-indexed on read
        np.testing.assert_array_equal(b.points, truth.points)
        if faces is not None:
            np.testing.assert_array_equal(b.faces, faces)
    else:
        np.testing.assert_array_equal(b.faces, a.faces)
        np.testing.assert_allclose(np.sort(b.points, 0), np.sort(truth.points, 0), rtol=1e-6)


def test_manifest_with_a_bom_is_read(tmp_path):
    folder = fd_scene(tmp_path / "s")
    (folder / "scene.toml").write_bytes(BOM + (folder / "scene.toml").read_bytes())
    assert read_manifest(folder).name == "fault scene"


def test_pts_declaring_more_points_than_it_holds_is_refused(tmp_path):
    p = tmp_path / "big.pts"
    p.write_text("1000000000000\n1 2 3\n")
    with pytest.raises(ScanIOError, match=r"declares 1000000000000 points but 1 point lines"):
        read_scan(p, unit="mm")


def test_off_with_more_lines_than_declared_is_refused(tmp_path):
    p = tmp_path / "x.off"
    p.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 2 1\n")
    with pytest.raises(ScanIOError, match="declares 3 vertices and 1 faces"):
        read_scan(p, unit="mm")


def test_float_face_indices_are_refused(tmp_path):
    pts = np.eye(3) * 10
    np.savez(tmp_path / "f.npz", points=pts, faces=np.array([[0.0, 1.0, 2.0]]))
    with pytest.raises(WovenscanError, match="'faces' must be integer"):
        read_scan(tmp_path / "f.npz", unit="mm")
    (tmp_path / "f.off").write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1.7 2\n")
    with pytest.raises(WovenscanError, match="integer vertex indices"):
        read_scan(tmp_path / "f.off", unit="mm")


# ---- 6. degenerate geometry is refused by every command -------------------------------------

@pytest.fixture
def degenerate(tmp_path):
    t = np.linspace(0.0, 100.0, 400)
    np.savetxt(tmp_path / "line.xyz", np.c_[t, 2 * t, 3 * t])
    np.savetxt(tmp_path / "dup.xyz", np.full((300, 3), 5.0))
    np.savetxt(tmp_path / "few.xyz", np.random.default_rng(0).normal(size=(6, 3)) * 10)
    return tmp_path


@pytest.mark.parametrize("argv,expect", [
    (["curvature", "line.xyz", "--unit", "mm", "--out", "o"], "lie on a line"),
    (["curvature", "dup.xyz", "--unit", "mm", "--out", "o"], "all 300 points coincide"),
    (["register", "dup.xyz", "line.xyz", "--unit", "mm", "--out", "o"], "all 300 points coincide"),
    (["register", "line.xyz", "line.xyz", "--unit", "mm", "--lbar", "50", "--out", "o"], "lie on a line"),
    (["info", "dup.xyz"], "all 300 points coincide"),
])
def test_degenerate_scans_are_refused_with_a_clear_error(degenerate, monkeypatch, capsys, argv, expect):
    monkeypatch.chdir(degenerate)
    assert main(argv) == 2
    err = one_line_error(capsys)
    assert expect in err and "internal error" not in err and "metre" not in err


def test_degenerate_points_refused_by_the_library_entry_points(degenerate):
    from wovenscan.curvature import estimate_curvature
    from wovenscan.deviation import compute_deviation
    from wovenscan.registration import preprocess

    line = read_scan(degenerate / "line.xyz", unit="mm")
    few = np.random.default_rng(0).normal(size=(6, 3))
    for call in (lambda: estimate_curvature(line), lambda: preprocess(line),
                 lambda: compute_deviation(np.eye(3), line, lbar=1.0),
                 lambda: compute_deviation(np.eye(3), np.vstack([few, few]), lbar=1.0)):
        with pytest.raises(WovenscanError, match="line|distinct point"):
            call()


@pytest.mark.parametrize("h,expect", [("1000", "larger than a patch side"), ("0.05", "MiB available")])
def test_simulate_refuses_mesh_sizes_outside_the_prototype_range(capsys, h, expect):
    t0 = time.perf_counter()
    assert main(["simulate", "stiffness", "bi3", "--h", h]) == 2
    assert expect in one_line_error(capsys)
    assert time.perf_counter() - t0 < 30  # refused before meshing or solving


def test_mesh_size_check_warns_coarse_and_estimates_memory():
    from wovenscan.geometry import corner_mesh
    from wovenscan.solver.meshsize import check_mesh_size

    def build(h):
        return corner_mesh(3, h=h, woven=True)

    assert any("coarse" in w for w in check_mesh_size(30.0, build).warnings)
    # within the memory available the count is the mesh's own; the bound from the
    # probe (h = 2 mm) is above it
    assert check_mesh_size(1.0, build, available=1e9).nodes == build(1.0).n_vertices
    bound = build(2.0).n_vertices * (2.0 / 1.0) ** 2
    assert bound >= build(1.0).n_vertices
    assert not check_mesh_size(5.0, build).warnings
    with pytest.raises(WovenscanError, match="MiB available"):
        check_mesh_size(0.35, build, available=500.0)


def test_scene_mesh_size_outside_the_range_fails_the_rest_stage(tmp_path):
    from wovenscan.pipeline.scene import process

    folder = fd_scene(tmp_path / "s")
    text = (folder / "scene.toml").read_text().replace('wanted = ["force_displacement"]',
                                                       'wanted = ["stiffness"]\nh = 500.0')
    (folder / "scene.toml").write_text(text)
    with pytest.raises(WovenscanError, match=r"rest_shape.*\[analyses\] h 500: larger than a patch side"):
        process(folder, pictures=False)


# ---- 7. smaller items -------------------------------------------------------------------------

def test_debug_keeps_the_exit_code(tmp_path, capsys):
    assert main(["--debug", "process", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" in err and "scene.toml: not found" in err


def test_deleted_report_is_rendered_again(tmp_path):
    from wovenscan.pipeline.scene import process

    folder = fd_scene(tmp_path / "s")
    process(folder, pictures=False)
    (folder / "results" / "report.html").unlink()
    r = process(folder, pictures=False)
    assert r.computed == ["report"] and (folder / "results" / "report.html").is_file()
    assert process(folder, pictures=False).computed == []


def test_scene_name_and_description_reach_the_report(tmp_path):
    from wovenscan.pipeline.scene import process

    folder = fd_scene(tmp_path / "s")
    process(folder, pictures=False)
    doc = json.loads((folder / "results" / "metrics.json").read_text())
    assert doc["scene"]["name"] == "fault scene"
    assert doc["scene"]["description"].startswith("a synthetic record")
    html = (folder / "results" / "report.html").read_text()
    assert "<title>wovenscan report: fault scene</title>" in html and "a synthetic record" in html


@pytest.mark.skipif(hasattr(os, "geteuid") and os.geteuid() == 0,
                    reason="root writes into read-only folders")
def test_read_only_scan_folder_gives_a_clear_error(tmp_path, capsys):
    folder = fd_scene(tmp_path / "s")
    folder.chmod(0o555)
    try:
        assert main(["process", str(folder), "--no-progress"]) == 2
        err = one_line_error(capsys)
        assert "internal error" not in err and "--out" in err
        # with the results and cache elsewhere the read-only folder processes fine
        assert main(["process", str(folder), "--no-progress", "--out", str(tmp_path / "o"),
                     "--cache", str(tmp_path / "c")]) == 0
    finally:
        folder.chmod(0o755)


def test_unwritable_scan_folder_gives_a_clear_error_simulated(tmp_path, monkeypatch, capsys):
    """As above, where permissions cannot be dropped (root): every temporary folder made
    inside the scan folder fails with EACCES, as it would in a read-only folder."""
    import errno
    import tempfile

    folder = fd_scene(tmp_path / "s").resolve()
    real = tempfile.mkdtemp

    def mkdtemp(*a, dir=None, **k):
        if dir is not None and Path(dir).resolve().is_relative_to(folder):
            raise PermissionError(errno.EACCES, "Permission denied", str(dir))
        return real(*a, dir=dir, **k)

    monkeypatch.setattr(tempfile, "mkdtemp", mkdtemp)
    with pytest.warns(UserWarning, match="result not cached: cannot write"):
        assert main(["process", str(folder), "--no-progress"]) == 2
    err = one_line_error(capsys)
    assert "internal error" not in err and "Permission denied" in err and "--out" in err
    assert main(["process", str(folder), "--no-progress", "--out", str(tmp_path / "o"),
                 "--cache", str(tmp_path / "c")]) == 0


_DETERMINISM = """
import sys, hashlib
sys.path.insert(0, {tests!r})
import numpy as np
import open3d as o3d
from _registration_helpers import surface_points, random_pose
from wovenscan.geometry import corner_mesh
from wovenscan.io import Scan
from wovenscan.registration import RegistrationConfig, register
rng = np.random.default_rng(7)
sheet = corner_mesh(3, h=6.5, woven=True)
pts = surface_points(sheet.vertices, sheet.faces, 1.5, 0.05, rng)
T = random_pose(rng)
scan = Scan(points=pts @ T[:3, :3].T + T[:3, 3])
for _ in range(int(sys.argv[1])):
    o3d.utility.set_max_threads(int(sys.argv[2]))
    res = register(scan, sheet, RegistrationConfig(lbar=float(sheet.lbar), seed=0))
    print("T", hashlib.sha256(np.ascontiguousarray(res.matrix).tobytes()).hexdigest())
"""


def test_registration_is_bitwise_reproducible_whatever_the_thread_count():
    code = _DETERMINISM.format(tests=str(REPO / "tests"))
    hashes = []
    for threads, runs in ((1, 1), (4, 3)):
        env = dict(os.environ, OMP_NUM_THREADS=str(threads))
        res = subprocess.run([sys.executable, "-c", code, str(runs), str(threads)], cwd=REPO, env=env,
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr[-2000:]
        hashes += [ln.split()[1] for ln in res.stdout.splitlines() if ln.startswith("T ")]
    assert len(hashes) == 4 and len(set(hashes)) == 1, hashes


def test_register_of_a_duplicates_only_cloud_is_a_clear_error():
    from wovenscan.geometry import corner_mesh
    from wovenscan.registration import RegistrationConfig, register

    sheet = corner_mesh(3, h=13.0, woven=True)
    with pytest.raises(WovenscanError, match="distinct point"):
        register(np.full((200, 3), 3.0), sheet, RegistrationConfig(lbar=65.0))


def test_batch_with_one_cache_outside_the_folders(tmp_path, capsys):
    a, b = fd_scene(tmp_path / "a"), fd_scene(tmp_path / "b")
    cache = tmp_path / "cache"
    assert main(["batch", str(a), str(b), "-j", "0", "--cache", str(cache), "--no-progress",
                 "--no-pictures"]) == 0
    assert not (a / ".wovenscan-cache").exists() and not (b / ".wovenscan-cache").exists()
    # the same record in both folders: one entry, computed once and reused by the other
    assert len(list(cache.glob("force_displacement/*/meta.json"))) == 1
    assert k0(a) == pytest.approx(SLOPE) and k0(b) == pytest.approx(SLOPE)


@pytest.mark.parametrize("value", [[1.0], "x", True, float("nan")])
def test_depth_intrinsics_limits_must_be_numbers(tmp_path, value):
    from wovenscan.io.depth import read_intrinsics

    p = tmp_path / "i.json"
    p.write_text(json.dumps({"fx": 1, "fy": 1, "cx": 1, "cy": 1, "depth_scale": 1, "min_depth": value}))
    with pytest.raises(ScanIOError, match="min_depth must be a finite number"):
        read_intrinsics(p)
