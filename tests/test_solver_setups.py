"""Physical test set-ups (bonded rigid plates, line supports, line loads) against closed forms."""

import dataclasses

import numpy as np
import pytest

from wovenscan.errors import SolverError
from wovenscan.solver import sheet_model
from wovenscan.solver.setups import (line_load, line_nodes, plane_nodes, plate_compression,
                                     restrain_rigid_modes, three_point_bending)
from wovenscan.solver.testmeshes import rect_sheet

E, T = 4900.0, 0.1          # MPa, continuous sheet thickness (mm): rect_sheet(thickness=T/2)
L, W = 100.0, 10.0          # strip length and width (mm)
ROUNDOFF = 1e-9             # exact-in-the-discretisation results (patch-test class) hold to this
CLOSED_FORM_RTOL = 0.03     # bending truth at the finest mesh (O(h²) discretisation error)
MESHES = [10, 20, 40, 80]   # cells along the strip


def _strip(nx, nu, *, standing=False):
    sh = rect_sheet(L, W, nx, max(1, nx // 10), thickness=T / 2)
    if standing:  # the strip's length along z (a column on a plate), width along x
        sh = dataclasses.replace(sh, vertices=sh.vertices[:, [1, 2, 0]].copy())
    return sh, sheet_model(sh, material={"E": E, "nu": nu})


@pytest.mark.parametrize("nu", [0.0, 0.38])
@pytest.mark.parametrize("standing", [False, True])
def test_prismatic_strip_between_plates_is_EA_over_L(nu, standing):
    """Bonded frictionless plates leave the lateral contraction free: uniform uniaxial
    stress, so K = E t W / L exactly (linear membrane elements pass this patch test)."""
    sh, mod = _strip(20, nu, standing=standing)
    x = sh.vertices
    axis = 2 if standing else 0
    r = plate_compression(mod, top=plane_nodes(x, axis, L), bottom=plane_nodes(x, axis, 0.0), axis=axis,
                          delta=0.3)
    assert r.k0 == pytest.approx(E * T * W / L, rel=ROUNDOFF)
    assert r.e_stretch == pytest.approx(1.0)
    assert r.imbalance < ROUNDOFF
    assert r.rigid_reaction < ROUNDOFF
    # the flat strip between two plates keeps 4 rigid modes free (2 translations, 2 rotations)
    assert len(r.regions["rigid_restraint"]) == 4
    U = r.linear.u.reshape(-1, 3)
    assert np.allclose(U[r.regions["top"], axis], -0.3)
    # lateral contraction is free: −ν ε across the width
    wa = 0 if standing else 1
    eps = 0.3 / L
    top_edge = np.flatnonzero(x[:, wa] > W - 1e-9)
    bot_edge = np.flatnonzero(x[:, wa] < 1e-9)
    lateral = (U[top_edge, wa].mean() - U[bot_edge, wa].mean()) / W
    assert lateral == pytest.approx(nu * eps, rel=1e-9, abs=1e-15)


def test_three_point_bending_by_lines_converges_to_48EI_over_L3():
    """Simply supported strip (rollers on the end lines), central line load: 48EI/L³
    (ν = 0, no anticlastic ambiguity), O(h²)."""
    errs = []
    ey = [0.0, 1.0, 0.0]
    for nx in MESHES:
        sh, mod = _strip(nx, 0.0)
        x = sh.vertices
        r = three_point_bending(mod, supports=[line_nodes(x, [0, 0, 0], ey), line_nodes(x, [L, 0, 0], ey)],
                                load_nodes=line_nodes(x, [L / 2, 0, 0], ey), normal=2, line_direction=ey)
        errs.append(r.k0 / (48 * E * W * T ** 3 / 12 / L ** 3) - 1.0)
        assert r.e_stretch < 1e-12  # flat sheet, transverse load: pure bending
        assert r.imbalance < 1e-6   # the finest strip is ill-conditioned (slender bending)
        assert r.rigid_reaction < ROUNDOFF
        assert len(r.regions["rigid_restraint"]) == 3  # in-plane: two translations and the spin
    errs = np.array(errs)
    assert abs(errs[-1]) < CLOSED_FORM_RTOL
    assert np.all(np.diff(np.abs(errs)) < 0)
    order = np.polyfit(np.log(L / np.array(MESHES, float)), np.log(np.abs(errs)), 1)[0]
    assert order > 1.8


def test_line_load_lumping_is_exact_for_resultant_and_moment():
    """Uneven node spacing: the lumped loads have the resultant and first moment of a
    uniform line load (∫ q ds = P, ∫ q s ds = P · midpoint)."""
    rng = np.random.default_rng(3)
    s = np.sort(np.concatenate([[0.0, 7.0], rng.uniform(0, 7.0, 9)]))
    x = np.column_stack([s, np.zeros_like(s), np.zeros_like(s)])
    perm = rng.permutation(len(s))  # node order on input does not matter
    f = line_load(x[perm], np.arange(len(s)), [1, 0, 0], [0, 0, -2.5]).reshape(-1, 3)
    xs = x[perm][:, 0]
    assert f[:, 2].sum() == pytest.approx(-2.5, rel=1e-14)
    assert (f[:, 2] * xs).sum() == pytest.approx(-2.5 * 3.5, rel=1e-13)
    assert np.allclose(f[:, :2], 0.0)


def test_rigid_modes_left_free_are_counted():
    x = rect_sheet(L, W, 4, 2).vertices
    n = len(x)
    none = np.zeros((n, 3), bool)
    assert len(restrain_rigid_modes(x, none)) == 6
    three = none.copy()
    three[[0, 4, 14]] = True  # three non-collinear clamped nodes: no rigid mode left
    assert restrain_rigid_modes(x, three) == []
    # a box-like point set between two z-plates: x, y translations and the z spin stay free
    rng = np.random.default_rng(0)
    box = rng.uniform(0, 1, (60, 3))
    box[:20, 2], box[20:40, 2] = 0.0, 1.0
    fz = np.zeros((60, 3), bool)
    fz[:40, 2] = True
    extra = restrain_rigid_modes(box, fz)
    assert len(extra) == 3
    assert all(d in (0, 1) for _, d in extra)


def test_point_regions_are_refused():
    sh, mod = _strip(10, 0.0)
    x = sh.vertices
    with pytest.raises(SolverError, match="region"):
        plate_compression(mod, top=[int(np.argmax(x[:, 0]))], bottom=plane_nodes(x, 0, 0.0), axis=0)
    ey = [0.0, 1.0, 0.0]
    with pytest.raises(SolverError, match="two nodes"):
        line_load(x, [3], ey, [0, 0, -1])
    with pytest.raises(SolverError, match="touches"):
        three_point_bending(mod, supports=[line_nodes(x, [0, 0, 0], ey), line_nodes(x, [L, 0, 0], ey)],
                            load_nodes=line_nodes(x, [0, 0, 0], ey), normal=2, line_direction=ey)
    with pytest.raises(SolverError, match="axis"):
        plane_nodes(x, 3, 0.0)


# ------------------------------------------------------------------- disc regions
def _flat(n, *, jitter=0.0):
    """Flat 100 mm square sheet, n cells a side, optionally with interior nodes moved."""
    sh = rect_sheet(100.0, 100.0, n, n, thickness=T / 2)
    x = sh.vertices - np.array([50.0, 50.0, 0.0])
    if jitter:
        rng = np.random.default_rng(7)
        inner = np.all(np.abs(x[:, :2]) < 50.0 - 1e-9, axis=1)
        x[inner, :2] += rng.uniform(-jitter, jitter, (inner.sum(), 2)) * 100.0 / n
    return x, sh.faces


@pytest.mark.parametrize("n, jitter", [(10, 0.0), (40, 0.0), (40, 0.3)])
@pytest.mark.parametrize("radius", [6.5, 0.4])
def test_disc_load_weights_integrate_the_disc(n, jitter, radius):
    """The consistent weights are the shape functions integrated over the disc: their sum
    is its area pi r^2 and, as sum_i N_i x_i = x, their first moment its centroid -- also
    for a disc smaller than a face (n = 10: 10 mm faces, r = 0.4 mm) and off a node."""
    from wovenscan.solver.setups import DISC_QUADRATURE_PER_RADIUS, disc_load_weights

    x, faces = _flat(n, jitter=jitter)
    for centre in (np.zeros(3), np.array([0.31, -0.17, 0.0]) * radius):
        nodes, w = disc_load_weights(x, faces, centre, radius)
        assert np.all(w > 0)
        # the rim strip of one sub-triangle (r / Q) bounds the error of the area
        assert w.sum() == pytest.approx(np.pi * radius ** 2, rel=4.0 / DISC_QUADRATURE_PER_RADIUS ** 1.5)
        np.testing.assert_allclose((w[:, None] * x[nodes]).sum(0) / w.sum(), centre, atol=1e-3 * radius)
        if radius < 100.0 / n:
            assert len(nodes) >= 3  # a disc inside the fan loads the fan's nodes, not one node


def test_disc_grip_holds_the_faces_the_disc_cuts_never_one_node():
    """A disc smaller than the mesh is held by the nodes of the faces it cuts (positive
    area); faces that only touch the rim (distance = r to round-off) are not cut."""
    from wovenscan.solver.setups import disc_faces, disc_grip

    x, faces = _flat(10)
    centre = np.zeros(3)  # a node of the 10 mm grid
    fan = np.unique(faces[np.any(np.isclose(x[faces], 0.0).all(axis=2), axis=1)])
    np.testing.assert_array_equal(disc_grip(x, faces, centre, 0.5), fan)
    # r = one cell exactly: the next ring of faces touches the disc at points only
    assert set(disc_grip(x, faces, centre, 10.0)) == set(fan)
    assert len(disc_faces(x, faces, centre, 10.0 + 1e-3)) > len(disc_faces(x, faces, centre, 10.0))
    with pytest.raises(SolverError, match="disc radius"):
        disc_grip(x, faces, centre, 0.0)
