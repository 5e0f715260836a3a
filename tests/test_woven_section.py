"""The woven section with physical extent, the material energy split, the ribbon-scale N5B8 model."""

import json

import numpy as np
import pytest

from wovenscan.cli import main
from wovenscan.errors import GeometryError, SolverError
from wovenscan.geometry import corner_mesh
from wovenscan.geometry.corner import Corner
from wovenscan.geometry.refine import refine
from wovenscan.geometry.regions import clip_convex_area, face_region_areas, section_regions
from wovenscan.geometry.ribbons import section_band_areas
from wovenscan.solver import linear_solve, linear_stiffness, make_supports, nodal_load, sheet_model
from wovenscan.solver.model import bending_modulus
from wovenscan.solver.ribbonscale import n5b8_ribbon_model, ribbon_scale_sheet
from wovenscan.solver.sheetmodel import woven_face_D
from wovenscan.solver.testmeshes import rect_sheet

#: areas from clipping agree with the closed forms to round-off (sums of ~1e4 faces)
AREA_RTOL = 1e-10
#: energy shares of an exactly decoupled case (flat sheet): round-off of u^T K u
SPLIT_ATOL = 1e-10


# ------------------------------------------------------------------ exact clipping
def test_clip_area_closed_forms():
    tri = np.array([[[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]]] * 3)
    # x <= 2: area 8 - 2 = 6 (the part x in [2, 4] is a triangle of legs 2)
    half = np.array([[[1.0, 0.0, 2.0]], [[0.0, 1.0, 1.0]], [[-1.0, -1.0, -4.0]]])
    np.testing.assert_allclose(clip_convex_area(tri, half), [6.0, 8.0 - 4.5, 0.0], atol=1e-12)
    # a unit square inside, a square straddling the hypotenuse: 1 and 0.5
    sq = np.array([[[-1, 0, -1], [1, 0, 2], [0, -1, -1], [0, 1, 2]],
                   [[-1, 0, -1.5], [1, 0, 2.5], [0, -1, -1.5], [0, 1, 2.5]]], float)
    np.testing.assert_allclose(clip_convex_area(tri[:2], sq), [1.0, 0.5], atol=1e-12)


@pytest.mark.parametrize("n, h, band, pin", [(3, 6.5, 6.5, 3.0), (3, 2.2, 4.0, 2.5), (5, 3.25, 6.5, 3.0),
                                             (2, 5.0, 3.0, 0.0)])
def test_region_areas_match_the_ribbon_layout(n, h, band, pin):
    """Band and pin areas summed over the faces equal the layout's closed forms, on meshes
    whose lines do and do not fall on the band edges (h = 2.2: cells of 2.17 mm)."""
    sheet = corner_mesh(n, h=h)
    A = face_region_areas(sheet, section_regions(sheet, band, pin))
    ref = section_band_areas(Corner.build(n), band, pin)
    assert A["band"].sum() == pytest.approx(ref["band"].sum(), rel=AREA_RTOL)
    assert A["pin"].sum() == pytest.approx(ref["pin"].sum(), rel=AREA_RTOL)
    np.testing.assert_allclose(A["pin"] + A["band"] + A["rest"], A["area"], rtol=1e-12, atol=1e-12)
    # per patch too
    for p in range(n):
        fs = sheet.face_patch == p
        assert A["band"][fs].sum() == pytest.approx(ref["band"][p], rel=AREA_RTOL)


def test_region_areas_are_mesh_independent_under_refinement():
    """Refined meshes (midpoint subdivision) keep the same region areas: the section no
    longer shrinks with h."""
    s0 = corner_mesh(3, h=6.5)
    s1 = refine(s0)
    a0 = face_region_areas(s0, section_regions(s0, 6.5, 3.0))
    a1 = face_region_areas(s1, section_regions(s1, 6.5, 3.0))
    for key in ("band", "pin"):
        assert a1[key].sum() == pytest.approx(a0[key].sum(), rel=AREA_RTOL)


def test_face_D_is_the_area_weighted_section():
    sheet = corner_mesh(3, h=2.2)
    E, nu, t = 4900.0, 0.38, sheet.thickness
    D, info = woven_face_D(sheet, material={"E": E, "nu": nu})
    ref = section_band_areas(Corner.build(3), info["band_width"], info["pin_radius"])
    D2t, Do, Ds = (float(bending_modulus(E, nu, h)) for h in (2 * t, np.cbrt(2) * t, t))
    total = Corner.build(3).patch_areas().sum()
    expect = D2t * ref["pin"].sum() + Ds * ref["band"].sum() + Do * (total - ref["pin"].sum() - ref["band"].sum())
    A = face_region_areas(sheet, section_regions(sheet, info["band_width"], info["pin_radius"]))["area"]
    assert float(D @ A) == pytest.approx(expect, rel=1e-10)
    assert info["band_width"] == pytest.approx(0.5 * 13.0)  # half a ribbon width by default
    assert D.min() >= Ds * (1 - 1e-12) and D.max() <= D2t * (1 + 1e-12)


def test_section_errors():
    sheet = corner_mesh(3, h=6.5)
    with pytest.raises(GeometryError, match="band_width: 14 mm bands overlap"):
        section_regions(sheet, 14.0, 0.0)
    with pytest.raises(GeometryError, match="pin_radius: 5 mm pins reach"):
        section_regions(sheet, 6.5, 5.0)
    with pytest.raises(SolverError, match="section.kind: unknown section model 'bands'"):
        sheet_model(sheet, section={"kind": "bands"})
    with pytest.raises(SolverError, match="section: unknown key"):
        sheet_model(sheet, section={"width": 1.0})
    with pytest.raises(SolverError, match="section.continuous"):
        sheet_model(sheet, woven=False, section={"continuous": "3t"})


def test_continuous_thickness_default_and_2t():
    sheet = corner_mesh(3, h=10.0)
    m = sheet_model(sheet, woven=False)
    assert m.meta["continuous_thickness"] == 0.3556 and m.meta["continuous_thickness_rule"] == "paper 0.3556 mm"
    m2 = sheet_model(sheet, woven=False, section={"continuous": "2t"})
    assert m2.meta["continuous_thickness"] == pytest.approx(2 * 0.1905)
    # other ribbons: 2t (the measured 0.3556 mm belongs to the paper's Mylar)
    s3 = corner_mesh(3, h=10.0, ribbons={"count": 5, "width": 13.0, "thickness": 0.5})
    assert sheet_model(s3, woven=False).meta["continuous_thickness_rule"] == "2t"


# ------------------------------------------------------------------ energy split
def _flat_plate(nx=12):
    sh = rect_sheet(60.0, 60.0, nx, nx, thickness=0.1905)
    x = sh.vertices
    edge = np.flatnonzero((x[:, 0] < 1e-9) | (x[:, 0] > 60 - 1e-9) | (x[:, 1] < 1e-9) | (x[:, 1] > 60 - 1e-9))
    return sh, sheet_model(sh), x, edge


def test_in_plane_load_on_a_flat_sheet_is_all_stretching():
    sh, mod, x, edge = _flat_plate()
    left = np.flatnonzero(x[:, 0] < 1e-9)
    right = np.flatnonzero(x[:, 0] > 60 - 1e-9)
    sup = make_supports(len(x), clamp=left, fix=[(v, 2) for v in range(len(x))])
    r = linear_solve(mod, sup, nodal_load(len(x), right, [1.0 / len(right), 0.3 / len(right), 0.0]))
    assert r.e_stretch == pytest.approx(1.0, abs=SPLIT_ATOL)
    assert r.e_bend == pytest.approx(0.0, abs=SPLIT_ATOL)
    assert r.energy_prestress == pytest.approx(0.0, abs=SPLIT_ATOL * r.compliance)
    # energy balance: ½fᵀu = ½uᵀK_mat u (no prestress)
    assert r.energy_stretch + r.energy_bend == pytest.approx(0.5 * r.compliance, rel=1e-9)


def test_transverse_load_on_a_flat_plate_is_pure_bending():
    sh, mod, x, edge = _flat_plate()
    mid = int(np.argmin(np.linalg.norm(x - [30.0, 30.0, 0.0], axis=1)))
    sup = make_supports(len(x), fix=[(v, 2) for v in edge] + [(edge[0], 0), (edge[0], 1), (edge[1], 1)])
    r = linear_solve(mod, sup, nodal_load(len(x), [mid], [0, 0, 1e-3]))
    assert r.e_stretch == pytest.approx(0.0, abs=SPLIT_ATOL)
    assert r.e_bend == pytest.approx(1.0, abs=SPLIT_ATOL)


@pytest.fixture(scope="module")
def bi3_prestressed():
    return corner_mesh(3, h=6.5)


@pytest.mark.parametrize("load", ["axial", "bending"])
def test_shares_of_a_prestressed_corner_lie_in_0_1_and_prestress_is_separate(bi3_prestressed, load):
    """The rest state's initial stress is in the tangent but not in the shares; the energy
    balance ½ P δ = E_mat + E_prestress closes."""
    k = linear_stiffness(bi3_prestressed, load=load)
    assert 0.0 <= k.e_stretch <= 1.0 and 0.0 <= k.e_bend <= 1.0
    assert k.e_stretch + k.e_bend == pytest.approx(1.0, abs=1e-14)
    assert k.energy_stretch >= 0 and k.energy_bend >= 0
    assert k.energy_stretch + k.energy_bend + k.energy_prestress == pytest.approx(0.5 * k.P * k.displacement,
                                                                                 rel=1e-8)
    assert k.energy_prestress != 0.0  # the self-morphed corner is prestressed
    k0 = linear_stiffness(bi3_prestressed, load=load, rest=k.rest, prestress=False)
    assert k0.energy_prestress == 0.0
    assert k0.energy_stretch + k0.energy_bend == pytest.approx(0.5 * k0.P * k0.displacement, rel=1e-8)


# ------------------------------------------------------------------ convergence
THREE = {"count": 3, "width": 13.0}


def test_banded_section_converges_under_refinement_and_edges_does_not_hold_its_bands():
    """Flat Bi4 of 39 mm patches (three 13 mm ribbons), clamped within 3.9 mm of its
    corners, transverse load on a 3.9 mm disc at the middle of P1: a stress-free plate, so
    the linear solve alone shows the section's effect. The banded model's K_0 converges
    (successive differences shrink by more than half, and the finest level is within 2 % of
    the geometric-series (Richardson) limit of the three: 1.1 % with the stabilised shell
    triangle, whose differences shrink 5.6x); the edge model's band area shrinks with h, so
    its K_0 drifts to the D/4-everywhere plate."""
    ks = {"regions": [], "edges": []}
    for h in (3.25, 1.625, 0.8125):
        sheet = corner_mesh(4, h=h, patch_lengths=39.0, ribbons=THREE)
        for kind in ks:
            k = linear_stiffness(sheet, load="bending", rest=False, load_model="disc", load_radius=3.9,
                                 support_radius=3.9, section={"kind": kind})
            ks[kind].append(k.k0)
    r = np.array(ks["regions"])
    d = np.abs(np.diff(r))
    assert d[1] < 0.5 * d[0]
    q = d[1] / d[0]
    assert d[1] * q / (1 - q) / r[-1] < 0.02
    # with no bands and no pins the banded section is the D/4 plate; the edge model tends to it
    sheet = corner_mesh(4, h=0.8125, patch_lengths=39.0, ribbons=THREE)
    k_quarter = linear_stiffness(sheet, load="bending", rest=False, load_model="disc", load_radius=3.9,
                                 support_radius=3.9, section={"band_width": 0.0, "pin_radius": 0.0}).k0
    e = np.array(ks["edges"])
    assert abs(e[-1] - k_quarter) < abs(e[0] - k_quarter)
    assert r[-1] < 0.9 * k_quarter  # the bands keep their effect at the finest level


# ------------------------------------------------------------------ ribbon-scale N5B8
def test_ribbon_scale_mesh_has_one_panel_per_crossing_and_no_pins():
    s = ribbon_scale_sheet(3)
    P = s.meta["n5b8"]
    assert len(P["panels"]) == 3 * 5 * 5
    np.testing.assert_allclose(np.ptp(P["panel_uv"][:, :, 0], axis=1), 13.0)
    assert len(s.pins) == 0
    m = n5b8_ribbon_model(s)
    assert m.meta["model"] == "n5b8-ribbon"
    # stress-free in the flat development: the rest lengths are the panel sides and half diagonals
    L = np.sort(np.unique(np.round(m.bars.rest, 9)))
    np.testing.assert_allclose(L, [13.0 / np.sqrt(2), 13.0])
    assert np.all(m.hinges.theta0 == np.pi)


def test_ribbon_scale_fold_and_panel_moduli_follow_the_section():
    """Woven folds (ribbon lines and seams) carry D(t), panels D(∛2 t), bars 2t; the
    continuous model one thickness. MERLIN2's fold stiffness is D/L* in series with a
    (L/t)^(1/3) term, the panel's ∝ D (L/t)^(1/3): ratios follow from the thicknesses."""
    s = ribbon_scale_sheet(3)
    w, c = n5b8_ribbon_model(s, woven=True), n5b8_ribbon_model(s, woven=False, section={"continuous": "2t"})
    np.testing.assert_allclose(w.bars.area / c.bars.area, 1.0)  # both 2t
    fold = w.hinges.kind == 1
    # panel bending: k ∝ t³ · t^(-1/3) = t^(8/3): (∛2 t / 2t)^(8/3)
    np.testing.assert_allclose(w.hinges.k[~fold] / c.hinges.k[~fold], (np.cbrt(2) / 2) ** (8 / 3), rtol=1e-12)
    # folds: D/L* and D (L/t)^(1/3) in series, t vs 2t: between 1/8 and 2^(1/3)/8
    r = w.hinges.k[fold] / c.hinges.k[fold]
    assert np.all(r > 1 / 8 - 1e-12) and np.all(r < np.cbrt(2) / 8 + 1e-12)


def test_cli_n5b8_ribbon_model(capsys):
    rc = main(["simulate", "stiffness", "bi3", "--model", "n5b8-ribbon", "--load", "bending", "--compare",
               "--continuous-thickness", "2t", "--json"])
    assert rc == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["model"] == "n5b8-ribbon"
    cont = rec["results"]["continuous"]
    assert cont["section"]["continuous_thickness_rule"] == "2t"
    assert 1.0 <= rec["k_cont_over_k_woven"] <= 8.0
    for v in rec["results"].values():
        assert 0 <= v["e_stretch"] <= 1 and v["e_stretch"] + v["e_bend"] == pytest.approx(1.0)
    assert main(["simulate", "stiffness", "bi3", "--continuous-thickness", "thick"]) == 2


@pytest.mark.slow
def test_bi3_banded_section_converges_under_refinement():
    """Bi3 self-morphed, h = 3.25, 1.625, 0.8125 mm (about 6 min on 2 shared cores): K_0 of
    the axial and the disc-loaded bending cases converges (each difference under 0.6 of
    the one before; pipelines/results/woven_section_convergence.md has the full table)."""
    ks = {"axial": [], "bending": []}
    for h in (3.25, 1.625, 0.8125):
        sheet = corner_mesh(3, h=h)
        rest = None
        for load in ks:
            kw = {} if load == "axial" else {"load_model": "disc", "support_radius": 6.5}
            k = linear_stiffness(sheet, load=load, rest=rest if rest is not None else True, **kw)
            rest = k.rest
            ks[load].append(k.k0)
    for load, v in ks.items():
        d = np.abs(np.diff(v))
        assert d[1] < 0.6 * d[0], (load, v)


def test_section_picks_the_bending_element_and_records_it():
    from wovenscan.solver.sheetmodel import DEFAULT_BENDING

    sheet = corner_mesh(3, h=20.0)
    assert sheet_model(sheet).meta["bending"] == DEFAULT_BENDING
    m = sheet_model(sheet, section={"bending": "ebst"})
    assert m.meta["bending"] == "ebst" and m.shells is not None and m.plates is None
    assert sheet_model(sheet, section={"kind": "edges"}).meta["bending"] == "plate"
    with pytest.raises(SolverError, match="section.bending"):
        sheet_model(sheet, section={"kind": "edges", "bending": "ebst"})
    with pytest.raises(SolverError, match="unknown bending model"):
        sheet_model(sheet, section={"bending": "dkt"})
    r = linear_stiffness(sheet, load="bending", rest=False, prestress=False, section={"bending": "ebst"})
    assert r.section["bending"] == "ebst" and r.load_model == "disc"
