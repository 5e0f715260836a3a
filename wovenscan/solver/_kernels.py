"""Fused numba kernels of the bar-and-hinge model.

The numpy implementation in :mod:`wovenscan.solver.elements` is the reference; the
kernels here compute exactly the same quantities (tests compare them to 1e-12) but
fuse, per element family, the energy, the internal force and the tangent stiffness and
scatter them straight into the global force vector and the ``data`` array of the
model's CSR matrix through a precomputed index map (no per-iteration COO build, no
sorting, no temporary ``(m, 3p, 3p)`` arrays). They run serially (the systems that
Newton iterations solve many times are small; the scatter is a race in parallel).

Index map of the stiffness: element ``e`` of a family with ``p`` nodes owns node-pair
blocks ``bmap[e, a*p + b]`` (block ids of :class:`~wovenscan.solver.blockpattern.BlockPattern`);
entry ``(r, c)`` of block ``q`` sits at ``data[rowpos[q, r] + c]`` (the three columns of a
block are consecutive in its CSR rows).

The sparse LDLᵀ that solves the Newton systems is :mod:`wovenscan.sparse._ldl` (its
names are re-exported at the end of this module).

All kernels are compiled with ``cache=True`` (first-call compile time is paid once per
machine and reported separately by the benchmark).
"""

from __future__ import annotations

import numpy as np
from numba import njit

_TWO_PI = 2.0 * np.pi
LAW_LINEAR, LAW_ENHANCED, LAW_SUPERLINEAR = 0, 1, 2
BAR_LINEAR, BAR_OGDEN = 0, 1


# ================================================================== scatter helpers
@njit(cache=True, inline="always")
def _scatter(data, rowpos, bmap, e, p, H):
    for a in range(p):
        for b in range(p):
            q = bmap[e, a * p + b]
            for r in range(3):
                o = rowpos[q, r]
                i = 3 * a + r
                j = 3 * b
                data[o] += H[i, j]
                data[o + 1] += H[i, j + 1]
                data[o + 2] += H[i, j + 2]


# ======================================================================= dihedral
@njit(cache=True, fastmath={'contract'}, inline="always")
def _cross_add(W, row0, col0, v0, v1, v2, sgn):
    """W[row0:row0+3, col0:col0+3] += sgn * [v]x."""
    W[row0 + 0, col0 + 1] -= sgn * v2
    W[row0 + 0, col0 + 2] += sgn * v1
    W[row0 + 1, col0 + 0] += sgn * v2
    W[row0 + 1, col0 + 2] -= sgn * v0
    W[row0 + 2, col0 + 0] -= sgn * v1
    W[row0 + 2, col0 + 1] += sgn * v0


@njit(cache=True, fastmath={'contract'})
def _dihedral(x, nj, nk, ni, nl, g, go, H, ho, want_H, ws):
    """θ of one hinge (axis j→k, wings i, l); gradient into ``g[go]`` (12,), Hessian into
    ``H[ho]`` (12, 12); ``ws`` is a (12, 12) float workspace. Same formulas as
    :func:`wovenscan.solver.elements.dihedral`: the wing normals m = r × a, n = a × q,
    θ = atan2((m × n)·a/|a|, m·n) in [0, 2π), the gradient in closed form, and the
    Hessian from the Jacobians of the intermediates (:func:`_dihedral_jacobians`,
    :func:`_dihedral_hessian`).
    """
    a0 = x[nk, 0] - x[nj, 0]
    a1 = x[nk, 1] - x[nj, 1]
    a2 = x[nk, 2] - x[nj, 2]
    r0 = x[ni, 0] - x[nj, 0]
    r1 = x[ni, 1] - x[nj, 1]
    r2 = x[ni, 2] - x[nj, 2]
    q0 = x[nk, 0] - x[nl, 0]
    q1 = x[nk, 1] - x[nl, 1]
    q2 = x[nk, 2] - x[nl, 2]
    m0 = r1 * a2 - r2 * a1
    m1 = r2 * a0 - r0 * a2
    m2 = r0 * a1 - r1 * a0
    n0 = a1 * q2 - a2 * q1
    n1 = a2 * q0 - a0 * q2
    n2 = a0 * q1 - a1 * q0
    c0 = m1 * n2 - m2 * n1
    c1 = m2 * n0 - m0 * n2
    c2 = m0 * n1 - m1 * n0
    La2 = a0 * a0 + a1 * a1 + a2 * a2
    La = np.sqrt(La2)
    s = m0 * m0 + m1 * m1 + m2 * m2
    t = n0 * n0 + n1 * n1 + n2 * n2
    cosv = m0 * n0 + m1 * n1 + m2 * n2
    sinv = (c0 * a0 + c1 * a1 + c2 * a2) / La
    theta = np.arctan2(sinv, cosv)
    if theta < 0.0:
        theta += _TWO_PI
    if theta >= _TWO_PI:
        theta -= _TWO_PI
    A = (r0 * a0 + r1 * a1 + r2 * a2) / La2
    Bc = (q0 * a0 + q1 * a1 + q2 * a2) / La2
    fi = La / s
    fl = -La / t
    di0, di1, di2 = m0 * fi, m1 * fi, m2 * fi
    dl0, dl1, dl2 = n0 * fl, n1 * fl, n2 * fl
    g[go, 6] = di0
    g[go, 7] = di1
    g[go, 8] = di2
    g[go, 9] = dl0
    g[go, 10] = dl1
    g[go, 11] = dl2
    g[go, 0] = (A - 1.0) * di0 - Bc * dl0
    g[go, 1] = (A - 1.0) * di1 - Bc * dl1
    g[go, 2] = (A - 1.0) * di2 - Bc * dl2
    g[go, 3] = (Bc - 1.0) * dl0 - A * di0
    g[go, 4] = (Bc - 1.0) * dl1 - A * di1
    g[go, 5] = (Bc - 1.0) * dl2 - A * di2
    if not want_H:
        return theta
    _dihedral_jacobians(ws, a0, a1, a2, r0, r1, r2, q0, q1, q2, La, La2, A, Bc)
    _dihedral_hessian(H, ho, ws, (m0, m1, m2), (n0, n1, n2), (di0, di1, di2), (dl0, dl1, dl2), La, s, t, A, Bc)
    return theta


@njit(cache=True, fastmath={'contract'}, inline="always")
def _dihedral_jacobians(ws, a0, a1, a2, r0, r1, r2, q0, q1, q2, La, La2, A, Bc):
    """Fill the (12, 12) workspace with the Jacobians of the hinge's intermediates
    w.r.t. the 12 coordinates: rows 0-2 Jm (m = r × a), 3-5 Jn (n = a × q), 9 ∇|a|,
    10 ∇A, 11 ∇B (A = r·a/|a|², B = q·a/|a|²; rows 6-8 unused, zero)."""
    for r in range(12):
        for c in range(12):
            ws[r, c] = 0.0
    _cross_add(ws, 0, 0, a0, a1, a2, 1.0)
    _cross_add(ws, 0, 0, r0, r1, r2, -1.0)
    _cross_add(ws, 0, 3, r0, r1, r2, 1.0)
    _cross_add(ws, 0, 6, a0, a1, a2, -1.0)
    _cross_add(ws, 3, 0, q0, q1, q2, 1.0)
    _cross_add(ws, 3, 3, a0, a1, a2, 1.0)
    _cross_add(ws, 3, 3, q0, q1, q2, -1.0)
    _cross_add(ws, 3, 9, a0, a1, a2, -1.0)
    ws[9, 0] = -a0 / La
    ws[9, 1] = -a1 / La
    ws[9, 2] = -a2 / La
    ws[9, 3] = a0 / La
    ws[9, 4] = a1 / La
    ws[9, 5] = a2 / La
    ws[10, 6] = a0 / La2
    ws[10, 7] = a1 / La2
    ws[10, 8] = a2 / La2
    ws[10, 3] = (r0 - 2.0 * A * a0) / La2
    ws[10, 4] = (r1 - 2.0 * A * a1) / La2
    ws[10, 5] = (r2 - 2.0 * A * a2) / La2
    ws[10, 0] = -(ws[10, 6] + ws[10, 3])
    ws[10, 1] = -(ws[10, 7] + ws[10, 4])
    ws[10, 2] = -(ws[10, 8] + ws[10, 5])
    ws[11, 9] = -a0 / La2
    ws[11, 10] = -a1 / La2
    ws[11, 11] = -a2 / La2
    ws[11, 3] = (q0 + a0 - 2.0 * Bc * a0) / La2
    ws[11, 4] = (q1 + a1 - 2.0 * Bc * a1) / La2
    ws[11, 5] = (q2 + a2 - 2.0 * Bc * a2) / La2
    ws[11, 0] = (-q0 + 2.0 * Bc * a0) / La2
    ws[11, 1] = (-q1 + 2.0 * Bc * a1) / La2
    ws[11, 2] = (-q2 + 2.0 * Bc * a2) / La2


@njit(cache=True, fastmath={'contract'}, inline="always")
def _dihedral_hessian(H, ho, ws, m, n, di, dl, La, s, t, A, Bc):
    """θ's Hessian into ``H[ho]`` (12, 12) from the Jacobians in ``ws``
    (:func:`_dihedral_jacobians`): the rows of the gradient's chain rule,
    Jdi = (m/s) ∇|a|ᵀ + (|a|/s)(Jm − 2 m (mᵀJm)/s), Jdl = −((n/t) ∇|a|ᵀ + (|a|/t)(Jn − 2 n (nᵀJn)/t)),
    then symmetrised (½(H + Hᵀ))."""
    m0, m1, m2 = m
    n0, n1, n2 = n
    di0, di1, di2 = di
    dl0, dl1, dl2 = dl
    fi = La / s
    ims = 1.0 / s
    int_ = 1.0 / t
    Lt = La / t
    for c in range(12):
        mJ = m0 * ws[0, c] + m1 * ws[1, c] + m2 * ws[2, c]
        nJ = n0 * ws[3, c] + n1 * ws[4, c] + n2 * ws[5, c]
        gl = ws[9, c]
        gA = ws[10, c]
        gB = ws[11, c]
        jdi = m0 * ims * gl + fi * (ws[0, c] - 2.0 * m0 * mJ * ims)
        jdl = -(n0 * int_ * gl + Lt * (ws[3, c] - 2.0 * n0 * nJ * int_))
        H[ho, 0, c] = di0 * gA + (A - 1.0) * jdi - dl0 * gB - Bc * jdl
        H[ho, 3, c] = dl0 * gB + (Bc - 1.0) * jdl - di0 * gA - A * jdi
        H[ho, 6, c] = jdi
        H[ho, 9, c] = jdl
        jdi = m1 * ims * gl + fi * (ws[1, c] - 2.0 * m1 * mJ * ims)
        jdl = -(n1 * int_ * gl + Lt * (ws[4, c] - 2.0 * n1 * nJ * int_))
        H[ho, 1, c] = di1 * gA + (A - 1.0) * jdi - dl1 * gB - Bc * jdl
        H[ho, 4, c] = dl1 * gB + (Bc - 1.0) * jdl - di1 * gA - A * jdi
        H[ho, 7, c] = jdi
        H[ho, 10, c] = jdl
        jdi = m2 * ims * gl + fi * (ws[2, c] - 2.0 * m2 * mJ * ims)
        jdl = -(n2 * int_ * gl + Lt * (ws[5, c] - 2.0 * n2 * nJ * int_))
        H[ho, 2, c] = di2 * gA + (A - 1.0) * jdi - dl2 * gB - Bc * jdl
        H[ho, 5, c] = dl2 * gB + (Bc - 1.0) * jdl - di2 * gA - A * jdi
        H[ho, 8, c] = jdi
        H[ho, 11, c] = jdl
    for r in range(12):
        for c in range(r + 1, 12):
            v = 0.5 * (H[ho, r, c] + H[ho, c, r])
            H[ho, r, c] = v
            H[ho, c, r] = v


@njit(cache=True, fastmath={'contract'})
def _hinge_law(code, th, th0, k, t1, t2):
    d = th - th0
    if code == LAW_LINEAR:
        return k * d, k, 0.5 * k * d * d
    if code == LAW_SUPERLINEAR:
        ad = abs(d)
        sg = 1.0 if d > 0 else (-1.0 if d < 0 else 0.0)
        M = sg * ad ** (4.0 / 3.0) * k
        dM = max(4.0 / 3.0 * ad ** (1.0 / 3.0) * k, 0.001 * k)
        return M, dM, 3.0 / 7.0 * ad ** (7.0 / 3.0) * k
    # enhanced
    if th < t1:
        c = np.pi / (2.0 * t1)
        z = c * (th - t1)
        base = t1 - th0
        cz = np.cos(z)
        return (k * base + k * np.tan(z) / c, k / (cz * cz),
                0.5 * k * base * base + k * base * (th - t1) - k / (c * c) * np.log(cz))
    if th > t2:
        c = np.pi / (2.0 * (_TWO_PI - t2))
        z = c * (th - t2)
        base = t2 - th0
        cz = np.cos(z)
        return (k * base + k * np.tan(z) / c, k / (cz * cz),
                0.5 * k * base * base + k * base * (th - t2) - k / (c * c) * np.log(cz))
    return k * d, k, 0.5 * k * d * d


# ========================================================================= families
@njit(cache=True)
def bars_kernel(x, nodes, rest, C, green, law, want_K, geometric, force, data, rowpos, bmap):
    """Bars: energy ``C·w(e)``; returns the total energy, adds forces and stiffness."""
    H = np.empty((6, 6))
    energy = 0.0
    for e in range(nodes.shape[0]):
        a = nodes[e, 0]
        b = nodes[e, 1]
        d0 = x[a, 0] - x[b, 0]
        d1 = x[a, 1] - x[b, 1]
        d2 = x[a, 2] - x[b, 2]
        L = rest[e]
        l2 = d0 * d0 + d1 * d1 + d2 * d2
        if green:
            inv = 1.0 / (L * L)
            eps = 0.5 * (l2 * inv - 1.0)
            f = inv
            l = 0.0
        else:
            l = np.sqrt(l2)
            eps = l / L - 1.0
            f = 1.0 / (l * L)
        de0 = d0 * f
        de1 = d1 * f
        de2 = d2 * f
        c = C[e]
        if law == BAR_OGDEN:
            lam = np.sqrt(2.0 * eps + 1.0)
            sv = (lam ** 3 - 1.0 / lam) / 4.0
            dsv = (3.0 * lam + lam ** -3) / 4.0
            wv = ((lam ** 5 - 1.0) / 5.0 - (lam - 1.0)) / 4.0
        else:
            sv = eps
            dsv = 1.0
            wv = 0.5 * eps * eps
        s = c * sv
        energy += c * wv
        force[3 * a] += s * de0
        force[3 * a + 1] += s * de1
        force[3 * a + 2] += s * de2
        force[3 * b] -= s * de0
        force[3 * b + 1] -= s * de1
        force[3 * b + 2] -= s * de2
        if not want_K:
            continue
        ct = c * dsv
        de = (de0, de1, de2)
        for r in range(3):
            for q in range(3):
                v = ct * de[r] * de[q]
                if geometric:
                    if green:
                        g2 = f if r == q else 0.0
                    else:
                        u_r = de[r] * L
                        u_q = de[q] * L
                        g2 = ((1.0 if r == q else 0.0) - u_r * u_q) / (L * l)
                    v += s * g2
                H[r, q] = v
                H[r, 3 + q] = -v
                H[3 + r, q] = -v
                H[3 + r, 3 + q] = v
        _scatter(data, rowpos, bmap, e, 2, H)
    return energy


@njit(cache=True)
def membranes_kernel(x, nodes, rest, C, green, want_K, geometric, force, data, rowpos, bmap):
    """CST-coupled edge triangles: energy ½ eᵀ C e over the edges (0,1), (1,2), (2,0)."""
    H = np.empty((9, 9))
    B = np.empty((3, 9))
    eps = np.empty(3)
    sv = np.empty(3)
    d2 = np.empty((3, 3, 3))
    energy = 0.0
    for e in range(nodes.shape[0]):
        for q in range(9):
            B[0, q] = 0.0
            B[1, q] = 0.0
            B[2, q] = 0.0
        for k in range(3):
            pa = k
            pb = (k + 1) % 3
            na = nodes[e, pa]
            nb = nodes[e, pb]
            d0 = x[na, 0] - x[nb, 0]
            d1 = x[na, 1] - x[nb, 1]
            d2_ = x[na, 2] - x[nb, 2]
            L = rest[e, k]
            l2 = d0 * d0 + d1 * d1 + d2_ * d2_
            if green:
                f = 1.0 / (L * L)
                eps[k] = 0.5 * (l2 * f - 1.0)
                for r in range(3):
                    for q in range(3):
                        d2[k, r, q] = f if r == q else 0.0
            else:
                l = np.sqrt(l2)
                eps[k] = l / L - 1.0
                f = 1.0 / (l * L)
                u = (d0 / l, d1 / l, d2_ / l)
                for r in range(3):
                    for q in range(3):
                        d2[k, r, q] = ((1.0 if r == q else 0.0) - u[r] * u[q]) / (L * l)
            B[k, 3 * pa] = d0 * f
            B[k, 3 * pa + 1] = d1 * f
            B[k, 3 * pa + 2] = d2_ * f
            B[k, 3 * pb] = -d0 * f
            B[k, 3 * pb + 1] = -d1 * f
            B[k, 3 * pb + 2] = -d2_ * f
        en = 0.0
        for k in range(3):
            sv[k] = C[e, k, 0] * eps[0] + C[e, k, 1] * eps[1] + C[e, k, 2] * eps[2]
            en += eps[k] * sv[k]
        energy += 0.5 * en
        for p in range(3):
            n_ = nodes[e, p]
            for r in range(3):
                q = 3 * p + r
                force[3 * n_ + r] += B[0, q] * sv[0] + B[1, q] * sv[1] + B[2, q] * sv[2]
        if not want_K:
            continue
        # H = Bᵀ C B
        for i in range(9):
            cb0 = C[e, 0, 0] * B[0, i] + C[e, 1, 0] * B[1, i] + C[e, 2, 0] * B[2, i]
            cb1 = C[e, 0, 1] * B[0, i] + C[e, 1, 1] * B[1, i] + C[e, 2, 1] * B[2, i]
            cb2 = C[e, 0, 2] * B[0, i] + C[e, 1, 2] * B[1, i] + C[e, 2, 2] * B[2, i]
            for j in range(9):
                H[i, j] = cb0 * B[0, j] + cb1 * B[1, j] + cb2 * B[2, j]
        if geometric:
            for k in range(3):
                pa = k
                pb = (k + 1) % 3
                for r in range(3):
                    for q in range(3):
                        v = sv[k] * d2[k, r, q]
                        H[3 * pa + r, 3 * pa + q] += v
                        H[3 * pb + r, 3 * pb + q] += v
                        H[3 * pa + r, 3 * pb + q] -= v
                        H[3 * pb + r, 3 * pa + q] -= v
        _scatter(data, rowpos, bmap, e, 3, H)
    return energy


@njit(cache=True, fastmath={'contract'})
def hinges_kernel(x, nodes, theta0, k, law, theta1, theta2, want_K, geometric, force, data, rowpos, bmap,
                  theta_out):
    """Rotational springs across edges; returns the total energy, writes θ into theta_out."""
    g2 = np.empty((1, 12))
    Hth = np.empty((1, 12, 12))
    H = np.empty((12, 12))
    ws = np.empty((12, 12))
    energy = 0.0
    for e in range(nodes.shape[0]):
        th = _dihedral(x, nodes[e, 0], nodes[e, 1], nodes[e, 2], nodes[e, 3], g2, 0, Hth, 0,
                       want_K and geometric, ws)
        theta_out[e] = th
        M, dM, W = _hinge_law(law[e], th, theta0[e], k[e], theta1[e], theta2[e])
        energy += W
        for p in range(4):
            n_ = nodes[e, p]
            for r in range(3):
                force[3 * n_ + r] += M * g2[0, 3 * p + r]
        if not want_K:
            continue
        for i in range(12):
            gi = dM * g2[0, i]
            for j in range(12):
                v = gi * g2[0, j]
                if geometric:
                    v += M * Hth[0, i, j]
                H[i, j] = v
        _scatter(data, rowpos, bmap, e, 4, H)
    return energy


@njit(cache=True)
def plates_kernel(x, nodes, mask, theta0, C, want_K, geometric, force, data, rowpos, bmap):
    """Coupled hinges of triangles (rotation-free plate): energy ½ δᵀ C δ."""
    loc = np.array([[0, 1, 2, 3], [1, 2, 0, 4], [2, 0, 1, 5]])
    g = np.empty((3, 12))
    Hth = np.empty((3, 12, 12))
    ws = np.empty((12, 12))
    H = np.empty((18, 18))
    G = np.empty((3, 18))
    dl = np.empty(3)
    M = np.empty(3)
    energy = 0.0
    for e in range(nodes.shape[0]):
        for k in range(3):
            for q in range(18):
                G[k, q] = 0.0
            if mask[e, k]:
                th = _dihedral(x, nodes[e, loc[k, 0]], nodes[e, loc[k, 1]], nodes[e, loc[k, 2]],
                               nodes[e, loc[k, 3]], g, k, Hth, k, want_K and geometric, ws)
                dl[k] = th - theta0[e, k]
                for p in range(4):
                    for r in range(3):
                        G[k, 3 * loc[k, p] + r] = g[k, 3 * p + r]
            else:
                dl[k] = 0.0
        en = 0.0
        for k in range(3):
            M[k] = C[e, k, 0] * dl[0] + C[e, k, 1] * dl[1] + C[e, k, 2] * dl[2]
            en += dl[k] * M[k]
        energy += 0.5 * en
        for p in range(6):
            n_ = nodes[e, p]
            for r in range(3):
                q = 3 * p + r
                force[3 * n_ + r] += G[0, q] * M[0] + G[1, q] * M[1] + G[2, q] * M[2]
        if not want_K:
            continue
        for i in range(18):
            cg0 = C[e, 0, 0] * G[0, i] + C[e, 1, 0] * G[1, i] + C[e, 2, 0] * G[2, i]
            cg1 = C[e, 0, 1] * G[0, i] + C[e, 1, 1] * G[1, i] + C[e, 2, 1] * G[2, i]
            cg2 = C[e, 0, 2] * G[0, i] + C[e, 1, 2] * G[1, i] + C[e, 2, 2] * G[2, i]
            for j in range(18):
                H[i, j] = cg0 * G[0, j] + cg1 * G[1, j] + cg2 * G[2, j]
        if geometric:
            for k in range(3):
                if not mask[e, k]:
                    continue
                mk = M[k]
                for p in range(4):
                    for r in range(3):
                        ii = 3 * loc[k, p] + r
                        for p2 in range(4):
                            for r2 in range(3):
                                H[ii, 3 * loc[k, p2] + r2] += mk * Hth[k, 3 * p + r, 3 * p2 + r2]
        _scatter(data, rowpos, bmap, e, 6, H)
    return energy


# ====================================================================== block pattern
@njit(cache=True)
def block_pattern(n, flat, offsets, psizes):  # pragma: no cover - compiled
    """Node-pair block pattern of element families (what ``np.unique`` of the keys
    ``a·n + b`` gives, without sorting them all).

    ``flat`` holds the families' connectivities one after another (family f: rows of
    ``psizes[f]`` nodes from ``offsets[f]``). Returns (indptr (n+1,), block_col
    (n_blocks,), block id of every pair: the n diagonal pairs first, then per family
    and element its p² pairs (a, b) row-major).
    """
    nf = psizes.shape[0]
    total = n
    for f in range(nf):
        total += ((offsets[f + 1] - offsets[f]) // psizes[f]) * psizes[f] * psizes[f]
    # candidate (row, col, slot) by a counting sort over rows
    cnt = np.zeros(n + 1, np.int64)
    for a in range(n):
        cnt[a + 1] += 1
    for f in range(nf):
        p = psizes[f]
        for o in range(offsets[f], offsets[f + 1], p):
            for i in range(p):
                cnt[flat[o + i] + 1] += p
    for a in range(n):
        cnt[a + 1] += cnt[a]
    pos = cnt[:-1].copy()
    ccol = np.empty(total, np.int64)
    cslot = np.empty(total, np.int64)
    for a in range(n):
        ccol[pos[a]] = a
        cslot[pos[a]] = a
        pos[a] += 1
    slot = n
    for f in range(nf):
        p = psizes[f]
        for o in range(offsets[f], offsets[f + 1], p):
            for i in range(p):
                a = flat[o + i]
                for j in range(p):
                    ccol[pos[a]] = flat[o + j]
                    cslot[pos[a]] = slot + i * p + j
                    pos[a] += 1
            slot += p * p
    # per row: distinct columns, sorted, numbered
    mark = np.full(n, -1, np.int64)
    bid = np.empty(n, np.int64)
    indptr = np.zeros(n + 1, np.int64)
    block_col = np.empty(total, np.int64)
    block_of = np.empty(total, np.int64)
    nb = 0
    buf = np.empty(n, np.int64)
    for a in range(n):
        k = 0
        for z in range(cnt[a], cnt[a + 1]):
            c = ccol[z]
            if mark[c] != a:
                mark[c] = a
                buf[k] = c
                k += 1
        for x in range(1, k):  # insertion sort of the row's few columns
            v = buf[x]
            y = x - 1
            while y >= 0 and buf[y] > v:
                buf[y + 1] = buf[y]
                y -= 1
            buf[y + 1] = v
        for i in range(k):
            bid[buf[i]] = nb + i
            block_col[nb + i] = buf[i]
        for z in range(cnt[a], cnt[a + 1]):
            block_of[cslot[z]] = bid[ccol[z]]
        nb += k
        indptr[a + 1] = nb
    return indptr, block_col[:nb].copy(), block_of


@njit(cache=True)
def block_reduction(indptr, block_col, free, n_dof):  # pragma: no cover - compiled
    """Rows ``free`` and columns ``free`` of the 3n × 3n CSR matrix that ``bsr.tocsr()``
    makes of a block pattern: (positions in its ``data``, indices, indptr) of the
    submatrix, columns sorted.

    In that CSR, entry (3·a + r, 3·b_j + c) of the j-th block of node row a sits at
    ``9·indptr[a] + 3·r·deg(a) + 3·j + c``.
    """
    newcol = np.full(n_dof, -1, np.int64)
    for i in range(free.shape[0]):
        newcol[free[i]] = i
    nf = free.shape[0]
    ptr = np.zeros(nf + 1, np.int64)
    for i in range(nf):
        a = free[i] // 3
        cnt = 0
        for j in range(indptr[a], indptr[a + 1]):
            b = block_col[j]
            for c in range(3):
                if newcol[3 * b + c] >= 0:
                    cnt += 1
        ptr[i + 1] = ptr[i] + cnt
    sel = np.empty(ptr[nf], np.int64)
    ind = np.empty(ptr[nf], np.int64)
    for i in range(nf):
        g = free[i]
        a, r = g // 3, g % 3
        deg = indptr[a + 1] - indptr[a]
        base = 9 * indptr[a] + 3 * r * deg
        k = ptr[i]
        for j in range(indptr[a], indptr[a + 1]):
            b = block_col[j]
            for c in range(3):
                nc = newcol[3 * b + c]
                if nc >= 0:
                    ind[k] = nc
                    sel[k] = base + 3 * (j - indptr[a]) + c
                    k += 1
        # insertion sort (a no-op when ``free`` is increasing: the row is sorted)
        for x in range(ptr[i] + 1, ptr[i + 1]):
            vi, vs = ind[x], sel[x]
            y = x - 1
            while y >= ptr[i] and ind[y] > vi:
                ind[y + 1], sel[y + 1] = ind[y], sel[y]
                y -= 1
            ind[y + 1], sel[y + 1] = vi, vs
    return sel, ind, ptr


# ============================================================================ EBST shells
@njit(cache=True, inline="always")
def _skew_into(S, v0, v1, v2, sgn):
    S[0, 0] = 0.0
    S[0, 1] = -sgn * v2
    S[0, 2] = sgn * v1
    S[1, 0] = sgn * v2
    S[1, 1] = 0.0
    S[1, 2] = -sgn * v0
    S[2, 0] = -sgn * v1
    S[2, 1] = sgn * v0
    S[2, 2] = 0.0


@njit(cache=True, fastmath={'contract'})
def shells_kernel(x, nodes, Ws, R, qr, Ar, kappa0, Dm, Wh, rho0, want_K, geometric, force, data, rowpos, bmap):
    """Shell triangles (:mod:`wovenscan.solver.ebst`, p stencil nodes): κ_c = t · Σ_j Ws_cj x_j + Σ_k Ar_ck φ_k
    and the stabilisation ρ_c = t · Σ_j Wh_cj x_j, energy ½ (κ − κ0)ᵀ Dm (κ − κ0) + ½ (ρ − ρ0)ᵀ Dm (ρ − ρ0);
    the same quantities as :func:`~wovenscan.solver.ebst.shell_energy`. Rows 0-2 of the work arrays are κ's,
    rows 3-5 ρ's."""
    p = nodes.shape[1]
    X = np.empty((p, 3))
    W = np.empty((6, p))
    Q = np.empty((6, 3))
    t = np.empty(3)
    ev = np.empty(6)
    M = np.empty(6)
    J = np.empty((3, 3, 3))
    dk = np.empty((6, 3 * p))
    H = np.empty((3 * p, 3 * p))
    F = np.empty((3, 3))
    Sk = np.empty((3, 3))
    Pn = np.empty((3, 3))
    dt = np.empty((3, 3, 3))
    JF = np.empty((3, 3))
    Qb = np.empty(3)
    Wb = np.empty(p)
    pb = np.empty(3)
    x4 = np.empty((4, 3))
    phi = np.empty(3)
    g4 = np.empty((3, 12))
    H4 = np.empty((3, 12, 12))
    ws = np.empty((12, 12))
    Y = np.empty((12, 3 * p))
    dphi = np.empty((3, 3 * p))
    energy = 0.0
    want_H = want_K and geometric
    for e in range(nodes.shape[0]):
        nn = _shell_frame(x, nodes[e], Ws[e], Wh[e], X, W, Q, t, J)
        for k in range(3):
            phi[k] = _shell_side_angle(X, t, R[e, k], qr[e, k], k, x4, g4, H4, ws, dphi, want_H)
        energy += _shell_moments(Q, t, Ar[e], phi, kappa0[e], rho0[e], Dm[e], ev, M)
        _shell_strain_gradient(W, Q, t, nn, J, Ar[e], dphi, ev, dk)
        for j in range(p):
            n_ = nodes[e, j]
            for d in range(3):
                col = 3 * j + d
                s = 0.0
                for c in range(6):
                    s += M[c] * dk[c, col]
                force[3 * n_ + d] += s
        if not want_K:
            continue
        _shell_material_hessian(Dm[e], dk, H)
        if geometric:
            _shell_normal_hessian(M, W, Q, t, nn, J, H, F, Sk, Pn, dt, JF, Qb, Wb, pb)
            for k in range(3):
                w = M[0] * Ar[e, 0, k] + M[1] * Ar[e, 1, k] + M[2] * Ar[e, 2, k]
                _shell_side_hessian(H, H4[k], R[e, k], k, -w, Y)
        _scatter(data, rowpos, bmap, e, p, H)
    return energy


@njit(cache=True, fastmath={'contract'})
def _shell_frame(x, nodes_e, Ws_e, Wh_e, X, W, Q, t, J):
    """Gather the stencil X (p, 3), the weights W = [Ws; Wh] (6, p) and Q = W X; the unit normal t of the
    central triangle, ∂n/∂x_v into J ([b−a]x, −[b]x, [a]x); returns |n|."""
    p = X.shape[0]
    for j in range(p):
        for d in range(3):
            X[j, d] = x[nodes_e[j], d]
    for c in range(3):
        for j in range(p):
            W[c, j] = Ws_e[c, j]
            W[3 + c, j] = Wh_e[c, j]
    for c in range(6):
        for d in range(3):
            s = 0.0
            for j in range(p):
                s += W[c, j] * X[j, d]
            Q[c, d] = s
    a0, a1, a2 = X[1, 0] - X[0, 0], X[1, 1] - X[0, 1], X[1, 2] - X[0, 2]
    b0, b1, b2 = X[2, 0] - X[0, 0], X[2, 1] - X[0, 1], X[2, 2] - X[0, 2]
    n0, n1, n2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    nn = np.sqrt(n0 * n0 + n1 * n1 + n2 * n2)
    t[0], t[1], t[2] = n0 / nn, n1 / nn, n2 / nn
    _skew_into(J[0], b0 - a0, b1 - a1, b2 - a2, 1.0)
    _skew_into(J[1], b0, b1, b2, -1.0)
    _skew_into(J[2], a0, a1, a2, 1.0)
    return nn


@njit(cache=True, fastmath={'contract'})
def _shell_moments(Q, t, Ar_e, phi, kappa0_e, rho0_e, Dm_e, ev, M):
    """Strains ev = (κ − κ0, ρ − ρ0) and moments M = (Dm ev[:3], Dm ev[3:]); returns the energy ½ evᵀ M."""
    for c in range(6):
        ev[c] = Q[c, 0] * t[0] + Q[c, 1] * t[1] + Q[c, 2] * t[2]
    for c in range(3):
        ev[c] += Ar_e[c, 0] * phi[0] + Ar_e[c, 1] * phi[1] + Ar_e[c, 2] * phi[2] - kappa0_e[c]
        ev[3 + c] -= rho0_e[c]
    en = 0.0
    for c in range(3):
        M[c] = Dm_e[c, 0] * ev[0] + Dm_e[c, 1] * ev[1] + Dm_e[c, 2] * ev[2]
        M[3 + c] = Dm_e[c, 0] * ev[3] + Dm_e[c, 1] * ev[4] + Dm_e[c, 2] * ev[5]
    for c in range(6):
        en += ev[c] * M[c]
    return 0.5 * en


@njit(cache=True, fastmath={'contract'})
def _shell_strain_gradient(W, Q, t, nn, J, Ar_e, dphi, ev, dk):
    """dk[c] = ∂(κ, ρ)_c/∂x (6, 3p): W_c ⊗ t, the side angles' part (κ only) and the normal's (∂τ_c/∂n = P_c)."""
    p = W.shape[1]
    for c in range(6):
        tau = Q[c, 0] * t[0] + Q[c, 1] * t[1] + Q[c, 2] * t[2]
        P0, P1, P2 = (Q[c, 0] - tau * t[0]) / nn, (Q[c, 1] - tau * t[1]) / nn, (Q[c, 2] - tau * t[2]) / nn
        for j in range(p):
            for d in range(3):
                dk[c, 3 * j + d] = W[c, j] * t[d]
        if c < 3:
            for col in range(3 * p):
                dk[c, col] += Ar_e[c, 0] * dphi[0, col] + Ar_e[c, 1] * dphi[1, col] + Ar_e[c, 2] * dphi[2, col]
        for v in range(3):
            for i in range(3):
                dk[c, 3 * v + i] += J[v, 0, i] * P0 + J[v, 1, i] * P1 + J[v, 2, i] * P2


@njit(cache=True, fastmath={'contract'})
def _shell_material_hessian(Dm_e, dk, H):
    """H = Σ_blocks dkᵀ Dm dk over κ's rows 0-2 and ρ's rows 3-5 (the same Dm)."""
    n = dk.shape[1]
    for i in range(n):
        c0 = Dm_e[0, 0] * dk[0, i] + Dm_e[1, 0] * dk[1, i] + Dm_e[2, 0] * dk[2, i]
        c1 = Dm_e[0, 1] * dk[0, i] + Dm_e[1, 1] * dk[1, i] + Dm_e[2, 1] * dk[2, i]
        c2 = Dm_e[0, 2] * dk[0, i] + Dm_e[1, 2] * dk[1, i] + Dm_e[2, 2] * dk[2, i]
        c3 = Dm_e[0, 0] * dk[3, i] + Dm_e[1, 0] * dk[4, i] + Dm_e[2, 0] * dk[5, i]
        c4 = Dm_e[0, 1] * dk[3, i] + Dm_e[1, 1] * dk[4, i] + Dm_e[2, 1] * dk[5, i]
        c5 = Dm_e[0, 2] * dk[3, i] + Dm_e[1, 2] * dk[4, i] + Dm_e[2, 2] * dk[5, i]
        for j in range(n):
            H[i, j] = c0 * dk[0, j] + c1 * dk[1, j] + c2 * dk[2, j] + c3 * dk[3, j] + c4 * dk[4, j] \
                + c5 * dk[5, j]


@njit(cache=True, fastmath={'contract'})
def _shell_side_angle(X, t, Rk, qrk, k, x4, g4, H4, ws, dphi, want_H):
    """Angle φ_k of side k (:func:`wovenscan.solver.ebst._side_angles`), the fold angle π − θ of the hinge
    (A, B; C, A + r_k); θ's Hessian from :func:`_dihedral` into H4[k], ∂φ_k/∂x into dphi[k] (3p,)."""
    p = X.shape[0]
    k1, k2 = (k + 1) % 3, (k + 2) % 3
    for d in range(3):
        r = qrk[d]
        for j in range(p):
            r += Rk[j] * X[j, d]
        x4[0, d] = X[k, d]
        x4[1, d] = X[k1, d]
        x4[2, d] = X[k2, d]
        x4[3, d] = X[k, d] + r
    _dihedral(x4, 0, 1, 2, 3, g4, k, H4, k, want_H, ws)
    e0, e1, e2 = x4[1, 0] - x4[0, 0], x4[1, 1] - x4[0, 1], x4[1, 2] - x4[0, 2]
    r0, r1, r2 = x4[3, 0] - x4[0, 0], x4[3, 1] - x4[0, 1], x4[3, 2] - x4[0, 2]
    tr = t[0] * r0 + t[1] * r1 + t[2] * r2                   # φ = atan2(t·r, m·r), m = ê × t, accurate near 0
    mr = ((e1 * t[2] - e2 * t[1]) * r0 + (e2 * t[0] - e0 * t[2]) * r1 + (e0 * t[1] - e1 * t[0]) * r2) \
        / np.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
    for j in range(p):
        for d in range(3):
            dphi[k, 3 * j + d] = -Rk[j] * g4[k, 9 + d]
    for d in range(3):
        dphi[k, 3 * k + d] -= g4[k, d] + g4[k, 9 + d]
        dphi[k, 3 * k1 + d] -= g4[k, 3 + d]
        dphi[k, 3 * k2 + d] -= g4[k, 6 + d]
    return np.arctan2(tr, mr)


@njit(cache=True, fastmath={'contract'})
def _shell_side_hessian(H, H4k, Rk, k, w, Y):
    """H += w Lᵀ H4k L, L the linear map from the stencil to the hinge points (A, B, C, A + r_k)."""
    p = Rk.shape[0]
    k1, k2 = (k + 1) % 3, (k + 2) % 3
    for r in range(12):                                 # Y = H4k L (12, 3p)
        for j in range(p):
            for d in range(3):
                Y[r, 3 * j + d] = Rk[j] * H4k[r, 9 + d]
        for d in range(3):
            Y[r, 3 * k + d] += H4k[r, d] + H4k[r, 9 + d]
            Y[r, 3 * k1 + d] += H4k[r, 3 + d]
            Y[r, 3 * k2 + d] += H4k[r, 6 + d]
    for j in range(p):                                  # H += w Lᵀ Y
        for d in range(3):
            i = 3 * j + d
            cj = w * Rk[j]
            for col in range(3 * p):
                H[i, col] += cj * Y[9 + d, col]
    for d in range(3):
        for col in range(3 * p):
            H[3 * k + d, col] += w * (Y[d, col] + Y[9 + d, col])
            H[3 * k1 + d, col] += w * Y[3 + d, col]
            H[3 * k2 + d, col] += w * Y[6 + d, col]


@njit(cache=True, fastmath={'contract'})
def _shell_normal_hessian(M, We, Q, t, nn, J, H, F, Sk, Pn, dt, JF, Qb, Wb, pb):
    """H += Σ_c M_c ∂²τ_c over the normal-projected terms τ_c = t · Q_c (the Hessian of t · Q̄, Q̄ = Σ_c M_c Q_c)."""
    p = We.shape[1]
    nc = M.shape[0]
    for d in range(3):
        s = 0.0
        for c in range(nc):
            s += M[c] * Q[c, d]
        Qb[d] = s
    for j in range(p):
        s = 0.0
        for c in range(nc):
            s += M[c] * We[c, j]
        Wb[j] = s
    kb = Qb[0] * t[0] + Qb[1] * t[1] + Qb[2] * t[2]
    inv2 = 1.0 / (nn * nn)
    for d in range(3):
        pb[d] = (Qb[d] - kb * t[d]) / nn
        for f in range(3):
            F[d, f] = (-(Qb[d] * t[f] + t[d] * Qb[f]) - (kb if d == f else 0.0) + 3.0 * kb * t[d] * t[f]) * inv2
            Pn[d, f] = ((1.0 if d == f else 0.0) - t[d] * t[f]) / nn
    for u in range(3):
        for i in range(3):
            for f in range(3):
                JF[i, f] = J[u, 0, i] * F[0, f] + J[u, 1, i] * F[1, f] + J[u, 2, i] * F[2, f]
            for v in range(3):
                for jj in range(3):
                    H[3 * u + i, 3 * v + jj] += JF[i, 0] * J[v, 0, jj] + JF[i, 1] * J[v, 1, jj] + JF[i, 2] * J[v, 2, jj]
    _skew_into(Sk, pb[0], pb[1], pb[2], 1.0)
    for i in range(3):
        for jj in range(3):
            s = Sk[i, jj]
            H[3 + i, 6 + jj] -= s
            H[6 + i, 3 + jj] += s
            H[3 + i, jj] += s
            H[i, 3 + jj] -= s
            H[i, 6 + jj] += s
            H[6 + i, jj] -= s
    for v in range(3):
        for d in range(3):
            for i in range(3):
                dt[v, d, i] = Pn[d, 0] * J[v, 0, i] + Pn[d, 1] * J[v, 1, i] + Pn[d, 2] * J[v, 2, i]
    for j in range(p):
        w = Wb[j]
        for v in range(3):
            for d in range(3):
                for i in range(3):
                    val = w * dt[v, d, i]
                    H[3 * j + d, 3 * v + i] += val
                    H[3 * v + i, 3 * j + d] += val


@njit(cache=True, fastmath={'contract'})
def lsq_gradient_weights(P, valid, penalty, out):
    """Gradient weights at the origin of penalised least-squares quadratics (one per row).

    For each row k: the quadratic c·(1, x, y, x², xy, y²) minimising
    Σ_valid (c·v_j − φ_j)² + penalty·|c_quad|² over the valid points P[k, j] (scaled by their
    RMS radius), solved by Householder QR of the augmented (s + 3) × 6 matrix; out[k] (2, s)
    receives the rows of ∂c/∂φ giving ∇φ(0). Same result as the numpy form in
    :func:`~wovenscan.solver.ebst._quadratic_gradient` (tests).
    """
    K, s = valid.shape
    rows = s + 3
    A = np.empty((rows, 6))
    V = np.empty((6, rows))
    vn = np.empty(6)
    y = np.empty(rows)
    sp = np.sqrt(penalty)
    for k in range(K):
        cnt = 0
        ss = 0.0
        for j in range(s):
            if valid[k, j]:
                cnt += 1
                ss += P[k, j, 0] * P[k, j, 0] + P[k, j, 1] * P[k, j, 1]
        scale = np.sqrt(ss / max(cnt, 1))
        for j in range(s):
            px = P[k, j, 0] / scale
            py = P[k, j, 1] / scale
            w = 1.0 if valid[k, j] else 0.0
            A[j, 0] = w
            A[j, 1] = w * px
            A[j, 2] = w * py
            A[j, 3] = w * px * px
            A[j, 4] = w * px * py
            A[j, 5] = w * py * py
        for r in range(3):
            for c in range(6):
                A[s + r, c] = 0.0
            A[s + r, 3 + r] = sp
        for c in range(6):                                  # Householder QR, reflectors in V
            nrm = 0.0
            for i in range(c, rows):
                nrm += A[i, c] * A[i, c]
            nrm = np.sqrt(nrm)
            alpha = -nrm if A[c, c] >= 0 else nrm
            for i in range(rows):
                V[c, i] = A[i, c] if i >= c else 0.0
            V[c, c] -= alpha
            vv = 0.0
            for i in range(c, rows):
                vv += V[c, i] * V[c, i]
            vn[c] = vv
            if vv == 0.0:
                continue
            for j in range(c, 6):
                d = 0.0
                for i in range(c, rows):
                    d += V[c, i] * A[i, j]
                f = 2.0 * d / vv
                for i in range(c, rows):
                    A[i, j] -= f * V[c, i]
        for j in range(s):                                  # column j of R⁻¹ (Qᵀ)[:6]
            if not valid[k, j]:
                out[k, 0, j] = 0.0
                out[k, 1, j] = 0.0
                continue
            for i in range(rows):
                y[i] = 0.0
            y[j] = 1.0
            for c in range(6):
                if vn[c] == 0.0:
                    continue
                d = 0.0
                for i in range(c, rows):
                    d += V[c, i] * y[i]
                f = 2.0 * d / vn[c]
                for i in range(c, rows):
                    y[i] -= f * V[c, i]
            x5 = y[5] / A[5, 5]
            x4 = (y[4] - A[4, 5] * x5) / A[4, 4]
            x3 = (y[3] - A[3, 4] * x4 - A[3, 5] * x5) / A[3, 3]
            x2 = (y[2] - A[2, 3] * x3 - A[2, 4] * x4 - A[2, 5] * x5) / A[2, 2]
            x1 = (y[1] - A[1, 2] * x2 - A[1, 3] * x3 - A[1, 4] * x4 - A[1, 5] * x5) / A[1, 1]
            out[k, 0, j] = x1 / scale
            out[k, 1, j] = x2 / scale


# the supernodal LDLᵀ of wovenscan.sparse, importable from here by its kernel names
from ..sparse._ldl import (SupernodalLDL, csr_residual_norm2, ldl_structure, ldl_symbolic,  # noqa: E402,F401
                           snode_assembly_map, snode_factor_solve, snode_layout, snode_numeric, snode_solve)

#: the sparse LDLᵀ of the Newton systems under its general name
SymmetricLDL = SupernodalLDL
