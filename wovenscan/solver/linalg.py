"""Sparse linear algebra of the bar-and-hinge solver: ordering, factorisation, solve.

The stiffness matrices of triangulated sheets are symmetric, 3×3-block structured
(three DOFs per node) and, for the rotation-free plate element (coupled hinges per
triangle, a 2-ring stencil), carry about 56 nonzeros per row. A general minimum-degree
ordering leaves a lot of fill on such matrices; a **nested-dissection** ordering
computed from the node coordinates (recursive bisection of the mesh along each part's
principal axis, with vertex separators taken from the matrix graph, ordered last)
keeps the fill of a 2-D-like surface mesh at O(n log n) and the work at O(n^1.5).

Functions
---------
- :func:`dissection_tree` / :func:`nested_dissection` -- node ordering (vectorized:
  all parts of a level of the bisection tree are split at once).
- :func:`dof_permutation` -- the DOF permutation that keeps the DOFs of a node together.
- :class:`MultifrontalCholesky` -- K = L Lᵀ on the dissection tree with dense fronts
  (LAPACK/BLAS-3 per tree node, numba extend-add).
- :func:`factorize` -- that Cholesky, or SuperLU (minimum degree on Aᵀ+A with
  diagonal pivots; COLAMD with partial pivoting), as a :class:`Factor`.
- :func:`solve` -- direct solve with a residual check and a fallback chain
  (multifrontal → SuperLU symmetric mode → SuperLU partial pivoting).

Measured (woven Bi3 under axial load, quiet 2-core machine, load ~1; the table is
``pipelines/results/solver_scaling.md``): at 108,871 nodes (326,604 free DOFs) the
multifrontal nested dissection orders, factorises and solves in 9.2-10.9 s (L 175 M
nonzeros, peak RSS 3.3 GB; the whole ``linear_stiffness`` call, the process's first
factorisation included, 13.1-16.8 s; fresh processes on a VM whose first touch of idle
memory is slow), SuperLU's minimum degree in 59.9-61.8 s (L+U 294 M, 7.3 GB).
METIS nested dissection (pymetis, measured on the 30,301-node matrix, not a dependency)
leaves 13 % less fill than this geometric one (29.7 M vs 34.2 M exact nonzeros of L).
Alternatives measured on the 10,981-node matrix: CG with a Jacobi preconditioner did
not converge in 5000 iterations (relative residual 1.8e-3); SuperLU's ILU (drop 1e-4)
reported a singular factor; CG with smoothed-aggregation AMG and the six rigid-body
modes (pyamg, not a dependency) took 197 iterations to 1e-8 -- the plate's fourth-order
bending next to the stiff membrane makes K too ill-conditioned for an iterative solve
to compete.
Fronts below :data:`PARALLEL_FRONT_ROWS` rows run on one OpenBLAS thread (thread
start-up costs more than their flops), larger ones on all the process's CPUs
(:class:`blas_threads`); the tree itself is walked serially (a tree-parallel version
could also use both cores on the lower levels: not done).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SolverError

#: parts with fewer nodes than this are not bisected further
LEAF_NODES = 64
#: relative residual ‖K x − b‖/‖b‖ above which a diagonal-pivot factor is rejected
RESIDUAL_RTOL = 1e-8
#: fronts with at least this many rows are factorised with all the BLAS threads asked
#: for (``threads``); smaller ones with one (thread start-up outweighs the flops there)
PARALLEL_FRONT_ROWS = 768


# ============================================================================= ordering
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
    """
    K = sp.csr_matrix(K)
    dof_node = np.asarray(dof_node, np.int64)
    # one representative DOF per node is enough when the pattern is node-block dense;
    # take all DOFs to be safe but collapse duplicates through a sparse product
    m = K.shape[0]
    P = sp.csr_matrix((np.ones(m), (dof_node, np.arange(m))), shape=(n_nodes, m))
    A = sp.csr_matrix(K, copy=True)
    A.data = np.ones_like(A.data)
    G = (P @ A @ P.T).tocsr()
    G.setdiag(0)
    G.eliminate_zeros()
    return G


def nested_dissection(coords: np.ndarray, graph: sp.spmatrix, *, leaf: int = LEAF_NODES,
                      axes: int = 2) -> np.ndarray:
    """Nested-dissection ordering of the nodes of a mesh (see :func:`dissection_tree`).

    Returns
    -------
    order : (n,) int
        ``order[k]`` is the node eliminated k-th.
    """
    key, _ = dissection_tree(coords, graph, leaf=leaf, axes=axes)
    return np.argsort(key, kind="stable")


def dissection_tree(coords: np.ndarray, graph: sp.spmatrix, *, leaf: int = LEAF_NODES, axes: int = 2):
    """Nested-dissection tree of the nodes of a mesh.

    Every part is split at the median of its nodes' projection on one of its principal
    axes (eigenvectors of the coordinate covariance, the ``axes`` largest tried); the
    vertex separator is the set of nodes of one half with a graph neighbour in the
    other, and per part the axis and half giving the smallest separator are kept. The
    two halves are ordered first (recursively), their separator last. All parts of one
    level are split together with array operations (no loop over nodes or parts).

    Parameters
    ----------
    coords : (n, 3) float
        Node coordinates (mm).
    graph : (n, n) sparse
        Symmetric adjacency of the matrix graph (two nodes coupled by an element).
    leaf : int
        Parts smaller than this are not split further.
    axes : int
        Principal axes tried per split (1..3).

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
    G = sp.coo_matrix(graph)
    ei, ej = G.row.astype(np.int64), G.col.astype(np.int64)
    keep = ei != ej
    ei, ej = ei[keep], ej[keep]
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
            cnt = np.bincount(lab, minlength=nparts).astype(np.float64)
        xi = x[idx]
        safe = np.maximum(cnt, 1.0)
        c = np.stack([np.bincount(lab, weights=xi[:, k], minlength=nparts) for k in range(3)], 1) / safe[:, None]
        d = xi - c[lab]
        C = np.empty((nparts, 3, 3))
        for a in range(3):
            for b in range(a, 3):
                C[:, a, b] = C[:, b, a] = np.bincount(lab, weights=d[:, a] * d[:, b], minlength=nparts)
        C += np.eye(3) * 1e-30
        _, vec = np.linalg.eigh(C)
        start = np.concatenate([[0], np.cumsum(cnt.astype(np.int64))])[:-1]
        # try the `axes` principal directions; keep, per part, the smallest separator
        best_size = np.full(nparts, np.iinfo(np.int64).max)
        best_side = np.zeros(len(idx), np.int8)
        for ax in range(axes):
            axis = vec[:, :, 2 - ax]
            proj = np.einsum("ij,ij->i", d, axis[lab])
            o = np.lexsort((proj, lab))
            rank = np.empty(len(idx), np.int64)
            rank[o] = np.arange(len(idx)) - start[lab[o]]
            side = np.zeros(n, np.int8)
            side[idx] = np.where(rank >= (cnt[lab] // 2), 1, -1)  # 0: not active
            # separator: the nodes of one side with a neighbour on the other side in the
            # same part; the smaller of the two sides' candidate sets
            cut = (side[ei] == 1) & (side[ej] == -1) & (label[ei] == label[ej])
            up = np.zeros(n, bool)
            up[ei[cut]] = True
            lo = np.zeros(n, bool)
            lo[ej[cut]] = True
            n_up = np.bincount(label[up], minlength=nparts)
            n_lo = np.bincount(label[lo], minlength=nparts)
            flip = n_lo < n_up  # per part: take the lower side's boundary as separator
            size = np.minimum(n_up, n_lo)
            better = size < best_size
            best_size = np.where(better, size, best_size)
            sd = side[idx] * np.where(flip[lab], -1, 1).astype(np.int8)  # separator side is +1
            take = better[lab]
            best_side[take] = sd[take]
        side = np.zeros(n, np.int8)
        side[idx] = best_side
        cut = (side[ei] == 1) & (side[ej] == -1) & (label[ei] == label[ej])
        sep = np.zeros(n, bool)
        sep[ei[cut]] = True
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


# ============================================================ multifrontal Cholesky (ND)
def _openblas_handles():
    """(set, get) thread-count functions of the OpenBLAS libraries loaded by scipy/numpy."""
    import ctypes

    out = []
    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln and ".so" in ln.split()[-1]})
    except OSError:
        return out
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for suffix in ("", "64_"):
            try:
                st = getattr(lib, f"scipy_openblas_set_num_threads{suffix}")
                gt = getattr(lib, f"scipy_openblas_get_num_threads{suffix}")
            except AttributeError:
                continue
            st.argtypes, gt.restype = [ctypes.c_int], ctypes.c_int
            out.append((st, gt))
            break
    return out


class blas_threads:
    """Context manager: run the enclosed BLAS/LAPACK calls with ``n`` OpenBLAS threads.

    Multi-threaded OpenBLAS ``potrf`` on fronts of a few hundred rows spends most of
    its time synchronising threads (measured here on 2 shared cores: 0.8 s for a
    200×200 Cholesky with the default threads, 0.3 ms with one). Does nothing where
    no OpenBLAS library with a thread-count setter is loaded.
    """

    _handles = None

    def __init__(self, n: int = 1):
        self.n = int(n)

    @classmethod
    def handles(cls) -> list:
        """The (set, get) thread-count functions, looked up once per process."""
        if cls._handles is None:
            import scipy.linalg  # noqa: F401  (load scipy's BLAS before looking it up)

            cls._handles = _openblas_handles()
        return cls._handles

    def __enter__(self):
        self._old = [(st, gt()) for st, gt in blas_threads.handles()]
        for st, _ in self._old:
            st(self.n)
        return self

    def set(self, n: int):
        """Change the thread count inside the context (cheap when unchanged)."""
        n = int(n)
        if n != self.n:
            self.n = n
            for st, _ in self._old:
                st(n)

    def __exit__(self, *exc):
        for st, old in self._old:
            st(old)
        return False


def default_threads() -> int:
    """BLAS threads for the large fronts: OpenBLAS's own setting (its default is the
    CPUs available; ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS``, as set for batch
    workers, or an outer :class:`blas_threads` lower it); 1 without OpenBLAS."""
    counts = [gt() for _, gt in blas_threads.handles()]
    return max(1, max(counts)) if counts else 1


def _decode_keys(keys: np.ndarray, depth: int):
    """(level, index) of post-order numbers of a complete binary tree of ``depth``."""
    lev = np.concatenate([np.full(1 << l, l, np.int64) for l in range(depth + 1)])
    idx = np.concatenate([np.arange(1 << l, dtype=np.int64) for l in range(depth + 1)])
    table = np.empty(len(lev), np.int64)
    table[_postorder(lev, idx, depth)] = np.arange(len(lev))
    j = table[np.asarray(keys, np.int64)]
    return lev[j], idx[j]


def _union_above_py(x, e, stamp, tag):
    u = np.unique(x)
    return u[u >= e]


def _extend_add_py(F, U, mi):
    F[np.ix_(mi, mi)] += U


try:  # numba is a core dependency; the fallback keeps the module importable without it
    import numba as _nb

    @_nb.njit(cache=True, nogil=True)
    def _extend_add(F, U, mi):  # pragma: no cover - compiled
        """F[mi[i], mi[j]] += U[i, j] on the lower triangle (i ≥ j); mi increasing."""
        q = mi.shape[0]
        for j in range(q):
            cj = mi[j]
            for i in range(j, q):
                F[mi[i], cj] += U[i, j]

    @_nb.njit(cache=True, nogil=True)
    def _union_above(x, e, stamp, tag):  # pragma: no cover - compiled
        """Sorted distinct entries of x that are >= e (stamp: scratch marks, tag: this call)."""
        out = np.empty(x.shape[0], np.int64)
        n = 0
        for v in x:
            if v >= e and stamp[v] != tag:
                stamp[v] = tag
                out[n] = v
                n += 1
        res = out[:n].copy()
        res.sort()
        return res
except ImportError:  # pragma: no cover
    _extend_add = _extend_add_py
    _union_above = _union_above_py


class MultifrontalCholesky:
    """Sparse Cholesky K = L Lᵀ on a nested-dissection tree (multifrontal, dense fronts).

    Every tree node owns a contiguous range of the permuted DOFs (its separator, or a
    whole leaf part). Its frontal matrix on (own DOFs ∪ boundary DOFs) is assembled
    from K and the children's update matrices (extend-add), partially factorised with
    LAPACK/BLAS (``potrf``, ``trsm``, ``syrk``: lower triangles only), and its Schur
    complement passed to the parent. The loop is over tree nodes (a few thousand for
    10⁵ nodes), never over matrix entries; the flops are dense BLAS-3.

    Parameters
    ----------
    Kp : (m, m) sparse
        Symmetric positive definite matrix, already permuted to the tree order.
    dof_key : (m,) int
        Post-order number of each (permuted) DOF's tree node, non-decreasing.
    depth : int
        Depth of the complete tree the numbers refer to.
    threads : int, optional
        OpenBLAS threads for fronts of at least :data:`PARALLEL_FRONT_ROWS` rows
        (smaller ones use one); default :func:`default_threads`.

    Attributes
    ----------
    fill : int
        Nonzeros of L (the dense front blocks).
    max_front : int
        Largest frontal matrix (rows).
    times : dict
        Seconds per phase: symbolic, assemble, extend_add, potrf, trsm, syrk.

    Raises
    ------
    SolverError
        A pivot block is not positive definite (the matrix is not SPD).
    """

    def __init__(self, Kp: sp.spmatrix, dof_key: np.ndarray, depth: int, *, threads: int | None = None):
        if threads is None:
            threads = default_threads()
        self.threads = max(1, int(threads))
        with blas_threads(1) as bt:
            self._factor(Kp, dof_key, depth, bt)

    def _factor(self, Kp, dof_key, depth, bt):
        from scipy.linalg import blas, lapack

        Kp = sp.csc_matrix(Kp)
        Kp.sort_indices()
        m = Kp.shape[0]
        dof_key = np.asarray(dof_key, np.int64)
        if m and np.any(np.diff(dof_key) < 0):
            raise SolverError("MultifrontalCholesky: dof_key must be non-decreasing (permute K first)")
        self.m = m
        # tree nodes: the keys present plus all their ancestors, in post-order
        ukeys = np.unique(dof_key)
        lev, idx = _decode_keys(ukeys, depth)
        nodes = set(zip(lev.tolist(), idx.tolist()))
        for l, p in list(nodes):
            while l > 0:
                l, p = l - 1, p >> 1
                if (l, p) in nodes:
                    break
                nodes.add((l, p))
        tl = np.array([a for a, _ in nodes], np.int64)
        tp = np.array([b for _, b in nodes], np.int64)
        tkey = _postorder(tl, tp, depth)
        o = np.argsort(tkey)
        tl, tp, tkey = tl[o], tp[o], tkey[o]
        pos = {(int(a), int(b)): i for i, (a, b) in enumerate(zip(tl, tp))}
        parent = np.array([pos.get((int(a) - 1, int(b) >> 1), -1) if a > 0 else -1 for a, b in zip(tl, tp)],
                          np.int64)
        start = np.searchsorted(dof_key, tkey, "left")
        stop = np.searchsorted(dof_key, tkey, "right")
        children = [[] for _ in range(len(tkey))]
        for i, pa in enumerate(parent):
            if pa >= 0:
                children[pa].append(i)
        indptr, indices, data = Kp.indptr, Kp.indices, Kp.data
        self.blocks = []  # (s, e, bnd positions, L11, L21)
        updates = {}
        potrf, trsm, syrk = lapack.dpotrf, blas.dtrsm, blas.dsyrk
        fill = 0
        import time

        clock = time.perf_counter
        tm = {"symbolic": 0.0, "assemble": 0.0, "extend_add": 0.0, "potrf": 0.0, "trsm": 0.0, "syrk": 0.0}
        self.max_front = 0
        stamp = np.full(m, -1, np.int64)  # front that last listed a DOF (boundary union)
        work = np.empty(0)
        for t in range(len(tkey)):
            c0 = clock()
            s, e = int(start[t]), int(stop[t])
            p = e - s
            a0, a1 = indptr[s], indptr[e]
            rows = indices[a0:a1]
            cols = np.repeat(np.arange(s, e), np.diff(indptr[s:e + 1]))
            low = rows >= cols
            rows, cols, vals = rows[low], cols[low], data[a0:a1][low]
            bparts = [rows[rows >= e]] + [updates[c][0] for c in children[t]]
            bnd = _union_above(np.concatenate(bparts).astype(np.int64, copy=False), e, stamp, t)
            q = len(bnd)
            k = p + q
            self.max_front = max(self.max_front, k)
            c1 = clock()
            # the front lives in one reused workspace (no fresh pages per front)
            if k * k > work.size:
                work = np.empty(int(k * k * 1.25))
            F = work[:k * k].reshape((k, k), order="F")
            F.fill(0.0)
            glob = np.concatenate([np.arange(s, e), bnd])
            lr = np.searchsorted(glob, rows)
            F[lr, cols - s] = vals
            c2 = clock()
            for c in children[t]:
                cb, U = updates.pop(c)
                _extend_add(F, U, np.searchsorted(glob, cb))
            c3 = clock()
            tm["symbolic"] += c1 - c0
            tm["assemble"] += c2 - c1
            tm["extend_add"] += c3 - c2
            bt.set(self.threads if k >= PARALLEL_FRONT_ROWS else 1)
            if p:
                L11, info = potrf(F[:p, :p], lower=1, overwrite_a=0, clean=1)
                c4 = clock()
                tm["potrf"] += c4 - c3
                if info != 0:
                    raise SolverError(f"matrix is not positive definite (pivot block {t}, info {info})")
                if q:
                    L21 = trsm(1.0, L11, F[p:, :p], side=1, lower=1, trans_a=1)
                    c5 = clock()
                    U = syrk(-1.0, L21, beta=1.0, c=F[p:, p:], lower=1, trans=0)
                    tm["trsm"] += c5 - c4
                    tm["syrk"] += clock() - c5
                else:
                    L21 = np.zeros((0, p))
                    U = np.zeros((0, 0))
                self.blocks.append((s, e, bnd, L11, L21))
                fill += p * (p + 1) // 2 + p * q
            else:
                U = F.copy(order="F")  # F is the reused workspace
            if parent[t] >= 0:
                updates[t] = (bnd, U)
            elif q:
                raise SolverError("MultifrontalCholesky: a root front has boundary DOFs (inconsistent tree)")
        self.fill = int(fill)  # nonzeros of L (dense blocks)
        self.times = tm

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x with (L Lᵀ) x = b in the permuted numbering; b (m,) or (m, k)."""
        from scipy.linalg import solve_triangular

        y = np.array(b, dtype=np.float64, copy=True)
        vec = y.ndim == 1
        if vec:
            y = y[:, None]
        for s, e, bnd, L11, L21 in self.blocks:
            ys = solve_triangular(L11, y[s:e], lower=True, check_finite=False)
            y[s:e] = ys
            if len(bnd):
                y[bnd] -= L21 @ ys
        for s, e, bnd, L11, L21 in reversed(self.blocks):
            r = y[s:e]
            if len(bnd):
                r = r - L21.T @ y[bnd]
            y[s:e] = solve_triangular(L11, r, lower=True, trans="T", check_finite=False)
        return y[:, 0] if vec else y


# ======================================================================== factorisation
#: below this many DOFs the "auto" ordering uses SuperLU (Python overhead per tree node
#: of the multifrontal factorisation outweighs its BLAS-3 speed on small systems)
ND_MIN_DOFS = 6000


@dataclass
class Factor:
    """A factorisation of a symmetric matrix K, ready to solve.

    Attributes
    ----------
    method : str
        "multifrontal-nd" (:class:`MultifrontalCholesky` on a nested-dissection
        ordering), "superlu-mmd" (SuperLU, minimum degree on Aᵀ+A, diagonal pivots)
        or "superlu-colamd" (COLAMD, partial pivoting; indefinite matrices).
    perm : (m,) int or None
        DOF permutation (``perm[k]`` eliminated k-th) for "multifrontal-nd".
    fill : int
        Nonzeros of the factor(s): L for the Cholesky, L + U for SuperLU.
    times : dict
        Seconds per phase ("order", "factor" and the Cholesky's own phases).
    """

    method: str
    fill: int
    perm: np.ndarray | None = None
    times: dict = field(default_factory=dict)
    _impl: object = None

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x with K x = b; b (m,) or (m, k)."""
        b = np.asarray(b, np.float64)
        if self.perm is None:
            return self._impl.solve(b)
        y = self._impl.solve(b[self.perm])
        x = np.empty_like(y)
        x[self.perm] = y
        return x


def _csc(K) -> sp.csc_matrix:
    if sp.isspmatrix_csr(K) and K.shape[0] == K.shape[1]:
        # K is symmetric: its CSR arrays are its CSC arrays (no conversion)
        return sp.csc_matrix((K.data, K.indices, K.indptr), shape=K.shape)
    return sp.csc_matrix(K)


def _resolve_ordering(ordering, m, coords, dof_node):
    if ordering not in ("auto", "nd", "mmd", "colamd"):
        raise SolverError(f"ordering: unknown value {ordering!r}; use 'auto', 'nd', 'mmd' or 'colamd'")
    if ordering == "auto":
        return "nd" if coords is not None and dof_node is not None and m >= ND_MIN_DOFS else "mmd"
    if ordering == "nd" and (coords is None or dof_node is None):
        raise SolverError("ordering 'nd': needs coords (node coordinates) and dof_node (node of each DOF)")
    return ordering


def factorize(K: sp.spmatrix, *, coords: np.ndarray | None = None, dof_node: np.ndarray | None = None,
              ordering: str = "auto", leaf: int = LEAF_NODES, threads: int | None = None) -> Factor:
    """Factorise a symmetric stiffness matrix.

    Parameters
    ----------
    K : (m, m) sparse
        Symmetric matrix (CSR or CSC); positive definite for "nd".
    coords : (n, 3) float, optional
        Node coordinates (mm), for the nested-dissection ordering.
    dof_node : (m,) int, optional
        Node (row of ``coords``) of each DOF (row of K).
    ordering : {"auto", "nd", "mmd", "colamd"}
        "nd": nested dissection from ``coords`` and the multifrontal Cholesky;
        "mmd": SuperLU with minimum degree on Aᵀ+A and diagonal pivots (symmetric
        mode); "colamd": SuperLU with partial pivoting (indefinite matrices);
        "auto": "nd" when coordinates are given and K has at least
        :data:`ND_MIN_DOFS` rows, else "mmd".
    leaf : int
        Nested dissection: parts below this many nodes are not split.
    threads : int, optional
        "nd": BLAS threads for fronts of at least :data:`PARALLEL_FRONT_ROWS` rows
        (default: OpenBLAS's own thread setting, :func:`default_threads`).

    Raises
    ------
    SolverError
        Bad arguments, a singular matrix, or (for "nd") a matrix that is not positive
        definite.
    """
    import time

    Kc = _csc(K)
    m = Kc.shape[0]
    method = _resolve_ordering(ordering, m, coords, dof_node)
    t0 = time.perf_counter()
    if method == "nd":
        coords = np.asarray(coords, np.float64).reshape(-1, 3)
        dof_node = np.asarray(dof_node, np.int64).reshape(-1)
        if dof_node.shape[0] != m:
            raise SolverError(f"dof_node: expected {m} entries (one per row of K), got {dof_node.shape[0]}")
        if m and (dof_node.min() < 0 or dof_node.max() >= len(coords)):
            raise SolverError(f"dof_node: node index out of range (coords has {len(coords)} rows)")
        used, local = np.unique(dof_node, return_inverse=True)
        G = node_graph(Kc, local, len(used))
        key, depth = dissection_tree(coords[used], G, leaf=leaf)
        perm = dof_permutation(np.argsort(key, kind="stable"), local)
        Kp = Kc[perm][:, perm].tocsc()
        t1 = time.perf_counter()
        mf = MultifrontalCholesky(Kp, key[local[perm]], depth, threads=threads)
        t2 = time.perf_counter()
        return Factor("multifrontal-nd", mf.fill, perm, {"order": t1 - t0, "factor": t2 - t1, **mf.times}, mf)
    try:
        if method == "mmd":
            lu = spla.splu(Kc, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        else:
            lu = spla.splu(Kc, permc_spec="COLAMD")
    except RuntimeError as exc:  # singular
        raise SolverError(f"stiffness matrix is singular ({exc}); check the supports "
                          "(rigid-body modes or mechanisms)") from None
    return Factor(f"superlu-{method}", int(lu.L.nnz + lu.U.nnz), None,
                  {"factor": time.perf_counter() - t0}, lu)


@dataclass
class SolveInfo:
    """How :func:`solve` got its answer.

    Attributes
    ----------
    method : str
        The factorisation that was kept (see :class:`Factor`).
    residual : float
        ‖K x − b‖ / ‖b‖.
    tried : list of str
        Methods tried before it, with the reason each was rejected.
    fill : int
    times : dict
    """

    method: str
    residual: float
    tried: list = field(default_factory=list)
    fill: int = 0
    times: dict = field(default_factory=dict)


def solve(K: sp.spmatrix, b: np.ndarray, *, coords: np.ndarray | None = None,
          dof_node: np.ndarray | None = None, ordering: str = "auto", info: bool = False):
    """Direct sparse solve of K x = b (b (m,) or (m, k)) with a residual check.

    The ordering's factorisation (:func:`factorize`) is tried first; where it fails
    (not positive definite, singular) or its relative residual exceeds
    :data:`RESIDUAL_RTOL`, the next one is tried: multifrontal-nd → superlu-mmd →
    superlu-colamd (partial pivoting, for indefinite tangents near limit points).

    Returns
    -------
    x : (m,) or (m, k) float
    info : SolveInfo
        Only with ``info=True``.

    Raises
    ------
    SolverError
        K is singular (rigid-body modes or mechanisms).
    """
    b = np.asarray(b, np.float64)
    Kc = _csc(K)
    first = _resolve_ordering(ordering, Kc.shape[0], coords, dof_node)
    chain = {"nd": ["nd", "mmd", "colamd"], "mmd": ["mmd", "colamd"], "colamd": ["colamd"]}[first]
    bn = max(float(np.linalg.norm(b)), 1e-300)
    tried = []
    for k, meth in enumerate(chain):
        last = k == len(chain) - 1
        try:
            fac = factorize(Kc, coords=coords, dof_node=dof_node, ordering=meth)
        except SolverError as exc:
            if last:
                raise
            tried.append(f"{meth}: {exc}")
            continue
        x = fac.solve(b)
        if not np.all(np.isfinite(x)):
            if last:
                raise SolverError("stiffness matrix is singular (non-finite solution); check the supports")
            tried.append(f"{meth}: non-finite solution")
            continue
        res = float(np.linalg.norm(Kc @ x - b)) / bn
        if res > RESIDUAL_RTOL and not last:
            tried.append(f"{meth}: residual {res:.2e} > {RESIDUAL_RTOL:g}")
            continue
        if info:
            return x, SolveInfo(fac.method, res, tried, fac.fill, fac.times)
        return x
