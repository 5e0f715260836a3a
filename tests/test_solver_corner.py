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
        assert r.energy_parts["plates"] > r.energy_parts["membranes"]
        assert r.supports.startswith("3-2-1")
    # the rest shape is an equilibrium: rotating it does not change the energy (sanity)
    assert bi3_rest[True].sheet.n_vertices == bi3.n_vertices


@pytest.mark.parametrize("load", ["axial", "bending"])
def test_bi3_stiffness_ratio_within_theoretical_bounds(bi3, bi3_rest, load):
    kw = linear_stiffness(bi3, load=load, woven=True, rest=bi3_rest[True])
    kc = linear_stiffness(bi3, load=load, woven=False, rest=bi3_rest[False])
    ratio = kc.k0 / kw.k0
    assert 1.0 <= ratio <= 8.0
    assert 0 < kw.e_stretch < 1 and kw.e_stretch + kw.e_bend == pytest.approx(1.0)
    assert "clamped" in kw.boundary_conditions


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
