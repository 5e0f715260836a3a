"""Registration accuracy against ground-truth poses, and the hard cases of issue 5."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from wovenscan.errors import InputError, RegistrationError
from wovenscan.geometry import corner_mesh
from wovenscan.io.scan import Scan
from wovenscan.registration import RegistrationConfig, prepare_reference, register
from wovenscan.registration._common import apply

from _registration_helpers import best_equivalent, bunny_truth, pose_errors, random_pose, surface_points

NOISE = 0.02  # mm, synthetic sensor noise
# issue 5 accuracy targets
BUNNY_DEG, BUNNY_MM = 0.5, 1.0
SYNTH_DEG, SYNTH_REL = 0.1, 1e-3  # 0.1 deg and 0.1 % of L-bar
BUNNY_CFG = RegistrationConfig(voxel=2.5)  # downsampled bunny keeps the default suite fast


# ---------------------------------------------------------------- real data (Stanford bunny)
@pytest.fixture(scope="module")
def bunny(bunny_dir):
    from wovenscan.io import read_scan

    ref = read_scan(bunny_dir / "reconstruction" / "bun_zipper.ply", unit="m")
    return bunny_dir, prepare_reference(ref, BUNNY_CFG)


def _bunny_scan(bunny_dir, name):
    from wovenscan.io import read_scan

    return read_scan(bunny_dir / "scans" / name, unit="m")


@pytest.mark.shared_data
@pytest.mark.parametrize("name,seed", [("bun045.ply", 1), ("bun090.ply", 2), ("bun315.ply", 3)])
def test_bunny_scan_from_random_pose(bunny, name, seed):
    bunny_dir, ref = bunny
    s = _bunny_scan(bunny_dir, name)
    T_world = bunny_truth(bunny_dir, name)
    P = random_pose(np.random.default_rng(seed), 180.0, 200.0)
    moved = apply(P, s.points)
    res = register(Scan(points=moved), ref, BUNNY_CFG)
    deg, mm = pose_errors(res.matrix, T_world @ np.linalg.inv(P), moved)
    assert deg < BUNNY_DEG and mm < BUNNY_MM, (deg, mm)
    assert res.fitness > 0.95 and res.rmse < 0.5 and not res.degenerate_directions
    assert abs(res.scale - 1.0) < 0.01  # similarity diagnostic: the unit is right
    assert res.n_hypotheses >= 2 and res.hypotheses[0].score_fine is not None


@pytest.mark.shared_data
def test_bunny_partial_overlap_30_percent(bunny):
    bunny_dir, ref = bunny
    s = _bunny_scan(bunny_dir, "bun000.ply")
    T_world = bunny_truth(bunny_dir, "bun000.ply")
    w = apply(T_world, s.points)
    keep = w[:, 0] > np.percentile(w[:, 0], 35.0)  # a strip of one view
    P = random_pose(np.random.default_rng(7), 180.0, 100.0)
    moved = apply(P, s.points[keep])
    res = register(Scan(points=moved), ref, BUNNY_CFG)
    assert 0.25 <= res.overlap <= 0.35  # the scan covers ~30 % of the reference
    deg, mm = pose_errors(res.matrix, T_world @ np.linalg.inv(P), moved)
    assert deg < BUNNY_DEG and mm < BUNNY_MM, (deg, mm)


@pytest.mark.shared_data
def test_bunny_metres_declared_as_mm(bunny):
    bunny_dir, ref = bunny
    s = _bunny_scan(bunny_dir, "bun045.ply")
    in_m = Scan(points=s.points / 1000.0)  # metre numbers read as mm
    with pytest.raises(RegistrationError, match=r"nearest unit factor 1000: a scan in m read as mm\?"):
        register(in_m, ref, BUNNY_CFG)
    res = register(in_m, ref, BUNNY_CFG.replaced(estimate_scale=True))
    assert res.scale == pytest.approx(1000.0, rel=2e-3)
    assert np.cbrt(np.linalg.det(res.matrix[:3, :3])) == pytest.approx(1000.0, rel=2e-3)
    T_true = bunny_truth(bunny_dir, "bun045.ply") @ np.diag([1000.0, 1000.0, 1000.0, 1.0])
    err = np.linalg.norm(apply(res.matrix, in_m.points) - apply(T_true, in_m.points), axis=1)
    assert err.max() < BUNNY_MM


@pytest.mark.shared_data
def test_wrong_object_is_refused(bunny):
    _, ref = bunny
    rng = np.random.default_rng(3)
    d = rng.normal(size=(20000, 3))
    sphere = 60.0 * d / np.linalg.norm(d, axis=1, keepdims=True)
    with pytest.raises(RegistrationError, match=r"^register: registration rejected: fitness"):
        register(Scan(points=sphere), ref, BUNNY_CFG)
    m = corner_mesh(3, h=5.0, embedding="folded")
    with pytest.raises(RegistrationError, match=r"wrong object"):
        register(Scan(points=1.3 * surface_points(m.vertices, m.faces, 1.5, NOISE, rng)), ref, BUNNY_CFG)


# ---------------------------------------------------------------- synthetic corners
@pytest.fixture(scope="module")
def folded_bi3():
    """Bi3 with flat patches folded at the seams (the cube corner): a well-posed shape."""
    m = corner_mesh(3, h=5.0, embedding="folded")
    return m, Scan(points=m.vertices, faces=m.faces)


def _synthetic_case(mesh, seed, offset=0.0, outliers=0.0, spacing=1.0):
    rng = np.random.default_rng(seed)
    p = surface_points(mesh.vertices, mesh.faces, spacing, NOISE, rng)
    P = random_pose(rng, 180.0, 100.0)
    P[:3, 3] += offset
    moved = apply(P, p)
    if outliers:
        lo, hi = moved.min(0), moved.max(0)
        moved = np.vstack([moved, rng.uniform(lo, hi, (int(outliers * len(moved)), 3))])
    return moved, np.linalg.inv(P), p


@pytest.mark.parametrize("seed", [11, 12])
def test_bi3_known_pose_and_symmetry(folded_bi3, seed):
    m, ref = folded_bi3
    moved, T_true, _ = _synthetic_case(m, seed)
    res = register(Scan(points=moved), ref)
    deg, mm = best_equivalent(res, T_true, moved)
    assert deg < SYNTH_DEG and mm < SYNTH_REL * m.lbar, (deg, mm)
    # the cube corner has a 3-fold axis along (1, 1, 1)
    axes = [np.abs(s["axis"]) for s in res.symmetries if s["order"] == 3]
    assert axes and np.allclose(axes[0], np.ones(3) / np.sqrt(3), atol=0.02)
    assert len(res.equivalent_matrices) == 2 and not res.degenerate_directions


def test_offset_1e6_mm(folded_bi3):
    m, _ = folded_bi3
    far_ref = Scan(points=m.vertices + 1e6, faces=m.faces)
    moved, T_true, _ = _synthetic_case(m, 21, offset=-1e6)
    T_true = np.eye(4) @ T_true
    T_true[:3, 3] += 1e6  # the reference moved by +1e6 too
    res = register(Scan(points=moved), far_ref)
    deg, mm = best_equivalent(res, T_true, moved)
    assert deg < SYNTH_DEG and mm < SYNTH_REL * m.lbar, (deg, mm)


def test_five_percent_outliers(folded_bi3):
    m, ref = folded_bi3
    moved, T_true, _ = _synthetic_case(m, 31, outliers=0.05)
    res = register(Scan(points=moved), ref)
    deg, mm = best_equivalent(res, T_true, moved[: int(len(moved) / 1.05)])
    assert deg < SYNTH_DEG and mm < SYNTH_REL * m.lbar, (deg, mm)


def test_bi3_cone_reports_its_axis():
    """The smooth Bi3 cone is a surface of revolution: spin about the axis is degenerate."""
    m = corner_mesh(3, h=5.0)
    moved, T_true, _ = _synthetic_case(m, 41)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = register(Scan(points=moved), Scan(points=m.vertices, faces=m.faces))
    assert len(res.degenerate_directions) == 1
    g = res.degenerate_directions[0]
    assert g["kind"] == "rotation" and abs(abs(g["axis"][2]) - 1.0) < 1e-2
    assert any(s["order"] == 3 and abs(abs(s["axis"][2]) - 1) < 1e-2 for s in res.symmetries)
    # the surface itself is matched: every scan point lies on the cone
    assert res.rmse < 3 * NOISE and res.fitness > 0.99
    # the 3-fold outline pins the spin; the true error stays inside the reported bound
    assert g["resolved_by_boundary"] and g["boundary_bound_unit"] == "deg"
    deg, _ = best_equivalent(res, T_true, moved)
    assert deg < g["boundary_bound"], (deg, g["boundary_bound"])


def test_flat_bi4_reports_in_plane_degeneracy():
    m = corner_mesh(4, h=5.0)  # flat, z = 0
    rng = np.random.default_rng(51)
    p = surface_points(m.vertices, m.faces, 1.0, NOISE, rng)
    p = p[np.linalg.norm(p[:, :2], axis=1) < 40.0]  # an interior patch: no outline to hold it
    P = random_pose(rng, 180.0, 50.0)
    moved = apply(P, p)
    ref = Scan(points=m.vertices, faces=m.faces)
    with pytest.warns(UserWarning, match="not determined"):
        res = register(Scan(points=moved), ref)
    kinds = sorted(g["kind"] for g in res.degenerate_directions)
    assert kinds == ["rotation", "translation", "translation"]
    assert not any(g["resolved_by_boundary"] for g in res.degenerate_directions)
    rot = next(g for g in res.degenerate_directions if g["kind"] == "rotation")
    assert abs(abs(rot["axis"][2]) - 1.0) < 1e-3  # about the sheet normal
    for g in res.degenerate_directions:
        if g["kind"] == "translation":
            assert abs(g["axis"][2]) < 1e-3  # in the plane
    # the determined components are right: the scan lies in the plane z = 0
    assert np.max(np.abs(apply(res.matrix, moved)[:, 2])) < 6 * NOISE
    assert not res.well_posed
    with pytest.raises(RegistrationError, match="not determined"):
        register(Scan(points=moved), ref, RegistrationConfig(on_degenerate="raise"))


def test_empty_overlap_after_cropping(folded_bi3):
    m, ref = folded_bi3
    moved, T_true, _ = _synthetic_case(m, 61)
    far = T_true.copy()
    far[:3, 3] += 500.0  # a wrong initial pose, far from the reference
    cfg = RegistrationConfig(init=far, crop_distance=2.0)
    with pytest.raises(RegistrationError, match=r"^register: empty overlap after cropping: 0 of \d+ scan "
                                                r"points lie within crop_distance 2 mm of the reference"):
        register(Scan(points=moved), ref, cfg)


def test_known_init_and_crop_keep_accuracy(folded_bi3):
    m, ref = folded_bi3
    moved, T_true, _ = _synthetic_case(m, 71)
    near = T_true.copy()
    near[:3, 3] += 0.5
    res = register(Scan(points=moved), ref, RegistrationConfig(init=near, crop_distance="auto"))
    deg, mm = pose_errors(res.matrix, T_true, moved)
    assert deg < SYNTH_DEG and mm < SYNTH_REL * m.lbar
    assert res.n_hypotheses == 1


def test_input_errors(folded_bi3):
    m, ref = folded_bi3
    pts = m.vertices
    with pytest.raises(InputError, match=r"^RegistrationConfig.on_degenerate: unknown value 'warm' "
                                         r"\(did you mean 'warn'\?\)"):
        register(pts, ref, RegistrationConfig(on_degenerate="warm"))
    with pytest.raises(InputError, match=r"^config: expected a RegistrationConfig, got dict$"):
        register(pts, ref, {"voxel": 1.0})
    with pytest.raises(InputError, match=r"^RegistrationConfig.voxel: must be a finite positive number, "
                                         r"got -1$"):
        register(pts, ref, RegistrationConfig(voxel=-1))


# ---------------------------------------------------------------- scanner simulator scans
@pytest.mark.parametrize("n,fixtures", [(5, {"table": True, "outliers": 0.05}), (6, {})])
def test_simulated_scan_of_saddle_corner(n, fixtures):
    """Simulator scans (partial views, depth noise, table, outliers) of Bi5/Bi6 rest shapes."""
    from wovenscan.registration import preprocess
    from wovenscan.scanner import ScannerConfig, simulate_scan
    from wovenscan.scanner.simulate import LABEL_OBJECT, LABEL_TABLE

    m = corner_mesh(n, h=5.0)
    ref = Scan(points=m.vertices, faces=m.faces)
    sim = simulate_scan(m.vertices, m.faces, ScannerConfig(noise=NOISE, seed=3, **fixtures))
    pre = preprocess(sim.scan, reference=ref)
    if fixtures.get("table"):
        table = sim.truth.label == LABEL_TABLE
        assert table.sum() > 0 and np.isin(np.flatnonzero(table), pre.kept).mean() < 0.01
    res = register(pre.scan, ref)
    obj = sim.scan.points[sim.truth.label == LABEL_OBJECT]
    deg, mm = best_equivalent(res, np.linalg.inv(sim.truth.matrix), obj)
    assert deg < SYNTH_DEG and mm < SYNTH_REL * m.lbar, (deg, mm)
