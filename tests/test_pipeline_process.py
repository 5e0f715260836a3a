"""The scene pipeline end to end with the real stages (small scenes, seeded)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from wovenscan.cli import main
from wovenscan.io import Scan, write_scan

from _sample_scene import TWO_SCANS

REPO = Path(__file__).resolve().parents[1]


def _have(module: str, *names: str) -> bool:
    try:
        mod = __import__(module, fromlist=list(names))
    except ImportError:
        return False
    return all(hasattr(mod, n) for n in names)


needs_curvature = pytest.mark.skipif(
    not _have("wovenscan.curvature", "estimate_curvature", "curvature_metrics", "damage"),
    reason="wovenscan.curvature (estimate_curvature, curvature_metrics, damage) not available")
needs_solver = pytest.mark.skipif(
    not _have("wovenscan.solver", "rest_shape", "linear_stiffness"),
    reason="wovenscan.solver (rest_shape, linear_stiffness) not available")


def cylinder_patch(radius: float, n: int, seed: int, noise: float = 0.01) -> np.ndarray:
    """Points on a cylinder patch (|H| = 1/(2R)) with seeded normal noise."""
    rng = np.random.default_rng(seed)
    th = rng.uniform(-0.8, 0.8, n)
    z = rng.uniform(-20, 20, n)
    r = radius + rng.normal(0, noise, n)
    return np.column_stack([r * np.cos(th), r * np.sin(th), z])


SCENE = """
[prototype]
corner = "Bi3"
woven = {woven}

""" + TWO_SCANS + """
[force_displacement]
file = "fd.csv"
displacement_column = "d"
force_column = "f"

[analyses]
wanted = {wanted}
"""


def scene(folder: Path, wanted, *, r_initial=40.0, r_unloaded=40.0, n=3000, woven="true") -> Path:
    folder.mkdir(parents=True)
    write_scan(Scan(points=cylinder_patch(r_initial, n, 1)), folder / "initial.ply")
    write_scan(Scan(points=cylinder_patch(r_unloaded, n, 2)), folder / "unloaded.ply")
    # load along F = 2 d to 20 mm, drop to F = 1.5 d at the turn, unload along it
    d = np.concatenate([np.linspace(0, 20, 201), np.linspace(20, 0, 201)])
    f = np.where(np.arange(len(d)) < 201, 2.0 * d, 1.5 * d)
    (folder / "fd.csv").write_text("d,f\n" + "\n".join(f"{a:.6f},{b:.6f}" for a, b in zip(d, f)) + "\n")
    (folder / "scene.toml").write_text(SCENE.format(woven=woven, wanted=json.dumps(list(wanted))))
    return folder


def test_cli_process_force_displacement_scene_and_noop_rerun(tmp_path, capsys):
    folder = scene(tmp_path / "fd", ["force_displacement"])
    assert main(["process", str(folder), "--no-pictures"]) == 0
    captured = capsys.readouterr()
    out = captured.out
    assert "ran 2 of 2 stage(s)" in out
    # the stage progress bar goes to stderr, the report path to stdout
    assert "stages" in captured.err and "2/2" in captured.err
    assert out.strip().endswith(f"report: {folder / 'results' / 'report.html'}")
    m = json.loads((folder / "results" / "metrics.json").read_text())
    fd = m["metrics"]["force_displacement"]
    assert fd["k0"] == pytest.approx(2.0, rel=1e-9)
    # loading 2d up to 20 mm, unloading 1.5d: enclosed area = (2 - 1.5) * 20^2 / 2
    assert fd["energy_dissipated"] == pytest.approx(100.0, rel=1e-6)
    assert main(["process", str(folder), "--no-pictures", "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "nothing to do: all 2 stage(s) up to date" in captured.out
    assert "stages" not in captured.err
    assert main(["process", str(folder), "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "force_displacement  cached" in out
    # changed parameters (pictures) make the report, and only it, stale
    assert "1 of 2 stage(s) to run" in out
    assert main(["process", str(folder), "--dry-run", "--no-pictures"]) == 0
    assert "0 of 2 stage(s) to run" in capsys.readouterr().out
    # --timings lists every stage that ran, slowest first, with the times in metrics.json
    assert main(["process", str(folder), "--no-progress", "--force", "--timings"]) == 0
    lines = [ln.split() for ln in capsys.readouterr().out.splitlines() if ln.startswith("  ")]
    assert sorted(ln[2] for ln in lines) == ["force_displacement", "report"]
    secs = [float(ln[0]) for ln in lines]
    assert secs == sorted(secs, reverse=True)
    m = json.loads((folder / "results" / "metrics.json").read_text())
    rec = m["provenance"]["stages"]["force_displacement"]["seconds"]
    assert float(next(ln[0] for ln in lines if ln[2] == "force_displacement")) == pytest.approx(rec, abs=0.006)


def test_cli_process_bad_folder_is_one_line(tmp_path, capsys):
    assert main(["process", str(tmp_path / "nope")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: ") and "scene.toml: not found" in err and "\n" not in err


@needs_curvature
def test_curvature_only_scene_never_imports_the_solver(tmp_path):
    folder = scene(tmp_path / "curv", ["curvature"])
    code = (
        "import sys\n"
        "from wovenscan.pipeline import process\n"
        f"r = process({str(folder)!r}, pictures=False)\n"
        "assert 'curvature[initial]' in r.computed, r.computed\n"
        "bad = sorted(m for m in sys.modules if m.startswith('wovenscan.solver'))\n"
        "print('SOLVER_MODULES', bad)\n"
    )
    res = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    assert "SOLVER_MODULES []" in res.stdout


@needs_curvature
def test_curvature_and_damage_metrics_against_cylinders(tmp_path):
    # initial cylinder R=40 mm (|H| = 1/80), unloaded R=20 mm (|H| = 1/40): P_norm = 1
    folder = scene(tmp_path / "dmg", ["curvature", "damage"], r_initial=40.0, r_unloaded=20.0)
    from wovenscan.pipeline import process

    r = process(folder)
    m = r.metrics["metrics"]
    h_ini = m["curvature[initial]"]["h_abs_median"]
    h_unl = m["curvature[unloaded]"]["h_abs_median"]
    assert h_ini == pytest.approx(1 / 80, rel=0.1)
    assert h_unl == pytest.approx(1 / 40, rel=0.1)
    assert m["damage[unloaded]"]["p_norm"] == pytest.approx(1.0, rel=0.25)
    res = folder / "results"
    assert (res / "maps" / "curvature_initial.png").is_file()
    assert (res / "nodes" / "curvature_unloaded.ply").is_file()
    html = (res / "report.html").read_text()
    assert "maps/curvature_initial.png" in html and "P<sub>norm</sub> (unloaded vs initial)" in html


VALIDATION_SCENE = """
[prototype]
corner = "Bi3"
woven = true

""" + TWO_SCANS + """
[analyses]
wanted = ["validation", "stiffness"]
h = 6.5
"""


@needs_solver
def test_validation_scene_deviation_against_simulated_scans(tmp_path):
    """Scans simulated from the solver's own rest shape: δ ≈ scanner noise; a bump of
    known height b in the unloaded scan shows up as max δ ≈ b."""
    from wovenscan import solver
    from wovenscan.geometry import corner_mesh
    from wovenscan.pipeline import process
    from wovenscan.scanner import ScannerConfig, simulate_scan

    rest = solver.rest_shape(corner_mesh(3, h=6.5))
    V, F = rest.sheet.vertices, rest.sheet.faces
    folder = tmp_path / "val"
    folder.mkdir()
    cfg = ScannerConfig(n_points=6000, noise=0.02, seed=4)
    write_scan(simulate_scan(V, F, cfg).scan, folder / "initial.ply")
    # a bump of height b = 2 mm along the normal at a mid-patch node (width >> mesh size)
    fn = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    vn = np.zeros_like(V)
    for k in range(3):
        np.add.at(vn, F[:, k], fn)
    vn /= np.linalg.norm(vn, axis=1, keepdims=True)
    r = np.linalg.norm(V - V[rest.sheet.centre], axis=1)
    i = int(np.argmin(np.abs(r - 40.0)))
    w = np.exp(-(np.linalg.norm(V - V[i], axis=1) / 10.0) ** 2)
    b = 2.0
    write_scan(simulate_scan(V + b * w[:, None] * vn[i], F,
                             ScannerConfig(n_points=6000, noise=0.02, seed=5)).scan,
               folder / "unloaded.ply")
    (folder / "scene.toml").write_text(VALIDATION_SCENE)
    res = process(folder, pictures=False)
    ids = [e.id for e in res.plan]
    assert ids[0] == "rest_shape" and "stiffness[axial]" in ids
    assert not any(i.startswith("curvature") for i in ids)
    m = res.metrics["metrics"]
    lbar = m["rest_shape"]["lbar"]
    assert m["rest_shape"]["h"] == 6.5 and m["rest_shape"]["adaptive"] is None
    assert m["deviation[initial]"]["coverage"] > 0.9
    assert m["deviation[initial]"]["p95"] * lbar < 0.15  # noise 0.02 mm (x depth factor)
    assert m["deviation[unloaded]"]["max"] * lbar == pytest.approx(b, rel=0.2)
    assert m["stiffness[axial]"]["k0"] > 0
    assert (folder / "results" / "nodes" / "deviation_unloaded.ply").is_file()
