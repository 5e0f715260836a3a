"""Adaptive mesh choice: Richardson estimates against closed-form convergence Q(h) = Q* + C h^p."""

from __future__ import annotations

import numpy as np
import pytest

from wovenscan.errors import InputError
from wovenscan.geometry.adaptive import choose_mesh_size


def test_estimate_equals_true_error_for_power_law_and_coarsest_h_is_chosen():
    q_star, c, p = 3.0, 0.02, 2.0
    calls = []

    def q(h):
        calls.append(h)
        return q_star + c * h ** p

    r = choose_mesh_size(q, lambda a, b: abs(a - b), h0=8.0, tol=0.1)
    # true errors: h=8: 1.28, h=4: 0.32, h=2: 0.08 -> the coarsest meeting 0.1 is h=2
    assert r.h == 2.0 and r.met
    assert r.order == pytest.approx(p, rel=1e-12)  # observed from three levels
    assert r.estimate == pytest.approx(c * 2.0 ** p, rel=1e-9)  # exact for a power law
    assert r.value == pytest.approx(q(2.0))
    assert calls[:4] == [8.0, 4.0, 2.0, 1.0]
    assert [lv["h"] for lv in r.levels] == [8.0, 4.0, 2.0]


def test_loose_tolerance_stops_at_two_levels():
    calls = []

    def q(h):
        calls.append(h)
        return 1.0 + 0.001 * h

    r = choose_mesh_size(q, lambda a, b: abs(a - b), h0=10.0, tol=0.05)
    assert r.h == 10.0 and calls == [10.0, 5.0]
    # first order assumed: e = d / (1 - 1/2) = 2 * 0.005 = true error 0.01
    assert r.estimate == pytest.approx(0.01)


def test_tolerance_not_met_warns_and_returns_finest():
    r = choose_mesh_size(lambda h: h, lambda a, b: abs(a - b), h0=8.0, tol=1e-6, max_levels=3)
    assert not r.met and r.h == 2.0
    assert r.estimate == pytest.approx(2.0)  # Q(h) = h: error of Q(2) is 2
    assert "still exceeds the tolerance 1e-06" in r.warnings[0]


def test_bad_arguments():
    with pytest.raises(InputError, match=r"^max_levels: need at least 2 refinement levels, got 1$"):
        choose_mesh_size(lambda h: h, lambda a, b: 0.0, h0=1.0, tol=1.0, max_levels=1)
    with pytest.raises(InputError, match=r"^tol: must be a finite positive number, got 0$"):
        choose_mesh_size(lambda h: h, lambda a, b: 0.0, h0=1.0, tol=0)
    with pytest.raises(InputError, match=r"distance: expected a finite non-negative number"):
        choose_mesh_size(lambda h: h, lambda a, b: float("nan"), h0=1.0, tol=1.0)


def test_shape_distance_is_rigid_invariant_and_sees_shape_change():
    from scipy.spatial.transform import Rotation

    from wovenscan.geometry import corner_mesh
    from wovenscan.deviation.shape import shape_distance

    a = corner_mesh(3, h=10.0)
    R = Rotation.from_rotvec([0.05, -0.03, 0.08]).as_matrix()
    moved = a.with_vertices(a.vertices @ R.T + [1.0, -2.0, 0.5])
    assert shape_distance(a, moved) < 1e-7
    # a different shape: a Gaussian bump of amplitude b (width >> h) along the normal of
    # a mid-patch node; the best rigid fit barely moves, so the largest distance is ~ b
    from wovenscan.curvature._geom import mesh_vertex_normals

    b = 2.0
    n = mesh_vertex_normals(a.vertices, a.faces)
    r = np.linalg.norm(a.vertices - a.vertices[a.centre], axis=1)
    i = int(np.argmin(np.abs(r - 35.0)))
    w = np.exp(-(np.linalg.norm(a.vertices - a.vertices[i], axis=1) / 12.0) ** 2)
    bumped = a.with_vertices(a.vertices + b * w[:, None] * n[i])
    assert shape_distance(a, bumped) * a.lbar == pytest.approx(b, rel=0.15)


@pytest.mark.slow
def test_stiffness_scene_chooses_coarsest_h_from_two_solver_levels(tmp_path):
    """Real solver: the reported estimate is the Richardson estimate of K_0 from the two
    levels (recomputed here independently), and the chosen h is the coarsest meeting it."""
    pytest.importorskip("wovenscan.solver")
    from wovenscan import solver
    from wovenscan.geometry import corner_mesh
    from wovenscan.pipeline import process

    k = {}
    coarse = solver.rest_shape(corner_mesh(3, h=6.5))
    fine = corner_mesh(3, h=3.25)  # the finer level starts from the coarse shape
    rests = {6.5: coarse,
             3.25: solver.rest_shape(fine, start=coarse.sheet)}
    for h, rest in rests.items():
        k[h] = solver.linear_stiffness(rest.sheet, load="axial", rest=rest).k0
    est = abs(k[6.5] - k[3.25]) / abs(k[3.25]) / (1 - 0.5)  # first order assumed
    for tol, h_expected in ((2 * est, 6.5), (0.3 * est, 3.25)):
        folder = tmp_path / f"tol{tol:.4f}"
        folder.mkdir()
        (folder / "scene.toml").write_text(
            '[prototype]\ncorner = "Bi3"\n\n[analyses]\nwanted = ["stiffness"]\n'
            f"stiffness_tolerance = {tol!r}\n")
        r = process(folder, pictures=False)
        m = r.metrics["metrics"]
        ad = m["rest_shape"]["adaptive"]
        assert m["rest_shape"]["h"] == h_expected
        assert ad["levels"][0]["estimate"] == pytest.approx(est, rel=1e-6)
        assert m["stiffness[axial]"]["k0"] == pytest.approx(k[h_expected], rel=1e-6)
        assert ad["met"] is (h_expected == 6.5)


def test_prolong_is_exact_for_the_folded_embedding():
    """The folded start maps every patch rigidly (affine in the development), so the
    coarse shape interpolated onto the finer mesh equals the finer mesh's own fold."""
    from wovenscan.geometry import corner_mesh
    from wovenscan.pipeline.impl_model import prolong

    for n in (3, 5):
        coarse = corner_mesh(n, h=13.0, embedding="folded")
        fine = corner_mesh(n, h=6.5, embedding="folded")
        X = prolong(coarse, fine)
        assert X.shape == fine.vertices.shape
        np.testing.assert_allclose(X, fine.vertices, rtol=0, atol=1e-9 * fine.lbar)
        # and a non-nested mesh size (levels need not be nested)
        other = corner_mesh(n, h=5.0, embedding="folded")
        np.testing.assert_allclose(prolong(coarse, other), other.vertices, rtol=0,
                                   atol=1e-9 * other.lbar)


def test_finer_levels_start_from_the_coarser_shape_with_one_start(monkeypatch):
    """The adaptive rest shape solves the coarsest level with the solver's own search and
    every finer level once, from the coarser solution (``start``: carried onto the finer
    mesh by the solver); an explicit ``n_starts`` keeps the multi-start path, one start
    from the prolonged shape."""
    import types

    from wovenscan import solver
    from wovenscan.pipeline import impl_model

    calls = []

    def fake_rest_shape(sheet, **kw):
        calls.append({"h": sheet.meta["h"], "n_starts": kw.get("n_starts"), "start": kw.get("start"),
                      "vertices": sheet.vertices.copy(), "sheet": sheet})
        # a "solved" shape: the start (the prolonged coarser shape, like the solver's
        # seed) bent by a smooth field (so levels differ a little)
        X = sheet.vertices if kw.get("start") is None else impl_model.prolong(kw["start"], sheet)
        V = X + 0.01 * np.sin(X[:, [1, 2, 0]] / 20.0)
        return types.SimpleNamespace(sheet=sheet.with_vertices(V), energy=1.0, iterations=3,
                                     residual=0.0, max_seam_gap=0.0, converged=True,
                                     candidates=[{}])

    monkeypatch.setattr(solver, "rest_shape", fake_rest_shape)
    params = {"prototype": {"corner": "Bi5", "woven": True}, "h": None, "h_max": 13.0,
              "deviation_tolerance": 1e-12, "target": "deviation", "seed": 0,
              "max_levels": 3}
    out = impl_model.rest_shape({}, params, None)
    assert [c["h"] for c in calls] == [13.0, 6.5, 3.25]
    assert [c["n_starts"] for c in calls] == [None, None, None]
    assert calls[0]["start"] is None
    for prev, cur in zip(calls, calls[1:]):
        X = prev["vertices"] if prev["start"] is None else impl_model.prolong(prev["start"], prev["sheet"])
        np.testing.assert_array_equal(cur["start"].vertices, X + 0.01 * np.sin(X[:, [1, 2, 0]] / 20.0))
        # the solver gets the level's own mesh (its embedding), the start beside it
        np.testing.assert_array_equal(cur["vertices"], cur["sheet"].vertices)
        assert cur["start"].n_vertices == prev["sheet"].n_vertices
    solves = out.metrics["solves"]
    assert [s["start"] for s in solves] == ["solver default starts"] + \
        ["prolonged from the coarser level"] * 2
    assert set(out.artifacts["timings"]) == {"solve h=13 mm", "solve h=6.5 mm",
                                             "solve h=3.25 mm"}


def test_explicit_n_starts_keeps_one_multistart_from_the_prolonged_shape(monkeypatch):
    import types

    from wovenscan import solver
    from wovenscan.pipeline import impl_model

    calls = []

    def fake_rest_shape(sheet, **kw):
        calls.append({"n_starts": kw.get("n_starts"), "start": kw.get("start"), "vertices": sheet.vertices.copy()})
        return types.SimpleNamespace(sheet=sheet, energy=1.0, iterations=3, residual=0.0, max_seam_gap=0.0,
                                     converged=True, candidates=[{}])

    monkeypatch.setattr(solver, "rest_shape", fake_rest_shape)
    params = {"prototype": {"corner": "Bi3", "woven": True}, "h": None, "h_max": 13.0,
              "deviation_tolerance": 1e-12, "target": "deviation", "seed": 0, "max_levels": 2, "n_starts": 2}
    impl_model.rest_shape({}, params, None)
    assert [c["n_starts"] for c in calls] == [2, 1]
    assert [c["start"] for c in calls] == [None, None]
