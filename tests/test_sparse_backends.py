"""The sparse-solver interface and its backends against independent truths: dense
solves, residuals, the inertia from the eigenvalues, and K_0 of one Bi3 through every
installed backend."""

import json

import numpy as np
import pytest
import scipy.sparse as sp

from wovenscan import sparse
from wovenscan.errors import SolverError
from wovenscan.geometry import corner_mesh
from wovenscan.solver import linear_stiffness

from test_solver_linalg import bi3_system  # noqa: F401  (the reduced Bi3 stiffness fixture)

#: agreement of two direct solves of the same well-conditioned system (rounding only)
AGREE_RTOL = 1e-9
INSTALLED = sparse.available_backends()


def spd_and_indefinite(n=80, seed=3):
    """A random sparse symmetric matrix shifted to be positive definite, and shifted to
    be indefinite (nonsingular), with their dense forms."""
    A = sp.random(n, n, density=0.06, random_state=np.random.RandomState(seed))
    A = (A + A.T + sp.eye(n)).tocsr()
    lo = np.linalg.eigvalsh(A.toarray()).min()
    spd = (A + (1.0 - lo) * sp.eye(n)).tocsr()
    ind = (A + (0.3 - lo - 1.0) * sp.eye(n)).tocsr()  # shifted below its lowest eigenvalue + 1
    return spd, ind


def test_multifrontal_and_superlu_are_always_there():
    assert INSTALLED[0] == sparse.default_backend()
    assert "multifrontal" in INSTALLED and "superlu" in INSTALLED
    assert list(INSTALLED) == [b for b in sparse.PREFERENCE if b in INSTALLED]


@pytest.mark.parametrize("backend", INSTALLED)
def test_analyze_factor_refactor_solve_match_a_dense_solve(backend):
    spd, _ = spd_and_indefinite()
    rng = np.random.default_rng(0)
    b = rng.normal(size=(spd.shape[0], 2))
    fac = sparse.analyze(spd, backend=backend)
    info = fac.factor(spd)
    assert info.backend == backend and info.n == spd.shape[0]
    ref = np.linalg.solve(spd.toarray(), b)
    assert np.abs(fac.solve(b) - ref).max() < 1e-10 * np.abs(ref).max()
    # new values, same pattern: the analysis is reused
    K2 = spd.copy()
    K2.data = K2.data * 1.5
    K2 = (K2 + sp.diags(np.linspace(0.1, 1.0, spd.shape[0]))).tocsr()
    K2.sort_indices()
    assert fac.matches(K2.indptr, K2.indices)
    fac.refactor(K2.data)
    ref2 = np.linalg.solve(K2.toarray(), b[:, 0])
    assert np.abs(fac.solve(b[:, 0]) - ref2).max() < 1e-10 * np.abs(ref2).max()


@pytest.mark.parametrize("backend, method", [("multifrontal", "ldl-mmd")]
                         + ([("cholmod", "cholmod-ldl-amd")] if "cholmod" in INSTALLED else []))
def test_ldlt_counts_the_negative_eigenvalues(backend, method):
    """Sylvester: the pivots of K = L D Lᵀ have the signs of K's eigenvalues."""
    spd, ind = spd_and_indefinite()
    neg = int((np.linalg.eigvalsh(ind.toarray()) < 0).sum())
    assert neg > 0
    fac = sparse.analyze(ind, backend=backend, inertia=True)
    info = fac.factor(ind)
    assert info.method == method and info.negative_pivots == neg and info.positive_definite is False
    assert int((fac.pivots <= 0).sum()) == neg
    b = np.arange(1.0, ind.shape[0] + 1)
    ref = np.linalg.solve(ind.toarray(), b)
    assert np.abs(fac.solve(b) - ref).max() < 1e-10 * np.abs(ref).max()
    assert fac.factor(spd).positive_definite and fac.info.negative_pivots == 0


@pytest.mark.skipif("cholmod" not in INSTALLED, reason="scikit-sparse not installed")
def test_cholmod_ldlt_reports_a_zero_pivot():
    Z = sp.csc_matrix(np.array([[1.0, 1.0], [1.0, 1.0]]))
    fac = sparse.analyze(Z, backend="cholmod", inertia=True)
    with pytest.raises(SolverError, match="zero pivot"):
        fac.factor(Z)
    assert fac.pivots is None


@pytest.mark.parametrize("backend", [b for b in INSTALLED if b in ("multifrontal", "cholmod")])
def test_a_cholesky_refuses_an_indefinite_matrix(backend):
    _, ind = spd_and_indefinite()
    n = ind.shape[0]
    coords = np.column_stack([np.arange(n), np.zeros(n), np.zeros(n)]).astype(float)
    fac = sparse.analyze(ind, coords, dof_node=np.arange(n), backend=backend, ordering="nd" if
                         backend == "multifrontal" else "amd")
    with pytest.raises(SolverError, match="not positive definite"):
        fac.factor(ind)


def test_checked_solve_falls_back_to_the_fastest_measured_path():
    """Where ours refuses (indefinite), the next factorisation tried is SuperLU's
    symmetric mode below SUPERLU_FIRST_MAX_DOFS rows, and from there on PARDISO's
    indefinite one where installed, then our LDLᵀ -- SuperLU after both."""
    _, ind = spd_and_indefinite()
    n = ind.shape[0]
    coords = np.column_stack([np.arange(n), np.zeros(n), np.zeros(n)]).astype(float)
    b = np.arange(n, dtype=float)
    res = sparse.solve_checked(ind, b, coords=coords, dof_node=np.arange(n), ordering="nd")
    x, info = res.x, res.info
    assert np.linalg.norm(ind @ x - b) / np.linalg.norm(b) < 1e-10
    assert info.tried[0].startswith("nd: ")
    assert info.backend == "superlu" and len(info.tried) == 1, info
    from wovenscan.sparse.direct import SUPERLU_FIRST_MAX_DOFS, _chain

    large = _chain("nd", None, SUPERLU_FIRST_MAX_DOFS)
    expect = ["pardiso", "ldl"] if "pardiso" in INSTALLED else ["ldl"]
    assert large[:1 + len(expect)] == ["nd"] + expect and large[-2:] == ["mmd", "colamd"], large
    assert _chain("nd", None, SUPERLU_FIRST_MAX_DOFS - 1)[:2] == ["nd", "mmd"]


def test_without_pardiso_a_large_refused_matrix_goes_to_our_ldlt(monkeypatch):
    """Above SUPERLU_FIRST_MAX_DOFS rows (lowered here to the test matrix's size) and
    without PARDISO, the step after our refused Cholesky is our LDLᵀ on the same
    ordering; its answer passes the checked solve's residual test."""
    import wovenscan.sparse.direct as direct
    from wovenscan.sparse import backends as bk

    _, ind = spd_and_indefinite()
    n = ind.shape[0]
    monkeypatch.setattr(direct, "SUPERLU_FIRST_MAX_DOFS", n)
    monkeypatch.setattr(bk._BACKENDS["pardiso"], "installed", staticmethod(lambda: False))
    coords = np.column_stack([np.arange(n), np.zeros(n), np.zeros(n)]).astype(float)
    b = np.arange(n, dtype=float)
    res = sparse.solve_checked(ind, b, coords=coords, dof_node=np.arange(n), ordering="nd")
    assert res.info.tried[0].startswith("nd: ") and len(res.info.tried) == 1, res.info
    assert res.info.backend == "multifrontal", res.info
    assert np.linalg.norm(ind @ res.x - b) / np.linalg.norm(b) < 1e-10


def test_a_mechanism_is_refused_not_solved():
    """An unsupported sheet (rigid-body modes): every factorisation 'succeeds' with a
    relative residual of order one; the checked solve says the matrix is singular."""
    from wovenscan.solver.model import model_from_mesh
    from wovenscan.solver.testmeshes import plate_mesh

    uv, faces = plate_mesh("delaunay", 12)
    x = np.column_stack([uv, np.zeros(len(uv))])
    K = model_from_mesh(x, faces, uv[faces], E=1e4, nu=0.3, h_membrane=0.01, bending="plate").evaluate().K
    b = np.random.default_rng(0).normal(size=K.shape[0])
    with pytest.raises(SolverError, match="singular"):
        sparse.solve(K, b)
    with pytest.raises(SolverError, match="singular"):
        sparse.solve(K, b, coords=x, dof_node=np.arange(K.shape[0]) // 3)


def _ill_conditioned_spd(n=300, cond=1e12, seed=3):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    K = (Q * np.logspace(0, np.log10(cond), n)) @ Q.T
    return sp.csc_matrix(0.5 * (K + K.T)), rng.normal(size=n)


def test_a_stable_factor_of_an_ill_conditioned_matrix_is_accepted():
    """Condition 1e12: the relative residual of a stable solve is ~1e-6 (above any fixed
    bound), its backward error ~1e-16; the checked solve keeps its first factor."""
    K, b = _ill_conditioned_spd()
    res = sparse.solve_checked(K, b)
    x, info = res.x, res.info
    assert info.residual > 1e-8 and not info.tried, info
    r = b - K @ x
    eta = np.abs(r).max() / (abs(K).sum(1).max() * np.abs(x).max() + np.abs(b).max())
    assert eta < 1e-13


def test_iterative_refinement_repairs_a_nearby_factor_and_stops_on_a_wrong_one():
    """A factor of K(1 + 1e-6 noise) leaves a backward error ~1e-6; two refinement steps
    bring it under the bound. With the factor of I the iteration does not contract and
    stops instead of being accepted."""
    K, b = _ill_conditioned_spd(cond=1e3)
    rng = np.random.default_rng(4)
    Kp = K.copy()
    Kp.data *= 1.0 + 1e-6 * rng.standard_normal(Kp.nnz)
    Kp = (0.5 * (Kp + Kp.T)).tocsc()
    fac = sparse.analyze(Kp, backend="superlu", ordering="mmd")
    fac.factor(Kp)
    knorm = float(abs(K).sum(1).max())
    x0 = fac.solve(b)
    eta0 = sparse.direct._backward_error(K, x0, b, b - K @ x0, knorm)
    x, eta = sparse.direct._refined(fac, K, b, x0, knorm)
    assert eta0 > 1e-8 > eta
    eye = sp.identity(K.shape[0], format="csc")
    wrong = sparse.analyze(eye, backend="superlu", ordering="mmd")
    wrong.factor(eye)
    _, eta_w = sparse.direct._refined(wrong, K, b, wrong.solve(b), knorm)
    assert eta_w > 1e-3


@pytest.mark.parametrize("backend", INSTALLED)
def test_every_backend_gives_the_same_k0(backend, bi3_system):
    """K_0 of a woven Bi3 (axial disc load) through each backend equals ours to 1e-9."""
    sheet = corner_mesh(3, h=5.0)
    ref = linear_stiffness(sheet, load="axial", rest=False, prestress=False)
    with sparse.use_backend(backend):
        got = linear_stiffness(sheet, load="axial", rest=False, prestress=False)
    assert abs(got.k0 - ref.k0) / ref.k0 < AGREE_RTOL
    # the same reduced matrix through the interface, with node coordinates
    _, _, sup, K = bi3_system
    f = np.zeros(K.shape[0])
    f[::7] = 1.0
    fac = sparse.analyze(K, sheet.vertices, dof_node=sup.free // 3, backend=backend)
    fac.factor(K)
    u = fac.solve(f)
    u_ref = sparse.solve(K, f)
    assert abs(f @ u - f @ u_ref) / abs(f @ u_ref) < AGREE_RTOL


def test_cli_solver_option(capsys):
    from wovenscan.cli import main

    ks = {}
    for name in INSTALLED:
        assert main(["simulate", "stiffness", "bi3", "--h", "20", "--json", "--solver", name]) == 0
        rec = json.loads(capsys.readouterr().out)
        assert rec["solver"] == name
        ks[name] = rec["results"]["woven"]["k0"]
    k = ks["multifrontal"]
    assert all(abs(v - k) / k < AGREE_RTOL for v in ks.values()), ks


def test_bad_backend_names():
    spd, _ = spd_and_indefinite()
    with pytest.raises(SolverError, match="unknown backend 'mumps'"):
        sparse.analyze(spd, backend="mumps")
    with pytest.raises(SolverError, match="unknown backend"):
        with sparse.use_backend("nope"):
            pass
    fac = sparse.analyze(spd, backend="superlu")
    with pytest.raises(SolverError, match="factor a matrix first"):
        fac.solve(np.ones(spd.shape[0]))
    with pytest.raises(SolverError, match="expected 80 rows"):
        fac.factor(spd)
        fac.solve(np.ones(3))


def test_small_solves_default_to_superlu_and_ours_when_named():
    """Below ND_MIN_DOFS the default one-shot solve is SuperLU's symmetric mode; our LDLᵀ
    when ``multifrontal`` is named."""
    spd, _ = spd_and_indefinite()
    b = np.ones(spd.shape[0])
    res = sparse.solve_checked(spd, b)
    x, info = res.x, res.info
    assert info.backend == "superlu" and info.method == "superlu-mmd" and not info.tried
    assert np.linalg.norm(spd @ x - b) < 1e-12 * np.linalg.norm(b) * 1e3
    info = sparse.solve_checked(spd, b, backend="multifrontal").info
    assert info.method == "ldl-mmd"


def test_solve_returns_an_array_and_solve_checked_a_result():
    """One return type per function: ``solve`` the solution, ``solve_checked`` a
    SolveResult with the same solution and its info; the deprecated ``info=True`` still
    gives the old (x, info) pair, with a DeprecationWarning."""
    spd, _ = spd_and_indefinite()
    b = np.arange(spd.shape[0], dtype=float)
    x = sparse.solve(spd, b)
    res = sparse.solve_checked(spd, b)
    assert isinstance(x, np.ndarray) and isinstance(res, sparse.SolveResult)
    assert isinstance(res.info, sparse.SolveInfo) and res.info.method == "superlu-mmd"
    np.testing.assert_array_equal(res.x, x)
    assert np.linalg.norm(spd @ x - b) < 1e-9 * np.linalg.norm(b)
    with pytest.warns(DeprecationWarning, match="solve_checked"):
        x_old, info_old = sparse.solve(spd, b, info=True)
    np.testing.assert_array_equal(x_old, x)
    assert info_old.method == res.info.method


#: a factor's reconstruction L D Lᵀ (or L Lᵀ) against the permuted matrix, relative to
#: max|K|: round-off of a few dot products of length <= the front size
RECONSTRUCT_RTOL = 1e-14


def _ldl_factor_dense(ldl):
    """Unit-lower L (n, n) of a SupernodalLDL from its supernode blocks (column-major nr × nc)."""
    L = np.zeros((ldl.n, ldl.n))
    for s in range(len(ldl.sstart) - 1):
        f, nc = ldl.sstart[s], ldl.sstart[s + 1] - ldl.sstart[s]
        rows = ldl.rows[ldl.rptr[s]:ldl.rptr[s + 1]]
        blk = ldl.X[ldl.xptr[s]:ldl.xptr[s + 1]].reshape(nc, len(rows)).T
        for c in range(nc):
            L[rows[c:], f + c] = blk[c:, c]
    return L


def _multifrontal_factor_dense(mf):
    """Lower L (m, m) of a MultifrontalCholesky from its fronts (packed L11, column-major L21)."""
    s = mf._sym
    L = np.zeros((mf.m, mf.m))
    for t in range(s["T"]):
        a, p, o = s["start"][t], s["stop"][t] - s["start"][t], s["loff"][t]
        bnd = s["bidx"][s["bptr"][t]:s["bptr"][t + 1]]
        for j in range(p):
            L[a + j:a + p, a + j] = mf._L[o:o + p - j]
            o += p - j
        L[np.ix_(bnd, np.arange(a, a + p))] = mf._L[o:o + len(bnd) * p].reshape(p, len(bnd)).T
    return L


def test_our_factors_reconstruct_the_permuted_matrix():
    """L D Lᵀ of the supernodal LDLᵀ (definite and indefinite) and L Lᵀ of the multifrontal
    Cholesky equal P K Pᵀ to round-off -- the truth the factor kernels must keep."""
    from test_solver_linalg import grid_laplacian
    from wovenscan.sparse._ldl import SupernodalLDL

    for K in spd_and_indefinite():
        ldl = SupernodalLDL(K.indptr, K.indices, sparse.minimum_degree(K))
        assert ldl.factor(K.data)
        L, Kp = _ldl_factor_dense(ldl), K.toarray()[np.ix_(ldl.P, ldl.P)]
        assert np.abs(L @ np.diag(ldl.D) @ L.T - Kp).max() <= RECONSTRUCT_RTOL * np.abs(Kp).max()
    K, coords, dn = grid_laplacian(12)
    fac = sparse.analyze(K, coords, dof_node=dn, backend="multifrontal", ordering="nd")
    fac.factor(K)
    mf = fac._impl._mf
    L, Kp = _multifrontal_factor_dense(mf), K.toarray()[np.ix_(fac._impl.perm, fac._impl.perm)]
    assert mf._sym["T"] > 3
    assert np.abs(L @ L.T - Kp).max() <= RECONSTRUCT_RTOL * np.abs(Kp).max()
