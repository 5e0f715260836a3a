"""Solver inputs: OBJ polygon panels, FOLD crease patterns, MERLIN2-compatible N5B8 model."""

import json

import numpy as np
import pytest

from wovenscan.errors import FormatError, ScanIOError
from wovenscan.solver import make_supports, minimize_energy
from wovenscan.solver.corner_analysis import supports_321
from wovenscan.solver.inputs import fold_model, merlin_n5b8, read_fold, read_obj_panels


def _write_obj(path, V, faces, slashes=False):
    lines = [f"v {x} {y} {z}" for x, y, z in V]
    for f in faces:
        lines.append("f " + " ".join(f"{i + 1}/{i + 1}" if slashes else str(i + 1) for i in f))
    path.write_text("\n".join(lines) + "\n")


def test_read_obj_panels_round_trip_and_errors(tmp_path):
    V = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [1, 1, 0], [0, 1, 0]], float)
    F = [[0, 1, 4, 5], [1, 2, 3, 4]]
    p = tmp_path / "strip.obj"
    _write_obj(p, V, F, slashes=True)
    V2, P2 = read_obj_panels(p)
    assert np.array_equal(V2, V) and [list(q) for q in P2] == F
    with pytest.raises(ScanIOError, match="missing.obj: file not found"):
        read_obj_panels(tmp_path / "missing.obj")
    bad = tmp_path / "bad.obj"
    bad.write_text("v 0 0 0\nv 1 0 x\n")
    with pytest.raises(FormatError, match="bad.obj: line 2: malformed 'v' record"):
        read_obj_panels(bad)


def _miura_like():
    """Two non-coplanar quads sharing an edge (a fold) -- a minimal N5B8 assembly."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.3], [0, 1, 0.3], [1, 2, 0], [0, 2, 0]], float)
    return V, [np.array([0, 1, 2, 3]), np.array([3, 2, 4, 5])]


def test_merlin_n5b8_structure_and_stress_free_start():
    V, P = _miura_like()
    m = merlin_n5b8(V, P, E=1e3, nu=0.3, t=0.25)
    assert m.n_nodes == 8                         # one centre node per quad
    assert len(m.bars) == 8 + 1 + 6               # spokes, the fold, boundary edges
    assert (m.hinges.kind == 0).sum() == 8 and (m.hinges.kind == 1).sum() == 1
    # centre = intersection of the diagonals of a planar quad
    assert np.allclose(m.x0[6], V[:4].mean(0))
    # rest angles "as is": the initial geometry is stress-free
    ev = m.evaluate()
    assert ev.energy < 1e-20 and np.abs(ev.force).max() < 1e-12
    # bar areas of a square panel (W = H = 1): Filipov et al. / MERLIN2 formulas
    t, nu = 0.25, 0.3
    W = 1.0
    H = np.linalg.norm(V[3] - V[0])
    Af_W = t * abs(H ** 2 - nu * W ** 2) / (2 * H * (1 - nu ** 2))
    i01 = [i for i, b in enumerate(m.bars.nodes.tolist()) if sorted(b) == [0, 1]][0]
    assert m.bars.area[i01] == pytest.approx(Af_W)


def test_merlin_n5b8_fd_and_rigid_body(rng):
    V, P = _miura_like()
    m = merlin_n5b8(V, P, E=1e3, nu=0.3, t=0.25)
    x = m.x0 + 0.1 * rng.normal(size=m.x0.shape)
    ev = m.evaluate(x)
    h = 1e-6
    gf = np.zeros(m.n_dof)
    for a in range(m.n_dof):
        xp, xm = x.copy().reshape(-1), x.copy().reshape(-1)
        xp[a] += h
        xm[a] -= h
        gf[a] = (m.energy(xp.reshape(-1, 3)) - m.energy(xm.reshape(-1, 3))) / (2 * h)
    assert np.abs(gf - ev.force).max() < 1e-6 * np.abs(ev.force).max()
    c, s = np.cos(0.7), np.sin(0.7)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    assert np.abs(m.evaluate(m.x0 @ R.T + 3.0).force).max() < 1e-10


def _fold_file(path, angle_deg):
    data = {"file_spec": 1.1, "vertices_coords": [[0, 0], [10, 0], [10, 10], [0, 10]],
            "faces_vertices": [[0, 1, 2], [0, 2, 3]],
            "edges_vertices": [[0, 1], [1, 2], [2, 0], [2, 3], [3, 0]],
            "edges_assignment": ["B", "B", "V", "B", "B"], "edges_foldAngle": [0, 0, angle_deg, 0, 0]}
    path.write_text(json.dumps(data))
    return path


def test_fold_pattern_folds_to_its_fold_angle(tmp_path):
    pat = read_fold(_fold_file(tmp_path / "one.fold", 90.0))
    m = fold_model(pat, E=1000.0, nu=0.3, thickness=0.2)
    assert m.hinges.kind.tolist() == [1]
    assert m.hinges.theta0[0] == pytest.approx(np.pi / 2)
    clamp, fix, _ = supports_321(m.x0, 0)
    # start slightly off the flat state (a flat crease is a bifurcation point)
    u0 = np.zeros(m.n_dof)
    u0[3 * 1 + 2] = 0.5
    u0[3 * 3 + 2] = 0.5
    sup = make_supports(m.n_nodes, clamp=clamp, fix=fix)
    u0[sup.fixed_dofs] = 0.0
    r = minimize_energy(m, sup, u0=u0)
    assert r.converged
    th = m.hinge_angles(r.x)
    assert th[0] == pytest.approx(np.pi / 2, abs=1e-6)
    assert r.energy < 1e-10


def test_read_fold_errors(tmp_path):
    p = tmp_path / "x.fold"
    p.write_text("{")
    with pytest.raises(FormatError, match="x.fold: not valid JSON"):
        read_fold(p)
    p.write_text(json.dumps({"vertices_coords": [[0, 0]]}))
    with pytest.raises(FormatError, match="x.fold: missing 'faces_vertices'"):
        read_fold(p)
