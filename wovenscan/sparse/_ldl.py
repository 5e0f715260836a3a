"""Supernodal sparse LDLᵀ without pivoting, its analysis reused across matrices.

The Newton loops factorise many tangents of one sparsity pattern, and the modified
Newton method needs their inertia: the signs of the pivots of K = L D Lᵀ give the
numbers of positive and negative eigenvalues (Sylvester's law of inertia), so a factor
with no pivot ≤ 0 certifies that K (or K + σ·diag|K|) is positive definite
(Nocedal & Wright 2006, Numerical Optimization, §3.4). A Cholesky factorisation only
says yes or no; this one counts.

The ordering is given (minimum degree, :func:`wovenscan.sparse.backends.minimum_degree`);
the elimination tree and column counts follow Davis (2005, ACM Trans. Math. Softw.
31(4) 587, "LDL"), the tree is postordered and its chains of columns with nested
structure are merged into supernodes (fundamental supernodes, then amalgamated; Liu,
Ng & Peyton 1993, SIAM J. Matrix Anal. Appl. 14(1) 242), and the numeric factorisation
is left-looking over dense supernode blocks. No pivoting: as stable as symmetric-mode
SuperLU (which pivots on the diagonal only) on the definite and mildly indefinite
tangents here; a zero or non-finite pivot or a residual above ``rtol`` is reported,
and the caller falls back to a pivoting solver.
"""

from __future__ import annotations

import numpy as np
from numba import njit, uint64

@njit(cache=True)
def _row_patterns(n, Ap, Ai, P, Pinv, parent, Lp, Li, build_tree):
    """One pass over the rows of L for P A Pᵀ: row k's nonzeros are the nodes met walking
    up the elimination tree from A's entries in column k (Davis 2005, "LDL").

    ``build_tree``: grow the tree in ``parent`` (Lp, Li unused); otherwise the tree is
    given and every column's row indices are written into ``Li`` at ``Lp``. Returns the
    column counts of L (strictly below the diagonal).
    """
    flag = np.empty(n, np.int64)
    lnz = np.zeros(n, np.int64)
    for k in range(n):
        if build_tree:
            parent[k] = -1
        flag[k] = k
        kk = P[k]
        for p in range(Ap[kk], Ap[kk + 1]):
            i = Pinv[Ai[p]]
            if i < k:
                while flag[i] != k:
                    if build_tree:
                        if parent[i] == -1:
                            parent[i] = k
                    else:
                        Li[Lp[i] + lnz[i]] = k
                    lnz[i] += 1
                    flag[i] = k
                    i = parent[i]
    return lnz


@njit(cache=True)
def ldl_symbolic(n, Ap, Ai, P, Pinv):
    """Elimination tree and column counts of L for P A Pᵀ (A symmetric, full CSC)."""
    parent = np.empty(n, np.int64)
    unused = np.empty(0, np.int64)
    lnz = _row_patterns(n, Ap, Ai, P, Pinv, parent, unused, unused, True)
    Lp = np.zeros(n + 1, np.int64)
    for k in range(n):
        Lp[k + 1] = Lp[k] + lnz[k]
    return parent, Lp


@njit(cache=True)
def csr_residual_norm2(n, Ap, Ai, Ax, x, b):
    """‖A x − b‖² and ‖b‖² for a CSR matrix and (n, r) x, b."""
    rr = 0.0
    bb = 0.0
    for col in range(b.shape[1]):
        for i in range(n):
            s = -b[i, col]
            for p in range(Ap[i], Ap[i + 1]):
                s += Ax[p] * x[Ai[p], col]
            rr += s * s
            bb += b[i, col] * b[i, col]
    return rr, bb


@njit(cache=True)
def _int64_array(values):
    """A typed list of ints as an int64 array."""
    out = np.empty(len(values), np.int64)
    for i in range(len(values)):
        out[i] = values[i]
    return out


@njit(cache=True)
def ldl_structure(n, Ap, Ai, P, Pinv, parent, Lp):
    """Row indices (ascending) of every column of L (strictly below the diagonal)."""
    Li = np.empty(Lp[n], np.int64)
    _row_patterns(n, Ap, Ai, P, Pinv, parent, Lp, Li, False)
    # rows are appended in increasing k: each column's list is sorted
    return Li


@njit(cache=True)
def supernodes(n, parent, Lp):
    """Fundamental supernodes: first column of each (and n at the end)."""
    cnt = Lp[1:] - Lp[:-1]
    starts = [0]
    for j in range(1, n):
        if not (parent[j - 1] == j and cnt[j - 1] == cnt[j] + 1):
            starts.append(j)
    starts.append(n)
    return _int64_array(starts)


@njit(cache=True)
def amalgamate(n, sstart, parent, Lp):
    """Relaxed supernodes: merge a supernode with the next one when that one is its parent
    (columns contiguous after a postorder) and the explicit zeros of the merged block
    stay few (more dense work, fewer indirect updates)."""
    cnt = Lp[1:] - Lp[:-1]
    ns = len(sstart) - 1
    out = [0]
    f = sstart[0]
    l = sstart[1] - 1
    true = 0
    for j in range(f, l + 1):
        true += cnt[j] + 1
    for s in range(1, ns):
        f2 = sstart[s]
        l2 = sstart[s + 1] - 1
        true2 = 0
        for j in range(f2, l2 + 1):
            true2 += cnt[j] + 1
        if parent[l] == f2:
            nc = l2 - f + 1
            nr = nc + cnt[l2]
            trap = nc * nr - nc * (nc - 1) // 2
            zeros = trap - true - true2
            if nc <= 4:
                ok = True
            elif nc <= 16:
                ok = zeros <= 0.5 * trap
            elif nc <= 48:
                ok = zeros <= 0.2 * trap
            else:
                ok = zeros <= 0.05 * trap
            if ok:
                l = l2
                true += true2
                continue
        out.append(f2)
        f = f2
        l = l2
        true = true2
    out.append(n)
    return _int64_array(out)


@njit(cache=True)
def etree_postorder(n, parent):
    """A postorder of the elimination forest (children before parents, subtrees contiguous)."""
    head = np.full(n, -1, np.int64)
    nxt = np.full(n, -1, np.int64)
    for j in range(n - 1, -1, -1):
        p = parent[j]
        if p != -1:
            nxt[j] = head[p]
            head[p] = j
    post = np.empty(n, np.int64)
    stack = np.empty(n, np.int64)
    k = 0
    for root in range(n):
        if parent[root] != -1:
            continue
        top = 0
        stack[0] = root
        while top >= 0:
            v = stack[top]
            c = head[v]
            if c == -1:
                top -= 1
                post[k] = v
                k += 1
            else:
                head[v] = nxt[c]
                top += 1
                stack[top] = c
    return post


@njit(cache=True)
def snode_layout(n, sstart, Lp, Li):
    """Row lists of supernodes (own columns, then the rows below) and value offsets."""
    ns = len(sstart) - 1
    rptr = np.zeros(ns + 1, np.int64)
    xptr = np.zeros(ns + 1, np.int64)
    for s in range(ns):
        f = sstart[s]
        l = sstart[s + 1] - 1
        nc = l - f + 1
        nr = nc + (Lp[l + 1] - Lp[l])
        rptr[s + 1] = rptr[s] + nr
        xptr[s + 1] = xptr[s] + nr * nc
    rows = np.empty(rptr[ns], np.int64)
    snode_of = np.empty(n, np.int64)
    for s in range(ns):
        f = sstart[s]
        l = sstart[s + 1] - 1
        q = rptr[s]
        for j in range(f, l + 1):
            rows[q] = j
            q += 1
            snode_of[j] = s
        for p in range(Lp[l], Lp[l + 1]):
            rows[q] = Li[p]
            q += 1
    return rptr, xptr, rows, snode_of


@njit(cache=True)
def _block(s, sstart, rptr, xptr):
    """Supernode ``s``'s first column f, column count nc, first row slot r0, row count nr
    and offset x0 of its dense column-major block in X."""
    f = sstart[s]
    r0 = rptr[s]
    return f, sstart[s + 1] - f, r0, rptr[s + 1] - r0, xptr[s]


@njit(cache=True, inline="always")
def _assemble_snode(f, nc, r0, nr, x0, Ap, Ax, P, rows, amap, rmap, X):
    """Clear supernode s's block, map its rows into ``rmap`` and add the entries of A
    (lower part of its columns of P A Pᵀ) through the precomputed positions ``amap``
    (-1: upper part, skipped)."""
    for q in range(nr * nc):
        X[x0 + q] = 0.0
    for q in range(nr):
        rmap[rows[r0 + q]] = q
    for c in range(nc):
        kk = P[f + c]
        for p in range(Ap[kk], Ap[kk + 1]):
            t = amap[p]
            if t >= 0:
                X[t] += Ax[p]


@njit(cache=True, inline="always")
def _update_from(d, f, nc, nr, x0, sstart, rptr, xptr, rows, rmap, ptr, X, D, W):
    """Subtract descendant supernode d's update to the columns f..f+nc-1 (its rows from
    ``ptr[d]`` on) from supernode s's block; returns d's first row past those columns."""
    rd0 = rptr[d]
    nrd = rptr[d + 1] - rd0
    ncd = sstart[d + 1] - sstart[d]
    xd = xptr[d]
    p1 = ptr[d]
    p2 = p1
    lim = f + nc
    while p2 < nrd and rows[rd0 + p2] < lim:
        p2 += 1
    m = nrd - p1          # rows affected (>= f)
    k2 = p2 - p1          # of which columns of s
    for q in range(m * k2):
        W[q] = 0.0
    fd = sstart[d]
    um = uint64(m)
    for c in range(k2):
        # unsigned offsets: no negative-index wraparound, so LLVM vectorises
        wcu = uint64(c * m)
        ucu = uint64(c)
        for k in range(ncd):
            au = uint64(xd + k * nrd + p1)
            wu = X[au + ucu] * D[fd + k]
            for ru in range(ucu, um):
                W[wcu + ru] += X[au + ru] * wu
    for c in range(k2):
        tc = rows[rd0 + p1 + c] - f
        base = x0 + tc * nr
        wc = c * m
        for r in range(c, m):
            X[base + rmap[rows[rd0 + p1 + r]]] -= W[wc + r]
    return p2


@njit(cache=True, inline="always")
def _dense_ldl(f, nc, nr, x0, X, D):
    """Dense LDLᵀ (no pivoting) of supernode s's nc columns in place (unit diagonal,
    pivots into ``D[f:f+nc]``); returns -1, or the first column with a zero or
    non-finite pivot."""
    unr = uint64(nr)
    for c in range(nc):
        colc = x0 + c * nr
        ucolc = uint64(colc)
        ucd = uint64(c)
        for k in range(c):
            ad = uint64(x0 + k * nr)
            wd = X[ad + ucd] * D[f + k]
            for rd in range(ucd, unr):
                X[ucolc + rd] -= X[ad + rd] * wd
        dj = X[colc + c]
        if dj == 0.0 or not np.isfinite(dj):
            return f + c
        D[f + c] = dj
        inv = 1.0 / dj
        X[colc + c] = 1.0
        for r in range(c + 1, nr):
            X[colc + r] *= inv
    return -1


@njit(cache=True, inline="always")
def _link(s, first, rows, rptr, snode_of, ptr, nxt, head):
    """Queue supernode s (its next target row at position ``first`` of its rows) on the
    list of the supernode that row belongs to."""
    ptr[s] = first
    t = snode_of[rows[rptr[s] + first]]
    nxt[s] = head[t]
    head[t] = s


@njit(cache=True)
def snode_numeric(n, Ap, Ai, Ax, P, Pinv, sstart, rptr, xptr, rows, snode_of, amap, X, D):
    """Left-looking supernodal LDLᵀ (no pivoting) of P A Pᵀ. Values of supernode s are
    stored column-major in ``X[xptr[s]:xptr[s+1]]`` (nr × nc, unit diagonal implied).
    Returns n on success, else the first column with a zero or non-finite pivot.

    Per supernode: assemble A (:func:`_assemble_snode`), subtract the updates of the
    descendants queued on it (:func:`_update_from`; a descendant is queued on the
    supernode of its next target row, ``head``/``nxt`` lists), factorise the diagonal
    block (:func:`_dense_ldl`) and queue the supernode on its first target.
    """
    ns = len(sstart) - 1
    rmap = np.full(n, -1, np.int64)
    head = np.full(ns, -1, np.int64)
    nxt = np.full(ns, -1, np.int64)
    ptr = np.zeros(ns, np.int64)          # position (in rows of d) of d's next target row
    maxnr = 0
    for s in range(ns):
        maxnr = max(maxnr, rptr[s + 1] - rptr[s])
    W = np.empty(maxnr * maxnr)
    for s in range(ns):
        f, nc, r0, nr, x0 = _block(s, sstart, rptr, xptr)
        _assemble_snode(f, nc, r0, nr, x0, Ap, Ax, P, rows, amap, rmap, X)
        d = head[s]
        head[s] = -1
        while d != -1:
            dn = nxt[d]
            p2 = _update_from(d, f, nc, nr, x0, sstart, rptr, xptr, rows, rmap, ptr, X, D, W)
            if p2 < rptr[d + 1] - rptr[d]:
                _link(d, p2, rows, rptr, snode_of, ptr, nxt, head)
            else:
                ptr[d] = p2
            d = dn
        bad = _dense_ldl(f, nc, nr, x0, X, D)
        if bad >= 0:
            return bad
        for q in range(nr):
            rmap[rows[r0 + q]] = -1
        if nr > nc:
            _link(s, nc, rows, rptr, snode_of, ptr, nxt, head)
    return n


@njit(cache=True)
def snode_assembly_map(n, Ap, Ai, P, Pinv, sstart, rptr, xptr, rows):
    """Position in the supernodal storage of every entry of A (lower part of P A Pᵀ), -1 else."""
    amap = np.full(Ap[n], -1, np.int64)
    rmap = np.full(n, -1, np.int64)
    ns = len(sstart) - 1
    for s in range(ns):
        f, nc, r0, nr, x0 = _block(s, sstart, rptr, xptr)
        for q in range(nr):
            rmap[rows[r0 + q]] = q
        for c in range(nc):
            j = f + c
            kk = P[j]
            for p in range(Ap[kk], Ap[kk + 1]):
                i = Pinv[Ai[p]]
                if i >= j:
                    amap[p] = xptr[s] + c * nr + rmap[i]
        for q in range(nr):
            rmap[rows[r0 + q]] = -1
    return amap


@njit(cache=True)
def snode_solve(n, P, sstart, rptr, xptr, rows, X, D, b, x):
    """x = A⁻¹ b from the supernodal factors; b, x are (n, r)."""
    ns = len(sstart) - 1
    y = np.empty(n)
    for col in range(b.shape[1]):
        for k in range(n):
            y[k] = b[P[k], col]
        for s in range(ns):
            f, nc, r0, nr, x0 = _block(s, sstart, rptr, xptr)
            for c in range(nc):
                yj = y[f + c]
                if yj != 0.0:
                    colc = x0 + c * nr
                    for r in range(c + 1, nr):
                        y[rows[r0 + r]] -= X[colc + r] * yj
        for j in range(n):
            y[j] /= D[j]
        for s in range(ns - 1, -1, -1):
            f, nc, r0, nr, x0 = _block(s, sstart, rptr, xptr)
            for c in range(nc - 1, -1, -1):
                colc = x0 + c * nr
                acc = y[f + c]
                for r in range(c + 1, nr):
                    acc -= X[colc + r] * y[rows[r0 + r]]
                y[f + c] = acc
        for k in range(n):
            x[P[k], col] = y[k]


@njit(cache=True)
def snode_factor_solve(n, Ap, Ai, Ax, P, Pinv, sstart, rptr, xptr, rows, snode_of, amap, X, D, b, x, rtol):
    """Numeric factorisation, solve and residual check in one call; True when x is valid."""
    if snode_numeric(n, Ap, Ai, Ax, P, Pinv, sstart, rptr, xptr, rows, snode_of, amap, X, D) != n:
        return False
    snode_solve(n, P, sstart, rptr, xptr, rows, X, D, b, x)
    rr, bb = csr_residual_norm2(n, Ap, Ai, Ax, x, b)
    return np.isfinite(rr) and rr <= (rtol * rtol) * max(bb, 1e-300)


class SupernodalLDL:
    """Reusable supernodal LDLᵀ of symmetric matrices sharing one sparsity pattern.

    Parameters
    ----------
    indptr, indices : (n+1,), (nnz,) int
        CSR (= CSC, the matrix being symmetric) structure, sorted, both triangles.
    perm : (n,) int
        Fill-reducing ordering (row ``perm[k]`` of A becomes row ``k``).

    The analysis (elimination tree, postorder, supernodes, block layout, assembly map)
    is done here, once; :meth:`factor` runs the numeric factorisation of new values,
    :meth:`substitute` the triangular solves, :meth:`solve` both and the residual
    check in one compiled call.

    Attributes
    ----------
    n : int
    D : (n,) float
        Pivots of the last factorisation (their signs are the inertia).
    nnz_L : int
        Nonzeros of L (unit diagonal included).
    """

    def __init__(self, indptr, indices, perm):
        self.indptr = np.ascontiguousarray(indptr, dtype=np.int64)
        self.indices = np.ascontiguousarray(indices, dtype=np.int64)
        self._seen = (indices, indptr)  # the caller's arrays last matched (identity check)
        self.n = n = len(self.indptr) - 1
        self._set_order(np.ascontiguousarray(perm, dtype=np.int64))
        # postorder the elimination tree (same fill) so that supernodes can be amalgamated
        self._set_order(self.P[etree_postorder(n, self.parent)])
        self.Li = ldl_structure(n, self.indptr, self.indices, self.P, self.Pinv, self.parent, self.Lp)
        self.sstart = amalgamate(n, supernodes(n, self.parent, self.Lp), self.parent, self.Lp)
        self.rptr, self.xptr, self.rows, self.snode_of = snode_layout(n, self.sstart, self.Lp, self.Li)
        self.X = np.empty(int(self.xptr[-1]))
        self.D = np.empty(n)
        self.amap = snode_assembly_map(n, self.indptr, self.indices, self.P, self.Pinv, self.sstart,
                                       self.rptr, self.xptr, self.rows)

    def _set_order(self, P):
        self.P = P
        self.Pinv = np.empty(self.n, np.int64)
        self.Pinv[P] = np.arange(self.n)
        self.parent, self.Lp = ldl_symbolic(self.n, self.indptr, self.indices, self.P, self.Pinv)

    @property
    def nnz_L(self) -> int:
        return int(self.Lp[-1]) + self.n

    def matches(self, indptr, indices) -> bool:
        """Whether a CSR structure is the analysed one (identity first, then values)."""
        if indices is self._seen[0] and indptr is self._seen[1]:
            return True
        ok = (len(indptr) == len(self.indptr) and len(indices) == len(self.indices)
              and np.array_equal(indices, self.indices) and np.array_equal(indptr, self.indptr))
        if ok:
            self._seen = (indices, indptr)
        return ok

    def factor(self, data) -> bool:
        """Numeric factorisation of the values ``data`` (the analysed pattern's order);
        False where a pivot is zero or not finite."""
        return snode_numeric(self.n, self.indptr, self.indices, np.asarray(data, np.float64), self.P, self.Pinv,
                             self.sstart, self.rptr, self.xptr, self.rows, self.snode_of, self.amap, self.X,
                             self.D) == self.n

    def substitute(self, b) -> np.ndarray:
        """x = A⁻¹ b with the last factor; b (n,) or (n, k)."""
        b2 = np.ascontiguousarray(b, dtype=np.float64).reshape(self.n, -1)
        x = np.empty_like(b2)
        snode_solve(self.n, self.P, self.sstart, self.rptr, self.xptr, self.rows, self.X, self.D, b2, x)
        return x.reshape(np.shape(b))

    def solve(self, data, b, rtol=1e-8):
        """Factorise ``data`` and solve for b; None where a pivot is zero or not finite or
        ‖A x − b‖ > rtol·‖b‖."""
        shape = np.shape(b)
        b2 = np.ascontiguousarray(b, dtype=np.float64).reshape(self.n, -1)
        x = np.empty_like(b2)
        if not snode_factor_solve(self.n, self.indptr, self.indices, data, self.P, self.Pinv, self.sstart,
                                  self.rptr, self.xptr, self.rows, self.snode_of, self.amap, self.X, self.D, b2, x,
                                  rtol):
            return None
        return x.reshape(shape)
