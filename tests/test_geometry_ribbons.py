"""Ribbons: straight in the development of their two patches, plain-weave parity, exports."""

from __future__ import annotations

import numpy as np
import pytest

from wovenscan.geometry import (
    REGION_GAP, REGION_OVERLAP, REGION_SINGLE, Corner, RibbonGroup, corner_mesh, export_sheet,
    ribbon_layout, uv_areas,
)
from wovenscan.geometry.ribbons import to_two_patch


def _layout_case():
    seams = np.array([60.0, 72.0, 54.0, 66.0, 80.0])
    lengths = np.stack([seams, np.roll(seams, 1)], axis=1)
    ribbons = [RibbonGroup(count=4, width=L / 6, gap=L / 24) for L in seams]
    return lengths, ribbons


@pytest.mark.parametrize("n", [3, 5])
def test_every_ribbon_is_a_straight_strip_in_its_two_patch_development(n):
    lengths, ribbons = _layout_case()
    lengths = np.stack([lengths[:n, 0], np.roll(lengths[:n, 0], 1)], axis=1)
    s = corner_mesh(n, h=3.0, patch_lengths=lengths, ribbons=ribbons[:n])
    lay = ribbon_layout(Corner.build(n, patch_lengths=lengths, ribbons=ribbons[:n]))
    area = uv_areas(s.face_uv)
    for rid in range(lay.n_ribbons):
        p0, p1 = lay.ribbon_patches[rid]
        on = np.any(s.face_ribbons == rid, axis=1)
        assert set(np.unique(s.face_patch[on])) == {p0, p1}
        pts = np.concatenate([to_two_patch(s.face_uv[on & (s.face_patch == p0)], False),
                              to_two_patch(s.face_uv[on & (s.face_patch == p1)], True)])
        lo, hi = lay.ribbon_edges[rid]
        x = pts[..., 0].ravel()
        assert x.min() == pytest.approx(lo, abs=1e-12) and x.max() == pytest.approx(hi, abs=1e-12)
        # it covers the whole straight strip [lo, hi] x [-L_{p1,1}, L_{p0,2}] exactly
        b0, a1 = lengths[p0, 1], lengths[p1, 0]
        y = pts[..., 1].ravel()
        assert y.min() == pytest.approx(-a1, abs=1e-12) and y.max() == pytest.approx(b0, abs=1e-12)
        assert area[on].sum() == pytest.approx((hi - lo) * (a1 + b0), rel=1e-12)
        assert lay.ribbon_length_needed[rid] == pytest.approx(a1 + b0)
        cl = lay.centreline(rid)["two_patch"]
        assert np.allclose(cl[:, 0], 0.5 * (lo + hi)) and len(cl) == 3   # one straight line


def test_plain_weave_alternates_along_every_ribbon_and_across_the_seam():
    n = 4
    lay = ribbon_layout(Corner.build(n))
    cr = lay.crossings
    for rid in range(lay.n_ribbons):
        p0, p1 = lay.ribbon_patches[rid]
        mine = (cr["top"] == rid) | (cr["bottom"] == rid)
        # position along the ribbon in its two-patch development (y decreasing = forward)
        first = cr["patch"] == p0
        y = np.where(first, cr["v"], -cr["u"])
        idx = np.flatnonzero(mine)
        idx = idx[np.argsort(-y[idx])]
        on_top = (cr["top"][idx] == rid).astype(int)
        assert len(on_top) == 10
        assert np.all(np.abs(np.diff(on_top)) == 1)


def test_mesh_parity_matches_layout_and_region_codes():
    s = corner_mesh(3, h=6.5)
    lay = ribbon_layout(Corner.build(3))
    cr = lay.crossings
    # the face containing each crossing centre lists the layout's top ribbon first
    for k in range(len(cr["patch"])):
        p = cr["patch"][k]
        sel = np.flatnonzero(s.face_patch == p)
        c = s.face_uv[sel].mean(axis=1)
        d = np.hypot(c[:, 0] - cr["u"][k], c[:, 1] - cr["v"][k])
        f = sel[np.argmin(d)]
        assert s.face_region[f] == REGION_OVERLAP
        assert s.face_ribbons[f, 0] == cr["top"][k] and s.face_ribbons[f, 1] == cr["bottom"][k]
    # gapped weave: single-layer faces list one ribbon, gaps none
    g = corner_mesh(3, h=2.0, ribbons=RibbonGroup(count=4, width=12.0, gap=4.0))
    assert np.all(g.face_ribbons[g.face_region == REGION_SINGLE, 1] == -1)
    assert np.all(g.face_ribbons[g.face_region == REGION_SINGLE, 0] >= 0)
    assert np.all(g.face_ribbons[g.face_region == REGION_GAP] == -1)
    assert len(g.ribbon_line_edges) == 0   # no dense lines when ribbons are spaced


@pytest.mark.parametrize("ext", ["ply", "vtp", "obj"])
def test_export_round_trip_keeps_ids(tmp_path, ext):
    from wovenscan.io import read_scan

    s = corner_mesh(3, h=6.5, ribbons=RibbonGroup(count=4, width=12.0, gap=4.0))
    path = export_sheet(s, tmp_path / f"bi3.{ext}")
    back = read_scan(path, unit="mm")
    np.testing.assert_allclose(back.points, s.vertices, rtol=0, atol=1e-12)
    assert back.n_faces == s.n_faces
    if ext in ("ply", "vtp"):
        from wovenscan.geometry.export import vertex_scalars

        want = vertex_scalars(s)
        for k in ("patch", "region", "pin"):
            np.testing.assert_array_equal(back.scalars[k], want[k])
    if ext == "vtp":
        import pyvista as pv

        poly = pv.read(path)
        np.testing.assert_array_equal(poly.cell_data["region"], s.face_region)
        np.testing.assert_array_equal(poly.cell_data["patch"], s.face_patch)
    if ext == "obj":
        groups = [ln.split()[1] for ln in path.read_text().splitlines() if ln.startswith("g ")]
        assert {"patch0_overlap", "patch2_single", "patch1_gap"} <= set(groups)
