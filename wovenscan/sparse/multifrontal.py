"""Multifrontal sparse Cholesky K = L Lᵀ on a nested-dissection tree.

The matrix is ordered by :mod:`wovenscan.sparse.ordering` (one tree node per
separator or leaf part); every tree node is a front whose dense frontal matrix is
assembled from K and its children's update matrices, partially factorised in place by
LAPACK/BLAS-3 and its Schur complement passed to the parent -- the multifrontal method
of Duff & Reid (1983, ACM Trans. Math. Softw. 9(3) 302), surveyed by Liu (1992, SIAM
Rev. 34(1) 82). The per-front work is compiled (:mod:`wovenscan.sparse._frontal`);
the tree is cut into disjoint subtrees that run on one worker thread per core, with
the fronts above them scheduled by the longest path of flops to the root (list
scheduling of an in-tree; Hu 1961, Oper. Res. 9(6) 841).

The analysis (tree, front boundaries, update-stack layout, schedule) depends on the
pattern only and is done once per :class:`MultifrontalCholesky`;
:meth:`MultifrontalCholesky.refactor` repeats the numeric phase for new values.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import SolverError
from .ordering import _postorder
from .threads import blas_threads, default_threads, setter_addresses

#: fronts with at least this many rows are factorised with all the BLAS threads asked
#: for (``threads``); smaller ones with one (thread start-up outweighs the flops there)
PARALLEL_FRONT_ROWS = 768
#: factorisations of fewer flops run serially (worker threads cost ~1 ms to start and
#: schedule; 1e8 flops take a few ms on one core)
PARALLEL_MIN_FLOPS = 1e8


def _csc(K) -> sp.csc_matrix:
    """K as CSC without a copy where it is a square CSR matrix (K is symmetric: its CSR
    arrays are its CSC arrays)."""
    if sp.isspmatrix_csr(K) and K.shape[0] == K.shape[1]:
        return sp.csc_matrix((K.data, K.indices, K.indptr), shape=K.shape)
    return sp.csc_matrix(K)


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


def _checked_inputs(K, dof_key, perm):
    """K as CSC, and the elimination keys and permutation checked against its size."""
    K = _csc(K)
    m = K.shape[0]
    dof_key = np.asarray(dof_key, np.int64)
    if dof_key.shape != (m,):
        raise SolverError(f"MultifrontalCholesky: dof_key must have {m} entries, got {dof_key.shape}")
    if m and np.any(np.diff(dof_key) < 0):
        raise SolverError("MultifrontalCholesky: dof_key must be non-decreasing (elimination order)")
    perm = np.arange(m, dtype=np.int64) if perm is None else np.asarray(perm, np.int64)
    return K, dof_key, perm


def _update_layout(workers, parent, cptr, cidx, flops, q, packed, uoff) -> dict:
    """Where each front's update matrix lives (offsets into ``uoff``, in place) and the
    size of the update storage: one stack, or with several workers one stack per
    subtree's worker plus an arena for the top fronts."""
    from . import _frontal as fr

    T = len(parent)
    if workers <= 1:
        seq = np.arange(T, dtype=np.int64)
        return {"size_S": fr.stack_layout(seq, q, cptr, cidx, np.zeros(T, np.int64), 0, 0, uoff)}
    subtrees, top, sub = _split_tree(parent, cptr, cidx, flops, workers)
    # every subtree is laid out from 0 and placed on its worker's stack when it runs (its
    # root's update stays there, for a top front to consume)
    region = np.full(T, -1, np.int64)
    peaks = np.zeros(len(subtrees), np.int64)
    for i, seq in enumerate(subtrees):
        region[seq] = i
        peaks[i] = fr.stack_layout(seq, q, cptr, cidx, region, i, 0, uoff)
    roots = [int(seq[-1]) for seq in subtrees]
    cap = int(packed[roots].sum() + peaks.max())
    # the top fronts' updates: an arena (first fit) after the workers' stacks; twice their
    # total size, so that first fit never runs out (the end beyond the highest offset used
    # grows by at most that total); untouched, the reserve costs no memory
    top_base = workers * cap
    return {"size_S": top_base + 2 * int(packed[top].sum()), "subtrees": subtrees, "top": top, "sub": sub,
            "cap": cap, "top_base": top_base}


class MultifrontalCholesky:
    """Sparse Cholesky K = L Lᵀ on a nested-dissection tree (multifrontal, dense fronts).

    Every tree node (front) owns a contiguous range of the permuted DOFs (its
    separator, or a whole leaf part). Its frontal matrix on (own DOFs ∪ boundary DOFs)
    is assembled from K and its children's update matrices (extend-add), partially
    factorised in place by LAPACK/BLAS (``potrf``, ``trsm``, ``syrk``: lower triangles
    only), and its Schur complement passed to the parent. All of it is compiled
    (:mod:`wovenscan.sparse._frontal`): no Python per front or per entry, the flops
    dense BLAS-3 (Duff & Reid 1983, ACM TOMS 9(3) 302; Liu 1992, SIAM Rev. 34(1) 82).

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
        default :func:`~wovenscan.sparse.threads.default_threads`.
    numeric : bool
        Factorise K here (default); False: the analysis only, :meth:`refactor` later.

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
        Seconds per phase: symbolic (tree, boundaries, layout), numeric (the last
        :meth:`refactor`).

    Raises
    ------
    SolverError
        A pivot block is not positive definite (the matrix is not SPD), or the tree
        does not separate the matrix graph.
    """

    def __init__(self, K: sp.spmatrix, dof_key: np.ndarray, depth: int, *, perm: np.ndarray | None = None,
                 threads: int | None = None, numeric: bool = True):
        import time

        from . import _frontal as fr

        if threads is None:
            threads = default_threads()
        self.threads = max(1, int(threads))
        clock = time.perf_counter
        t0 = clock()
        K, dof_key, perm = _checked_inputs(K, dof_key, perm)
        m = self.m = K.shape[0]
        iperm = np.empty(m, np.int64)
        iperm[perm] = np.arange(m)
        if m == 0:
            tkey, parent = np.zeros(0, np.int64), np.zeros(0, np.int64)
            cptr, cidx = np.zeros(1, np.int64), np.zeros(0, np.int64)
            start = stop = np.zeros(0, np.int64)
        else:
            tkey, parent, cptr, cidx, start, stop = _tree(dof_key, depth)
        Ap, Ai = K.indptr, K.indices  # int32 or int64, as scipy holds them (no copy)
        bptr, bidx, ok = fr.symbolic(Ap, Ai, perm, iperm, start, stop, cptr, cidx)
        if not ok:
            raise SolverError("MultifrontalCholesky: the tree does not separate the matrix graph "
                              "(a boundary DOF below its parent's range)")
        T = len(start)
        p = (stop - start).astype(np.int64)
        q = np.diff(bptr)
        if T and q[parent < 0].any():
            raise SolverError("MultifrontalCholesky: a root front has boundary DOFs (inconsistent tree)")
        sizes = p * (p + 1) // 2 + p * q  # each front's nonzeros of L (packed L11, L21)
        # L holds the fronts in reverse post-order: the root first
        loff = (int(sizes.sum()) - np.cumsum(sizes)).astype(np.int64)
        self.fill = int(sizes.sum())
        self.max_front = int((p + q).max()) if T else 0
        pf = p.astype(np.float64)
        flops = pf ** 3 / 3 + pf * pf * q + pf * q.astype(np.float64) ** 2
        self.flops = float(flops.sum())
        self.workers = self.threads if T > 1 and self.flops >= PARALLEL_MIN_FLOPS else 1
        packed = q * (q + 1) // 2
        uoff = np.zeros(T, np.int64)
        layout = _update_layout(self.workers, parent, cptr, cidx, flops, q, packed, uoff)
        self._sym = dict(Ap=Ap, Ai=Ai, perm=perm, iperm=iperm, start=start, stop=stop, bptr=bptr, bidx=bidx,
                         cptr=cptr, cidx=cidx, loff=loff, uoff=uoff, p=p, q=q, T=T, parent=parent, flops=flops,
                         packed=packed, lapack=fr.lapack_addresses(), setters=setter_addresses(), **layout)
        self.times = {"symbolic": clock() - t0}
        self._set_solve_layout()
        if numeric:
            self.refactor(K)

    def _set_solve_layout(self):
        """The substitutions: the same subtrees in parallel, the top fronts serially."""
        s, m = self._sym, self.m
        self._start, self._stop, self._bptr, self._bidx, self._loff = s["start"], s["stop"], s["bptr"], s["bidx"], \
            s["loff"]
        if self.workers > 1 and len(s["subtrees"]) > 1:
            self._subtrees, self._top = s["subtrees"], s["top"]
            top = s["top"]
            top_rows = np.concatenate([np.arange(s["start"][t], s["stop"][t]) for t in top]) if len(top) else \
                np.zeros(0, np.int64)
            self._topmap = np.full(m, -1, np.int64)
            self._topmap[top_rows] = np.arange(len(top_rows))
            self._top_rows = top_rows
        else:
            self._subtrees, self._top = [np.arange(s["T"], dtype=np.int64)], np.zeros(0, np.int64)
            self._topmap, self._top_rows = np.full(m, -1, np.int64), np.zeros(0, np.int64)

    def refactor(self, K: sp.spmatrix):
        """Numeric factorisation of a matrix with the analysed pattern (new values).

        Raises
        ------
        SolverError
            A pivot block is not positive definite.
        """
        import time

        t0 = time.perf_counter()
        K = _csc(K)
        if K.shape != (self.m, self.m) or len(K.indices) != len(self._sym["Ai"]):
            raise SolverError(f"MultifrontalCholesky.refactor: K must have the analysed pattern "
                              f"({self.m} rows, {len(self._sym['Ai'])} entries)")
        self._L = self._numeric(np.asarray(K.data, np.float64))
        self.times["numeric"] = time.perf_counter() - t0

    def _numeric(self, Ax):
        """L of the analysed pattern with values ``Ax`` (phases as in the class notes)."""
        s = self._sym
        T, m, workers, size_S = s["T"], self.m, self.workers, s["size_S"]
        p, q, cptr, cidx, uoff0, packed = s["p"], s["q"], s["cptr"], s["cidx"], s["uoff"], s["packed"]
        uoff = uoff0.copy()  # the parallel phase places subtrees on the workers' stacks
        L, S = np.zeros(self.fill), np.empty(max(size_S, 1))
        args = (s["Ap"], s["Ai"], Ax, s["perm"], s["iperm"], s["start"], s["stop"], s["bptr"], s["bidx"], cptr,
                cidx, s["loff"], uoff, L, S)
        lapack, setters = s["lapack"], s["setters"]
        from . import _frontal as fr

        wmax = max(int((q ** 2).max()) if T else 1, 1)
        dmax = max(int((p ** 2).max()) if T else 1, 1)

        def factor(seq, work, loc, nthreads):
            f = fr.factor_fronts(seq, *args, work[0], work[1], loc, lapack, setters, nthreads,
                                 PARALLEL_FRONT_ROWS)
            if f >= 0:
                raise SolverError(f"matrix is not positive definite (pivot block of front {f})")

        with blas_threads(1) as bt:
            if workers == 1:
                factor(np.arange(T, dtype=np.int64), (np.empty(wmax), np.empty(dmax)), np.empty(m, np.int64),
                       self.threads)
            else:
                import threading

                local = threading.local()
                stack_top = {}
                lock = threading.Lock()
                top, cap, top_base = s["top"], s["cap"], s["top_base"]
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

                tasks, parent_task = self._tasks()
                err = _run_tasks(tasks, parent_task, workers, run, release)
                if err is not None:
                    raise err
        return L

    def _tasks(self):
        """Tasks of the parallel phase (the subtrees, then the top fronts) with their
        priorities -- the flops on the path from the task to the root, its own and its
        ancestors', the longest first (list scheduling of an in-tree) -- and each task's
        parent task (-1: none)."""
        s = self._sym
        top, parent, flops, sub, subtrees, T = s["top"], s["parent"], s["flops"], s["sub"], s["subtrees"], s["T"]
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
        return tasks, parent_task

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
