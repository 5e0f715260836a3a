"""Assemblies: joints, conservation of edge lengths, topology, curvature bookkeeping."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wovenscan.errors import CompatibilityError, GeometryError, InputError
from wovenscan.geometry import (
    ASSEMBLY_NAMES, Corner, assembly_mesh, build_assembly, column8, half_column, metasurface,
    uv_areas,
)
from wovenscan.geometry.assembly import default_ribbons

from test_geometry_corner import angle_sums, boundary_vertices, edges_with_lengths

H = 6.5  # mm: coarse but ribbon-aligned (half a ribbon width)


def euler_and_manifold(sheet):
    e = np.sort(np.concatenate([sheet.faces[:, [0, 1]], sheet.faces[:, [1, 2]],
                                sheet.faces[:, [2, 0]]]), axis=1)
    ue, cnt = np.unique(e, axis=0, return_counts=True)
    return sheet.n_vertices - len(ue) + sheet.n_faces, int(cnt.max())


# expected: Euler characteristic, and the concentrated angle defects (deg -> count)
EXPECTED = {
    "half_column": (1, {90.0: 4}),
    "column8": (2, {90.0: 8}),
    "column8_rot45": (2, {90.0: 8}),
    "column_bi2": (2, {90.0: 4, 180.0: 2}),
    "elbow": (2, {90.0: 10, -90.0: 2}),
    "arm": (1, {90.0: 6, -90.0: 2}),
    "open_bi7": (1, {-270.0: 1}),
    "open_bi8": (1, {-360.0: 1}),
}


@pytest.fixture(scope="module")
def meshes():
    return {name: assembly_mesh(name, h=H) for name in EXPECTED}


@pytest.mark.parametrize("name", list(EXPECTED))
def test_assembly_topology_and_gauss_bonnet(meshes, name):
    m = meshes[name]
    chi, maxface = euler_and_manifold(m)
    want_chi, want_defects = EXPECTED[name]
    assert maxface == 2 and chi == want_chi
    sums = angle_sums(m)
    inner = np.setdiff1d(np.arange(m.n_vertices), boundary_vertices(m.faces))
    K = np.degrees(2 * math.pi - sums[inner])
    conc = np.abs(K) > 1e-9
    got = dict(zip(*np.unique(np.round(K[conc], 9), return_counts=True)))
    assert {float(k): int(v) for k, v in got.items()} == want_defects
    # the unit centres carry their corner's defect 360 - n*90
    for c, u in zip(m.meta["unit_centres"], m.meta["units"]):
        assert 2 * math.pi - sums[c] == pytest.approx(2 * math.pi - u["n"] * math.pi / 2, abs=1e-12)
    if want_chi == 2:  # closed surface: total curvature 4 pi
        assert K.sum() == pytest.approx(720.0, abs=1e-9)


@pytest.mark.parametrize("name", list(EXPECTED))
def test_joints_conserve_edge_lengths(meshes, name):
    """Every edge shared by two faces has the same rest length in both faces' metrics
    (also across joints between units, where the faces come from different units)."""
    m = meshes[name]
    e, _, rest = edges_with_lengths(m)
    key = np.sort(e, axis=1)
    f = np.tile(np.arange(m.n_faces), 3)
    order = np.lexsort(key.T[::-1])
    k, r, fo = key[order], rest[order], f[order]
    same = np.all(k[1:] == k[:-1], axis=1)
    unit = np.asarray(m.meta["face_unit"])
    across = same & (unit[fo[1:]] != unit[fo[:-1]])
    assert across.sum() > 0
    np.testing.assert_allclose(r[1:][same], r[:-1][same], rtol=1e-13)


def test_area_is_the_sum_of_all_patches(meshes):
    for name, m in meshes.items():
        total = sum(np.prod(np.array(u["patch_lengths"]), axis=1).sum() for u in m.meta["units"])
        assert uv_areas(m.face_uv).sum() == pytest.approx(total, rel=1e-12), name
        assert sum(m.meta["region_areas"].values()) == pytest.approx(total, rel=1e-12)


@pytest.mark.parametrize("name", ["half_column", "column8", "elbow", "arm"])
def test_folded_assemblies_start_exactly_isometric(meshes, name):
    _, l3, rest = edges_with_lengths(meshes[name])
    np.testing.assert_allclose(l3, rest, rtol=1e-12)
    assert meshes[name].meta["start_max_strain"] < 1e-12


def test_column_units_and_loop_lengths():
    c = column8()
    assert [u.corner.n for u in c.units] == [3] * 8
    assert c.meta["L_upper"] == c.meta["L_lower"] == 8 * 65.0
    assert c.lbar == 65.0
    kinds = {J.kind for J in c.joints}
    assert kinds == {"local"}
    rot = column8(rotate45=True)
    # the mid-height loop is glued one patch edge further: different unit pairs meet
    pairs = lambda a: {(J.a[0][0], J.b[0][0]) for J in a.joints if J.a[0][0] < 4 <= J.b[0][0]}
    assert pairs(c) != pairs(rot) and len(pairs(rot)) == 8


def test_upper_and_lower_lengths_must_agree():
    with pytest.raises(CompatibilityError) as exc:
        column8(upper_side=60.0)
    assert str(exc.value) == (
        "assembly column8: joint 17 (loop): unit #1 (Bi3 upper #1) edge P2.a (L = 60 mm) meets "
        "unit #5 (Bi3 lower #5) edge P3.b (L = 65 mm); the joined chains have L = 480 mm and "
        "520 mm (edge-length compatibility: sum of L on one side = sum of L on the other)")
    column8(upper_height=60.0)       # heights do not enter the mid-height loop
    # changing one unit after building is caught by check(), naming unit and edge
    asm = half_column()
    u0 = asm.units[0].corner
    bad = Corner(n=3, lengths=u0.lengths * [[1.0, 1.0], [1.0, 1.0], [1.0, 1.0]] + 5.0,
                 groups=tuple(default_ribbons(L + 5.0) for L in u0.seam_lengths))
    with pytest.raises(CompatibilityError, match=r"assembly half_column: joint \d+: unit #1 "
                                                 r"\(Bi3\) edge P\d\.[ab] has L = 70 mm but "
                                                 r"unit #\d \(Bi3\) edge P\d\.[ab] has L = 65 mm"):
        asm.with_unit(0, bad).check()


def test_column_bi2_uses_chain_joints():
    c = build_assembly("column_bi2")
    chains = [J for J in c.joints if J.kind != "local"]
    assert len(chains) == 4
    for J in chains:
        assert len(J.a) == 1 and len(J.b) == 2      # one 130 mm Bi2 edge on two 65 mm edges
    assert c.meta["L_upper"] == c.meta["L_lower"] == 520.0


def test_metasurface_rules_and_surface_I():
    P = np.zeros((3, 5), int)
    P[1, 1:4] = 1                        # one 1 x 3 half-column
    m = metasurface(P).mesh(h=13.0)
    chi, mx = euler_and_manifold(m)
    assert chi == 1 and mx == 2
    K = np.degrees(2 * math.pi - angle_sums(m))
    inner = np.setdiff1d(np.arange(m.n_vertices), boundary_vertices(m.faces))
    vals = dict(zip(*np.unique(np.round(K[inner][np.abs(K[inner]) > 1e-9], 9), return_counts=True)))
    assert {float(k): int(v) for k, v in vals.items()} == {90.0: 4, -90.0: 4}
    with pytest.raises(GeometryError, match=r"pattern: the half-column group at row 0, "
                                            r"column 0 is not a rectangle"):
        metasurface([[1, 1], [1, 0]])
    with pytest.raises(GeometryError, match="touch at a corner"):
        metasurface([[1, 0], [0, 1]])
    s1 = build_assembly("surface_I")
    counts = s1.summary()["unit_counts"]
    assert counts == {"Bi3": 64, "Bi4": 81 - 16}
    assert len(s1.meta["half_columns"]) == 16


def test_unknown_assembly_name():
    with pytest.raises(InputError, match=r"assembly: unknown value 'colum8' \(did you mean "
                                         r"'column8'\?\)"):
        assembly_mesh("colum8")
    assert "surface_I" in ASSEMBLY_NAMES


def test_n5b8_assembly_and_smoothed_start():
    m = assembly_mesh("half_column", h=13.0, element="n5b8")
    P = m.meta["n5b8"]
    assert m.n_faces == 4 * len(P["panels"])
    chi, mx = euler_and_manifold(m)
    assert chi == 1 and mx == 2
    # every panel centre is the apex of its four triangles
    np.testing.assert_array_equal(m.faces[:, 2].reshape(-1, 4), np.repeat(P["panel_centres"][:, None], 4, 1))
    # the rotated column does not meet exactly at its mid loop: smoothing spreads the
    # joint's correction into the units (lower strain than plain averaging), metric unchanged
    raw = assembly_mesh("column8_rot45", h=13.0, smooth_start=False)
    smooth = assembly_mesh("column8_rot45", h=13.0)
    assert raw.meta["start_joint_gap"] > 1.0
    assert smooth.meta["start_max_strain"] < 0.6 * raw.meta["start_max_strain"]
    np.testing.assert_array_equal(raw.face_uv, smooth.face_uv)
    np.testing.assert_array_equal(raw.faces, smooth.faces)


def test_elbow_is_two_half_columns_two_bi5_and_one_bi4():
    from wovenscan.geometry.assembly import elbow

    e = build_assembly("elbow")
    assert e.summary()["unit_counts"] == {"Bi3": 8, "Bi5": 2, "Bi4": 1}
    labels = [u.label for u in e.units]
    assert labels.count("half-column z") == labels.count("half-column x") == 4
    arm = build_assembly("arm")
    assert arm.summary()["unit_counts"] == {"Bi3": 4, "Bi5": 2, "Bi4": 1}
    # the arm's free boundary is the removed cap's loop: 8 edges, 4 * 130 mm
    m = assembly_mesh("arm", h=13.0)
    bv = boundary_vertices(m.faces)
    assert np.allclose(m.vertices[bv, 2], 3 * 65.0)
    poly = elbow(reading="polycube")
    assert poly.summary()["unit_counts"] == {"Bi3": 10, "Bi4": 4, "Bi5": 2}
