"""Sparse linear algebra of the bar-and-hinge solver: ordering, factorisation, solve.

The stiffness matrices of triangulated sheets are symmetric, 3×3-block structured
(three DOFs per node) and, for the rotation-free plate element (coupled hinges per
triangle, a 2-ring stencil), carry about 56 nonzeros per row. A general minimum-degree
ordering leaves a lot of fill on such matrices; a **nested-dissection** ordering
computed from the node coordinates (recursive bisection of the mesh across the cut
direction, of twelve in each part's principal plane, that gives the smallest vertex
separator in the matrix graph; separators ordered last)
keeps the fill of a 2-D-like surface mesh at O(n log n) and the work at O(n^1.5).

Functions
---------
- :func:`node_graph`, :func:`dissection_tree` / :func:`nested_dissection` -- node
  ordering (all parts of a level of the bisection tree split at once; candidate cuts,
  separator sets, median splits and the node graph compiled).
- :func:`dof_permutation` -- the DOF permutation that keeps the DOFs of a node together.
- :class:`MultifrontalCholesky` -- K = L Lᵀ on the dissection tree with dense fronts:
  compiled front assembly and extend-add, in-place LAPACK/BLAS-3 per front
  (:mod:`wovenscan.solver._frontal`), subtrees and fronts scheduled on one worker
  thread per CPU.
- :func:`factorize` -- that Cholesky, or SuperLU (minimum degree on Aᵀ+A with
  diagonal pivots; COLAMD with partial pivoting), as a :class:`Factor`.
- :func:`solve` -- direct solve with a residual check and a fallback chain
  (multifrontal → SuperLU symmetric mode → SuperLU partial pivoting).

Measured (woven Bi3 under axial load, 2-core shared VM; the table is
``pipelines/results/solver_scaling.md``, each row a fresh process): at 108,871 nodes
(326,604 free DOFs, 1.64e11 flops, L 156.8 M nonzeros, peak RSS 3.0-3.2 GiB) ordering +
factorisation + solve took 3.57-4.74 s (median 3.71 s) in 13 runs on 2026-12-18
(ordering 0.40-0.66 s, factorisation 2.9-3.9 s; the host's one-thread dgemm ran at
38-46 GFLOP/s meanwhile), SuperLU's minimum degree 55 s (L+U 294 M, 7.1 GiB). The
twelve cut directions per bisection cut the flops by 19 % (2.02e11 with the two
principal axes alone) for ~0.1 s more
ordering; mapping the factor's pages in the background during the ordering
(:class:`_Prefault`) saved a median 0.47 s over 8 paired runs, in its first version
(a byte written per page, slower than the ``MADV_POPULATE_WRITE`` it uses now; this
VM backs memory lazily: first-touching L's 1.25 GB takes 1.6-2.0 s). In four instrumented runs the
two workers spent 4.9-5.6 s (summed) in trsm and syrk and 1.6-4.1 s in assembly,
extend-add and packing of the update matrices. METIS nested dissection (pymetis, not
a dependency) leaves 5 % less node-level Σc² than this dissection (5.48e9 vs 5.79e9;
24 % less than the principal axes alone) but takes 1.1-1.5 s to order the node graph
(this dissection: 0.5-0.7 s warm).
Alternatives measured on the 10,981-node matrix: CG with a Jacobi preconditioner did
not converge in 5000 iterations (relative residual 1.8e-3); SuperLU's ILU (drop 1e-4)
reported a singular factor; CG with smoothed-aggregation AMG and the six rigid-body
modes (pyamg, not a dependency) took 197 iterations to 1e-8 -- the plate's fourth-order
bending next to the stiff membrane makes K too ill-conditioned for an iterative solve
to compete.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SolverError

#: parts with fewer nodes than this are not bisected further
LEAF_NODES = 64
#: cut directions tried per bisection (every 15°): on the 108,871-node Bi3 the factor's
#: flops fall by 19 % from the two principal axes alone (2.02e11 -> 1.64e11, measured;
#: node-level Σc²: 2 directions 7.17e9, 8: 5.94e9, 12: 5.79e9, 16: 5.83e9)
CUT_DIRECTIONS = 12
#: relative residual ‖K x − b‖/‖b‖ above which a diagonal-pivot factor is rejected
RESIDUAL_RTOL = 1e-8
#: fronts with at least this many rows are factorised with all the BLAS threads asked
#: for (``threads``); smaller ones with one (thread start-up outweighs the flops there)
PARALLEL_FRONT_ROWS = 768
#: factorisations of fewer flops run serially (worker threads cost ~1 ms to start and
#: schedule; 1e8 flops take ~3 ms on one core)
PARALLEL_MIN_FLOPS = 1e8
#: matrices with at least this many DOFs have their factor's memory mapped in the
#: background while they are ordered (:class:`_Prefault`)
PREFAULT_MIN_DOFS = 50_000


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

    def set(self, n: int, *, force: bool = False):
        """Change the thread count inside the context (cheap when unchanged; ``force``:
        set it even so, after compiled code changed it behind the context's back)."""
        n = int(n)
        if n != self.n or force:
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


def _tree(dof_key: np.ndarray, depth: int):
    """Fronts of the dissection tree present in ``dof_key`` (plus their ancestors).

    Returns the post-order numbers, parents (-1 for a root), children (CSR: ``cptr``,
    ``cidx``), and each front's range ``start:stop`` of the (sorted) ``dof_key``.
    """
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
    start = np.searchsorted(dof_key, tkey, "left").astype(np.int64)
    stop = np.searchsorted(dof_key, tkey, "right").astype(np.int64)
    has = parent >= 0
    cidx = np.flatnonzero(has)[np.argsort(parent[has], kind="stable")].astype(np.int64)
    cptr = np.zeros(len(tkey) + 1, np.int64)
    cptr[1:] = np.cumsum(np.bincount(parent[has], minlength=len(tkey)))
    return tkey, parent, cptr, cidx, start, stop


def _split_tree(parent, cptr, cidx, flops, workers):
    """Disjoint subtrees for the parallel phase, and the fronts above them.

    The subtree with the most flops is replaced by its children until there are
    ``8·workers`` subtrees (or none can be split). Returns the subtrees (each the
    post-order range of its fronts, ending at its root), the top fronts (post-order)
    and every front's subtree flops (its own and its descendants').
    """
    T = len(parent)
    sub = flops.astype(np.float64).copy()
    size = np.ones(T, np.int64)
    for t in range(T):  # post-order: children before parents (a few thousand fronts)
        pa = parent[t]
        if pa >= 0:
            sub[pa] += sub[t]
            size[pa] += size[t]
    frontier = [int(t) for t in np.flatnonzero(parent < 0)]
    top = []
    while len(frontier) < 8 * workers:
        split = [f for f in frontier if cptr[f + 1] > cptr[f]]
        if not split:
            break
        f = max(split, key=lambda x: sub[x])
        frontier.remove(f)
        top.append(f)
        frontier.extend(int(c) for c in cidx[cptr[f]:cptr[f + 1]])
    subtrees = [np.arange(f - size[f] + 1, f + 1, dtype=np.int64) for f in sorted(frontier)]
    return subtrees, np.sort(np.array(top, np.int64)), sub


def _iv_union(ivs):
    """Union of (start, length) intervals, merged and sorted."""
    out = []
    for a, n in sorted(iv for iv in ivs if iv[1] > 0):
        if out and a <= out[-1][0] + out[-1][1]:
            b = max(out[-1][0] + out[-1][1], a + n)
            out[-1] = (out[-1][0], b - out[-1][0])
        else:
            out.append((a, n))
    return out


def _iv_minus(ivs, cut):
    """(start, length) intervals less the interval ``cut``."""
    c0, c1 = cut[0], cut[0] + cut[1]
    out = []
    for a, n in ivs:
        b = a + n
        if b <= c0 or a >= c1:
            out.append((a, n))
            continue
        if a < c0:
            out.append((a, c0 - a))
        if b > c1:
            out.append((c1, b - c1))
    return out


def _first_fit(ivs, size):
    """Start of the first interval of at least ``size`` (ivs sorted)."""
    for a, n in ivs:
        if n >= size:
            return a
    raise SolverError("MultifrontalCholesky: internal: no room for a front's update")


def _run_tasks(tasks, parent_task, workers, run, release):
    """Run a tree of tasks on ``workers`` threads, each task after its children.

    ``tasks[i]`` is (priority, payload); ``parent_task[i]`` the task waiting for it
    (-1: none). Ready tasks are taken highest priority first; ``run(payload,
    exclusive)`` gets ``exclusive=True`` when nothing else runs or is ready (nothing can
    start before it ends, so it may use every core); ``release()`` is called after an
    exclusive task, before any other starts. Returns the first exception raised by
    ``run`` (None when all succeeded).
    """
    import heapq
    import threading

    n = len(tasks)
    pending = np.zeros(n, np.int64)
    for pa in parent_task:
        if pa >= 0:
            pending[pa] += 1
    ready = [(-tasks[i][0], i) for i in range(n) if pending[i] == 0]
    heapq.heapify(ready)
    state = {"running": 0, "left": n, "error": None}
    cond = threading.Condition()

    def worker():
        while True:
            with cond:
                while not ready and state["left"] and state["error"] is None:
                    cond.wait()
                if not state["left"] or state["error"] is not None:
                    return
                _, i = heapq.heappop(ready)
                state["running"] += 1
                exclusive = state["running"] == 1 and not ready
            try:
                run(tasks[i][1], exclusive)
                err = None
            except BaseException as exc:  # noqa: BLE001 - handed to the caller
                err = exc
            with cond:
                if exclusive:
                    release()
                state["running"] -= 1
                state["left"] -= 1
                if err is not None and state["error"] is None:
                    state["error"] = err
                pa = parent_task[i]
                if pa >= 0:
                    pending[pa] -= 1
                    if pending[pa] == 0:
                        heapq.heappush(ready, (-tasks[pa][0], pa))
                cond.notify_all()

    pool = [threading.Thread(target=worker) for _ in range(workers)]
    for th in pool:
        th.start()
    for th in pool:
        th.join()
    return state["error"]


def _populate_write():
    """``f(address, length)`` = ``madvise(address, length, MADV_POPULATE_WRITE)`` (0 on
    success) through ctypes, which releases the GIL during the call; None off Linux."""
    import ctypes
    import sys

    if not sys.platform.startswith("linux"):
        return None
    try:
        madvise = ctypes.CDLL(None, use_errno=True).madvise
    except (OSError, AttributeError):
        return None
    madvise.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
    madvise.restype = ctypes.c_int
    return lambda address, length: madvise(address, length, 23)  # MADV_POPULATE_WRITE


class _Prefault:
    """Memory for a factor, mapped page by page by a background thread.

    Where memory is backed lazily (a VM whose host maps a page at its first touch),
    writing a factor for the first time costs ~1 s per GB, and that would fall on the
    factorisation's workers. The ordering and the symbolic analysis run on one core,
    so a thread maps the pages of an anonymous mapping on another core meanwhile;
    :meth:`take` stops it and cuts the factor's buffers from the mapping. The mapping
    reserves ``limit`` bytes of address space (unmapped pages cost nothing); mapped
    pages past what is taken (all of them, if the buffers do not fit) go back to the
    system at once.
    """

    CHUNK = 1 << 24  # bytes mapped between two looks at the stop flag

    def __init__(self, limit: int):
        import mmap
        import threading
        import time

        from . import _frontal as fr

        page = mmap.PAGESIZE
        self.size = max(page, -(-int(limit) // page) * page)
        flags = mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | getattr(mmap, "MAP_NORESERVE", 0)
        self._map = mmap.mmap(-1, self.size, flags=flags)
        self._raw = np.frombuffer(self._map, np.uint8)
        self._stop = threading.Event()
        self.touched = 0
        self.seconds = 0.0

        populate = _populate_write()

        def run():
            t0 = time.perf_counter()
            base = self._raw.ctypes.data
            use_madvise = populate is not None
            while not self._stop.is_set() and self.touched < self.size:
                end = min(self.touched + self.CHUNK, self.size)
                # MADV_POPULATE_WRITE maps the pages in the kernel, without a fault per
                # page (0.45-0.50 s per GiB here, against 0.69-0.82 s writing a byte
                # per page); kernels before 5.14 refuse it: then write
                if not (use_madvise and populate(base + self.touched, end - self.touched) == 0):
                    use_madvise = False
                    fr.touch_pages(self._raw, self.touched, end, page)
                self.touched = end
            self.seconds = time.perf_counter() - t0

        self._thread = threading.Thread(target=run, name="wovenscan-prefault", daemon=True)
        self._thread.start()

    @classmethod
    def for_dofs(cls, m: int):
        """An arena for the factor of an m-DOF matrix, or None where it would not pay
        (fewer than :data:`PREFAULT_MIN_DOFS`, one CPU, no anonymous mappings)."""
        import mmap
        import os

        cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
        if m < PREFAULT_MIN_DOFS or cpus < 2 or not hasattr(mmap, "MAP_ANONYMOUS"):
            return None
        try:
            free = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            return None
        # a bound on what is touched, not an estimate: the factor of a Bi3 holds
        # 24-26 m log2 m doubles (measured from 9e4 to 3.3e5 DOFs); a larger factor
        # gets the rest of its pages as usual
        limit = min(free // 2, 8 * 48 * m * int(np.log2(m)))
        if limit <= cls.CHUNK:
            return None
        try:
            return cls(limit)
        except (OSError, ValueError, RuntimeError):  # no address space (strict overcommit), no thread
            return None

    def finish(self):
        """Stop touching (idempotent)."""
        self._stop.set()
        self._thread.join()

    def take(self, counts):
        """float64 buffers of ``counts`` entries, zero, from the start of the mapping,
        or None if they do not fit; gives back the touched pages past them."""
        import mmap

        self.finish()
        offs, end = [], 0
        for c in counts:
            offs.append(end)
            end += -(-int(c) * 8 // 64) * 64  # 64-byte aligned
        if end > self.size:
            if self.touched:
                self._map.madvise(mmap.MADV_DONTNEED, 0, self.touched)
            return None
        page = mmap.PAGESIZE
        keep = -(-end // page) * page
        if self.touched > keep:
            self._map.madvise(mmap.MADV_DONTNEED, keep, self.touched - keep)
        return [self._raw[o:o + 8 * int(c)].view(np.float64) for o, c in zip(offs, counts)]

    def give_back(self, buf: np.ndarray):
        """Return the whole pages of ``buf`` (taken from this arena) to the system."""
        import mmap

        page = mmap.PAGESIZE
        off = buf.ctypes.data - self._raw.ctypes.data
        a, b = -(-off // page) * page, (off + buf.nbytes) // page * page
        if b > a:
            self._map.madvise(mmap.MADV_DONTNEED, a, b - a)


class MultifrontalCholesky:
    """Sparse Cholesky K = L Lᵀ on a nested-dissection tree (multifrontal, dense fronts).

    Every tree node (front) owns a contiguous range of the permuted DOFs (its
    separator, or a whole leaf part). Its frontal matrix on (own DOFs ∪ boundary DOFs)
    is assembled from K and its children's update matrices (extend-add), partially
    factorised in place by LAPACK/BLAS (``potrf``, ``trsm``, ``syrk``: lower triangles
    only), and its Schur complement passed to the parent. All of it is compiled
    (:mod:`wovenscan.solver._frontal`): no Python per front or per entry, the flops
    dense BLAS-3.

    With ``threads`` > 1 the tree is cut into ``8·threads`` disjoint subtrees and
    the fronts above them, and these tasks run on ``threads`` worker threads, each
    task once its children are done, the longest path of flops to the root first
    (:func:`_run_tasks`). A task runs on one BLAS thread, except when nothing else
    runs or is ready (the root and the chain below it): then its fronts of at least
    :data:`PARALLEL_FRONT_ROWS` rows get ``threads`` BLAS threads. Serial and
    parallel runs give the same factor up to rounding.

    Parameters
    ----------
    K : (m, m) sparse
        Symmetric positive definite matrix (both triangles stored), in the original
        numbering; it is read through ``perm``, never permuted.
    dof_key : (m,) int
        Post-order number of the tree node of each DOF in elimination order
        (``dof_key[k]`` belongs to DOF ``perm[k]``), non-decreasing.
    depth : int
        Depth of the complete tree the numbers refer to.
    perm : (m,) int, optional
        Elimination order (``perm[k]`` is the DOF eliminated k-th); default identity
        (K already permuted).
    threads : int, optional
        Worker threads of the subtree phase and BLAS threads of the large top fronts;
        default :func:`default_threads`.
    prefault : _Prefault, optional
        Memory mapped in the background (started before the ordering) to cut L and
        the update stack from, where they fit; stopped here, after the symbolic phase.

    Attributes
    ----------
    fill : int
        Nonzeros of L (the dense front blocks).
    max_front : int
        Largest frontal matrix (rows).
    flops : float
        Floating-point operations of the dense kernels.
    workers : int
        Worker threads the factorisation ran on (1 below :data:`PARALLEL_MIN_FLOPS`).
    times : dict
        Seconds per phase: symbolic (tree, boundaries, layout), numeric; with
        ``prefault``, also the seconds its thread ran ("prefault").
    prefaulted : int
        Bytes of L and the update stack mapped before the numeric phase began.

    Raises
    ------
    SolverError
        A pivot block is not positive definite (the matrix is not SPD), or the tree
        does not separate the matrix graph.
    """

    def __init__(self, K: sp.spmatrix, dof_key: np.ndarray, depth: int, *, perm: np.ndarray | None = None,
                 threads: int | None = None, prefault: _Prefault | None = None):
        import threading
        import time

        from . import _frontal as fr

        if threads is None:
            threads = default_threads()
        self.threads = max(1, int(threads))
        clock = time.perf_counter
        t0 = clock()
        K = _csc(K)
        m = K.shape[0]
        dof_key = np.asarray(dof_key, np.int64)
        if dof_key.shape != (m,):
            raise SolverError(f"MultifrontalCholesky: dof_key must have {m} entries, got {dof_key.shape}")
        if m and np.any(np.diff(dof_key) < 0):
            raise SolverError("MultifrontalCholesky: dof_key must be non-decreasing (elimination order)")
        perm = np.arange(m, dtype=np.int64) if perm is None else np.asarray(perm, np.int64)
        iperm = np.empty(m, np.int64)
        iperm[perm] = np.arange(m)
        self.m = m
        if m == 0:
            tkey, parent = np.zeros(0, np.int64), np.zeros(0, np.int64)
            cptr, cidx = np.zeros(1, np.int64), np.zeros(0, np.int64)
            start = stop = np.zeros(0, np.int64)
        else:
            tkey, parent, cptr, cidx, start, stop = _tree(dof_key, depth)
        Ap, Ai = K.indptr, K.indices  # int32 or int64, as scipy holds them (no copy)
        Ax = np.asarray(K.data, np.float64)
        bptr, bidx, ok = fr.symbolic(Ap, Ai, perm, iperm, start, stop, cptr, cidx)
        if not ok:
            raise SolverError("MultifrontalCholesky: the tree does not separate the matrix graph "
                              "(a boundary DOF below its parent's range)")
        T = len(start)
        p = (stop - start).astype(np.int64)
        q = np.diff(bptr)
        k = p + q
        if T and q[parent < 0].any():
            raise SolverError("MultifrontalCholesky: a root front has boundary DOFs (inconsistent tree)")
        sizes = p * (p + 1) // 2 + p * q  # each front's nonzeros of L (packed L11, L21)
        # L holds the fronts in reverse post-order: the root first. The background page
        # mapping (:class:`_Prefault`) covers L from its start, and the top fronts,
        # written one at a time at the end, would otherwise take their page faults
        # with the other core idle
        loff = (int(sizes.sum()) - np.cumsum(sizes)).astype(np.int64)
        self.fill = int(sizes.sum())
        self.max_front = int(k.max()) if T else 0
        pf = p.astype(np.float64)
        flops = pf ** 3 / 3 + pf * pf * q + pf * q.astype(np.float64) ** 2
        self.flops = float(flops.sum())
        workers = self.threads if T > 1 and self.flops >= PARALLEL_MIN_FLOPS else 1
        self.workers = workers
        lapack = fr.lapack_addresses()
        setters = np.array([ctypes_address(st) for st, _ in blas_threads.handles()], np.int64)
        packed = q * (q + 1) // 2
        uoff = np.zeros(T, np.int64)
        if workers > 1:
            subtrees, top, sub = _split_tree(parent, cptr, cidx, flops, workers)
            # every subtree is laid out from 0 and placed on its worker's stack when it
            # runs (its root's update stays there, for a top front to consume)
            region = np.full(T, -1, np.int64)
            peaks = np.zeros(len(subtrees), np.int64)
            for i, seq in enumerate(subtrees):
                region[seq] = i
                peaks[i] = fr.stack_layout(seq, q, cptr, cidx, region, i, 0, uoff)
            roots = [int(seq[-1]) for seq in subtrees]
            cap = int(packed[roots].sum() + peaks.max())
            # the top fronts' updates: an arena (first fit) after the workers' stacks;
            # twice their total size, so that first fit never runs out (the end beyond
            # the highest offset used grows by at most that total); untouched, the
            # reserve costs no memory
            top_base = workers * cap
            size_S = top_base + 2 * int(packed[top].sum())
        else:
            seq = np.arange(T, dtype=np.int64)
            size_S = fr.stack_layout(seq, q, cptr, cidx, np.zeros(T, np.int64), 0, 0, uoff)
        t1 = clock()
        got = prefault.take([self.fill, max(size_S, 1)]) if prefault is not None else None
        L, S = got if got is not None else (np.zeros(self.fill), np.empty(max(size_S, 1)))
        args = (Ap, Ai, Ax, perm, iperm, start, stop, bptr, bidx, cptr, cidx, loff, uoff, L, S)
        wmax = max(int((q ** 2).max()) if T else 1, 1)
        dmax = max(int((p ** 2).max()) if T else 1, 1)

        def factor(seq, work, loc, nthreads):
            f = fr.factor_fronts(seq, *args, work[0], work[1], loc, lapack, setters, nthreads,
                                 PARALLEL_FRONT_ROWS)
            if f >= 0:
                raise SolverError(f"matrix is not positive definite (pivot block of front {f})")

        with blas_threads(1) as bt:
            if workers == 1:
                factor(seq, (np.empty(wmax), np.empty(dmax)), np.empty(m, np.int64), self.threads)
            else:
                import threading

                local = threading.local()
                stack_top = {}
                lock = threading.Lock()
                arena = [(top_base, size_S - top_base)]  # free intervals (start, length)
                is_top = np.zeros(T, bool)
                is_top[top] = True

                def run(task, exclusive):
                    kind, seq = task
                    with lock:
                        if not hasattr(local, "id"):
                            local.id = len(stack_top)
                            stack_top[local.id] = 0
                        if kind == "subtree":  # place it on this worker's stack
                            uoff[seq] += local.id * cap + stack_top[local.id]
                            stack_top[local.id] += int(packed[seq[-1]])
                        else:  # first fit, over the free space and its own children's updates
                            t = int(seq[0])
                            kids = [(int(uoff[c]), int(packed[c])) for c in cidx[cptr[t]:cptr[t + 1]] if is_top[c]]
                            start_t = _first_fit(_iv_union(arena + kids), int(packed[t]))
                            taken = (start_t, int(packed[t]))
                            arena[:] = _iv_minus(arena, taken)
                            later = _iv_minus(_iv_union(kids), taken)
                            uoff[t] = start_t
                    if not hasattr(local, "work"):
                        local.work, local.loc = (np.empty(wmax), np.empty(dmax)), np.empty(m, np.int64)
                    factor(seq, local.work, local.loc, self.threads if exclusive else 1)
                    if kind != "subtree":  # the children's updates are consumed
                        with lock:
                            arena[:] = _iv_union(arena + later)

                def release():  # back to one BLAS thread per worker
                    bt.set(1, force=True)

                # priority: the flops on the path from the task to the root (its own and
                # its ancestors'), the longest first (list scheduling of an in-tree)
                path = flops.astype(np.float64).copy()
                for t in top[::-1]:  # reverse post-order: parents before children
                    if parent[t] >= 0:
                        path[t] += path[parent[t]]
                task_of = np.full(T, -1, np.int64)
                tasks = []
                for seq in subtrees:
                    r = int(seq[-1])
                    task_of[r] = len(tasks)
                    tasks.append((sub[r] + (path[parent[r]] if parent[r] >= 0 else 0.0), ("subtree", seq)))
                for t in top:
                    task_of[t] = len(tasks)
                    tasks.append((path[t], ("front", np.array([t], np.int64))))
                parent_task = np.array([task_of[parent[int(task[1][-1])]] if parent[int(task[1][-1])] >= 0
                                        else -1 for _, task in tasks], np.int64)
                err = _run_tasks(tasks, parent_task, workers, run, release)
                if err is not None:
                    raise err
        t2 = clock()
        if got is not None:
            prefault.give_back(S)  # the update stack is not needed any more
        self._start, self._stop, self._bptr, self._bidx, self._loff, self._L = start, stop, bptr, bidx, loff, L
        # the substitutions: the same subtrees in parallel, the top fronts serially
        if workers > 1 and len(subtrees) > 1:
            self._subtrees, self._top = subtrees, top
            top_rows = np.concatenate([np.arange(start[t], stop[t]) for t in top]) if len(top) else \
                np.zeros(0, np.int64)
            self._topmap = np.full(m, -1, np.int64)
            self._topmap[top_rows] = np.arange(len(top_rows))
            self._top_rows = top_rows
        else:
            self._subtrees, self._top = [np.arange(T, dtype=np.int64)], np.zeros(0, np.int64)
            self._topmap, self._top_rows = np.full(m, -1, np.int64), np.zeros(0, np.int64)
        self.times = {"symbolic": t1 - t0, "numeric": t2 - t1}
        self.prefaulted = 0
        if prefault is not None:
            self.times["prefault"] = prefault.seconds
            self.prefaulted = min(prefault.touched, 8 * (self.fill + max(size_S, 1))) if got is not None else 0

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x with (L Lᵀ) x = b in the permuted numbering; b (m,) or (m, k)."""
        from . import _frontal as fr

        y = np.array(b, dtype=np.float64, order="C", copy=True)
        vec = y.ndim == 1
        if vec:
            y = y[:, None]
        if y.shape[0] != self.m:
            raise SolverError(f"b: expected {self.m} rows, got {y.shape[0]}")
        y = np.ascontiguousarray(y)
        geom = (self._start, self._stop, self._bptr, self._bidx, self._loff, self._L)
        subtrees, top = self._subtrees, self._top
        if len(subtrees) == 1:
            fr.forward_fronts(subtrees[0], *geom, y, self._topmap, np.zeros((0, y.shape[1])))
            fr.backward_fronts(subtrees[0], *geom, y)
            return y[:, 0] if vec else y
        import threading

        # independent tasks (no parents) on the scheduler of the factorisation, each
        # worker with its own accumulator for the top fronts' rows
        tasks = [(float(len(seq)), seq) for seq in subtrees]
        no_parent = np.full(len(tasks), -1, np.int64)
        nt = len(self._top_rows)
        local = threading.local()
        accs = []

        def forward(seq, exclusive):
            if not hasattr(local, "acc"):
                local.acc = np.zeros((nt, y.shape[1]))
                accs.append(local.acc)  # list.append is atomic
            fr.forward_fronts(seq, *geom, y, self._topmap, local.acc)

        def backward(seq, exclusive):
            fr.backward_fronts(seq, *geom, y)

        def on_subtrees(fn):
            err = _run_tasks(tasks, no_parent, self.workers, fn, lambda: None)
            if err is not None:
                raise err

        on_subtrees(forward)
        for acc in accs:
            y[self._top_rows] += acc
        fr.forward_fronts(top, *geom, y, np.full(self.m, -1, np.int64), np.zeros((0, y.shape[1])))
        fr.backward_fronts(top, *geom, y)
        on_subtrees(backward)
        return y[:, 0] if vec else y


def ctypes_address(fn) -> int:
    """Address of a ctypes function (for the compiled kernels)."""
    import ctypes

    return int(ctypes.cast(fn, ctypes.c_void_p).value)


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
        arena = _Prefault.for_dofs(m)
        try:
            used, local = np.unique(dof_node, return_inverse=True)
            G = node_graph(Kc, local, len(used))
            key, depth = dissection_tree(coords[used], G, leaf=leaf)
            perm = dof_permutation(np.argsort(key, kind="stable"), local)
            t1 = time.perf_counter()
            mf = MultifrontalCholesky(Kc, key[local[perm]], depth, perm=perm, threads=threads, prefault=arena)
            t2 = time.perf_counter()
        finally:
            if arena is not None:
                arena.finish()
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
