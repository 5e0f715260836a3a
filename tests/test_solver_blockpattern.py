"""The block pattern and the free-DOF reduction against their scipy definitions
(np.unique of the node-pair keys; K[free][:, free] of the assembled CSR)."""

import numpy as np
import pytest
import scipy.sparse as sp

from wovenscan.geometry import corner_mesh
from wovenscan.solver import make_supports, sheet_model
from wovenscan.solver.blockpattern import BlockPattern
from wovenscan.solver.model import mesh_edges


def _unique_reference(n, families):
    keys = [np.arange(n, dtype=np.int64) * (n + 1)]
    for nodes in families:
        nodes = np.asarray(nodes, dtype=np.int64)
        keys.append((nodes[:, :, None] * n + nodes[:, None, :]).reshape(-1))
    uniq, inv = np.unique(np.concatenate(keys), return_inverse=True)
    return uniq // n, uniq % n, inv


@pytest.fixture(scope="module")
def bi3():
    sheet = corner_mesh(3, h=10.0)
    return sheet, sheet_model(sheet)


def test_block_pattern_is_the_sorted_unique_pairs(bi3):
    _, model = bi3
    fams = [s.nodes for _, s in model.families()]
    rng = np.random.default_rng(0)
    fams_rand = [rng.integers(0, 40, (30, 2)), rng.integers(0, 40, (20, 4)), rng.integers(0, 40, (5, 6))]
    for n, families in ((model.n_nodes, fams), (45, fams_rand)):  # 45: isolated nodes too
        pat = BlockPattern(n, families)
        row, col, inv = _unique_reference(n, families)
        assert np.array_equal(pat.block_row, row) and np.array_equal(pat.block_col, col)
        assert np.array_equal(pat.indptr, np.concatenate([[0], np.cumsum(np.bincount(row, minlength=n))]))
        got = np.concatenate([pat.diag_map] + [m.reshape(-1) for m in pat.maps])
        assert np.array_equal(got, inv)
    with pytest.raises(ValueError, match="element nodes out of range"):
        BlockPattern(3, [np.array([[0, 3]])])
    with pytest.raises(ValueError, match=r"families: every connectivity must be a \(m, p\) array"):
        BlockPattern(3, [np.array([0, 1])])
    empty = BlockPattern(4, [np.zeros((0, 3), np.int64), np.array([[0, 1]])])  # an empty family
    assert empty.n_blocks == 6 and empty.maps[0].shape == (0, 9)


def test_reduction_is_the_free_submatrix(bi3):
    sheet, model = bi3
    K = model.evaluate(geometric=False).K
    sup = make_supports(sheet.n_vertices, clamp=sheet.meta["patch_far_corners"])
    rng = np.random.default_rng(1)
    n3 = 3 * model.n_nodes
    for free in (sup.free, np.sort(rng.choice(n3, n3 // 2, replace=False)), rng.permutation(n3)[: n3 // 3]):
        ref = K[free][:, free].tocsr()
        ref.sort_indices()
        got = model.pattern.reduce(K, free)
        assert np.array_equal(got.indptr, ref.indptr) and np.array_equal(got.indices, ref.indices)
        assert np.array_equal(got.data, ref.data)
    with pytest.raises(ValueError, match="free: DOF indices must be distinct"):
        model.pattern.reduction(np.array([0, 0, 1]))


def test_mesh_edges_match_row_unique():
    faces = corner_mesh(3, h=10.0).faces
    edges, inv, face_of, local = mesh_edges(faces)
    he = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1).reshape(-1, 2)
    ref, rinv = np.unique(np.sort(he, axis=1), axis=0, return_inverse=True)
    assert np.array_equal(edges, ref) and np.array_equal(inv, rinv.reshape(-1))
    assert np.array_equal(edges[inv], np.sort(he, axis=1))
