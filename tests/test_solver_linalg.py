"""Nested-dissection ordering and the multifrontal Cholesky against independent truths
(SuperLU on the same matrix, residuals, the separator property of the ordering)."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from wovenscan.errors import SolverError
from wovenscan.geometry import corner_mesh
from wovenscan.solver import linalg, linear_solve, make_supports, nodal_load, sheet_model
from wovenscan.sparse import backends, multifrontal

#: agreement of two direct solves of the same well-conditioned system
AGREE_RTOL = 1e-9


@pytest.fixture(scope="module")
def bi3_system():
    """Reduced stiffness of a woven Bi3 (h = 5 mm), three corners clamped."""
    sheet = corner_mesh(3, h=5.0)
    model = sheet_model(sheet)
    sup = make_supports(sheet.n_vertices, clamp=sheet.meta["patch_far_corners"])
    K = model.pattern.reduce(model.evaluate(geometric=False).K, sup.free)
    return sheet, model, sup, K


def grid_laplacian(n, dofs=3):
    """(n×n)-node grid, 5-point Laplacian + identity, Kronecker 3 DOFs per node; coords."""
    T = sp.diags([-np.ones(n - 1), 2.0 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1])
    A = sp.kron(T, sp.identity(n)) + sp.kron(sp.identity(n), T) + 0.1 * sp.identity(n * n)
    B = np.array([[2.0, 0.5, 0.1], [0.5, 1.5, 0.2], [0.1, 0.2, 1.0]])[:dofs, :dofs]
    K = sp.kron(A, B).tocsr()
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    coords = np.column_stack([j.ravel(), i.ravel(), np.zeros(n * n)]).astype(float)
    return K, coords, np.repeat(np.arange(n * n), dofs)


def test_postorder_numbers_a_complete_tree():
    depth = 4
    lev = np.concatenate([np.full(1 << l, l) for l in range(depth + 1)])
    idx = np.concatenate([np.arange(1 << l) for l in range(depth + 1)])
    key = linalg._postorder(lev, idx, depth)
    assert np.array_equal(np.sort(key), np.arange(2 ** (depth + 1) - 1))  # a bijection
    # every child comes right before its subtree's end, and before its parent
    parent = linalg._postorder(np.maximum(lev - 1, 0), idx >> 1, depth)
    assert np.all(key[lev > 0] < parent[lev > 0])
    assert key[0] == 2 ** (depth + 1) - 2  # the root is last
    l2, i2 = linalg._decode_keys(key, depth)
    assert np.array_equal(l2, lev) and np.array_equal(i2, idx)


def test_dissection_separates_the_matrix_graph(bi3_system):
    """Two nodes coupled by an element lie in tree nodes of which one is an ancestor of
    the other (the property that makes the multifrontal elimination exact)."""
    sheet, _, sup, K = bi3_system
    dof_node = sup.free // 3
    used, local = np.unique(dof_node, return_inverse=True)
    G = linalg.node_graph(K, local, len(used))
    assert abs(G - G.T).sum() == 0
    key, depth = linalg.dissection_tree(sheet.vertices[used], G, leaf=16)
    assert depth >= 5
    lev, idx = linalg._decode_keys(key, depth)
    C = G.tocoo()
    li, pi, lj, pj = lev[C.row], idx[C.row], lev[C.col], idx[C.col]

    def anc(la, pa, lb, pb):
        return (la <= lb) & ((pb >> np.maximum(lb - la, 0)) == pa)

    assert np.all(anc(li, pi, lj, pj) | anc(lj, pj, li, pi))
    order = linalg.nested_dissection(sheet.vertices[used], G, leaf=16)
    assert np.array_equal(np.sort(order), np.arange(len(used)))
    perm = linalg.dof_permutation(order, local)
    assert np.array_equal(np.sort(perm), np.arange(K.shape[0]))
    same = local[perm][1:] == local[perm][:-1]  # DOFs of a node stay adjacent
    assert same.sum() == K.shape[0] - len(used)


def test_multifrontal_cholesky_matches_superlu_on_a_bi3(bi3_system):
    sheet, _, sup, K = bi3_system
    rng = np.random.default_rng(0)
    b = rng.normal(size=(K.shape[0], 2))
    ref = spla.splu(K.tocsc()).solve(b)
    fac = linalg.factorize(K, coords=sheet.vertices, dof_node=sup.free // 3, ordering="nd")
    assert fac.method == "multifrontal-nd"
    x = fac.solve(b)
    assert np.linalg.norm(x - ref) / np.linalg.norm(ref) < AGREE_RTOL
    assert np.linalg.norm(K @ x - b) / np.linalg.norm(b) < 1e-10  # cond(K) ~ 1e9: SuperLU gives ~1e-11
    assert 0 < fac.fill < K.shape[0] * (K.shape[0] + 1) // 2  # sparse, not dense
    x1 = fac.solve(b[:, 0])
    assert x1.shape == (K.shape[0],) and np.allclose(x1, x[:, 0], rtol=0, atol=1e-12 * np.abs(x).max())


def test_nd_fill_grows_like_n_log_n_on_grids():
    """Nested dissection on an n×n grid: fill O(N log N) (N = n²); a band ordering
    would give O(N^1.5). Doubling n (4× the nodes) must give less than 4·(1 + log 4 /
    log N) ≈ 6 times the fill; O(N^1.5) would give 8."""
    fills = []
    for n in (24, 48):
        K, coords, dn = grid_laplacian(n)
        fac = linalg.factorize(K, coords=coords, dof_node=dn, ordering="nd", leaf=16)
        b = np.ones(K.shape[0])
        assert np.linalg.norm(K @ fac.solve(b) - b) / np.linalg.norm(b) < 1e-12
        fills.append(fac.fill)
    assert fills[1] / fills[0] < 6.0, fills


def test_linear_stiffness_same_with_nested_dissection(bi3_system, monkeypatch):
    """K_0 of a Bi3 through the multifrontal path equals the SuperLU path to 1e-9."""
    sheet, model, sup, _ = bi3_system
    node = int(sheet.centre)
    f = nodal_load(sheet.n_vertices, [node], [0.0, 0.0, -1.0])
    r_mmd = linear_solve(model, sup, f, prestress=False)
    monkeypatch.setattr(backends, "ND_MIN_DOFS", 0)
    r_nd = linear_solve(model, sup, f, prestress=False)
    assert "factor_numeric" in r_nd.times and "factor_numeric" not in r_mmd.times
    k_mmd, k_nd = 1.0 / r_mmd.compliance, 1.0 / r_nd.compliance
    assert abs(k_nd - k_mmd) / k_mmd < AGREE_RTOL
    assert r_nd.residual < 1e-10
    assert abs(r_nd.e_stretch - r_mmd.e_stretch) < 1e-9


def test_indefinite_matrix_falls_back_to_pivoting():
    K, coords, dn = grid_laplacian(12)
    K = (K - 2.0 * sp.identity(K.shape[0])).tocsr()  # symmetric indefinite, nonsingular
    with pytest.raises(SolverError, match="not positive definite"):
        linalg.factorize(K, coords=coords, dof_node=dn, ordering="nd")
    b = np.arange(K.shape[0], dtype=float)
    res = linalg.solve_checked(K, b, coords=coords, dof_node=dn, ordering="nd")
    x, info = res.x, res.info
    assert info.tried and info.tried[0].startswith("nd: ")
    assert np.linalg.norm(K @ x - b) / np.linalg.norm(b) < 1e-10
    with pytest.raises(SolverError, match="singular"):
        linalg.solve(sp.csr_matrix((3, 3)), np.ones(3))


def test_bad_arguments():
    K, coords, dn = grid_laplacian(4)
    with pytest.raises(SolverError, match="ordering: unknown value 'metis'"):
        linalg.factorize(K, ordering="metis")
    with pytest.raises(SolverError, match="ordering 'nd': needs coords"):
        linalg.factorize(K, ordering="nd")
    with pytest.raises(SolverError, match="dof_node: expected 48 entries"):
        linalg.factorize(K, coords=coords, dof_node=dn[:-1], ordering="nd")
    with pytest.raises(SolverError, match="dof_node: node index out of range"):
        linalg.factorize(K, coords=coords[:3], dof_node=dn, ordering="nd")


def test_blas_threads_restores_the_thread_count():
    handles = linalg.blas_threads.handles()
    before = [g() for _, g in handles]
    with linalg.blas_threads(1):
        assert all(g() == 1 for _, g in handles)
    assert [g() for _, g in handles] == before


def test_threaded_fronts_give_the_same_factor(bi3_system, monkeypatch):
    """Large fronts on several BLAS threads: same solution, thread count restored."""
    sheet, _, sup, K = bi3_system
    b = np.random.default_rng(1).normal(size=K.shape[0])
    handles = linalg.blas_threads.handles()
    before = [g() for _, g in handles]
    x1 = linalg.factorize(K, coords=sheet.vertices, dof_node=sup.free // 3, ordering="nd", threads=1).solve(b)
    monkeypatch.setattr(multifrontal, "PARALLEL_FRONT_ROWS", 0)  # every front on 2 threads
    x2 = linalg.factorize(K, coords=sheet.vertices, dof_node=sup.free // 3, ordering="nd", threads=2).solve(b)
    assert np.linalg.norm(x2 - x1) / np.linalg.norm(x1) < 1e-10
    assert [g() for _, g in handles] == before
    with linalg.blas_threads(1) as bt:
        bt.set(2)
        assert all(g() == 2 for _, g in handles)
    assert [g() for _, g in handles] == before


def test_default_threads_follow_the_openblas_setting():
    # batch workers lower OpenBLAS's threads; the large fronts must not use more
    if not linalg.blas_threads.handles():  # no OpenBLAS with a thread-count setter: one thread
        assert linalg.default_threads() == 1
        return
    with linalg.blas_threads(1):
        assert linalg.default_threads() == 1
    with linalg.blas_threads(2):
        assert linalg.default_threads() == 2


def test_node_graph_is_the_collapsed_pattern(bi3_system):
    """The compiled node graph equals the pattern of P·|K|·Pᵀ without its diagonal
    (P: the DOF-to-node incidence), also for a matrix whose node blocks are not full."""
    _, _, sup, K = bi3_system
    rng = np.random.default_rng(3)
    A = sp.random(60, 60, density=0.05, random_state=4, format="csr")
    A = (A + A.T).tocsr()
    # rows of one node with as many entries as the node's previous row but other
    # columns (the shortcut for repeated row patterns must not skip them), and rows
    # with exactly the previous row's columns
    C = sp.lil_matrix((12, 12))
    for r, cols in enumerate([[0, 3], [1, 4], [1, 4], [5, 9], [5, 9], [6, 9], [2, 7], [8, 11], [10, 11],
                              [0, 1], [2, 3], [4, 5]]):
        C[r, cols] = 1.0
    C = (C + C.T).tocsr()
    for M, dn in ((K, sup.free // 3), (A, rng.integers(0, 25, 60)), (C, np.arange(12) // 3)):
        used, local = np.unique(dn, return_inverse=True)
        P = sp.csr_matrix((np.ones(len(local)), (local, np.arange(len(local)))), shape=(len(used), len(local)))
        B = sp.csr_matrix(M, copy=True)
        B.data = np.ones_like(B.data)
        ref = (P @ B @ P.T).tolil()
        ref.setdiag(0)
        ref = sp.csr_matrix(ref)
        ref.eliminate_zeros()
        for form in (sp.csr_matrix(M), sp.csc_matrix(M)):
            G = linalg.node_graph(form, local, len(used))
            assert (G != 0).nnz == G.nnz
            assert abs((G != 0).astype(int) - (ref != 0).astype(int)).sum() == 0


def test_median_sides_ranks_like_lexsort():
    """Upper/lower half of every part by a stable sort, ties included."""
    from wovenscan.solver import _frontal

    rng = np.random.default_rng(5)
    lab = rng.integers(0, 7, 500)
    proj = np.round(rng.normal(size=500), 1)  # many ties
    o = np.lexsort((proj, lab))
    cnt = np.bincount(lab, minlength=7)
    start = np.concatenate([[0], np.cumsum(cnt)])[:-1]
    rank = np.empty(500, np.int64)
    rank[o] = np.arange(500) - start[lab[o]]
    ref = np.where(rank >= cnt[lab] // 2, 1, -1)
    assert np.array_equal(_frontal.median_sides(lab, proj, 7), ref)


def test_tree_parallel_factor_is_the_serial_factor(bi3_system, monkeypatch):
    """Subtrees on two worker threads (dynamic schedule) give the serial factor's
    solution; a matrix that is not positive definite fails the same way in both."""
    monkeypatch.setattr(multifrontal, "PARALLEL_MIN_FLOPS", 0.0)
    sheet, _, sup, K = bi3_system
    coords, dn = sheet.vertices, sup.free // 3
    b = np.random.default_rng(2).normal(size=(K.shape[0], 3))
    f1 = linalg.factorize(K, coords=coords, dof_node=dn, ordering="nd", threads=1)
    f2 = linalg.factorize(K, coords=coords, dof_node=dn, ordering="nd", threads=2)
    assert f1.fill == f2.fill
    assert f1._impl.workers == 1 and f2._impl.workers == 2
    x1, x2 = f1.solve(b), f2.solve(b)
    assert np.linalg.norm(x2 - x1) / np.linalg.norm(x1) < 1e-12
    assert np.linalg.norm(K @ x2 - b) / np.linalg.norm(b) < 1e-10
    Kbad = (K - 2.0 * abs(K).max() * sp.identity(K.shape[0])).tocsr()
    for th in (1, 2):
        with pytest.raises(SolverError, match="not positive definite"):
            linalg.factorize(Kbad, coords=coords, dof_node=dn, ordering="nd", threads=th)


def test_run_tasks_respects_the_tree_and_reports_errors():
    import threading
    import time as _time

    # task tree: 0,1 -> 4; 2,3 -> 5; 4,5 -> 6
    parent = np.array([4, 4, 5, 5, 6, 6, -1])
    done, lock = [], threading.Lock()

    def run(i, exclusive):
        _time.sleep(0.002 * (i % 3))
        kids = np.flatnonzero(parent == i)
        with lock:
            assert all(int(c) in done for c in kids)
            done.append(i)

    tasks = [(float(7 - i), i) for i in range(7)]
    assert linalg._run_tasks(tasks, parent, 2, run, lambda: None) is None
    assert sorted(done) == list(range(7)) and done[-1] == 6

    def bad(i, exclusive):
        if i == 2:
            raise SolverError("boom")

    err = linalg._run_tasks(tasks, parent, 2, bad, lambda: None)
    assert isinstance(err, SolverError) and str(err) == "boom"


def test_interval_arena_helpers():
    assert linalg._iv_union([(5, 2), (0, 3), (3, 1), (10, 0)]) == [(0, 4), (5, 2)]
    assert linalg._iv_minus([(0, 10)], (3, 4)) == [(0, 3), (7, 3)]
    assert linalg._iv_minus([(0, 3), (5, 5)], (2, 4)) == [(0, 2), (6, 4)]
    assert linalg._first_fit([(0, 2), (6, 4)], 3) == 6
    with pytest.raises(SolverError, match="no room"):
        linalg._first_fit([(0, 2)], 3)


def test_small_factorisations_run_serially():
    K, coords, dn = grid_laplacian(16)
    f = linalg.factorize(K, coords=coords, dof_node=dn, ordering="nd", leaf=16, threads=2)
    assert 0 < f._impl.flops < linalg.PARALLEL_MIN_FLOPS and f._impl.workers == 1
    b = np.ones(K.shape[0])
    assert np.linalg.norm(K @ f.solve(b) - b) / np.linalg.norm(b) < 1e-12


def test_disconnected_parts_and_empty_matrix(monkeypatch):
    """Two disconnected grids: the first separator is empty (a front without own DOFs);
    an empty matrix factorises and solves to an empty vector."""
    monkeypatch.setattr(multifrontal, "PARALLEL_MIN_FLOPS", 0.0)
    K1, c1, d1 = grid_laplacian(10)
    K = sp.block_diag([K1, 2.0 * K1]).tocsr()
    coords = np.vstack([c1, c1 + [100.0, 0.0, 0.0]])
    dn = np.concatenate([d1, d1 + len(c1)])
    b = np.random.default_rng(4).normal(size=K.shape[0])
    for th in (1, 2):
        f = linalg.factorize(K, coords=coords, dof_node=dn, ordering="nd", leaf=8, threads=th)
        assert f._impl.workers == th
        assert np.linalg.norm(K @ f.solve(b) - b) / np.linalg.norm(b) < 1e-12
        assert (f._impl._stop - f._impl._start == 0).any()  # a front without own DOFs
    E = sp.csr_matrix((0, 0))
    mf = linalg.MultifrontalCholesky(E, np.zeros(0, np.int64), 0)
    assert mf.fill == 0 and mf.solve(np.zeros(0)).shape == (0,)


def test_cut_scan_counts_like_cut_sets():
    """All candidate cuts counted in one pass equal, candidate by candidate, the
    one-sided separators of :func:`cut_sets` at the same (sampled) median; one part is
    larger than the median sample, so its threshold comes from every 2nd member."""
    from wovenscan.solver import _frontal

    K, coords, dn = grid_laplacian(60, dofs=1)
    G = linalg.node_graph(K, dn, 3600)
    gp, gi = G.indptr.astype(np.int64), G.indices.astype(np.int64)
    rng = np.random.default_rng(2)
    x = coords[:, :2] + rng.normal(scale=0.05, size=(3600, 2))  # no ties in projections
    label = (coords[:, 0] > 20).astype(np.int64)  # parts of 1260 and 2340 nodes
    assert np.bincount(label).max() > _frontal.SCAN_SAMPLE
    idx = np.arange(3600, dtype=np.int64)[rng.random(3600) > 0.1]  # some nodes inactive
    lab = label[idx]
    angles = np.linspace(0, np.pi, 12, endpoint=False)
    got = _frontal.cut_scan(gp, gi, idx, lab, x[idx, 0], x[idx, 1], np.cos(angles), np.sin(angles), 2)
    for c, a in enumerate(angles):
        proj = x[idx, 0] * np.cos(a) + x[idx, 1] * np.sin(a)
        side = np.zeros(3600, np.int8)
        for part in range(2):
            mem = np.flatnonzero(lab == part)
            step = -(-len(mem) // _frontal.SCAN_SAMPLE)
            sample = np.sort(proj[mem[::step]])
            side[idx[mem]] = np.where(proj[mem] >= sample[len(sample) // 2], 1, -1)
        _, _, n_up, n_lo = _frontal.cut_sets(gp, gi, idx, side, label, 2)
        assert np.array_equal(got[:, c], np.minimum(n_up, n_lo)), c
        assert got[:, c].min() > 0


def test_more_cut_directions_give_a_cheaper_factor():
    """Twelve cut directions per bisection instead of the two principal axes: fewer
    flops on a Bi3 (measured 8.6 % fewer at h = 2.5 mm; 19 % at 108,871 nodes), the
    same solution."""
    sheet = corner_mesh(3, h=2.5)
    model = sheet_model(sheet)
    sup = make_supports(sheet.n_vertices, clamp=sheet.meta["patch_far_corners"])
    K = model.pattern.reduce(model.evaluate(geometric=False).K, sup.free)
    used, local = np.unique(sup.free // 3, return_inverse=True)
    G = linalg.node_graph(K, local, len(used))
    b = np.random.default_rng(0).normal(size=K.shape[0])
    flops, xs = [], []
    for d in (2, linalg.CUT_DIRECTIONS):
        key, depth = linalg.dissection_tree(sheet.vertices[used], G, directions=d)
        perm = linalg.dof_permutation(np.argsort(key, kind="stable"), local)
        mf = linalg.MultifrontalCholesky(K, key[local[perm]], depth, perm=perm)
        flops.append(mf.flops)
        x = np.empty_like(b)
        x[perm] = mf.solve(b[perm])
        xs.append(x)
    assert flops[1] < 0.95 * flops[0], flops
    assert np.linalg.norm(xs[1] - xs[0]) / np.linalg.norm(xs[0]) < AGREE_RTOL
    with pytest.raises(SolverError, match="dissection_tree: directions must be 1..64, got 65"):
        linalg.dissection_tree(sheet.vertices[used], G, directions=65)


def test_int64_indices_give_the_same_factor(bi3_system):
    """K's index arrays are read as scipy holds them (int32 here, int64 past 2^31
    entries): both give the same solution."""
    sheet, _, sup, K = bi3_system
    K = K.tocsc()
    K64 = K.copy()  # scipy's constructors would downcast the index arrays again
    K64.indices, K64.indptr = K.indices.astype(np.int64), K.indptr.astype(np.int64)
    assert K.indices.dtype == np.int32 and K64.indices.dtype == np.int64
    b = np.random.default_rng(4).normal(size=K.shape[0])
    x = [linalg.factorize(M, coords=sheet.vertices, dof_node=sup.free // 3, ordering="nd").solve(b) for M in (K, K64)]
    assert np.linalg.norm(x[1] - x[0]) / np.linalg.norm(x[0]) < 1e-12
