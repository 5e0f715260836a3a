"""Files other tools read: PLY scalar names, strict JSON, umask, closed pipes, E57, ASC.

CloudCompare (an independent reader) is the judge of the PLY scalar names: the slow
test loads a written file with its command line and compares the scalar fields it
exports with the values written.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

from wovenscan.files import default_mode, to_json
from wovenscan.io import Scan, read_scan, write_scan

RNG = np.random.default_rng(17)


def _cloud(n=200):
    p = RNG.random((n, 3)) * 50.0
    return Scan(points=p, scalars={"h_abs": p[:, 0] * 1e-3, "delta_mm": p[:, 1] * 1e-2})


def test_ply_scalars_carry_the_cloudcompare_prefix_and_round_trip(tmp_path):
    s = _cloud()
    path = write_scan(s, tmp_path / "n.ply", scalar_units={"h_abs": "1/mm", "delta_mm": "mm"})
    head = path.read_bytes().split(b"end_header")[0].decode()
    assert "property double scalar_h_abs" in head and "property double scalar_delta_mm" in head
    assert "comment scalar_h_abs unit 1/mm" in head and "comment unit mm" in head
    r = read_scan(path)
    assert set(r.scalars) == {"h_abs", "delta_mm"}
    np.testing.assert_array_equal(r.scalars["h_abs"], s.scalars["h_abs"])


def test_json_is_strict_null_for_undefined():
    text = to_json({"a": float("nan"), "b": [np.float32("inf"), 1.5], "c": np.array([np.nan, 2.0]),
                    "d": (np.float64(-np.inf),)})
    doc = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard constant {c}"))
    assert doc == {"a": None, "b": [None, 1.5], "c": [None, 2.0], "d": [None]}


def test_results_folder_mode_follows_the_umask(tmp_path):
    from wovenscan.pipeline.report import atomic_folder

    old = os.umask(0o022)
    try:
        with atomic_folder(tmp_path / "results") as tmp:
            (tmp / "x.txt").write_text("x")
        assert (tmp_path / "results").stat().st_mode & 0o777 == 0o755 == default_mode(True)
    finally:
        os.umask(old)


class _ClosedPipe(io.TextIOBase):
    def write(self, s):
        raise BrokenPipeError(32, "Broken pipe")

    def fileno(self):
        raise io.UnsupportedOperation("no file descriptor")


def test_closed_pipe_ends_quietly(monkeypatch, capsys, tmp_path):
    from wovenscan.cli import main

    p = write_scan(_cloud(), tmp_path / "c.ply")
    monkeypatch.setattr(sys, "stdout", _ClosedPipe())
    assert main(["info", str(p)]) == 141
    assert capsys.readouterr().err == ""


def test_closed_pipe_in_a_real_shell_pipeline(tmp_path):
    p = write_scan(_cloud(), tmp_path / "c.ply")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(sys.path))
    # a reader that closes at once: `info` writes into a closed pipe
    cmd = f"{sys.executable} -m wovenscan info {p} | true"
    r = subprocess.run(["bash", "-c", cmd + "; echo ${PIPESTATUS[0]}"], capture_output=True,
                       text=True, env=env, timeout=120)
    assert "Traceback" not in r.stderr and "BrokenPipeError" not in r.stderr, r.stderr
    assert r.stdout.strip() in ("0", "141")


def test_cloudcompare_ascii_header_is_read(tmp_path):
    f = tmp_path / "cc.asc"
    f.write_text("//X Y Z R G B Nx Ny Nz h_abs\n"
                 "1 2 3 255 0 0 0 0 1 0.5\n4 5 6 0 255 0 0 1 0 0.25\n7 8 9 0 0 255 1 0 0 0.125\n")
    s = read_scan(f, unit="mm")
    np.testing.assert_array_equal(s.points[1], [4, 5, 6])
    np.testing.assert_array_equal(s.colors[2], [0, 0, 1])
    np.testing.assert_array_equal(s.normals[0], [0, 0, 1])
    np.testing.assert_array_equal(s.scalars["h_abs"], [0.5, 0.25, 0.125])


def test_e57_two_posed_scans_in_metres(tmp_path):
    pye57 = pytest.importorskip("pye57")
    from wovenscan.io.e57 import read_e57  # noqa: F401  (registered)

    path = tmp_path / "two.e57"
    a, b = RNG.random((40, 3)), RNG.random((30, 3))
    e = pye57.E57(str(path), mode="w")
    e.write_scan_raw({"cartesianX": a[:, 0], "cartesianY": a[:, 1], "cartesianZ": a[:, 2],
                      "intensity": a[:, 0]})
    # the second scan posed 90 degrees about z and 2 m along x (E57 pose: p_world = R p + t)
    e.write_scan_raw({"cartesianX": b[:, 0], "cartesianY": b[:, 1], "cartesianZ": b[:, 2],
                      "intensity": b[:, 1]},
                     rotation=np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)]),
                     translation=np.array([2.0, 0.0, 0.0]))
    e.close()
    s = read_scan(path)
    assert s.unit == "m" and not s.unit_guessed and s.n_points == 70
    f32 = 2.0**-23  # pye57's writer stores coordinates as float32
    np.testing.assert_allclose(s.points[:40], a * 1000.0, rtol=f32)
    Rz = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(s.points[40:], (b @ Rz.T + [2.0, 0, 0]) * 1000.0, rtol=f32, atol=1e-9)
    np.testing.assert_allclose(s.scalars["intensity"], np.r_[a[:, 0], b[:, 1]], rtol=1e-6)


def test_e57_garbage_is_one_clear_error(tmp_path):
    pytest.importorskip("pye57")
    from wovenscan.errors import WovenscanError

    f = tmp_path / "bad.e57"
    f.write_bytes(b"not an e57 file at all" * 10)
    with pytest.raises(WovenscanError, match="bad.e57: not a readable E57 file"):
        read_scan(f)


def _cloudcompare():
    exe = shutil.which("CloudCompare")
    if exe is None and os.geteuid() == 0 and shutil.which("apt-get"):
        env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
        subprocess.run(["apt-get", "install", "-y", "-qq", "--no-install-recommends", "cloudcompare"],
                       env=env, capture_output=True, timeout=900)
        exe = shutil.which("CloudCompare")
    if exe is None:
        pytest.skip("CloudCompare CLI not installed (apt-get install cloudcompare)")
    return exe


@pytest.mark.slow
def test_cloudcompare_loads_the_per_node_scalars(tmp_path):
    exe = _cloudcompare()
    s = _cloud()
    write_scan(s, tmp_path / "n.ply")
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    r = subprocess.run([exe, "-SILENT", "-O", str(tmp_path / "n.ply"), "-C_EXPORT_FMT", "ASC",
                        "-ADD_HEADER", "-PREC", "12", "-SAVE_CLOUDS", "FILE", str(tmp_path / "cc.asc")],
                       env=env, capture_output=True, text=True, timeout=300)
    assert (tmp_path / "cc.asc").is_file(), r.stdout + r.stderr
    back = read_scan(tmp_path / "cc.asc", unit="mm")  # our ASC reader on CloudCompare's file
    assert set(back.scalars) == {"h_abs", "delta_mm"}
    np.testing.assert_allclose(back.points, s.points, atol=1e-9)
    for k in ("h_abs", "delta_mm"):  # CloudCompare keeps scalar fields as float32
        np.testing.assert_allclose(back.scalars[k], s.scalars[k], rtol=2e-7, atol=1e-12)


# ----------------------------------------------------------------------------------
# warnings that mean something


def test_no_tbb_message_from_numba(tmp_path):
    """numba's TBB probe (an old system TBB) printed a warning on every run."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING")}
    env["PYTHONPATH"] = os.pathsep.join(sys.path)
    code = ("import numpy as np, numba, wovenscan\n"
            "from wovenscan.curvature import estimate_curvature\n"
            "p = np.random.default_rng(0).random((3000, 3)) * [100, 100, 0.01]\n"
            "estimate_curvature(p, radius=10.0)\n"
            "try:\n    print(numba.threading_layer())\n"
            "except ValueError:\n    print('not started')\n")  # no parfor ran: no layer
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=600)
    assert r.returncode == 0, r.stderr
    assert "TBB" not in r.stderr and r.stdout.strip() in ("omp", "workqueue", "not started")


def test_pnorm_note_prints_the_number_it_claims():
    from wovenscan.curvature import p_norm_from_metrics
    from wovenscan.curvature.damage import NOT_SIGNIFICANT
    from wovenscan.curvature.metrics import CurvatureMetrics

    def met(top, std):
        return CurvatureMetrics(top, top, std, std, (top, top), 0.0, top / 5, top / 5, 0.105,
                                0.0, 0.0, 0.0, 100, 100)

    p, pstd, ok, flags = p_norm_from_metrics(met(0.0500, 0.0014), met(0.0503, 0.0014))
    assert ok and p == pytest.approx(0.006) and p < 2 * pstd
    (note,) = flags
    assert note.startswith(NOT_SIGNIFICANT)
    assert f"2 x {pstd:.3g} = {2 * pstd:.3g}" in note
    # a clear change carries no note
    assert p_norm_from_metrics(met(0.05, 0.0014), met(0.08, 0.0014))[3] == []


def test_compile_notice_only_when_the_kernel_cache_is_empty(tmp_path):
    env = {k: v for k, v in os.environ.items()}
    env["PYTHONPATH"] = os.pathsep.join(sys.path)
    env["NUMBA_CACHE_DIR"] = str(tmp_path / "empty-cache")
    code = ("from wovenscan.pipeline.coldstart import uncompiled_kernels\n"
            "print(','.join(uncompiled_kernels(['curvature', 'validation'])))\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    assert set(r.stdout.strip().split(",")) == {"wovenscan.curvature._kernels",
                                                 "wovenscan.solver._kernels"}
    # in this process the curvature kernels have run (cached): nothing to announce
    from wovenscan.curvature import estimate_curvature
    from wovenscan.pipeline.coldstart import uncompiled_kernels

    estimate_curvature(RNG.random((500, 3)) * [50, 50, 0.01], radius=8.0)
    assert uncompiled_kernels(["curvature"]) == []


def test_process_says_once_that_it_compiles(tmp_path, monkeypatch, capsys):
    from _sample_scene import curvature_scene

    from wovenscan.cli import main
    from wovenscan.pipeline import coldstart

    folder = curvature_scene(tmp_path)
    monkeypatch.setattr(coldstart, "uncompiled_kernels", lambda analyses: ["wovenscan.curvature._kernels"])
    assert main(["process", str(folder), "--no-pictures", "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert err.count("note: compiling the curvature kernels once (numba)") == 1
