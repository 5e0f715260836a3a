"""Fill-reducing orderings of mesh stiffness matrices from the node coordinates.

The stiffness matrices of triangulated sheets are symmetric with three DOFs per node;
the rotation-free plate element couples the 2-ring of every node, so a row carries
about 56 nonzeros. On such a 2-D-like graph a **nested-dissection** ordering keeps the
fill at O(n log n) and the factorisation work at O(n^1.5) (George 1973, SIAM J. Numer.
Anal. 10(2) 345; Lipton, Rose & Tarjan 1979, SIAM J. Numer. Anal. 16(2) 346), where a
minimum-degree ordering leaves more fill. The separators here come from the geometry:
each part is bisected at the median of its nodes' projection on the direction (of
:data:`CUT_DIRECTIONS`, in the part's principal plane) whose cut gives the smallest
vertex separator in the matrix graph, as in coordinate nested dissection (Heath &
Raghavan 1995, SIAM J. Matrix Anal. Appl. 16(1) 235); several directions find the
narrow cuts across the ribbons of a woven sheet that the two principal axes miss.

Functions
---------
- :func:`node_graph` -- the node adjacency of a DOF matrix.
- :func:`dissection_tree` / :func:`nested_dissection` -- the ordering (all parts of a
  level split at once, the graph passes compiled in :mod:`wovenscan.sparse._frontal`).
- :func:`dof_permutation` -- the DOF permutation that keeps the DOFs of a node together.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import SolverError

#: parts with fewer nodes than this are not bisected further (smaller leaves make more,
#: smaller fronts, whose BLAS calls are dominated by their overhead)
LEAF_NODES = 64
#: cut directions tried per bisection, evenly spaced in angle: the two principal axes
#: alone miss the cuts along the ribbons of a woven sheet and leave a more expensive
#: factor (``pipelines/results/solver_scaling.md`` and
#: ``tests/test_solver_linalg.py::test_more_cut_directions_give_a_cheaper_factor``)
CUT_DIRECTIONS = 12


def node_graph(K: sp.spmatrix, dof_node: np.ndarray, n_nodes: int) -> sp.csr_matrix:
    """Node adjacency (n_nodes × n_nodes, CSR, no diagonal) of a DOF matrix.

    Parameters
    ----------
    K : (m, m) sparse
        Matrix on the DOFs.
    dof_node : (m,) int
        Node of each DOF.
    n_nodes : int
        Number of nodes (nodes without a DOF are isolated).

    A CSC matrix is read by columns (the graph of Kᵀ, the same for the symmetric
    matrices here), anything else by rows.
    """
    from . import _frontal as fr

    if not sp.isspmatrix_csc(K):  # a CSC matrix is read column by column (its transpose's rows)
        K = sp.csr_matrix(K)
    dof_node = np.asarray(dof_node, np.int64)
    if dof_node.shape[0] != K.shape[0]:
        raise SolverError(f"dof_node: expected {K.shape[0]} entries (one per row of K), got {dof_node.shape[0]}")
    order = np.argsort(dof_node, kind="stable")
    # K's index arrays as scipy holds them (int32 below 2^31 entries): an int64 copy
    # would be 150 MB of fresh memory at 1e5 nodes
    indptr, indices = fr.node_adjacency(K.indptr, K.indices, dof_node, order, int(n_nodes))
    return sp.csr_matrix((np.ones(len(indices)), indices, indptr), shape=(n_nodes, n_nodes))


def nested_dissection(coords: np.ndarray, graph: sp.spmatrix, *, leaf: int = LEAF_NODES,
                      directions: int = CUT_DIRECTIONS) -> np.ndarray:
    """Nested-dissection ordering of the nodes of a mesh (see :func:`dissection_tree`).

    Returns
    -------
    order : (n,) int
        ``order[k]`` is the node eliminated k-th.
    """
    key, _ = dissection_tree(coords, graph, leaf=leaf, directions=directions)
    return np.argsort(key, kind="stable")


def dissection_tree(coords: np.ndarray, graph: sp.spmatrix, *, leaf: int = LEAF_NODES,
                    directions: int = CUT_DIRECTIONS):
    """Nested-dissection tree of the nodes of a mesh.

    Every part is split at the median of its nodes' projection on one of ``directions``
    directions, evenly spaced in angle (180°/``directions`` apart) in the plane of its
    two principal axes (eigenvectors of the coordinate covariance); the vertex
    separator is the set of nodes of one half with a graph neighbour in the other, and
    per part the direction and half giving the smallest separator are kept (all
    directions are counted in one pass over the graph, :func:`_frontal.cut_scan`). The
    two halves are ordered first (recursively), their separator last. All parts of one
    level are split together (no loop over nodes or parts in Python).

    Parameters
    ----------
    coords : (n, 3) float
        Node coordinates (mm).
    graph : (n, n) sparse
        Symmetric adjacency of the matrix graph (two nodes coupled by an element).
    leaf : int
        Parts smaller than this are not split further.
    directions : int
        Cut directions tried per split (1..64; 1: the largest principal axis only, 2:
        the two principal axes).

    Returns
    -------
    key : (n,) int
        Post-order number (:func:`_postorder`) of each node's tree node in a complete
        binary tree of depth ``depth``; sorting the nodes by it is the ordering.
    depth : int
    """
    x = np.asarray(coords, np.float64).reshape(-1, 3)
    n = len(x)
    if n == 0:
        return np.zeros(0, np.int64), 0
    from . import _frontal as fr

    directions = int(directions)
    if not 1 <= directions <= 64:
        raise SolverError(f"dissection_tree: directions must be 1..64, got {directions}")
    angles = np.pi * np.arange(directions) / directions
    G = sp.csr_matrix(graph)
    gp, gi = G.indptr.astype(np.int64, copy=False), G.indices.astype(np.int64, copy=False)
    depth = max(0, int(np.ceil(np.log2(max(n / float(leaf), 1.0)))))
    label = np.zeros(n, np.int64)      # part at the current level
    active = np.ones(n, bool)          # not yet placed in a separator or a finished leaf
    tree_level = np.full(n, depth, np.int64)
    tree_label = np.zeros(n, np.int64)
    for lev in range(depth):
        idx = np.flatnonzero(active)
        if len(idx) == 0:
            break
        lab = label[idx]
        nparts = 1 << lev
        cnt = np.bincount(lab, minlength=nparts).astype(np.float64)
        # small parts stop here: they become leaves of the tree at this level
        small = cnt[lab] < leaf
        if small.any():
            s = idx[small]
            tree_level[s], tree_label[s] = lev, label[s]
            active[s] = False
            idx, lab = idx[~small], lab[~small]
            if len(idx) == 0:
                break
        c, C = fr.part_moments(x, idx, lab, nparts)
        C += np.eye(3) * 1e-30
        _, vec = np.linalg.eigh(C)
        # candidate cuts: the median planes normal to `directions` directions in the
        # plane of the part's two principal axes; keep, per part, the smallest
        # separator (all candidates counted in one graph pass)
        p0, p1 = fr.part_project(x, idx, lab, c, np.ascontiguousarray(vec[:, :, 2]),
                                 np.ascontiguousarray(vec[:, :, 1]))
        sizes = fr.cut_scan(gp, gi, idx, lab, p0, p1, np.cos(angles), np.sin(angles), nparts)
        best = angles[np.argmin(sizes, axis=1)][lab]
        proj = p0 * np.cos(best) + p1 * np.sin(best)
        side = np.zeros(n, np.int8)  # 0: not active
        side[idx] = fr.median_sides(lab, proj, nparts)
        # separator: the nodes of one side with a neighbour on the other side in the
        # same part; the smaller of the two sides' candidate sets
        up, lo, n_up, n_lo = fr.cut_sets(gp, gi, idx, side, label, nparts)
        flip = n_lo < n_up  # per part: take the lower side's boundary as separator
        side[idx] *= np.where(flip[lab], -1, 1).astype(np.int8)  # separator side is +1
        sep = np.where(flip[label], lo, up)
        s = np.flatnonzero(sep)
        tree_level[s], tree_label[s] = lev, label[s]
        active[s] = False
        rest = idx[~sep[idx]]
        label[rest] = 2 * label[rest] + (side[rest] == 1)
    rest = np.flatnonzero(active)
    tree_level[rest], tree_label[rest] = depth, label[rest]
    return _postorder(tree_level, tree_label, depth), depth


def _subtree_size(level, depth):
    return (np.int64(1) << (depth - np.asarray(level, np.int64) + 1)) - 1


def _postorder(level: np.ndarray, index: np.ndarray, depth: int) -> np.ndarray:
    """Post-order number of tree node (level l, index p) of a complete binary tree.

    The nodes before it are its own descendants (S_l − 1 of them, S_l = 2^(depth−l+1)
    − 1) and, for every level k ≤ l where its path turns right, the whole left
    sibling subtree (S_k nodes).
    """
    level = np.asarray(level, np.int64)
    index = np.asarray(index, np.int64)
    key = _subtree_size(level, depth) - 1
    for k in range(1, depth + 1):
        sh = level - k
        on = sh >= 0
        bit = np.where(on, (index >> np.maximum(sh, 0)) & 1, 0)
        key = key + bit * ((np.int64(1) << (depth - k + 1)) - 1)
    return key


def dof_permutation(node_order: np.ndarray, dof_node: np.ndarray) -> np.ndarray:
    """DOF permutation from a node ordering, keeping each node's DOFs together.

    Parameters
    ----------
    node_order : (n,) int
        Nodes in elimination order.
    dof_node : (m,) int
        Node of each DOF.

    Returns
    -------
    perm : (m,) int
        ``perm[k]`` is the DOF eliminated k-th.
    """
    rank = np.empty(len(node_order), np.int64)
    rank[node_order] = np.arange(len(node_order))
    return np.argsort(rank[np.asarray(dof_node, np.int64)], kind="stable")


def dissection_order(K: sp.spmatrix, coords: np.ndarray, dof_node: np.ndarray, *, leaf: int | None = None):
    """Nested-dissection DOF ordering of a stiffness matrix from its node coordinates.

    Parameters
    ----------
    K : (m, m) sparse
        Symmetric matrix on the DOFs.
    coords : (n, 3) float
        Node coordinates (mm).
    dof_node : (m,) int
        Node (row of ``coords``) of each DOF.
    leaf : int, optional
        Parts below this many nodes are not split (default :data:`LEAF_NODES`).

    Returns
    -------
    perm : (m,) int
        ``perm[k]`` is the DOF eliminated k-th.
    dof_key : (m,) int
        Post-order number of the tree node of each DOF in elimination order
        (non-decreasing), as :class:`~wovenscan.sparse.multifrontal.MultifrontalCholesky`
        takes it.
    depth : int
        Depth of the dissection tree.

    Raises
    ------
    SolverError
        ``dof_node`` of the wrong length or out of range.
    """
    m = K.shape[0]
    coords = np.asarray(coords, np.float64).reshape(-1, 3)
    dof_node = np.asarray(dof_node, np.int64).reshape(-1)
    if dof_node.shape[0] != m:
        raise SolverError(f"dof_node: expected {m} entries (one per row of K), got {dof_node.shape[0]}")
    if m and (dof_node.min() < 0 or dof_node.max() >= len(coords)):
        raise SolverError(f"dof_node: node index out of range (coords has {len(coords)} rows)")
    used, local = np.unique(dof_node, return_inverse=True)
    G = node_graph(K, local, len(used))
    key, depth = dissection_tree(coords[used], G, leaf=LEAF_NODES if leaf is None else int(leaf))
    perm = dof_permutation(np.argsort(key, kind="stable"), local)
    return perm, key[local[perm]], depth
