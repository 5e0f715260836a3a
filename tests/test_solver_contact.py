"""Clamp jaws and rigid-plate contact against closed forms and force balance."""

import numpy as np
import pytest

from wovenscan.errors import SolverError
from wovenscan.solver.clamps import jaws_at, jaws_from_regions
from wovenscan.solver.contact import ContactSolver, RigidPlate, solve_contact
from wovenscan.solver.model import BarSet, Model, model_from_mesh
from wovenscan.solver.solve import make_supports
from wovenscan.solver.testmeshes import plate_mesh
from wovenscan.tolerances import TOL

EA = 10.0  # N, bar axial stiffness E*A of the column system


def _columns(heights, spacing=10.0):
    """Vertical bars on clamped bases: the base node 2i at z = 0, the top node 2i+1 at h_i.

    Lateral springs (1 N/mm) hold the tops upright; the exact contact force of a top
    pressed to level L is EA (h - L) / h (linear bar law in the engineering strain).
    """
    h = np.asarray(heights, float)
    n = len(h)
    x = np.zeros((2 * n, 3))
    x[0::2, 0] = x[1::2, 0] = spacing * np.arange(n)
    x[1::2, 2] = h
    nodes = np.stack([np.arange(0, 2 * n, 2), np.arange(1, 2 * n, 2)], 1)
    bars = BarSet(nodes, h.copy(), EA * h, np.ones(n))
    model = Model(x, bars=bars)
    sup = make_supports(2 * n, clamp=np.arange(0, 2 * n, 2),
                        springs=[(2 * i + 1, d, 1.0) for i in range(n) for d in (0, 1)])
    return model, sup


def test_column_contact_set_and_forces_match_closed_form():
    heights = [10.0, 9.0, 9.6, 8.0, 9.3]
    level = 9.3  # the last column grazes the plate: zero gap, zero force
    model, sup = _columns(heights)
    r = solve_contact(model, sup, [RigidPlate(level, -1)])
    assert r.converged, r.reason
    want = sorted(2 * i + 1 for i, hh in enumerate(heights) if hh > level)
    act = sorted(set(r.active[0].tolist()) - {9})  # the grazing node may sit in either set
    assert act == want
    f_true = {2 * i + 1: EA * (hh - level) / hh for i, hh in enumerate(heights) if hh > level}
    got = dict(zip(r.active[0].tolist(), r.contact_force[0]))
    for node, f in f_true.items():
        assert got[node] == pytest.approx(f, rel=1e-9)
    assert abs(got.get(9, 0.0)) <= 1e-6 * max(f_true.values())
    assert r.plate_force[0] == pytest.approx(sum(f_true.values()), rel=1e-9)
    # body force balance: plate push + clamp reactions = 0 along z
    fz = r.reactions.reshape(-1, 3)[:, 2]
    assert fz[0::2].sum() + fz[r.active[0]].sum() == pytest.approx(0.0, abs=1e-9)
    # non-penetration of every node
    assert np.all(RigidPlate(level, -1).gap(r.x) >= -1e-12)
    assert r.active_set_iterations <= 3  # the grazing node does not chatter


def test_nodes_leave_contact_when_the_plate_retracts():
    model, sup = _columns([10.0, 9.0])
    solver = ContactSolver(model, sup)
    r1 = solver.solve([RigidPlate(8.5, -1)])
    assert sorted(r1.active[0].tolist()) == [1, 3]
    r2 = solver.solve([RigidPlate(9.5, -1)], u0=r1.u, active0=r1.active)
    assert r2.converged and r2.active[0].tolist() == [1]
    assert r2.contact_force[0][0] == pytest.approx(EA * 0.5 / 10.0, rel=1e-9)
    assert r2.x[3, 2] == pytest.approx(9.0, abs=1e-9)  # the released top is back at rest


def test_two_plates_squeeze_a_free_bar():
    """A free vertical bar between a bottom plate (fixed) and a top plate pressed down."""
    x = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 10.0]])
    model = Model(x, bars=BarSet(np.array([[0, 1]]), np.array([10.0]), np.array([EA * 10.0]), np.ones(1)))
    sup = make_supports(2, fix=[(0, 0), (0, 1), (1, 0), (1, 1)])
    r = solve_contact(model, sup, [RigidPlate(9.0, -1), RigidPlate(0.0, +1)])
    assert r.converged, r.reason
    assert r.plate_force[0] == pytest.approx(EA * 0.1, rel=1e-9)
    assert r.plate_force[1] == pytest.approx(r.plate_force[0], rel=1e-12)


def test_finite_plate_edge_node_is_out_of_contact():
    model, sup = _columns([10.0, 10.0, 10.0], spacing=10.0)
    # disc of radius 10 centred on the middle column: the outer columns sit exactly on its edge
    r_in = solve_contact(model, sup, [RigidPlate(9.0, -1, radius=10.0, centre=(10.0, 0.0))])
    assert r_in.converged and sorted(r_in.active[0].tolist()) == [1, 3, 5]
    r_out = solve_contact(model, sup, [RigidPlate(9.0, -1, radius=9.999, centre=(10.0, 0.0))])
    assert r_out.converged and r_out.active[0].tolist() == [3]


def _strip(nx, ny, alpha=0.05, E=1000.0, h=0.5, length=100.0, width=10.0):
    uv, faces = plate_mesh("alternating", nx, ny, Lx=length, Ly=width)
    x = np.c_[uv[:, 0] * np.cos(alpha), uv[:, 1], uv[:, 0] * np.sin(alpha)]
    return uv, faces, x, model_from_mesh(x, faces, uv[faces], E=E, nu=0.0, h_membrane=h)


def test_tilted_cantilever_pressed_at_its_tip_matches_beam_theory():
    """A strip rising at 0.05 rad, clamped by a jaw over its first 10 mm, is pressed by a
    top plate first touching its tip: P/δ = 3EI/(L³ cos²α) with L = 90 mm (ν = 0, so the
    strip is a beam, EI = E b h³/12)."""
    E, h, b, L, alpha = 1000.0, 0.5, 10.0, 90.0, 0.05
    uv, faces, x, model = _strip(80, 8, alpha, E, h)
    jaws = jaws_from_regions({"root": np.flatnonzero(uv[:, 0] <= 10.0 + 1e-9)}, x=x, faces=faces)
    d = 0.01
    r = solve_contact(model, jaws.supports(len(x)), [RigidPlate(x[:, 2].max() - d, -1)])
    assert r.converged, r.reason
    k_true = 3 * E * b * h ** 3 / 12 / L ** 3 / np.cos(alpha) ** 2
    # the EBST free-edge error is O(h): -2.6 % with 1.25 mm cells (-1.3 % at 0.625 mm)
    assert r.plate_force[0] / d == pytest.approx(k_true, rel=0.04)
    tip = np.flatnonzero(uv[:, 0] >= 100.0 - 1e-9)
    assert set(r.active[0].tolist()) <= set(tip.tolist()) and len(r.active[0]) >= 3
    fz = r.reactions.reshape(-1, 3)[:, 2]
    assert fz[jaws.nodes].sum() + fz[r.active[0]].sum() == pytest.approx(0.0, abs=1e-6 * r.plate_force[0] + 10 * TOL.force_floor)
    assert r.max_penetration <= TOL.contact_gap_rtol * 200.0


def test_clamp_stiffness_converges_under_refinement_and_never_rests_on_one_node():
    """The jaw clamps the slope of the rotation-free shell: the cantilever's stiffness
    approaches 3EI/L³ as the mesh is refined (truth: beam theory), not a value set by
    single nodes."""
    E, h, b, L, alpha = 1000.0, 0.5, 10.0, 90.0, 0.05
    k_true = 3 * E * b * h ** 3 / 12 / L ** 3 / np.cos(alpha) ** 2
    errs = []
    for nx, ny in ((40, 4), (80, 8), (160, 16)):
        uv, faces, x, model = _strip(nx, ny, alpha, E, h)
        jaws = jaws_from_regions({"root": np.flatnonzero(uv[:, 0] <= 10.0 + 1e-9)}, x=x, faces=faces)
        r = solve_contact(model, jaws.supports(len(x)), [RigidPlate(x[:, 2].max() - 0.01, -1)])
        assert r.converged, r.reason
        errs.append(r.plate_force[0] / 0.01 / k_true - 1.0)
    # O(h) convergence of the free edges: |error| halves with the cell size, below 2 % at 0.625 mm
    assert abs(errs[-1]) < 0.02
    assert abs(errs[2]) < abs(errs[1]) < abs(errs[0])


def test_a_jaw_must_hold_a_patch():
    uv, faces, x, _ = _strip(10, 2, 0.0)
    with pytest.raises(SolverError, match="no whole face"):
        jaws_at(x, [0], 1.0, faces=faces)
    jaws = jaws_at(x, [0], 15.0, faces=faces)
    assert len(jaws.nodes) >= 3
    with pytest.raises(SolverError, match="radius"):
        jaws_at(x, [0], 0.0)
