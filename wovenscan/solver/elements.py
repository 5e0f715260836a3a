"""Vectorized element kernels of the bar-and-hinge model.

Every kernel works on a batch of elements at once (no Python loop per element) and
returns, per element, the energy, the gradient with respect to the element's nodal
coordinates and (optionally) the Hessian. Node order inside an element is the order
of its connectivity row; coordinates are flattened node-major: ``(x0, y0, z0, x1, ...)``.

Three families:

- **edge strains** (:func:`edge_strain`): the strain of a segment between two nodes,
  small-strain ``"engineering"`` (``(l - L)/L``) or ``"green"`` Green--Lagrange
  (``(l² - L²)/(2L²)``), with exact first and second derivatives;
- **bar / membrane groups** (:func:`group_energy`): the energy ``½ eᵀ C e`` of a group of
  edge strains ``e`` coupled by a symmetric matrix ``C``. A pure bar is a group of one
  edge (``C = E·A·L``); a membrane triangle is a group of its three edges with the
  constant-strain-triangle (CST) matrix, which with Green strains is exactly the
  St Venant--Kirchhoff membrane and with engineering strains its small-strain form.
  Internal forces act along the edges in both cases (they are bars with a coupled law);
- **dihedral hinges** (:func:`dihedral`): the signed dihedral angle θ ∈ [0, 2π) of four
  nodes ``(j, k, i, l)`` (axis j→k, wings i and l; θ = π flat), computed with ``atan2``
  so it is accurate at θ = π and near 0 / 2π, with the exact gradient (Liu & Paulino
  2017) and an exact Hessian obtained by differentiating that gradient analytically.
  Constitutive laws of the rotational springs: :func:`hinge_law`.
"""

from __future__ import annotations

import numpy as np

_EYE3 = np.eye(3)


def _cross_matrix(v: np.ndarray) -> np.ndarray:
    """Batch of skew matrices ``[v]x`` with ``[v]x @ w = v × w``; ``v`` is (n, 3)."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1] = -v[..., 2]
    out[..., 0, 2] = v[..., 1]
    out[..., 1, 0] = v[..., 2]
    out[..., 1, 2] = -v[..., 0]
    out[..., 2, 0] = -v[..., 1]
    out[..., 2, 1] = v[..., 0]
    return out


# ----------------------------------------------------------------------------- edges
def edge_strain(xa: np.ndarray, xb: np.ndarray, rest: np.ndarray, measure: str = "engineering",
                *, hessian: bool = True):
    """Strain of segments a→b with exact derivatives.

    Parameters
    ----------
    xa, xb : (n, 3) float
        End positions.
    rest : (n,) float
        Rest lengths L (> 0).
    measure : {"engineering", "green"}
    hessian : bool
        Whether to return the second-derivative factors.

    Returns
    -------
    e : (n,) float
        Strain.
    de : (n, 3) float
        ∂e/∂x_a (and ∂e/∂x_b = -de).
    d2 : (n, 3, 3) float or None
        ∂²e/∂x_a² (the full 6×6 Hessian is ``[[d2, -d2], [-d2, d2]]``).
    """
    d = xa - xb
    if measure == "green":
        l2 = np.einsum("ij,ij->i", d, d)
        inv = 1.0 / (rest * rest)
        e = 0.5 * (l2 * inv - 1.0)
        de = d * inv[:, None]
        d2 = (inv[:, None, None] * _EYE3) if hessian else None
        return e, de, d2
    if measure != "engineering":
        raise ValueError(f"measure: unknown strain measure {measure!r}")
    l = np.sqrt(np.einsum("ij,ij->i", d, d))
    u = d / l[:, None]
    e = l / rest - 1.0
    de = u / rest[:, None]
    d2 = None
    if hessian:
        d2 = (_EYE3 - u[:, :, None] * u[:, None, :]) / (rest * l)[:, None, None]
    return e, de, d2


def group_energy(x: np.ndarray, nodes: np.ndarray, pairs: np.ndarray, rest: np.ndarray,
                 C: np.ndarray, measure: str = "engineering", *, stress_law=None,
                 hessian: bool = True, geometric: bool = True):
    """Energy of groups of coupled edge strains (bars: 1 edge; CST triangles: 3 edges).

    Parameters
    ----------
    x : (N, 3) float
        All nodal positions.
    nodes : (m, p) int
        Nodes of each group (p = 2 for a bar, 3 for a triangle).
    pairs : (q, 2) int
        Local node indices (into ``nodes`` columns) of the q edges of a group.
    rest : (m, q) float
        Rest lengths of the edges.
    C : (m, q, q) float
        Symmetric stiffness of the group (energy ``½ eᵀ C e`` for a linear law).
    measure : {"engineering", "green"}
    stress_law : callable or None
        For q = 1 only: ``law(e) -> (s, ds, w)`` giving the scalar "stress" factor, its
        derivative and the energy density per unit ``C`` (energy ``C·w(e)``, force
        ``C·s(e)``); None means linear (``w = e²/2``).
    hessian : bool
    geometric : bool
        Include the stress (geometric) part of the Hessian; False gives the material
        stiffness only.

    Returns
    -------
    energy : (m,) float
    grad : (m, 3p) float
    hess : (m, 3p, 3p) float or None
    strain : (m, q) float
    """
    m, p = nodes.shape
    q = pairs.shape[0]
    e = np.empty((m, q))
    B = np.zeros((m, q, p, 3))
    d2s = []
    for k, (a, b) in enumerate(pairs):
        ek, dek, d2k = edge_strain(x[nodes[:, a]], x[nodes[:, b]], rest[:, k], measure,
                                   hessian=hessian)
        e[:, k] = ek
        B[:, k, a] = dek
        B[:, k, b] = -dek
        d2s.append(d2k)
    B = B.reshape(m, q, 3 * p)
    if stress_law is None:
        s = np.einsum("mkl,ml->mk", C, e)
        energy = 0.5 * np.einsum("mk,mk->m", e, s)
        Ct = C
    else:
        if q != 1:
            raise ValueError("stress_law: only supported for single-edge groups (bars)")
        sv, dsv, wv = stress_law(e[:, 0])
        c = C[:, 0, 0]
        s = (c * sv)[:, None]
        energy = c * wv
        Ct = (c * dsv)[:, None, None]
    grad = np.einsum("mki,mk->mi", B, s)
    if not hessian:
        return energy, grad, None, e
    Bt = np.transpose(B, (0, 2, 1))
    hess = np.matmul(Bt * Ct[:, 0, 0][:, None, None], B) if q == 1 else np.matmul(np.matmul(Bt, Ct), B)
    if not geometric:
        return energy, grad, hess, e
    h5 = hess.reshape(m, p, 3, p, 3)
    for k, (a, b) in enumerate(pairs):
        blk = s[:, k, None, None] * d2s[k]
        h5[:, a, :, a, :] += blk
        h5[:, b, :, b, :] += blk
        h5[:, a, :, b, :] -= blk
        h5[:, b, :, a, :] -= blk
    return energy, grad, hess, e


def cst_matrix(uv: np.ndarray, E, nu, h) -> tuple[np.ndarray, np.ndarray]:
    """CST membrane stiffness in terms of the three edge strains of each triangle.

    For a triangle with rest corners ``uv`` (flat development) and edges
    (0,1), (1,2), (2,0), the edge strain ``e_k = t_kᵀ ε t_k`` (t_k the rest unit edge
    direction) is linear in the strain tensor ε, ``e = T ε`` (Voigt, engineering
    shear), so the plane-stress energy ``½ A h εᵀ Q ε`` equals ``½ eᵀ C e`` with
    ``C = A h T⁻ᵀ Q T⁻¹``. This reproduces the stretching modulus Y = E·h and Poisson's
    ratio ν exactly for any triangle shape.

    Parameters
    ----------
    uv : (m, 3, 2) float
    E, nu, h : float or (m,) float
        Young's modulus (MPa), Poisson's ratio, membrane thickness (mm).

    Returns
    -------
    C : (m, 3, 3) float
        N·mm.
    rest : (m, 3) float
        Rest edge lengths (mm).
    """
    uv = np.asarray(uv, dtype=np.float64)
    m = len(uv)
    d = np.stack([uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 1], uv[:, 0] - uv[:, 2]], axis=1)
    L = np.linalg.norm(d, axis=2)
    t = d / L[:, :, None]
    T = np.stack([t[..., 0] ** 2, t[..., 1] ** 2, t[..., 0] * t[..., 1]], axis=2)  # (m,3,3)
    area = 0.5 * np.abs(d[:, 0, 0] * (-d[:, 2, 1]) - d[:, 0, 1] * (-d[:, 2, 0]))
    E = np.broadcast_to(np.asarray(E, dtype=np.float64), (m,))
    nu = np.broadcast_to(np.asarray(nu, dtype=np.float64), (m,))
    h = np.broadcast_to(np.asarray(h, dtype=np.float64), (m,))
    Q = np.zeros((m, 3, 3))
    f = E / (1.0 - nu ** 2)
    Q[:, 0, 0] = Q[:, 1, 1] = f
    Q[:, 0, 1] = Q[:, 1, 0] = f * nu
    Q[:, 2, 2] = f * (1.0 - nu) / 2.0
    Ti = np.linalg.inv(T)
    C = (area * h)[:, None, None] * np.einsum("mki,mkl,mlj->mij", Ti, Q, Ti)
    C = 0.5 * (C + np.transpose(C, (0, 2, 1)))
    return C, L


# ----------------------------------------------------------------------------- hinges
def dihedral(xj, xk, xi, xl, *, hessian: bool = True):
    """Signed dihedral angle of hinges (axis j→k, wings i, l) with exact derivatives.

    θ ∈ [0, 2π), θ = π when the two triangles (i, j, k) and (j, k, l) are coplanar and
    on opposite sides of the axis (flat). Same convention as MERLIN (Liu & Paulino):
    with ``r_ij = x_i - x_j``, ``r_kj = x_k - x_j``, ``r_kl = x_k - x_l``,
    ``m = r_ij × r_kj``, ``n = r_kj × r_kl``, θ = acos(m̂·n̂) when ``n·r_ij ≥ 0`` and
    2π − acos(m̂·n̂) otherwise -- evaluated here as ``atan2`` so that it is accurate at
    θ = π and near 0 and 2π.

    Parameters
    ----------
    xj, xk, xi, xl : (n, 3) float

    Returns
    -------
    theta : (n,) float
    grad : (n, 12) float
        ∂θ/∂(x_j, x_k, x_i, x_l).
    hess : (n, 12, 12) float or None
    """
    a = xk - xj          # r_kj (axis)
    rij = xi - xj
    rkl = xk - xl
    m = np.cross(rij, a)
    nn = np.cross(a, rkl)
    La2 = np.einsum("ij,ij->i", a, a)
    La = np.sqrt(La2)
    s = np.einsum("ij,ij->i", m, m)
    t = np.einsum("ij,ij->i", nn, nn)
    cosv = np.einsum("ij,ij->i", m, nn)
    sinv = np.einsum("ij,ij->i", np.cross(m, nn), a) / La
    theta = np.mod(np.arctan2(sinv, cosv), 2.0 * np.pi)
    A = np.einsum("ij,ij->i", rij, a) / La2
    Bc = np.einsum("ij,ij->i", rkl, a) / La2
    di = m * (La / s)[:, None]
    dl = -nn * (La / t)[:, None]
    dj = (A - 1.0)[:, None] * di - Bc[:, None] * dl
    dk = (Bc - 1.0)[:, None] * dl - A[:, None] * di
    grad = np.concatenate([dj, dk, di, dl], axis=1)
    if not hessian:
        return theta, grad, None
    n_h = len(theta)
    Xa = _cross_matrix(a)
    Xr = _cross_matrix(rij)
    Xl = _cross_matrix(rkl)
    # Jacobians wrt (j, k, i, l), each (n, 3, 12)
    Jm = np.zeros((n_h, 3, 4, 3))
    Jm[:, :, 2] = -Xa
    Jm[:, :, 1] = Xr
    Jm[:, :, 0] = Xa - Xr
    Jn = np.zeros((n_h, 3, 4, 3))
    Jn[:, :, 1] = Xa - Xl
    Jn[:, :, 0] = Xl
    Jn[:, :, 3] = -Xa
    Jm = Jm.reshape(n_h, 3, 12)
    Jn = Jn.reshape(n_h, 3, 12)
    ahat = a / La[:, None]
    gLa = np.zeros((n_h, 4, 3))
    gLa[:, 1] = ahat
    gLa[:, 0] = -ahat
    gLa = gLa.reshape(n_h, 12)
    Pm = _EYE3 - 2.0 * m[:, :, None] * m[:, None, :] / s[:, None, None]
    Pn = _EYE3 - 2.0 * nn[:, :, None] * nn[:, None, :] / t[:, None, None]
    Jdi = (m / s[:, None])[:, :, None] * gLa[:, None, :] \
        + (La / s)[:, None, None] * np.matmul(Pm, Jm)
    Jdl = -((nn / t[:, None])[:, :, None] * gLa[:, None, :]
            + (La / t)[:, None, None] * np.matmul(Pn, Jn))
    gA = np.zeros((n_h, 4, 3))
    gA[:, 2] = a / La2[:, None]
    gA[:, 1] = (rij - 2.0 * A[:, None] * a) / La2[:, None]
    gA[:, 0] = -(gA[:, 2] + gA[:, 1])
    gA = gA.reshape(n_h, 12)
    gB = np.zeros((n_h, 4, 3))
    gB[:, 3] = -a / La2[:, None]
    gB[:, 1] = (rkl + a - 2.0 * Bc[:, None] * a) / La2[:, None]
    gB[:, 0] = (-rkl + 2.0 * Bc[:, None] * a) / La2[:, None]
    gB = gB.reshape(n_h, 12)
    Jdj = di[:, :, None] * gA[:, None, :] + (A - 1.0)[:, None, None] * Jdi \
        - dl[:, :, None] * gB[:, None, :] - Bc[:, None, None] * Jdl
    Jdk = dl[:, :, None] * gB[:, None, :] + (Bc - 1.0)[:, None, None] * Jdl \
        - di[:, :, None] * gA[:, None, :] - A[:, None, None] * Jdi
    H = np.concatenate([Jdj, Jdk, Jdi, Jdl], axis=1)
    H = 0.5 * (H + np.transpose(H, (0, 2, 1)))
    return theta, grad, H


def hinge_law(theta, theta0, k, law: str = "linear", theta1=None, theta2=None):
    """Moment, tangent stiffness and energy of rotational springs.

    Parameters
    ----------
    theta, theta0 : (n,) float
        Current and rest angles (rad).
    k : (n,) float
        Initial rotational stiffness (N·mm/rad).
    law : {"linear", "enhanced", "superlinear"}
        ``linear``: M = k(θ-θ0). ``enhanced``: MERLIN's enhanced linear law, linear
        between θ1 and θ2 and stiffening as ``tan`` barriers that make the energy
        infinite at θ = 0 and θ = 2π. ``superlinear``: MERLIN2's panel bending law
        M = k·sign(Δ)|Δ|^{4/3} (its tangent is floored at 0.001·k as in MERLIN2, so
        for that law the tangent is not the exact derivative near Δ = 0).
    theta1, theta2 : (n,) float, optional
        Barrier partition angles of the ``enhanced`` law (rad, 0 < θ1 < θ0 < θ2 < 2π).

    Returns
    -------
    M, dM, W : (n,) float
        Moment, dM/dθ and energy.
    """
    d = theta - theta0
    if law == "linear":
        return k * d, k.copy() if isinstance(k, np.ndarray) else k + 0 * d, 0.5 * k * d * d
    if law == "superlinear":
        ad = np.abs(d)
        M = np.sign(d) * ad ** (4.0 / 3.0) * k
        dM = np.maximum(4.0 / 3.0 * ad ** (1.0 / 3.0) * k, 0.001 * k)
        W = 3.0 / 7.0 * ad ** (7.0 / 3.0) * k
        return M, dM, W
    if law != "enhanced":
        raise ValueError(f"law: unknown hinge law {law!r}")
    t1 = np.broadcast_to(theta1, theta.shape)
    t2 = np.broadcast_to(theta2, theta.shape)
    k = np.broadcast_to(k, theta.shape)
    M = k * d
    dM = np.array(k, dtype=np.float64, copy=True)
    W = 0.5 * k * d * d
    lo = theta < t1
    hi = theta > t2
    if lo.any():
        c = np.pi / (2.0 * t1[lo])
        z = c * (theta[lo] - t1[lo])
        kk = k[lo]
        base = t1[lo] - theta0[lo]
        M[lo] = kk * base + kk * np.tan(z) / c
        dM[lo] = kk / np.cos(z) ** 2
        W[lo] = 0.5 * kk * base ** 2 + kk * base * (theta[lo] - t1[lo]) - kk / c ** 2 * np.log(np.cos(z))
    if hi.any():
        c = np.pi / (2.0 * (2.0 * np.pi - t2[hi]))
        z = c * (theta[hi] - t2[hi])
        kk = k[hi]
        base = t2[hi] - theta0[hi]
        M[hi] = kk * base + kk * np.tan(z) / c
        dM[hi] = kk / np.cos(z) ** 2
        W[hi] = 0.5 * kk * base ** 2 + kk * base * (theta[hi] - t2[hi]) - kk / c ** 2 * np.log(np.cos(z))
    return M, dM, W


def bar_law(name: str = "linear"):
    """Scalar bar laws ``law(e) -> (s, ds, w)`` per unit ``C = E·A·L``.

    ``linear``: w = e²/2. ``ogden``: MERLIN2's default Ogden-type law in the
    Green--Lagrange strain (α = 5, 1): with stretch λ = √(2e+1),
    s = (λ³ − λ⁻¹)/4, w = ((λ⁵−1)/5 − (λ−1))/4 (so ds = 1 at e = 0).
    """
    if name == "linear":
        return None
    if name == "ogden":
        def ogden(e):
            lam = np.sqrt(2.0 * e + 1.0)
            s = (lam ** 3 - lam ** -1) / 4.0
            ds = (3.0 * lam + lam ** -3) / 4.0
            w = ((lam ** 5 - 1.0) / 5.0 - (lam - 1.0)) / 4.0
            return s, ds, w
        return ogden
    raise ValueError(f"bar law: unknown law {name!r}")


# ------------------------------------------------------------------ coupled hinges
_TRI_EDGE_LOCAL = np.array([[0, 1, 2, 3], [1, 2, 0, 4], [2, 0, 1, 5]])


def coupled_hinge_energy(x: np.ndarray, nodes: np.ndarray, mask: np.ndarray, theta0: np.ndarray,
                         C: np.ndarray, *, hessian: bool = True, geometric: bool = True):
    """Bending energy of triangles from the dihedral angles of their three edges.

    Each triangle (v0, v1, v2) with the opposite vertices (o0, o1, o2) of its
    neighbours across edges (v0,v1), (v1,v2), (v2,v0) carries the energy
    ``½ δᵀ C δ`` with δ_e = θ_e − θ0_e the hinge-angle changes of its edges (rotational
    springs across edges with a coupled law). With ``C`` from :func:`plate_matrix`
    this is the rotation-free plate triangle (Oñate & Zárate 2000): the curvature of the
    triangle is ``K = Σ_e |e| δ_e n_e n_eᵀ / (2A)`` and the energy the Kirchhoff plate
    energy ``½ A (D (tr K)² − 2D(1−ν) det K)``.

    Parameters
    ----------
    x : (N, 3) float
    nodes : (m, 6) int
        (v0, v1, v2, o0, o1, o2); where an edge has no neighbour, any valid index.
    mask : (m, 3) bool
        Edges that have a neighbour (others carry no hinge).
    theta0 : (m, 3) float
    C : (m, 3, 3) float

    Returns
    -------
    energy : (m,) float
    grad : (m, 18) float
    hess : (m, 18, 18) float or None
    theta : (m, 3) float
    """
    m = len(nodes)
    th = np.zeros((m, 3))
    G = np.zeros((m, 3, 18))
    Hs = []
    for k in range(3):
        loc = _TRI_EDGE_LOCAL[k]
        nk = nodes[:, loc]
        t, g, H = dihedral(x[nk[:, 0]], x[nk[:, 1]], x[nk[:, 2]], x[nk[:, 3]],
                           hessian=hessian and geometric)
        mk = mask[:, k]
        th[:, k] = t
        dofs = (3 * loc[:, None] + np.arange(3)).reshape(-1)
        G[:, k, dofs] = g * mk[:, None]
        Hs.append((dofs, H))
    d = np.where(mask, th - theta0, 0.0)
    M = np.einsum("mkl,ml->mk", C, d)
    energy = 0.5 * np.einsum("mk,mk->m", d, M)
    grad = np.einsum("mki,mk->mi", G, M)
    if not hessian:
        return energy, grad, None, th
    hess = np.matmul(np.matmul(np.transpose(G, (0, 2, 1)), C), G)
    if not geometric:
        return energy, grad, hess, th
    for k, (dofs, H) in enumerate(Hs):
        hess[:, dofs[:, None], dofs[None, :]] += (M[:, k] * mask[:, k])[:, None, None] * H
    return energy, grad, hess, th


def plate_matrix(uv: np.ndarray, D_edge: np.ndarray, nu, mask: np.ndarray) -> np.ndarray:
    """Coupling matrix of :func:`coupled_hinge_energy` for Kirchhoff plate bending.

    ``C_ef = A c_e c_f √(D_e D_f) [ν + (1−ν)(n_e·n_f)²]`` with ``c_e = |e| / (2A)``, n_e
    the in-plane unit normal of edge e in the rest development, D_e the bending
    modulus assigned to edge e (N·mm). This makes ``½ δᵀCδ = ½ A (ν (tr K)² +
    (1−ν) tr K²)·D``, the plate energy of the triangle's curvature K.

    Parameters
    ----------
    uv : (m, 3, 2) float
    D_edge : (m, 3) float
    nu : float
    mask : (m, 3) bool

    Returns
    -------
    C : (m, 3, 3) float
    """
    d = np.stack([uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 1], uv[:, 0] - uv[:, 2]], axis=1)
    L = np.linalg.norm(d, axis=2)
    n = np.stack([d[..., 1], -d[..., 0]], axis=2) / L[:, :, None]
    area = 0.5 * np.abs(d[:, 0, 0] * (-d[:, 2, 1]) - d[:, 0, 1] * (-d[:, 2, 0]))
    c = L / (2.0 * area[:, None]) * mask
    nn = np.einsum("mei,mfi->mef", n, n) ** 2
    sD = np.sqrt(D_edge)
    C = area[:, None, None] * (c * sD)[:, :, None] * (c * sD)[:, None, :] * (nu + (1.0 - nu) * nn)
    return C
