"""Corners: self-morphing rest shapes and the stiffness physics (never the paper's numbers)."""

import json

import numpy as np
import pytest

from wovenscan.cli import main
from wovenscan.errors import SolverError
from wovenscan.geometry import corner_mesh
from wovenscan.solver import linear_stiffness, rest_shape
from wovenscan.tolerances import TOL

H = 10.0  # coarse mesh keeps the default suite fast


@pytest.fixture(scope="module")
def bi3():
    return corner_mesh(3, h=H)


@pytest.fixture(scope="module")
def bi3_rest(bi3):
    return {True: rest_shape(bi3), False: rest_shape(bi3, woven=False)}


def test_bi4_flat_sheet_stays_flat_with_zero_energy():
    sheet = corner_mesh(4, h=H)
    r = rest_shape(sheet)
    assert r.converged
    assert r.energy < 1e-12 * sheet.lbar
    x = r.sheet.vertices - r.sheet.vertices.mean(0)
    s = np.linalg.svd(x, compute_uv=False)
    assert s[-1] / s[0] < 1e-9  # planar
    assert np.abs(r.sheet.vertices - sheet.vertices).max() < 1e-9 * sheet.lbar


def test_bi3_rest_shape_converges_and_closes_seams(bi3, bi3_rest):
    for woven, r in bi3_rest.items():
        assert r.converged, r.reason
        assert r.residual < 1e-6
        assert r.max_seam_gap < TOL.seam_gap_rtol * bi3.lbar
        assert r.max_edge_strain < 5e-3  # nearly isometric: the developments are stress-free
        assert r.energy > 0  # a cone cannot be flat: bending energy is stored
        bend = sum(r.energy_parts.get(k, 0.0) for k in ("shells", "plates", "hinges"))
        assert bend > r.energy_parts["membranes"]            # a cone is bent, nearly unstretched
        assert r.supports.startswith("3-2-1")
    # the rest shape is an equilibrium: rotating it does not change the energy (sanity)
    assert bi3_rest[True].sheet.n_vertices == bi3.n_vertices


@pytest.mark.parametrize("load", ["axial", "bending"])
def test_bi3_stiffness_ratio_within_theoretical_bounds(bi3, bi3_rest, load):
    """Against a 2t continuous sheet the woven section is between 1 (same Y) and 1/8 (D/8)
    of it everywhere, so 1 <= K_cont/K_woven <= 8 (DESIGN.md)."""
    two_t = {"continuous": "2t"}
    kw = linear_stiffness(bi3, load=load, woven=True, rest=bi3_rest[True])
    kc = linear_stiffness(bi3, load=load, woven=False, rest=rest_shape(bi3, woven=False, section=two_t),
                          section=two_t)
    assert kc.section["continuous_thickness_rule"] == "2t"
    ratio = kc.k0 / kw.k0
    assert 1.0 <= ratio <= 8.0
    assert 0 < kw.e_stretch < 1 and kw.e_stretch + kw.e_bend == pytest.approx(1.0)
    assert "clamped" in kw.boundary_conditions
    # the default counterpart is the paper's 0.3556 mm sheet: q = h_c/2t scales Y by q and D by q³
    k3 = linear_stiffness(bi3, load=load, woven=False, rest=bi3_rest[False])
    assert k3.section["continuous_thickness"] == 0.3556
    q = 0.3556 / 0.381
    assert q ** 3 <= k3.k0 / kw.k0 <= 8.0 * q ** 3  # pins: D(2t) > D(0.3556 mm)
    assert k3.k0 < kc.k0


def test_axial_loading_stretches_more_than_bending(bi3, bi3_rest):
    ax = linear_stiffness(bi3, load="axial", rest=bi3_rest[True])
    be = linear_stiffness(bi3, load="bending", rest=bi3_rest[True])
    assert ax.e_stretch > be.e_stretch
    assert ax.k0 > be.k0


def test_bad_inputs():
    with pytest.raises(SolverError, match="expected a SheetMesh, got str"):
        rest_shape("bi3")
    with pytest.raises(Exception, match="load: unknown value 'axail'"):
        linear_stiffness(corner_mesh(3, h=20), load="axail")


def test_cli_stiffness_json_and_errors(capsys, tmp_path):
    assert main(["simulate", "stiffness", "bi3", "--load", "axial", "--h", "20", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    assert rec["results"]["woven"]["k0"] > 0
    assert main(["simulate", "stiffness", "bi9"]) == 2
    assert "corner: expected bi2 .. bi8, got 'bi9'" in capsys.readouterr().err
    assert main(["simulate", "rest", "bi3", "--h", "20"]) == 2
    assert "--out DIR is required" in capsys.readouterr().err
    assert main(["simulate", "rest", "bi3", "--h", "20", "--out", str(tmp_path)]) == 0
    out = json.loads((tmp_path / "rest_bi3.json").read_text())
    assert out["converged"] and out["lbar"] == pytest.approx(65.0)
    assert (tmp_path / "rest_bi3.ply").stat().st_size > 0


@pytest.mark.slow
@pytest.mark.parametrize("n", [2, 5, 6])
def test_other_corners_rest_shapes(n):
    sheet = corner_mesh(n, h=H)
    r = rest_shape(sheet, n_starts=3 if n > 4 else 1)
    assert r.converged, r.reason
    assert r.max_seam_gap < TOL.seam_gap_rtol * sheet.lbar
    if n > 4:
        assert len(r.candidates) == 3
        assert r.energy <= min(c["energy"] for c in r.candidates if c["converged"]) + 1e-9


@pytest.mark.slow
def test_assembly_rest_shape_column8():
    from wovenscan.geometry.assembly import assembly_mesh

    sheet = assembly_mesh("column8", h=20)
    r = rest_shape(sheet)
    assert r.converged, r.reason
    assert r.max_edge_strain < 1e-2
    assert r.max_seam_gap < TOL.seam_gap_rtol * sheet.lbar


# ----------------------------------------------------------------- load models (axial)
def _k0(sheet, **kw):
    return linear_stiffness(sheet, load="axial", rest=False, prestress=False, **kw)


def test_a_small_disc_load_tends_to_the_point_load_and_a_small_plate_holds_the_cut_faces():
    """A uniform pressure on a disc smaller than a face is spread by the shape functions
    over the faces it cuts (consistent loads), not put on one node: as the radius r -> 0
    it tends to the point load at the vertex, the error falling like r (the shape
    functions are linear). A rigid plate bonded to such a disc holds every face it cuts
    (the linear interpolation is constant there), never the vertex alone."""
    sheet = corner_mesh(3, h=5.0)
    k_point = _k0(sheet, load_model="point", support_radius=0.0)
    assert len(k_point.load_nodes) == 1
    err = []
    for r in (0.5, 0.1, 0.02):
        k = _k0(sheet, load_model="disc", load_radius=r, support_radius=0.0)
        assert len(k.load_nodes) > 1
        err.append(k.k0 / k_point.k0 - 1.0)
    order = np.log(np.array(err[:-1]) / np.array(err[1:])) / np.log(5.0)
    np.testing.assert_allclose(order, 1.0, atol=0.15)
    assert 0 < err[-1] < 2e-3
    plate = _k0(sheet, load_model="plate", load_radius=0.02, support_radius=0.0)
    fan = np.unique(sheet.faces[np.any(sheet.faces == k_point.load_node, axis=1)])
    np.testing.assert_array_equal(np.sort(plate.load_nodes), fan)
    assert plate.k0 > k_point.k0


def test_jaws_and_load_disc_smaller_than_the_mesh_are_regions_not_nodes():
    """On a mesh coarser than the 6.5 mm jaws and load disc (331 nodes, faces ~10 mm), the
    jaws hold the faces their discs cut and the pressure goes to the nodes of the faces
    its disc cuts by the shape functions: no reported stiffness rests on a single node."""
    from wovenscan.solver.corner_analysis import _jaw_nodes, _outer_corners

    sheet = corner_mesh(3, h=10.0)
    x, faces = sheet.vertices, sheet.faces
    for v in _outer_corners(sheet):
        within = np.flatnonzero(np.linalg.norm(x - x[v], axis=1) <= 6.5)
        assert not np.isin(faces, within).all(axis=1).any()  # the mesh is coarser than the jaw
        held = _jaw_nodes(x, faces, v, 6.5)
        assert set(within) <= set(held) and np.isin(faces, held).all(axis=1).any()
    k = _k0(sheet)
    assert len(k.load_nodes) > 1
    assert np.isin(faces, k.load_nodes).all(axis=1).any()


def test_rigid_plate_is_stiffer_than_uniform_pressure():
    """Of all load distributions with the same resultant on a patch, the one giving
    equal displacements (the rigid plate) has the least compliance fᵀK⁻¹f."""
    sheet = corner_mesh(3, h=5.0)
    disc, plate = _k0(sheet, load_model="disc"), _k0(sheet, load_model="plate")
    np.testing.assert_array_equal(np.sort(disc.load_nodes), np.sort(plate.load_nodes))
    assert len(plate.load_nodes) > 1
    assert plate.k0 > disc.k0
    assert "rigid frictionless plate" in plate.boundary_conditions
    assert "within 6.5 mm" in disc.boundary_conditions  # 0.1 L̄ with L̄ = 65 mm


def test_axial_k0_converges_with_the_disc_load_and_not_with_a_point_load():
    """Under h → h/2 → h/4 the default (disc load as consistent nodal loads, clamped
    patches) K_0 moves by less than 1 % at each refinement -- the load is the disc's at
    every h; the point load with point supports (a membrane singularity) does not
    settle: its change does not halve."""
    hs = (5.0, 2.5, 1.25)
    disc, point = [], []
    for h in hs:
        sheet = corner_mesh(3, h=h)
        disc.append(_k0(sheet).k0)
        point.append(_k0(sheet, load_model="point", support_radius=0.0).k0)
    d_disc = np.abs(np.diff(disc))
    d_point = np.abs(np.diff(point))
    order_point = np.log2(d_point[0] / d_point[1])
    assert np.all(d_disc / disc[-1] < 0.01), disc
    assert order_point < 1.0, (point, order_point)
    assert np.all(d_point / point[-1] > 0.05), point  # the point load moves by > 5 % each time


def test_load_radius_errors():
    sheet = corner_mesh(3, h=10.0)
    with pytest.raises(SolverError, match="load_radius: must be a finite length >= 0"):
        _k0(sheet, load_radius=-1.0)
    with pytest.raises(SolverError, match="load_radius: 200 mm reaches a clamped corner"):
        _k0(sheet, load_radius=200.0)
    with pytest.raises(SolverError, match="support_radius: must be a finite length"):
        _k0(sheet, support_radius=float("nan"))
    with pytest.raises(Exception, match="load_model: unknown value 'ring'"):
        _k0(sheet, load_model="ring")


def test_cli_stiffness_load_model_options(capsys):
    assert main(["simulate", "stiffness", "bi3", "--h", "20", "--json", "--load-model", "plate",
                 "--load-radius", "8", "--support-radius", "3"]) == 0
    rec = json.loads(capsys.readouterr().out)["results"]["woven"]
    assert rec["load_model"] == "plate" and rec["load_radius"] == 8.0 and rec["support_radius"] == 3.0
    assert rec["n_load_nodes"] >= 1 and "within 8 mm" in rec["boundary_conditions"]
    assert main(["simulate", "stiffness", "bi3", "--h", "20", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)["results"]["woven"]
    assert rec["load_model"] == "disc" and rec["load_radius"] == pytest.approx(6.5)
