"""|H|_yield, |H|^5%, area above yield, uncertainty, P_norm, loading history, CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from wovenscan.curvature import (CurvatureResult, bending_thickness, curvature_metrics, damage,
                                 estimate_curvature, loading_history, plot_history,
                                 render_curvature_map, surfaces, top_mean, top_mean_area,
                                 yield_curvature)
from wovenscan.errors import CurvatureError, InputError
from wovenscan.tolerances import TOL


def synthetic_result(h_abs, area=None, boundary=None, radius=5.0):
    n = len(h_abs)
    h_abs = np.asarray(h_abs, dtype=float)
    return CurvatureResult(
        H=h_abs.copy(), h_abs=h_abs, k1=h_abs, k2=h_abs, area=np.ones(n) if area is None else np.asarray(area, float),
        normals=np.tile([0, 0, 1.0], (n, 1)), boundary=np.zeros(n, bool) if boundary is None else boundary,
        valid=np.isfinite(h_abs), H_std=np.full(n, 1e-4), radius_mm=radius, spacing_mm=1.0, noise_mm=0.01,
        method="quadric", points=np.zeros((n, 3)))


def test_yield_curvature_definition():
    # sigma_y / (E h); woven h = t, continuous h = 2t -> woven threshold is twice the continuous
    t = 0.1905
    hw = yield_curvature(4900.0, 98.0, bending_thickness(t, woven=True))
    hc = yield_curvature(4900.0, 98.0, bending_thickness(t, woven=False))
    assert hw == pytest.approx(98.0 / (4900.0 * 0.1905), rel=1e-15)
    assert hw == pytest.approx(2 * hc, rel=1e-15)
    assert yield_curvature(4900.0, 98.0, t, factor=2.0) == pytest.approx(2 * hw)
    with pytest.raises(InputError, match=r"^E: must be a finite positive number, got 0$"):
        yield_curvature(0, 98.0, t)


def test_top_means():
    v = np.arange(1, 101, dtype=float)  # top 5% = 96..100
    assert top_mean(v) == pytest.approx(98.0)
    assert top_mean(np.array([3.0])) == 3.0
    assert top_mean(np.arange(1, 42, dtype=float)) == pytest.approx(40.0)  # ceil(2.05) = 3 -> 39,40,41
    assert top_mean_area(v, np.ones(100)) == pytest.approx(98.0)
    # one node holding exactly 5% of the area alone defines the area-weighted top 5%
    vv = np.r_[1000.0, np.ones(99)]
    aa = np.r_[99 * 0.05 / 0.95, np.ones(99)]
    assert top_mean_area(vv, aa) == pytest.approx(1000.0)
    # a big node smaller than 5% of the area: the next nodes fill the rest of the 5%
    aa3 = np.r_[2.0, np.ones(99)]  # total 101, 5% = 5.05 -> 2 x 1000 + 3.05 x 1
    assert top_mean_area(vv, aa3) == pytest.approx((2 * 1000 + 3.05) / 5.05)


def test_metrics_on_a_known_field():
    h = np.r_[np.full(90, 0.01), np.full(10, 0.2)]
    area = np.r_[np.full(90, 1.0), np.full(10, 3.0)]
    res = synthetic_result(h, area)
    m = curvature_metrics(res, h_yield=0.1, n_bootstrap=50)
    assert m.h_abs_top5_mean == pytest.approx(0.2)
    assert m.area_fraction_above_yield == pytest.approx(30 / 120)
    assert m.node_fraction_above_yield == pytest.approx(0.1)
    assert m.area_above_yield == pytest.approx(30.0)
    assert m.h_abs_median == pytest.approx(0.01)
    assert m.h_yield == 0.1 and m.n_used == 100
    assert m.h_abs_top5_boot_std >= 0 and m.h_abs_top5_std >= m.h_abs_top5_noise_std
    # boundary exclusion and masks
    b = np.zeros(100, bool)
    b[90:] = True
    m2 = curvature_metrics(synthetic_result(h, area, b), h_yield=0.1, exclude_boundary=True, n_bootstrap=0)
    assert m2.h_abs_top5_mean == pytest.approx(0.01) and m2.area_fraction_above_yield == 0.0
    with pytest.raises(CurvatureError, match=r"^curvature metrics: no usable node among 100"):
        curvature_metrics(res, h_yield=0.1, mask=np.zeros(100, bool))
    with pytest.raises(InputError, match=r"^mask: expected 100 values, got 3$"):
        curvature_metrics(res, h_yield=0.1, mask=[True, False, True])


def test_top5_on_noisy_sphere_within_uncertainty():
    s = surfaces.sphere(6000, R=40.0, noise_rel=1e-3, seed=31)
    res = estimate_curvature(s.points)
    m = curvature_metrics(res, h_yield=1 / 30.0)
    assert m.h_abs_top5_mean * 40 == pytest.approx(1.0, rel=0.03)
    assert m.area_fraction_above_yield == 0.0  # 1/40 < 1/30 everywhere
    assert 0 < m.h_abs_top5_std < 0.05 / 40
    m2 = curvature_metrics(res, h_yield=1 / 50.0)
    assert m2.area_fraction_above_yield == pytest.approx(1.0)


def test_damage_pnorm_of_two_spheres():
    a = surfaces.sphere(5000, R=50.0, noise_rel=1e-3, seed=32)
    b = surfaces.sphere(5000, R=46.0, noise_rel=1e-3, seed=33)
    d = damage((a.points, a.faces), (b.points, b.faces), h_yield=0.01)
    assert d.p_norm == pytest.approx(50 / 46 - 1, abs=0.01)  # |1/46 - 1/50| / (1/50)
    assert d.meaningful and d.radius_mm > 0
    assert d.curvature_initial.radius_mm == d.curvature_unloaded.radius_mm  # same scale on both
    assert d.overlap_initial > 0.9


def test_damage_uses_the_matrix_for_the_overlap():
    a = surfaces.cylinder(3000, R=50.0, seed=34)
    T = np.eye(4)
    T[:3, 3] = [500.0, 0, 0]
    moved = a.points @ T[:3, :3].T + T[:3, 3]
    with pytest.raises(CurvatureError, match=r"do not overlap"):
        damage((a.points, a.faces), (moved, a.faces), radius=10.0, h_yield=0.005)
    d = damage((a.points, a.faces), (moved, a.faces), radius=10.0, h_yield=0.005, matrix=np.linalg.inv(T))
    assert d.p_norm < 1e-4 and d.overlap_unloaded == 1.0  # same surface, up to voxel round-off
    with pytest.raises(InputError, match=r"^matrix: expected a finite 4x4 matrix, got shape \(3, 3\)$"):
        damage(a.points, a.points, matrix=np.eye(3))


def test_damage_flat_initial_is_an_error_or_flagged():
    rng = np.random.default_rng(35)
    flat = np.c_[rng.uniform(0, 100, (3000, 2)), np.zeros(3000)]
    bent = surfaces.cylinder(3000, R=50.0, seed=36)
    hy = yield_curvature(4900.0, 98.0, 0.1905)
    with pytest.raises(CurvatureError, match=r"^\|H\|\^5%_initial = .* is below 0.05 x \|H\|_yield "
                                             r"\(.* 1/mm\): the initial surface is nearly flat"):
        damage(flat, bent.points, radius=10.0, overlap=False)
    d = damage(flat, bent.points, radius=10.0, overlap=False, on_flat="flag")
    assert not d.meaningful and d.flags[0].startswith("initial_near_zero")
    assert d.h_abs_top5_initial < TOL.pnorm_min_rel_initial * hy


def test_loading_history_and_plot(tmp_path):
    import cv2

    scans = [("initial", 0.0, surfaces.sphere(2500, R=60.0, seed=40).points),
             ("loaded", 5.0, surfaces.sphere(2500, R=45.0, seed=41).points),
             ("loaded", 10.0, surfaces.sphere(2500, R=30.0, seed=42).points),
             ("unloaded", 0.0, surfaces.sphere(2500, R=55.0, seed=43).points)]
    h = loading_history(scans)
    np.testing.assert_allclose(h.h_abs_top5 * [60, 45, 30, 55], 1.0, rtol=0.01)
    assert h.p_norm == pytest.approx(60 / 55 - 1, abs=0.01)
    assert h.states == ["initial", "loaded", "loaded", "unloaded"]
    out = plot_history(h, tmp_path / "hist.png", title="sphere history")
    img = cv2.imread(str(out))
    assert img is not None and img.std() > 5
    with pytest.raises(InputError, match=r"^scans\[0\]\.state: unknown value 'loading'"):
        loading_history([("loading", 1.0, scans[0][2])])


def test_render_curvature_map_red_above_yield(tmp_path):
    import cv2

    s = surfaces.sphere(1500, R=20.0, seed=44)
    res = estimate_curvature((s.points, s.faces), radius=6.0)
    out = render_curvature_map(res, tmp_path / "m.png", h_yield=0.01, window_size=(320, 240))
    img = cv2.imread(str(out))
    red = (img[:, :, 2] > 200) & (img[:, :, 1] < 60) & (img[:, :, 0] < 60)
    assert red.sum() > 50


# ---------------------------------------------------------------------- CLI

def _write(tmp_path, name, surf, cloud=False):
    from wovenscan.io import Scan, write_scan

    p = tmp_path / name
    write_scan(Scan(points=surf.points, faces=None if cloud else surf.faces), p)
    return p


def test_cli_curvature_and_damage(tmp_path, capsys):
    from wovenscan.cli import main
    from wovenscan.io import read_scan

    a = _write(tmp_path, "a.ply", surfaces.sphere(3000, R=50.0, noise_rel=1e-3, seed=50))
    b = _write(tmp_path, "b.ply", surfaces.sphere(3000, R=46.0, noise_rel=1e-3, seed=51))
    # a sphere is no prototype: the least-error radius ("auto") instead of 0.4 x ribbon
    # width, and --raw keeps every node (no outlier cleaning)
    auto = ["--radius", "auto", "--raw"]
    rc = main(["curvature", str(a), "--out", str(tmp_path / "c"), "--material", "4900,0.38,98",
               "--thickness", "0.1905", "--continuous", "--unit", "mm", *auto])
    assert rc == 0
    doc = json.loads((tmp_path / "c" / "curvature.json").read_text())
    for k in ("h_abs_top5_mean", "h_abs_median", "h_yield", "area_fraction_above_yield", "radius_mm",
              "noise_mm", "method", "h_abs_top5_std", "provenance"):
        assert k in doc
    assert doc["h_yield"] == pytest.approx(98 / (4900 * 2 * 0.1905))
    assert doc["h_abs_top5_mean"] * 50 == pytest.approx(1.0, rel=0.05)
    nodes = read_scan(tmp_path / "c" / "curvature.ply")
    assert nodes.n_points == 3000 and {"H", "h_abs", "k1", "k2", "area", "above_yield"} <= set(nodes.scalars)
    assert (tmp_path / "c" / "curvature.png").stat().st_size > 1000
    assert doc["estimator"]["degree"] == 2 and doc["estimator"]["max_neighbours"] == 3000
    assert doc["radius_source"].startswith("--radius auto") and doc["settings"]["radius"] == "auto"
    rc = main(["curvature", str(a), "--out", str(tmp_path / "c3"), "--degree", "3", "--no-png", *auto])
    assert rc == 0
    doc3 = json.loads((tmp_path / "c3" / "curvature.json").read_text())
    assert doc3["estimator"]["degree"] == 3
    assert doc3["h_abs_median"] * 50 == pytest.approx(1.0, rel=0.02)
    rc = main(["damage", str(a), str(b), "--out", str(tmp_path / "d"), "--h-yield", "0.01", *auto])
    assert rc == 0
    d = json.loads((tmp_path / "d" / "damage.json").read_text())
    assert d["p_norm"] == pytest.approx(50 / 46 - 1, abs=0.015)
    capsys.readouterr()
    rc = main(["curvature", str(a), "--out", str(tmp_path / "e"), "--material", "4900,98"])
    assert rc == 2
    assert capsys.readouterr().err.strip() == \
        "error: --material: expected E,NU,SIGMA_Y (three numbers), got '4900,98'"
