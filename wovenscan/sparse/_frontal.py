"""Compiled kernels of the multifrontal Cholesky (:mod:`wovenscan.sparse.multifrontal`) and of
the nested-dissection ordering (:mod:`wovenscan.sparse.ordering`).

The whole numeric factorisation of a sequence of fronts runs in one numba function:
front assembly from K (read through the permutation, K itself is never permuted),
extend-add of the children's update matrices, and the dense partial factorisation by
LAPACK/BLAS (``dpotrf``, ``dtrsm``, ``dsyrk``) called **in place** on the factor's own
storage through scipy's Cython BLAS/LAPACK function pointers (no copies, no Python per
front, the GIL released so that two subtrees can be factorised at once).

Storage
-------
- ``L`` (one float64 buffer, exactly the nonzeros of the factor): front ``t`` (``p``
  own DOFs, ``q`` boundary DOFs) owns ``L[loff[t] :]``: L11's lower triangle packed
  column by column (p(p+1)/2 entries), then L21 (``q × p``, column-major, leading
  dimension ``q``). L11 is assembled and factorised in a ``p × p`` workspace.
- ``S`` (one float64 buffer): the update matrices (Schur complements, lower
  triangles packed column by column) on one stack per worker region; front ``t``'s
  rests at ``uoff[t]`` (:func:`stack_layout`). Each is formed in a reused ``q × q``
  workspace by ``syrk`` with β = 0 (nothing to clear) and packed once its children's
  updates are consumed.

Calls through a raw address
---------------------------
:func:`_fortran_call` builds a numba intrinsic that calls a Fortran-convention function
at an address held in an int64 (every argument by reference). The address is a run-time
argument, so the kernels stay cacheable (``cache=True``) although the library is loaded
at a different address in every process.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import get_cython_function_address, intrinsic


def _fortran_call(kinds: str):
    """Numba intrinsic ``f(address, *args)`` calling the function at ``address``.

    ``kinds`` gives each argument: ``c`` a character (an int, passed as ``char *``),
    ``i`` an int (``int *``), ``d`` a float64 (``double *``), ``p`` an address (int64,
    passed as ``double *``), ``v`` an int passed by value (``int``).
    """

    @intrinsic
    def call(typingctx, addr, args):
        if not isinstance(args, types.BaseTuple) or len(args) != len(kinds):
            return None
        for kind, ty in zip(kinds, args):
            if not isinstance(ty, types.Float if kind == "d" else types.Integer):
                return None
        sig = types.void(addr, args)

        def codegen(context, builder, signature, llargs):
            i8, i32, f64 = ir.IntType(8), ir.IntType(32), ir.DoubleType()
            vals = cgutils.unpack_tuple(builder, llargs[1])
            argv, argt = [], []
            for kind, v in zip(kinds, vals):
                if kind == "c":
                    argv.append(cgutils.alloca_once_value(builder, builder.trunc(v, i8)))
                    argt.append(i8.as_pointer())
                elif kind in "iv":
                    w = builder.trunc(v, i32) if v.type.width > 32 else builder.sext(v, i32) \
                        if v.type.width < 32 else v
                    if kind == "i":
                        argv.append(cgutils.alloca_once_value(builder, w))
                        argt.append(i32.as_pointer())
                    else:
                        argv.append(w)
                        argt.append(i32)
                elif kind == "d":
                    argv.append(cgutils.alloca_once_value(builder, v))
                    argt.append(f64.as_pointer())
                else:  # "p"
                    argv.append(builder.inttoptr(v, f64.as_pointer()))
                    argt.append(f64.as_pointer())
            fn = builder.inttoptr(llargs[0], ir.FunctionType(ir.VoidType(), argt).as_pointer())
            builder.call(fn, argv)
            return context.get_dummy_value()

        return sig, codegen

    return call


_potrf = _fortran_call("cipip")          # uplo, n, a, lda, info
_trsm = _fortran_call("cccciidpipi")     # side, uplo, transa, diag, m, n, alpha, a, lda, b, ldb
_syrk = _fortran_call("cciidpidpi")      # uplo, trans, n, k, alpha, a, lda, beta, c, ldc
_set_threads = _fortran_call("v")        # openblas_set_num_threads(int)


#: members of a part whose median a candidate cut of :func:`cut_scan` is placed at
SCAN_SAMPLE = 2048


def lapack_addresses() -> np.ndarray:
    """Addresses of scipy's ``dpotrf``, ``dtrsm`` and ``dsyrk`` (int64 (3,))."""
    return np.array([get_cython_function_address("scipy.linalg.cython_lapack", "dpotrf"),
                     get_cython_function_address("scipy.linalg.cython_blas", "dtrsm"),
                     get_cython_function_address("scipy.linalg.cython_blas", "dsyrk")], np.int64)


# ============================================================================ ordering
@njit(cache=True, nogil=True)
def node_adjacency(Kp, Ki, dof_node, order, n_nodes):  # pragma: no cover - compiled
    """CSR (indptr, indices) of the node graph of a DOF matrix pattern (no diagonal).

    ``order`` lists the DOFs grouped by node (``argsort(dof_node)``); node a is linked
    to node b when a row of a DOF of a holds a column of a DOF of b.
    """
    m = dof_node.shape[0]
    mark = np.full(n_nodes, -1, np.int64)
    indptr = np.zeros(n_nodes + 1, np.int64)
    cap = max(16, Ki.shape[0] // 2)
    indices = np.empty(cap, np.int64)
    n = 0
    a_prev = -1
    r_prev = -1
    for o in range(m):
        r = order[o]
        a = dof_node[r]
        if a != a_prev:
            for x in range(a_prev + 1, a + 1):
                indptr[x] = n
            a_prev = a
        elif Kp[r + 1] - Kp[r] == Kp[r_prev + 1] - Kp[r_prev]:
            # a row with the same columns as the node's previous row adds nothing (the
            # DOFs of a node share their pattern in block-structured matrices): a
            # sequential compare instead of a lookup and a mark per entry
            d = Kp[r_prev] - Kp[r]
            same = True
            for z in range(Kp[r], Kp[r + 1]):
                if Ki[z] != Ki[z + d]:
                    same = False
                    break
            if same:
                continue
        r_prev = r
        for z in range(Kp[r], Kp[r + 1]):
            b = dof_node[Ki[z]]
            if b != a and mark[b] != a:
                mark[b] = a
                if n == cap:
                    cap *= 2
                    grown = np.empty(cap, np.int64)
                    grown[:n] = indices[:n]
                    indices = grown
                indices[n] = b
                n += 1
    for x in range(a_prev + 1, n_nodes + 1):
        indptr[x] = n
    return indptr, indices[:n].copy()


@njit(cache=True, nogil=True)
def part_moments(x, idx, lab, nparts):  # pragma: no cover - compiled
    """Centroid (nparts, 3) and scatter matrix (nparts, 3, 3) of the nodes ``idx`` of
    every part (``lab``), summed in node order (as ``np.bincount`` sums)."""
    n_a = idx.shape[0]
    cnt = np.zeros(nparts)
    c = np.zeros((nparts, 3))
    for r in range(n_a):
        a, i = lab[r], idx[r]
        cnt[a] += 1.0
        for k in range(3):
            c[a, k] += x[i, k]
    for a in range(nparts):
        w = max(cnt[a], 1.0)
        for k in range(3):
            c[a, k] /= w
    C = np.zeros((nparts, 3, 3))
    for r in range(n_a):
        a, i = lab[r], idx[r]
        d0, d1, d2 = x[i, 0] - c[a, 0], x[i, 1] - c[a, 1], x[i, 2] - c[a, 2]
        C[a, 0, 0] += d0 * d0
        C[a, 0, 1] += d0 * d1
        C[a, 0, 2] += d0 * d2
        C[a, 1, 1] += d1 * d1
        C[a, 1, 2] += d1 * d2
        C[a, 2, 2] += d2 * d2
    for a in range(nparts):
        C[a, 1, 0], C[a, 2, 0], C[a, 2, 1] = C[a, 0, 1], C[a, 0, 2], C[a, 1, 2]
    return c, C


@njit(cache=True, nogil=True)
def part_project(x, idx, lab, c, u, v):  # pragma: no cover - compiled
    """Coordinates of the nodes ``idx`` relative to their part's centroid along its
    axes ``u`` and ``v`` (nparts, 3 each): two (n_a,) arrays."""
    n_a = idx.shape[0]
    p0 = np.empty(n_a)
    p1 = np.empty(n_a)
    for r in range(n_a):
        a, i = lab[r], idx[r]
        d0, d1, d2 = x[i, 0] - c[a, 0], x[i, 1] - c[a, 1], x[i, 2] - c[a, 2]
        p0[r] = d0 * u[a, 0] + d1 * u[a, 1] + d2 * u[a, 2]
        p1[r] = d0 * v[a, 0] + d1 * v[a, 1] + d2 * v[a, 2]
    return p0, p1


@njit(cache=True, nogil=True, inline="always")
def _by_part(lab, nparts):  # pragma: no cover - compiled
    """Counting sort by part (stable): part a's members are ``order[cnt[a]:cnt[a+1]]``."""
    n = lab.shape[0]
    cnt = np.zeros(nparts + 1, np.int64)
    for i in range(n):
        cnt[lab[i] + 1] += 1
    for a in range(nparts):
        cnt[a + 1] += cnt[a]
    pos = cnt[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        order[pos[lab[i]]] = i
        pos[lab[i]] += 1
    return cnt, order


@njit(cache=True, nogil=True)
def median_sides(lab, proj, nparts):  # pragma: no cover - compiled
    """+1 for the upper half (rank ≥ count // 2) of every part's projections, else -1.

    Ranks are those of a stable sort by (part, projection), as ``np.lexsort((proj,
    lab))`` gives them.
    """
    n = lab.shape[0]
    cnt, order = _by_part(lab, nparts)
    side = np.empty(n, np.int8)
    for a in range(nparts):
        s, e = cnt[a], cnt[a + 1]
        if e == s:
            continue
        members = order[s:e]
        o = np.argsort(proj[members], kind="mergesort")
        half = (e - s) // 2
        for r in range(e - s):
            side[members[o[r]]] = 1 if r >= half else -1
    return side


@njit(cache=True, nogil=True)
def cut_sets(gp, gi, idx, side, label, nparts):  # pragma: no cover - compiled
    """Nodes of side +1 with a graph neighbour of side -1 in the same part (``up``),
    and the neighbours themselves (``lo``); returns ``(up, lo, n_up, n_lo)`` with the
    counts per part (``side`` 0 marks nodes outside every part)."""
    n = side.shape[0]
    up = np.zeros(n, np.bool_)
    lo = np.zeros(n, np.bool_)
    for i in idx:
        if side[i] != 1:
            continue
        li = label[i]
        for z in range(gp[i], gp[i + 1]):
            j = gi[z]
            if side[j] == -1 and label[j] == li:
                up[i] = True
                lo[j] = True
    n_up = np.zeros(nparts, np.int64)
    n_lo = np.zeros(nparts, np.int64)
    for i in idx:
        if up[i]:
            n_up[label[i]] += 1
        if lo[i]:
            n_lo[label[i]] += 1
    return up, lo, n_up, n_lo


@njit(cache=True, nogil=True)
def cut_scan(gp, gi, idx, lab, p0, p1, cs, sn, nparts):  # pragma: no cover - compiled
    """Separator sizes of ``K`` candidate median splits of every part, in one graph pass.

    ``idx`` (n_a,) are the nodes being split, ``lab`` their parts, ``p0``/``p1`` their
    coordinates along the part's two principal axes; candidate c projects them on
    ``(cs[c], sn[c])`` (K ≤ 64 directions) and puts the nodes at or above the part's
    median (of at most :data:`SCAN_SAMPLE` evenly spread members: an evaluation, not the
    final split) on the upper side, bit c of a per-node mask. One pass over the edges
    inside the parts then finds, for all candidates at once, the upper nodes with a
    lower neighbour and the lower nodes with an upper one (the two one-sided separators
    of :func:`cut_sets`). Returns (nparts, K) int64: the smaller of the two.
    """
    n_a = idx.shape[0]
    K = cs.shape[0]
    N = gp.shape[0] - 1
    cnt, order = _by_part(lab, nparts)
    one = np.uint64(1)
    bits = np.zeros(n_a, np.uint64)
    buf = np.empty(min(n_a, SCAN_SAMPLE) + 1)
    for a in range(nparts):
        s, e = cnt[a], cnt[a + 1]
        if e == s:
            continue
        step = (e - s + SCAN_SAMPLE - 1) // SCAN_SAMPLE
        ns = (e - s + step - 1) // step
        half = ns // 2
        for c in range(K):
            cc, ss = cs[c], sn[c]
            k = 0
            for r in range(s, e, step):
                o = order[r]
                buf[k] = p0[o] * cc + p1[o] * ss
                k += 1
            thr = np.partition(buf[:ns], half)[half]
            bit = one << np.uint64(c)
            for r in range(s, e):
                o = order[r]
                if p0[o] * cc + p1[o] * ss >= thr:
                    bits[o] |= bit
    pos = np.full(N, -1, np.int64)
    for r in range(n_a):
        pos[idx[r]] = r
    up = np.zeros(n_a, np.uint64)
    lo = np.zeros(n_a, np.uint64)
    for r in range(n_a):
        i = idx[r]
        b = bits[r]
        if b == 0:
            continue
        la = lab[r]
        for z in range(gp[i], gp[i + 1]):
            rj = pos[gi[z]]
            if rj >= 0 and lab[rj] == la:
                m = b & ~bits[rj]
                if m != 0:
                    up[r] |= m
                    lo[rj] |= m
    n_up = np.zeros((nparts, K), np.int64)
    n_lo = np.zeros((nparts, K), np.int64)
    for r in range(n_a):
        u, w = up[r], lo[r]
        if u == 0 and w == 0:
            continue
        la = lab[r]
        for c in range(K):
            bit = one << np.uint64(c)
            if u & bit:
                n_up[la, c] += 1
            if w & bit:
                n_lo[la, c] += 1
    return np.minimum(n_up, n_lo)


# ============================================================================ symbolic
@njit(cache=True, nogil=True)
def symbolic(Ap, Ai, perm, iperm, start, stop, cptr, cidx):  # pragma: no cover - compiled
    """Boundary DOFs of every front (sorted, permuted numbering).

    Front t's boundary is the set of rows ≥ stop[t] of K's columns start[t]..stop[t]-1
    and of its children's boundaries. Returns ``(bptr, bidx, ok)``: front t's boundary
    is ``bidx[bptr[t]:bptr[t+1]]``; ``ok`` is False where a child's boundary holds a
    DOF below its parent's range (the tree does not separate the matrix graph).
    """
    T = start.shape[0]
    m = perm.shape[0]
    mark = np.full(m, -1, np.int64)
    tmp = np.empty(m, np.int64)
    bptr = np.zeros(T + 1, np.int64)
    cap = max(16, 8 * m)
    bidx = np.empty(cap, np.int64)
    for t in range(T):
        s, e = start[t], stop[t]
        n = 0
        for j in range(s, e):
            oc = perm[j]
            for z in range(Ap[oc], Ap[oc + 1]):
                r = iperm[Ai[z]]
                if r >= e and mark[r] != t:
                    mark[r] = t
                    tmp[n] = r
                    n += 1
        for ci in range(cptr[t], cptr[t + 1]):
            c = cidx[ci]
            for z in range(bptr[c], bptr[c + 1]):
                r = bidx[z]
                if r < s:
                    return bptr, bidx[:0].copy(), False
                if r >= e and mark[r] != t:
                    mark[r] = t
                    tmp[n] = r
                    n += 1
        srt = np.sort(tmp[:n])
        b0 = bptr[t]
        if b0 + n > cap:
            while b0 + n > cap:
                cap *= 2
            grown = np.empty(cap, np.int64)
            grown[:b0] = bidx[:b0]
            bidx = grown
        bidx[b0:b0 + n] = srt
        bptr[t + 1] = b0 + n
    return bptr, bidx[:bptr[T]].copy(), True


@njit(cache=True)
def stack_layout(seq, q, cptr, cidx, region, reg, base, uoff):  # pragma: no cover - compiled
    """Update-stack offsets of the fronts ``seq`` (processing order) of region ``reg``.

    An update is stored packed (the lower triangle, column by column: q(q+1)/2
    entries) where its first same-region child's update began (children are consumed
    before it is written). Fills ``uoff`` (offset by ``base``); returns the region's
    peak size.
    """
    top = 0
    peak = 0
    for t in seq:
        low = top
        for ci in range(cptr[t], cptr[t + 1]):
            c = cidx[ci]
            if region[c] == reg and uoff[c] - base < low:
                low = uoff[c] - base
        uoff[t] = base + low
        top = low + q[t] * (q[t] + 1) // 2
        if top > peak:
            peak = top
    return peak


# ============================================================================= numeric
@njit(cache=True, inline="always")
def _col(j, q):  # pragma: no cover - compiled
    """Offset of column j of a packed lower-triangular q × q matrix."""
    return j * q - (j * (j - 1)) // 2


@njit(cache=True, inline="always")
def _front(t, start, stop, bptr, loff):  # pragma: no cover - compiled
    """First own DOF, own DOFs p, first boundary entry, boundary size q of front t, and
    the offset of its L21 block (q × p, column-major, leading dimension q; its packed
    L11 starts at ``loff[t]``)."""
    s = start[t]
    p = stop[t] - s
    return s, p, bptr[t], bptr[t + 1] - bptr[t], loff[t] + p * (p + 1) // 2


@njit(cache=True, inline="always")
def _child_rows(c, bptr, bidx, uoff, loc, shift, mi):  # pragma: no cover - compiled
    """Front-local rows (less ``shift``) of child c's update into ``mi``; returns its
    size and the offset of its packed update."""
    c0 = bptr[c]
    qc = bptr[c + 1] - c0
    for i in range(qc):
        mi[i] = loc[bidx[c0 + i]] - shift
    return qc, uoff[c]


@njit(cache=True, inline="always")
def _assemble_front(s, p, q, b0, l21, Ap, Ai, Ax, perm, iperm, bidx, loc, L, D):  # pragma: no cover - compiled
    """Map the front's rows into ``loc`` (own DOFs 0..p-1, boundary p..p+q-1), clear the
    lower triangle of its pivot block ``D`` (p × p) and add K's entries of its own
    columns (lower triangle, through the permutation) to D and the L21 block."""
    e = s + p
    for i in range(p):
        loc[s + i] = i
    for i in range(q):
        loc[bidx[b0 + i]] = p + i
    for j in range(p):  # the lower triangle of the pivot block
        for i in range(j, p):
            D[i + j * p] = 0.0
    for j in range(s, e):
        oc = perm[j]
        lj = j - s
        for z in range(Ap[oc], Ap[oc + 1]):
            r = iperm[Ai[z]]
            if r >= j:
                li = loc[r]
                if li < p:
                    D[li + lj * p] += Ax[z]
                else:
                    L[l21 + (li - p) + lj * q] += Ax[z]


@njit(cache=True, inline="always")
def _add_children_pivot(t, p, q, l21, cptr, cidx, bptr, bidx, uoff, loc, mi, S, L, D):  # pragma: no cover
    """Add the children's update columns on the front's own DOFs to D and L21."""
    for ci in range(cptr[t], cptr[t + 1]):
        qc, uc = _child_rows(cidx[ci], bptr, bidx, uoff, loc, 0, mi)
        for jj in range(qc):
            lj = mi[jj]
            if lj >= p:
                break
            src = uc + _col(jj, qc) - jj
            ii = jj
            while ii < qc and mi[ii] < p:
                D[mi[ii] + lj * p] += S[src + ii]
                ii += 1
            col = l21 + lj * q - p
            while ii < qc:
                L[col + mi[ii]] += S[src + ii]
                ii += 1


@njit(cache=True, inline="always")
def _add_children_update(t, p, q, cptr, cidx, bptr, bidx, uoff, loc, mi, S, W):  # pragma: no cover
    """Add the children's remaining columns (boundary × boundary) to the update W (q × q)."""
    for ci in range(cptr[t], cptr[t + 1]):
        qc, uc = _child_rows(cidx[ci], bptr, bidx, uoff, loc, p, mi)
        for jj in range(qc):
            lj = mi[jj]
            if lj < 0:
                continue
            src = uc + _col(jj, qc) - jj
            col = lj * q
            for ii in range(jj, qc):
                W[col + mi[ii]] += S[src + ii]


@njit(cache=True, inline="always")
def _pack_lower(src, n, out, o):  # pragma: no cover - compiled
    """Pack the lower triangle of the n × n column-major ``src`` into ``out`` from
    offset ``o`` (column by column)."""
    for j in range(n):
        col = j * n
        for i in range(j, n):
            out[o] = src[col + i]
            o += 1


@njit(cache=True, nogil=True)
def factor_fronts(seq, Ap, Ai, Ax, perm, iperm, start, stop, bptr, bidx, cptr, cidx, loff, uoff,
                  L, S, W, D, loc, lapack, setters, threads, big_rows):  # pragma: no cover - compiled
    """Factorise the fronts ``seq`` in order (each after its children).

    ``L`` must be zero on the L21 blocks of ``seq``; ``W`` (at least max q² of
    ``seq``), ``D`` (at least max p²) and ``loc`` ((m,) int64) are scratch private to
    the caller. Per front: K and the children's update columns that meet the front's
    own DOFs are added to its pivot block (in ``D``, p × p) and its L21 block (in
    ``L``), the pivot block is factorised (``potrf``) and packed into ``L``, L21 is
    solved for (``trsm``), the update is formed in ``W`` by ``syrk`` (β = 0: no
    clearing), the children's remaining columns are added to it, and it is packed onto
    the stack. Fronts with at least ``big_rows`` rows run on ``threads`` BLAS threads
    (set through the ``setters`` addresses; never touched when ``threads`` ≤ 1).
    Returns -1, or the front whose pivot block is not positive definite.
    """
    cur = -1
    info = np.zeros(1, np.int32)
    info_ptr = np.int64(info.ctypes.data)
    Lp = np.int64(L.ctypes.data)
    Wp = np.int64(W.ctypes.data)
    Dp = np.int64(D.ctypes.data)
    mi = np.empty(perm.shape[0], np.int64)
    for t in seq:
        s, p, b0, q, l21 = _front(t, start, stop, bptr, loff)
        _assemble_front(s, p, q, b0, l21, Ap, Ai, Ax, perm, iperm, bidx, loc, L, D)
        _add_children_pivot(t, p, q, l21, cptr, cidx, bptr, bidx, uoff, loc, mi, S, L, D)
        if p > 0:
            want = threads if (threads > 1 and p + q >= big_rows) else 1
            if want != cur and threads > 1:
                for a in setters:
                    _set_threads(a, (want,))
                cur = want
            _potrf(lapack[0], (76, p, Dp, p, info_ptr))  # 76 = "L"
            if info[0] != 0:
                return t
            _pack_lower(D, p, L, loff[t])
        if q == 0:
            continue
        if p > 0:
            # L21 = F21 L11^-T ; W = -L21 L21^T  (82 "R", 84 "T", 78 "N")
            _trsm(lapack[1], (82, 76, 84, 78, q, p, 1.0, Dp, p, Lp + 8 * l21, q))
            _syrk(lapack[2], (76, 78, q, p, -1.0, Lp + 8 * l21, q, 0.0, Wp, q))
        else:
            for j in range(q):
                for i in range(j, q):
                    W[i + j * q] = 0.0
        _add_children_update(t, p, q, cptr, cidx, bptr, bidx, uoff, loc, mi, S, W)
        _pack_lower(W, q, S, uoff[t])  # onto the stack (over the consumed children)
    return -1


@njit(cache=True, nogil=True)
def forward_fronts(seq, start, stop, bptr, bidx, loff, L, Y, topmap, acc):  # pragma: no cover - compiled
    """Forward substitution (L y = b, in place in Y (m, r)) over the fronts ``seq``.

    Updates of rows with ``topmap[row] ≥ 0`` (rows of fronts another worker also
    updates) go to ``acc[topmap[row]]`` instead, for the caller to add to Y.
    """
    nr = Y.shape[1]
    for t in seq:
        s, p, b0, q, l21 = _front(t, start, stop, bptr, loff)
        for r in range(nr):
            for j in range(p):
                col = loff[t] + _col(j, p) - j  # L11[i, j] = L[col + i], i >= j
                yj = Y[s + j, r] / L[col + j]
                Y[s + j, r] = yj
                if yj != 0.0:
                    for i in range(j + 1, p):
                        Y[s + i, r] -= L[col + i] * yj
                    c21 = l21 + j * q
                    for i in range(q):
                        g = bidx[b0 + i]
                        h = topmap[g]
                        if h < 0:
                            Y[g, r] -= L[c21 + i] * yj
                        else:
                            acc[h, r] -= L[c21 + i] * yj
    return Y


@njit(cache=True, nogil=True)
def backward_fronts(seq, start, stop, bptr, bidx, loff, L, Y):  # pragma: no cover - compiled
    """Back substitution (Lᵀ x = y, in place in Y (m, r)) over the fronts ``seq``
    (walked last to first; reads only the rows of later fronts)."""
    nr = Y.shape[1]
    for x in range(seq.shape[0] - 1, -1, -1):
        t = seq[x]
        s, p, b0, q, l21 = _front(t, start, stop, bptr, loff)
        for r in range(nr):
            for j in range(p - 1, -1, -1):
                col = loff[t] + _col(j, p) - j
                acc = Y[s + j, r]
                for i in range(j + 1, p):
                    acc -= L[col + i] * Y[s + i, r]
                c21 = l21 + j * q
                for i in range(q):
                    acc -= L[c21 + i] * Y[bidx[b0 + i], r]
                Y[s + j, r] = acc / L[col + j]
    return Y
