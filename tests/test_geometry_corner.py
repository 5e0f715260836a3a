"""Bi_n corners: compatibility, development metric, meshes, embeddings."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wovenscan.errors import CompatibilityError, GeometryError, InputError
from wovenscan.geometry import (
    REGION_GAP, REGION_OVERLAP, REGION_SINGLE, Corner, RibbonGroup, corner_mesh,
    corner_quad_mesh, solve_compatibility, uv_areas,
)

ANGLE_ATOL = 1e-12          # rad: angle sums of an exact development
AREA_RTOL = 1e-12


def corner_angles(sheet) -> np.ndarray:
    """(m, 3) interior angles of every face from its development coordinates."""
    uv = sheet.face_uv
    out = np.empty((len(uv), 3))
    for c in range(3):
        a = uv[:, (c + 1) % 3] - uv[:, c]
        b = uv[:, (c + 2) % 3] - uv[:, c]
        out[:, c] = np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.sum(a * b, axis=1))
    return out


def angle_sums(sheet) -> np.ndarray:
    ang = corner_angles(sheet)
    s = np.zeros(sheet.n_vertices)
    np.add.at(s, sheet.faces.ravel(), ang.ravel())
    return s


def boundary_vertices(faces) -> np.ndarray:
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    u, cnt = np.unique(e, axis=0, return_counts=True)
    return np.unique(u[cnt == 1])


def edges_with_lengths(sheet):
    """Every face edge with its 3D and rest (face_uv) length."""
    f, uv, X = sheet.faces, sheet.face_uv, sheet.vertices
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    rest = np.concatenate([np.linalg.norm(uv[:, 1] - uv[:, 0], axis=1),
                           np.linalg.norm(uv[:, 2] - uv[:, 1], axis=1),
                           np.linalg.norm(uv[:, 0] - uv[:, 2], axis=1)])
    return e, np.linalg.norm(X[e[:, 0]] - X[e[:, 1]], axis=1), rest


# ------------------------------------------------------------------ compatibility
def test_compatibility_fills_from_the_other_side_of_each_seam():
    sol = solve_compatibility(3, [[70.0, None], [None, None], [None, 50.0]])
    # seam S1: L11 = 70 -> L22 = 70; seam S2: nothing -> default 65; S3: L32? given L3,2=50
    # L_{3,2} = 50 is on seam S2 (L_{2,1} = L_{3,2})
    assert np.allclose(sol.lengths, [[70, 65], [50, 70], [65, 50]])
    assert sol.source.tolist() == [["given", "default"], ["seam", "seam"], ["default", "given"]]


def test_compatibility_conflict_names_the_seam_exactly():
    L = [[65, 65], [65, 60], [65, 65]]
    with pytest.raises(CompatibilityError) as exc:
        solve_compatibility(3, L)
    assert str(exc.value) == (
        "patch_lengths: incompatible seam of Bi3: S1 (P1-P2): L_{1,1} = 65 mm but "
        "L_{2,2} = 60 mm (the compatibility condition needs L_{i,1} = L_{i+1,2})")


def test_compatibility_names_every_conflicting_seam_and_the_wraparound():
    L = [[64, 64], [65, 65], [65, 65], [66, 65]]
    with pytest.raises(CompatibilityError, match=r"seams of Bi4: S1 .*; S4 \(P4-P1\): "
                                                 r"L_\{4,1\} = 66 mm but L_\{1,2\} = 64 mm"):
        solve_compatibility(4, L)


def test_compatibility_never_adjusts_and_underdetermined_without_default():
    with pytest.raises(CompatibilityError, match="underdetermined: no length given for "
                                                 r"seam\(s\) S2 \(L_\{2,1\} = L_\{3,2\}\)"):
        solve_compatibility(3, {(1, 1): 60, (3, 1): 60}, default=None)
    # a relative mismatch below the tolerance is accepted, a larger one is not
    solve_compatibility(2, [[65, 65], [65, 65 * (1 + 1e-12)]])
    with pytest.raises(CompatibilityError):
        solve_compatibility(2, [[65, 65], [65, 65.001]])


def test_bad_n_and_lengths_have_clear_messages():
    with pytest.raises(InputError, match=r"n: a Bi_n corner needs 2 <= n <= 8 patches, got 9"):
        Corner.build(9)
    with pytest.raises(InputError, match=r"patch_lengths: expected shape \(3, 2\)"):
        solve_compatibility(3, [[1, 2]])
    with pytest.raises(InputError, match=r"L_\{2,1\} must be a finite positive length"):
        solve_compatibility(3, [[1, 1], [-1, 1], [1, 1]])


def test_ribbons_that_do_not_fit_their_seam_are_reported():
    with pytest.raises(GeometryError, match=r"ribbons: group 1 \(5 x 14 mm, gap 0 mm, span 70 mm\)"
                                            r" does not fit seam S1 \(P1-P2\) of length 65 mm"):
        Corner.build(3, ribbons=RibbonGroup(width=14.0))


def test_corner_defaults_are_the_prototype():
    c = Corner.build(3)
    assert np.all(c.lengths == 65.0) and c.lbar == 65.0
    assert all(g.count == 5 and g.width == 13.0 and g.thickness == 0.1905 for g in c.groups)
    assert c.shell_thickness == 0.1905
    assert Corner.build(3, woven=False).shell_thickness == pytest.approx(0.381)


# ------------------------------------------------------------------ development metric
@pytest.mark.parametrize("n", range(2, 9))
def test_centre_angle_sum_and_gaussian_curvature(n):
    s = corner_mesh(n, h=6.5)
    sums = angle_sums(s)
    assert abs(sums[s.centre] - n * math.pi / 2) < ANGLE_ATOL
    defect = 2 * math.pi - sums
    assert abs(defect[s.centre] - (2 * math.pi - n * math.pi / 2)) < ANGLE_ATOL
    interior = np.setdiff1d(np.arange(s.n_vertices), np.append(boundary_vertices(s.faces), s.centre))
    assert len(interior) > 0
    assert np.abs(defect[interior]).max() < ANGLE_ATOL


@pytest.mark.parametrize("n", [2, 3, 5, 8])
def test_unequal_patches_keep_exact_metric_and_areas(n):
    rng = np.random.default_rng(n)
    seams = rng.uniform(40.0, 90.0, n)
    lengths = np.stack([seams, np.roll(seams, 1)], axis=1)
    ribbons = [RibbonGroup(count=4, width=L / 5, gap=L / 20) for L in seams]
    s = corner_mesh(n, h=4.0, patch_lengths=lengths, ribbons=ribbons)
    sums = angle_sums(s)
    assert abs(sums[0] - n * math.pi / 2) < ANGLE_ATOL
    area = uv_areas(s.face_uv)
    assert area.min() > 0
    patch_area = lengths[:, 0] * lengths[:, 1]
    per_patch = np.bincount(s.face_patch, weights=area, minlength=n)
    np.testing.assert_allclose(per_patch, patch_area, rtol=AREA_RTOL)
    # region areas against the closed form: ribbons cover 4 * L/5 of each side
    cov_u = 4 * seams / 5            # seam s covered by group s
    for p in range(n):
        a, b = lengths[p]
        cu, cv = cov_u[p], cov_u[(p - 1) % n]      # along u (group p), along v (group p-1)
        sel = s.face_patch == p
        reg = s.face_region[sel]
        ar = area[sel]
        assert ar[reg == REGION_OVERLAP].sum() == pytest.approx(cu * cv, rel=1e-12)
        assert ar[reg == REGION_SINGLE].sum() == pytest.approx(cu * b + cv * a - 2 * cu * cv, rel=1e-12)
        assert ar[reg == REGION_GAP].sum() == pytest.approx((a - cu) * (b - cv), rel=1e-12)
    m = s.meta["region_areas"]
    assert m["overlap"] + m["single"] + m["gap"] == pytest.approx(patch_area.sum(), rel=1e-12)


def test_seams_are_shared_and_centre_is_shared_by_all_patches():
    n = 5
    s = corner_mesh(n, h=5.0)
    for p in range(n):
        assert np.any(s.faces[s.face_patch == p] == s.centre)
    # a vertex on seam s appears in faces of patches s and s+1, at the same distance from
    # the centre measured in both patch frames
    for sidx, verts in enumerate(s.meta["seam_vertices"]):
        for p, col in ((sidx, (0, 1)), ((sidx + 1) % n, (1, 0))):
            sel = s.face_patch == p
            f, uv = s.faces[sel].ravel(), s.face_uv[sel].reshape(-1, 2)
            on = np.isin(f, verts)
            got = dict(zip(f[on], uv[on, col[0]]))
            assert np.allclose(uv[on, col[1]], 0.0)
            dist = np.array([got[v] for v in verts[1:]])
            assert np.all(np.diff(dist) > 0)            # ordered outwards from the centre
    # every interior edge has exactly two faces: a manifold disk (Euler characteristic 1)
    e = np.sort(np.concatenate([s.faces[:, [0, 1]], s.faces[:, [1, 2]], s.faces[:, [2, 0]]]), axis=1)
    ue, cnt = np.unique(e, axis=0, return_counts=True)
    assert set(cnt.tolist()) <= {1, 2}
    assert s.n_vertices - len(ue) + s.n_faces == 1


def test_shared_edges_agree_in_length_from_both_patches():
    s = corner_mesh(3, h=3.0)
    e, _, rest = edges_with_lengths(s)
    key = np.sort(e, axis=1)
    order = np.lexsort(key.T[::-1])
    k, r = key[order], rest[order]
    same = np.all(k[1:] == k[:-1], axis=1)
    assert same.sum() > 0
    np.testing.assert_allclose(r[1:][same], r[:-1][same], rtol=1e-14)


@pytest.mark.parametrize("n", [3, 6])
def test_refinement_keeps_topology_and_halves_h(n):
    coarse = corner_mesh(n, h=6.5)
    fine = corner_mesh(n, h=3.25)

    def euler(s):
        e = np.unique(np.sort(np.concatenate([s.faces[:, [0, 1]], s.faces[:, [1, 2]],
                                              s.faces[:, [2, 0]]]), axis=1), axis=0)
        return s.n_vertices - len(e) + s.n_faces

    assert euler(coarse) == euler(fine) == 1
    _, _, rc = edges_with_lengths(coarse)
    _, _, rf = edges_with_lengths(fine)
    # grid edges (the shortest edges) halve exactly; faces x4
    assert rf.min() == pytest.approx(rc.min() / 2, rel=1e-12)
    assert rf.max() == pytest.approx(rc.max() / 2, rel=1e-12)
    assert fine.n_faces == 4 * coarse.n_faces


# ------------------------------------------------------------------ embeddings
@pytest.mark.parametrize("n", [2, 3])
def test_cone_embedding_is_the_isometric_cone(n):
    s = corner_mesh(n, h=5.0)
    X = s.vertices
    r, theta = s.meta["vertex_r"], s.meta["vertex_theta"]
    Theta = n * math.pi / 2
    # independent inverse: distance to the apex is r, the cone's half-angle has
    # sin(beta) = Theta / (2 pi), and the azimuth is theta scaled by 2 pi / Theta
    np.testing.assert_allclose(np.linalg.norm(X, axis=1), r, rtol=1e-13, atol=1e-13)
    rho = np.hypot(X[:, 0], X[:, 1])
    np.testing.assert_allclose(rho, r * Theta / (2 * math.pi), rtol=1e-13, atol=1e-12)
    assert np.all(X[:, 2] <= 1e-12)
    phi = np.mod(np.arctan2(X[:, 1], X[:, 0]), 2 * math.pi)
    ok = r > 0
    dphi = np.angle(np.exp(1j * (phi[ok] - theta[ok] * 2 * math.pi / Theta)))
    assert np.abs(dphi).max() < 1e-12
    # radial mesh edges (seams, diagonals through the centre) keep their rest length
    e, l3, rest = edges_with_lengths(s)
    radial = np.any(e == s.centre, axis=1)
    np.testing.assert_allclose(l3[radial], rest[radial], rtol=1e-12)
    # chords are never longer than the rest length (the cone is developable: geodesic
    # distance = rest distance >= chord)
    assert np.all(l3 <= rest * (1 + 1e-12))


def test_cone_chord_error_converges_away_from_the_apex():
    errs = []
    for h in (1.625, 0.8125):
        s = corner_mesh(3, h=h)
        e, l3, rest = edges_with_lengths(s)
        far = np.min(np.array(s.meta["vertex_r"])[e], axis=1) > 40.0
        errs.append(np.abs(l3[far] / rest[far] - 1).max())
    assert errs[0] < 1e-3
    assert errs[0] / errs[1] > 3.5   # O(h^2)


@pytest.mark.parametrize("n", [3, 4, 5, 6])
def test_folded_embedding_is_exactly_isometric(n):
    for element in ("tri", "n5b8"):
        s = corner_mesh(n, h=5.0, embedding="folded", element=element)
        _, l3, rest = edges_with_lengths(s)
        np.testing.assert_allclose(l3, rest, rtol=1e-12)


def test_flat_bi4_is_isometric_and_saddle_is_wavy_and_seeded():
    s = corner_mesh(4, h=5.0)
    _, l3, rest = edges_with_lengths(s)
    np.testing.assert_allclose(l3, rest, rtol=1e-12)
    assert np.abs(s.vertices[:, 2]).max() == 0.0
    s5 = corner_mesh(5, h=5.0)
    r = np.array(s5.meta["vertex_r"])
    np.testing.assert_allclose(np.linalg.norm(s5.vertices, axis=1), r, rtol=1e-13, atol=1e-13)
    assert np.ptp(s5.vertices[:, 2]) > 0.5 * s5.lbar
    assert np.array_equal(corner_mesh(5, h=5.0, seed=3).vertices, corner_mesh(5, h=5.0, seed=3).vertices)
    assert not np.allclose(corner_mesh(5, h=5.0, seed=3).vertices, s5.vertices)
    with pytest.raises(GeometryError, match=r"embedding: 'cone' needs n < 4"):
        corner_mesh(5, embedding="cone")


@pytest.mark.filterwarnings("ignore::scipy.integrate.IntegrationWarning")
@pytest.mark.parametrize("n,k", [(5, 2), (6, 2), (7, 3), (8, 3), (6, 3)])
def test_saddle_curve_has_the_sector_angle(n, k):
    """The saddle is a cone over a spherical curve of length n*pi/2: check the curve's
    length independently with scipy's adaptive quadrature and the arc-length map at
    vertices against that quadrature."""
    from scipy.integrate import quad

    from wovenscan.geometry.embed import cone_curve

    c = cone_curve(n, saddle_k=k, amplitude=0.1, seed=1)
    opts = dict(limit=1000, epsabs=1e-14, epsrel=1e-14)
    length, _ = quad(lambda p: float(c.speed(np.array(p))), 0, 2 * math.pi, **opts)
    assert length == pytest.approx(n * math.pi / 2, rel=1e-11)
    th = np.array([0.3, 2.0, n * math.pi / 2 - 0.1])
    phi = c.phi_of_theta(th)
    for t, p in zip(th, phi):
        got, _ = quad(lambda q: float(c.speed(np.array(q))), 0, p, **opts)
        assert got == pytest.approx(t, abs=1e-11)


# ------------------------------------------------------------------ tags, n5b8
def test_dense_woven_mesh_tags_and_pins():
    s = corner_mesh(3, h=6.5)
    assert np.all(s.face_region == REGION_OVERLAP)
    # 4 lines between 5 ribbons, in both directions, in 3 patches, each 65 mm long
    rest = np.linalg.norm(s.vertices[s.ribbon_line_edges[:, 0]] - s.vertices[s.ribbon_line_edges[:, 1]], axis=1)
    uvlen = {}
    for f, uv in zip(s.faces, s.face_uv):
        for a in range(3):
            uvlen[tuple(sorted((f[a], f[(a + 1) % 3])))] = np.linalg.norm(uv[a] - uv[(a + 1) % 3])
    total = sum(uvlen[tuple(e)] for e in s.ribbon_line_edges.tolist())
    assert total == pytest.approx(3 * 2 * 4 * 65.0, rel=1e-12)
    assert rest.shape[0] == len(s.ribbon_line_edges)
    # split pins: the external crossings, 2*5-1 per patch
    assert len(s.pins) == 3 * 9
    cont = corner_mesh(3, h=6.5, woven=False)
    assert not cont.woven and len(cont.pins) == 0 and len(cont.ribbon_line_edges) == 0
    assert np.array_equal(cont.faces, s.faces)
    extra = corner_mesh(3, h=6.5, extra_pins=4, seed=1)
    assert len(extra.pins) == 3 * 13 and np.isin(s.pins, extra.pins).all()
    with pytest.raises(InputError, match="extra_pins: 17 extra pins per patch requested but "
                                         "patch P1 has only 16 internal crossings"):
        corner_mesh(3, h=6.5, extra_pins=17)


def test_n5b8_panels():
    s = corner_quad_mesh(3, h=6.5)
    tri = corner_mesh(3, h=6.5)
    P = s.meta["n5b8"]
    assert len(P["panels"]) == tri.n_faces // 2
    assert s.n_faces == 4 * len(P["panels"])
    assert s.n_vertices == tri.n_vertices + len(P["panels"])
    np.testing.assert_allclose(uv_areas(s.face_uv).sum(), 3 * 65.0 ** 2, rtol=1e-12)
    assert abs(angle_sums(s)[0] - 3 * math.pi / 2) < ANGLE_ATOL
    # centre nodes sit at the panel centroids in the development
    cu = s.face_uv[2::4, 2]
    np.testing.assert_allclose(cu, P["panel_uv"][::1].mean(axis=1)[:, :][np.arange(len(cu))], atol=0)


def test_inputs_are_not_mutated_and_errors_name_parameters():
    L = np.full((3, 2), 65.0)
    L0 = L.copy()
    corner_mesh(3, patch_lengths=L, h=10)
    assert np.array_equal(L, L0)
    with pytest.raises(InputError, match=r"h: must be a finite positive number, got -1"):
        corner_mesh(3, h=-1)
    with pytest.raises(InputError, match=r"element: unknown value 'n5b9' \(did you mean 'n5b8'\?\)"):
        corner_mesh(3, element="n5b9")


@pytest.mark.parametrize("kind", ["corner3", "corner5", "assembly"])
def test_uniform_refine_halves_every_edge_and_keeps_everything_exact(kind):
    from wovenscan.geometry import assembly_mesh, refine

    s = {"corner3": lambda: corner_mesh(3, h=6.5),
         "corner5": lambda: corner_mesh(5, h=6.5, embedding="folded"),
         "assembly": lambda: assembly_mesh("half_column", h=13.0)}[kind]()
    r = refine(s)

    def euler(m):
        e = np.unique(np.sort(np.concatenate([m.faces[:, [0, 1]], m.faces[:, [1, 2]],
                                              m.faces[:, [2, 0]]]), axis=1), axis=0)
        return m.n_vertices - len(e) + m.n_faces

    assert euler(r) == euler(s) and r.n_faces == 4 * s.n_faces
    _, _, rest0 = edges_with_lengths(s)
    _, _, rest1 = edges_with_lengths(r)
    assert sorted(set(np.round(rest1, 9))) == sorted(set(np.round(rest0 / 2, 9)))
    assert uv_areas(r.face_uv).sum() == pytest.approx(uv_areas(s.face_uv).sum(), rel=1e-13)
    sums = angle_sums(r)
    if s.centre >= 0:
        assert sums[r.centre] == pytest.approx(angle_sums(s)[s.centre], abs=ANGLE_ATOL)
    # ribbon-line edges: twice as many, half as long, on the same lines
    assert len(r.ribbon_line_edges) == 2 * len(s.ribbon_line_edges)
    if kind != "corner3":   # folded starts stay exactly isometric after refinement
        _, l3, rest = edges_with_lengths(r)
        np.testing.assert_allclose(l3, rest, rtol=1e-12)
    else:                   # new vertices sit on the cone: |x| = r
        np.testing.assert_allclose(np.linalg.norm(r.vertices, axis=1), r.meta["vertex_r"],
                                   rtol=1e-13, atol=1e-13)


def test_compatibility_solver_properties():
    """Random partial specifications: the solution satisfies every seam, keeps every given
    value, fills the rest from the other side of its seam or the default, and a changed
    value on one side of a fully given seam is always reported with that seam's name."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    @settings(max_examples=30, deadline=None, derandomize=True)
    @given(n=st.integers(2, 8), data=st.data())
    def check(n, data):
        seams = data.draw(st.lists(st.floats(10, 200), min_size=n, max_size=n))
        full = np.stack([seams, np.roll(seams, 1)], axis=1)
        mask = np.array(data.draw(st.lists(st.booleans(), min_size=2 * n, max_size=2 * n))).reshape(n, 2)
        given_L = np.where(mask, full, np.nan)
        sol = solve_compatibility(n, given_L, default=77.0)
        L = sol.lengths
        np.testing.assert_array_equal(L[:, 0], np.roll(L[:, 1], -1))
        np.testing.assert_array_equal(L[mask], full[mask])
        for s in range(n):
            known = mask[s, 0] or mask[(s + 1) % n, 1]
            assert L[s, 0] == (full[s, 0] if known else 77.0)
        s = data.draw(st.integers(0, n - 1))
        bad = full.copy()
        bad[s, 0] *= 1.01
        with pytest.raises(CompatibilityError, match=rf"S{s + 1} \(P{s + 1}-P{(s + 1) % n + 1}\)"):
            solve_compatibility(n, bad)

    check()


def test_manifest_ribbons_object_is_accepted():
    from wovenscan.io import Ribbons

    c = Corner.build(3, ribbons=Ribbons(count=4, width=15.0, thickness=0.2, gap=1.0))
    assert all(g.count == 4 and g.width == 15.0 and g.gap == 1.0 and g.thickness == 0.2
               for g in c.groups)
    s = corner_mesh(3, h=5.0, ribbons={"count": 4, "width": 15.0, "gap": 1.0})
    assert s.meta["ribbon_groups"][0]["width"] == 15.0
    with pytest.raises(InputError, match=r"ribbons: unknown key\(s\) 'colour'"):
        corner_mesh(3, ribbons={"colour": "red"})
