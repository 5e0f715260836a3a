"""Nonlinear solvers: snap-through of a von Mises truss (analytic path), quadratic Newton
convergence, work = stored energy, displacement control, result objects."""

import numpy as np
import pytest

from wovenscan.errors import SolverError
from wovenscan.solver import (arc_length, displacement_control, make_supports, newton_solve, nodal_load,
                              sheet_model)
from wovenscan.solver.model import BarSet, Model
from wovenscan.solver.testmeshes import rect_sheet

H0 = 0.3     # apex height of the shallow truss (half span 1)
EA = 100.0   # N


def _truss():
    x = np.array([[-1.0, 0, 0], [1.0, 0, 0], [0, H0, 0]])
    L0 = np.sqrt(1 + H0 ** 2)
    bars = BarSet(np.array([[0, 2], [1, 2]]), np.full(2, L0), np.full(2, EA * L0), np.ones(2), "green", "linear")
    mod = Model(x, bars=bars)
    sup = make_supports(3, clamp=[0, 1], fix=[(2, 0), (2, 2)])
    f = nodal_load(3, [2], [0, -1.0, 0])
    return mod, sup, f, L0


def _lam_exact(y, L0):
    """Load factor in equilibrium with apex height y (Green strain bars)."""
    return EA * L0 * y * (H0 ** 2 - y ** 2) / L0 ** 4


def test_arc_length_passes_snap_through():
    mod, sup, f, L0 = _truss()
    res = arc_length(mod, sup, f, max_increments=200, initial_load_factor=0.05, monitor=(2, 1),
                     stop=lambda u, lam: u[7] < -2.2 * H0)
    assert res.converged and res.reason == "stop criterion met"
    y = H0 + res.path["displacement"]
    lam = res.path["load_factor"]
    assert np.allclose(lam, _lam_exact(y, L0), atol=1e-8 * EA)
    lam_lim = _lam_exact(H0 / np.sqrt(3), L0)
    assert lam[y > 0].max() == pytest.approx(lam_lim, rel=0.05)  # went up to the limit point...
    assert lam.min() < -0.5 * lam_lim                      # ...down the unstable branch...
    assert y.min() < -H0                                    # ...and snapped through


def test_displacement_control_follows_softening_branch():
    mod, sup, f, L0 = _truss()
    sup2 = make_supports(3, clamp=[0, 1], fix=[(2, 2)], prescribed=[(2, 1, -2 * H0)])  # apex x free
    res = displacement_control(mod, sup2, n_steps=40)
    assert res.converged and res.steps == 40
    y = H0 + res.path["displacement"]
    # reaction = internal force = −(external load) = −λ(y)·(−1)
    assert np.allclose(res.path["force"], -_lam_exact(y, L0), atol=1e-8 * EA)


def test_newton_quadratic_convergence_and_result():
    mod, sup, f, L0 = _truss()
    lam = 0.5 * _lam_exact(H0 / np.sqrt(3), L0)
    res = newton_solve(mod, sup, lam * f, n_steps=1)
    assert res.converged and res.reason == "converged"
    y = H0 + res.u[7]
    assert _lam_exact(y, L0) == pytest.approx(lam, rel=1e-10)
    r = np.array(res.residual_history)
    r = r[r > 1e-11]
    # r_{k+1} ≈ C r_k²: the exponent log r_{k+1} / log r_k (relative to the first) tends to 2
    rel = r / r[0]
    ratios = np.log(rel[2:]) / np.log(rel[1:-1])
    assert ratios.max() > 1.8


def test_newton_reports_failure_instead_of_silent_answer():
    mod, sup, f, L0 = _truss()
    lam = 3.0 * _lam_exact(H0 / np.sqrt(3), L0)  # beyond the limit load: no nearby equilibrium
    res = newton_solve(mod, sup, lam * f, n_steps=1, max_iter=4, max_cuts=2)
    assert not res.converged
    assert "step cutting exhausted" in res.reason
    assert res.load_factor < 1.0


def test_work_equals_stored_energy_large_deflection():
    """Cantilever strip under a large tip load: ∫ f·du along the Newton path = stored energy."""
    sh = rect_sheet(50.0, 5.0, 10, 1, thickness=0.05)
    mod = sheet_model(sh, material={"E": 4900.0, "nu": 0.3}, strain="green")
    x = sh.vertices
    clamp = np.flatnonzero(x[:, 0] < 5.0 + 1e-9)
    tip = np.flatnonzero(x[:, 0] > 50 - 1e-9)
    f = nodal_load(len(x), tip, [0, 0, 2e-3 / len(tip)])
    res = newton_solve(mod, make_supports(len(x), clamp=clamp), f, n_steps=10, monitor=(int(tip[0]), 2))
    assert res.converged
    w_tip = res.u.reshape(-1, 3)[tip, 2].mean()
    assert w_tip > 10.0  # large deflection (20% of the length)
    res2 = newton_solve(mod, make_supports(len(x), clamp=clamp), f, n_steps=40, keep_states=True)
    assert res2.converged
    lam, us = res2.path["load_factor"], res2.path["u"]
    work = sum(0.5 * (lam[i] + lam[i + 1]) * float(f @ (us[i + 1] - us[i])) for i in range(len(lam) - 1))
    assert work == pytest.approx(res2.energy, rel=2e-3)
    bend = sum(res2.energy_parts.get(k, 0.0) for k in ("plates", "shells", "hinges"))
    assert bend > 0 and res2.energy_parts["membranes"] > 0


def test_bad_supports_raise():
    mod, sup, f, L0 = _truss()
    with pytest.raises(SolverError, match="node 7 out of range"):
        make_supports(3, clamp=[7])
    with pytest.raises(SolverError, match="unknown DOF 'w'"):
        make_supports(3, fix=[(0, "w")])
    free = make_supports(3)
    res = newton_solve(mod, free, f)  # rigid-body modes: singular tangent
    assert not res.converged and "singular" in res.reason


def test_linear_supports_springs_prescribed_and_distributed_loads():
    from wovenscan.solver import distributed_load, linear_solve

    mod, sup, f, L0 = _truss()
    k_truss = 2 * EA * H0 ** 2 / L0 ** 3  # apex vertical stiffness of the unloaded truss
    ks = 7.0
    sp_sup = make_supports(3, clamp=[0, 1], fix=[(2, 0), (2, 2)], springs=[(2, 1, ks)])
    r = linear_solve(mod, sp_sup, f)
    assert r.u[7] == pytest.approx(-1.0 / (k_truss + ks), rel=1e-12)
    pr = make_supports(3, clamp=[0, 1], fix=[(2, 2)], prescribed=[(2, 1, -0.01)])
    r = linear_solve(mod, pr, np.zeros(9))
    assert r.u[7] == -0.01 and r.reactions[7] == pytest.approx(-0.01 * k_truss, rel=1e-12)
    # lumped distributed loads keep the resultant
    sh = rect_sheet(4.0, 2.0, 4, 2)
    fz = distributed_load(sh.vertices, sh.faces, traction=[0, 0, -0.5]).reshape(-1, 3)
    assert fz.sum(0) == pytest.approx([0, 0, -0.5 * 8.0])
    fp = distributed_load(sh.vertices, sh.faces, pressure=0.25).reshape(-1, 3)
    assert fp.sum(0) == pytest.approx([0, 0, 0.25 * 8.0])


def test_material_tangent_equals_full_tangent_at_a_stress_free_state(rng):
    sh = rect_sheet(3.0, 2.0, 3, 2, thickness=0.1, z=lambda x, y: 0.1 * x * y)
    mod = sheet_model(sh)  # rest metric flat, embedding curved: prestressed
    flat = mod.evaluate(np.column_stack([sh.vertices[:, :2], np.zeros(sh.n_vertices)]))
    flat_m = mod.evaluate(np.column_stack([sh.vertices[:, :2], np.zeros(sh.n_vertices)]), geometric=False)
    assert np.allclose(flat.K.toarray(), flat_m.K.toarray(), atol=1e-10)
    curved = mod.evaluate()
    curved_m = mod.evaluate(geometric=False)
    assert np.abs(curved.K.toarray() - curved_m.K.toarray()).max() > 1e-6


# ----------------------------------------------- fast path: reusable LDLᵀ, numba kernels
def _miura(nx=4, ny=4):
    """A small Miura-ori (planar parallelogram panels) as OBJ-like panels."""
    i, j = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    V = np.stack([i + 0.3 * (j % 2), j * 1.0, 0.4 * (i % 2)], -1).reshape(-1, 3).astype(float)
    idx = np.arange(nx * ny).reshape(nx, ny)
    P = [np.array([idx[a, b], idx[a + 1, b], idx[a + 1, b + 1], idx[a, b + 1]])
         for a in range(nx - 1) for b in range(ny - 1)]
    return V, P


def test_supernodal_ldl_matches_dense_solve(rng):
    import scipy.sparse as sp

    from wovenscan.solver._kernels import SupernodalLDL, SymmetricLDL
    from wovenscan.sparse import minimum_degree as _fill_reducing_order

    n = 60
    A = sp.random(n, n, density=0.08, random_state=np.random.RandomState(3)) + sp.eye(n)
    A = (A + A.T).tocsr()
    for shift in (5.0, -1.3):  # positive definite, then indefinite (non-singular)
        K = (A + shift * sp.eye(n)).tocsr()
        K.sort_indices()
        Kd = K.toarray()
        assert np.linalg.matrix_rank(Kd) == n
        b = rng.normal(size=(n, 2))
        ref = np.linalg.solve(Kd, b)
        for cls in (SymmetricLDL, SupernodalLDL):
            ldl = cls(K.indptr, K.indices, _fill_reducing_order(K))
            x = ldl.solve(K.data, b)
            assert x is not None and np.abs(x - ref).max() < 1e-10 * np.abs(ref).max()
            assert ldl.matches(K.indptr, K.indices.copy())
    # a zero pivot without pivoting: the solver reports it (None) instead of a wrong answer
    Z = sp.csr_matrix(np.array([[0.0, 1.0], [1.0, 0.0]]))
    assert SupernodalLDL(Z.indptr, Z.indices, np.arange(2)).solve(Z.data, np.ones(2)) is None


def test_fast_path_reproduces_reference_path(monkeypatch):
    """Displacement control of a Miura-ori in the MERLIN2-compatible mode: numba kernels with
    the reusable LDLᵀ give the path of the numpy reference with the sparse LU solver."""
    from wovenscan.solver import solve as solve_mod
    from wovenscan.solver.inputs import merlin_n5b8

    V, P = _miura()
    runs = {}
    for name in ("fast", "reference"):
        m = merlin_n5b8(V, P, E=1e3, nu=0.3, t=0.25)
        if name == "reference":
            m.backend = "numpy"
            monkeypatch.setattr(solve_mod, "LDL_MAX_DOF", 0)
        sup = make_supports(m.n_nodes, clamp=[0], fix=[(3, 1), (3, 2), (15, 2)], prescribed=[(15, 0, -0.8)])
        runs[name] = displacement_control(m, sup, n_steps=8)
    a, b = runs["fast"], runs["reference"]
    assert a.converged and b.converged
    assert np.abs(b.path["force"]).max() > 1e-3
    assert np.abs(a.path["force"] - b.path["force"]).max() < 1e-8 * np.abs(b.path["force"]).max()
    assert a.iterations == b.iterations
