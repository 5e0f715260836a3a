"""Rotation-free thin-shell triangle with least-squares quadratic side gradients (EBST family).

Each triangle ("central" element, nodes v0, v1, v2; side k joins v_k and v_{k+1}) carries
a constant curvature obtained, as in Morley's triangle and the basic shell triangles of
Oñate & Zárate (2000, IJNME 47) and Flores & Oñate (2005, CMAME 194), from the gradient
of the surface at the midpoints of its three sides:

    κ_αβ = (1/A) ∫_A φ_,αβ · t dA = (1/2A) Σ_k ℓ_k (n^k_α φ_,β + n^k_β φ_,α)|_{m_k} · t,

with t the unit normal of the central triangle and n^k the outward normal of side k in
the rest plane. The midpoint rule on each side is exact when φ is quadratic.

**Side gradients.** At an interior side the gradient is that of the least-squares
quadratic through the side's stencil, laid flat in the central triangle's rest frame: the
two triangles sharing the side and the vertices opposite their other sides (8 nodes).
It is exact for quadratic fields, so constant curvature, twist, spherical and saddle
bending are reproduced exactly on every interior triangle of any triangulation (the
patch test). The 6-node patch of the central triangle alone (Flores & Oñate's EBST) is
also exact for quadratics, but on meshes with alternating diagonals it sees the
checkerboard mode (−1)^(i+j) as a smooth quadratic of the same mean curvature on every
triangle, and the discrete solution converges to a plate that is far too soft; the
8-node side stencil has no such alias (``tests/test_solver_shells.py``).

**Large rotations.** Splitting each side gradient into its parts along the side normal n
and along the side s, ``(n_α φ_,β + n_β φ_,α) · t = 2 n_α n_β (t · g_n) + (n_α s_β + n_β s_α)(t · g_s)``.
The first term is the rotation of the surface across the side, which ``t · g_n`` measures
only as a sine: it falls like cos of the relative rotation and vanishes for a sheet folded
flat onto itself. It is replaced by the side angle φ_k -- the signed angle, about the
side, from the central triangle's outward in-plane normal m_k to a rotation vector r_k
(towards t positive): at an interior side r_k = 2 g_n − g_n,CST, the neighbour's slope
(the midpoint gradient of a quadratic is the mean of the slopes on either side, which
shrinks to nothing at a 180° fold), its angle halved; at a boundary side r_k = g_n, its
angle as is. To first order about a flat state this side rotation (φ_k/2 or φ_k) is
t · g_n, so the linear element and its patch test are unchanged; a flat fold gives the crease sides ±π/2 and costs the energy
of a crease of rotation π. The tangential term stays linear, t · g_s (g_s ≈ the side's
secant, t · g_s vanishes for quadratic fields):

    κ_c = t · Σ_j Ws_cj x_j + Σ_k Ar_ck φ_k,   φ_k = atan2(t · r_k, m_k · r_k),   r_k = Σ_j R_kj x_j + qr_k,

with fixed weights (Voigt order κ11, κ22, 2κ12) and constants qr (clamped sides only).
φ_k is the fold angle of the hinge (side ends; opposite vertex, side start + r_k), so its
exact derivatives are those of the dihedral angle, and the energy
``½ (κ − κ0)ᵀ A D (κ − κ0)`` is exactly differentiable twice; rigid motions leave κ
unchanged (the weights of every r_k and of Ws sum to zero). φ_k ∈ (−π, π]: the branch
cut is a sheet folded through itself.

**Boundary sides** (no neighbour): ``free`` -- the default, which also serves simply
supported edges (the displacement is fixed by supports, the rotation stays free) -- takes
the gradient of the least-squares quadratic through the triangle's whole stencil,
extrapolated to the side (exact for quadratics where the stencil determines one; the
linear interpolation of the triangle alone, the classical choice, leaves an O(h) error
in the strip along the edge);
``clamped`` (also a symmetry edge, whose slope across the edge is zero) takes the exact
tangential derivative (the side's secant) and holds the normal derivative vector at its
reference value. Free edges carry no moment only in the limit h → 0, as for every
rotation-free triangle.

**Stabilisation.** The least-squares quadratics filter out a field that varies from node to
node: a single-node bump keeps only a fraction of its curvature, and on woven corners it is
about six times softer than with the hinge-based plate element (1.1 against 6.6 N/mm, median
over the nodes), soft enough for membrane compression to turn rest states into saddles. The
part of the normal heights that the quadratic fit through the 12-node stencil misses is given
the curvature of the basic shell triangle (slope jumps of the linear interpolation across the
sides, Oñate & Zárate 2000) and the element's own energy ``½ ρᵀ A D ρ``, as in the physical
hourglass stabilisation of under-integrated elements (Belytschko & Bindeman 1991):
:func:`stabilisation_operator`. It has no free coefficient, vanishes for quadratic fields (the
patch tests stay exact) and rigid motions, and is O(h²) of the energy of a smooth field.

**Crease energy.** A crease along mesh lines of a uniform mesh folded by θ stores
0.73-1.16 (1.00 at θ = π) times ½ D θ² L / h, the closed form of the rotation spread
over one cell width h (without the stabilisation 0.59 (θ → 0) to 1.00; the sine measure
t · g_n would store 0.24 of it at 90° and nothing at 180°; ``tests/test_solver_shells.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import SolverError
from . import elements as el

#: Voigt components κ11, κ22, 2κ12 as (α, β, f): κ_c = f Σ_k (ℓ_k/2A)(n_α φ_,β + n_β φ_,α) · t
_VOIGT = ((0, 0, 1.0), (1, 1, 1.0), (0, 1, 2.0))


@dataclass
class ShellSet:
    """EBST triangles: the bending family of :class:`~wovenscan.solver.model.Model`.

    Attributes
    ----------
    nodes : (m, 12) int
        Stencil of each triangle (:func:`_stencil`): v0, v1, v2, the vertices o0, o1, o2
        across its sides, and for each side k the two vertices across the neighbour's
        other sides; a slot without a vertex holds any valid index (its weights are zero).
    Ws : (m, 3, 12) float
        Tangential curvature weights (1/mm²), see :func:`shell_operator`.
    R : (m, 3, 12) float
        Side rotation vectors r_k = Σ_j R[k, j] x_j + qr[k].
    qr : (m, 3, 3) float
        Their constant part (nonzero at clamped sides only).
    Ar : (m, 3, 3) float
        Weights (1/mm) of the side angles: κ_c = t · Σ_j Ws[c, j] x_j + Σ_k Ar[c, k] φ_k.
    kappa0 : (m, 3) float
        Rest curvatures (1/mm), Voigt (κ11, κ22, 2κ12).
    Dm : (m, 3, 3) float
        Area × bending matrix, ``A D [[1, ν, 0], [ν, 1, 0], [0, 0, (1−ν)/2]]`` (N·mm³).
    Wh : (m, 3, 12) float
        Stabilisation weights (1/mm², :func:`stabilisation_operator`): the curvature of the
        part of the field that the stencil's quadratic fit misses, ρ_c = t · Σ_j Wh[c, j] x_j
        (zero for quadratic fields); all zero switches the stabilisation off.
    rho0 : (m, 3) float
        Its rest value (nonzero for stress-free curved references only).
    """

    nodes: np.ndarray
    Ws: np.ndarray
    R: np.ndarray
    qr: np.ndarray
    Ar: np.ndarray
    kappa0: np.ndarray
    Dm: np.ndarray
    Wh: np.ndarray
    rho0: np.ndarray

    #: the operator arrays in the order of :func:`shell_energy` and the compiled kernel
    OPERATORS = ("Ws", "R", "qr", "Ar", "kappa0", "Dm", "Wh", "rho0")

    def operators(self, rows=slice(None)) -> tuple:
        """The operator arrays (``OPERATORS``) of the rows ``rows``."""
        return tuple(getattr(self, f)[rows] for f in self.OPERATORS)

    def __len__(self):
        return len(self.nodes)


# ----------------------------------------------------------------------------- set-up
def _unfold(uv_c, uv_n, a_n, b_n, o_n):
    """Opposite vertex of a neighbour triangle laid flat across side (a, b) of the central one.

    uv_c : (k, 2, 2) central side ends (a, b); uv_n : (k, 3, 2) neighbour rest triangle;
    a_n, b_n, o_n : (k,) local indices of a, b and the opposite vertex in the neighbour.
    Returns (k, 2): the vertex on the far side of the central side, at the neighbour's
    distance along and across the side.
    """
    r = np.arange(len(uv_n))
    pa, pb, po = uv_n[r, a_n], uv_n[r, b_n], uv_n[r, o_n]
    e = pb - pa
    l2 = np.einsum("ij,ij->i", e, e)
    s = np.einsum("ij,ij->i", po - pa, e) / l2
    h = np.abs(e[:, 0] * (po - pa)[:, 1] - e[:, 1] * (po - pa)[:, 0]) / np.sqrt(l2)
    ca, cb = uv_c[:, 0], uv_c[:, 1]
    ec = cb - ca
    lc = np.linalg.norm(ec, axis=1)
    out = np.stack([ec[:, 1], -ec[:, 0]], 1) / lc[:, None]     # outward for a CCW central triangle
    return ca + s[:, None] * ec + h[:, None] * out


def _area_gradients(uv):
    """Area 2A and gradients ∇L_i (m, 3, 2) of CCW triangles uv (m, 3, 2)."""
    x, y = uv[..., 0], uv[..., 1]
    twoA = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    gx = np.stack([y[:, 1] - y[:, 2], y[:, 2] - y[:, 0], y[:, 0] - y[:, 1]], 1) / twoA[:, None]
    gy = np.stack([x[:, 2] - x[:, 1], x[:, 0] - x[:, 2], x[:, 1] - x[:, 0]], 1) / twoA[:, None]
    return twoA, np.stack([gx, gy], 2)


#: stencil slots of side k: the central vertices, the three opposite vertices and the two
#: vertices across the neighbour's other sides (slots 6 + 2k, 7 + 2k)
N_STENCIL = 12
_SIDE_SLOTS = np.array([[0, 1, 2, 3, 4, 5, 6 + 2 * k, 7 + 2 * k] for k in range(3)])
#: weight of the penalty on the quadratic coefficients (in stencil-scaled coordinates): among the
#: quadratics that fit a stencil with fewer than six independent points (near a boundary) it picks
#: the least curved one, so linear fields -- rigid motions included -- stay exact; elsewhere it biases
#: the fit by about this relative amount (far below the patch-test tolerance)
_LSQ_QUAD_PENALTY = 1e-12


def _quadratic_gradient(P, valid, backend: str = "numba"):
    """Gradient weights at the origin of the least-squares quadratic through points P.

    P : (k, s, 2) stencil coordinates relative to the evaluation point; valid : (k, s).
    Returns (k, 2, s): ∇φ(0) = Σ_j G[:, j] φ_j. Exact for quadratic fields where the valid
    points determine a quadratic, and for linear fields always. ``backend="numba"``: one
    Householder QR per row (:func:`~wovenscan.solver._kernels.lsq_gradient_weights`);
    ``"numpy"``: the batched pseudo-inverse, the reference.
    """
    k, n = valid.shape
    if backend == "numba":
        from . import _kernels as kn

        out = np.empty((k, 2, n))
        kn.lsq_gradient_weights(np.ascontiguousarray(P, dtype=np.float64),
                                np.ascontiguousarray(valid, dtype=np.bool_), _LSQ_QUAD_PENALTY, out)
        return out
    scale = np.sqrt(np.sum(np.where(valid, np.einsum("ksa,ksa->ks", P, P), 0.0), 1) /
                    np.maximum(valid.sum(1), 1))
    X = P / scale[:, None, None]
    V = np.zeros((k, n + 3, 6))
    V[:, :n] = np.stack([np.ones_like(X[..., 0]), X[..., 0], X[..., 1], X[..., 0] ** 2, X[..., 0] * X[..., 1],
                         X[..., 1] ** 2], 2) * valid[..., None]
    V[:, n + np.arange(3), 3 + np.arange(3)] = np.sqrt(_LSQ_QUAD_PENALTY)
    pinv = np.linalg.pinv(V)[:, :, :n] * valid[:, None, :]
    return pinv[:, 1:3] / scale[:, None, None]


def _side_gradients(P, valid, has_opp, clamped, x_ref_cst):
    """Gradient operators at the three side midpoints (see :func:`shell_operator`).

    Returns
    -------
    G : (m, 3, 2, 12) float
        ∇φ at the midpoint of side k = Σ_j G[k, :, j] x_j + qs[k].
    qs : (m, 3, 2, 3) float
        Constant part (clamped sides).
    twoA : (m,) float
    ell : (m, 3) float
    nrm : (m, 3, 2) float
        Side lengths and outward unit normals in the rest frame.
    """
    m = len(P)
    uv = P[:, :3]
    twoA, gL = _area_gradients(uv)
    if np.any(twoA <= 0):
        raise SolverError("shell: a rest triangle has zero or negative area (faces must be "
                          "counter-clockwise in their rest coordinates)")
    k0, k1 = np.arange(3), (np.arange(3) + 1) % 3
    d = uv[:, k1] - uv[:, k0]
    ell = np.linalg.norm(d, axis=2)
    tang = d / ell[:, :, None]
    nrm = np.stack([tang[..., 1], -tang[..., 0]], 2)                        # outward side normals
    G = np.zeros((m, 3, 2, N_STENCIL))
    G[:, :, :, :3] = np.transpose(gL, (0, 2, 1))[:, None]                   # linear (CST) gradient
    for k in range(3):
        sl = _SIDE_SLOTS[k]
        mid = 0.5 * (uv[:, k0[k]] + uv[:, k1[k]])
        inner = has_opp[:, k]
        if inner.any():
            Gs = np.zeros((int(inner.sum()), 2, N_STENCIL))
            Gs[:, :, sl] = _quadratic_gradient(P[inner][:, sl] - mid[inner, None], valid[inner][:, sl])
            G[inner, k] = Gs
        edge = ~inner & ~clamped[:, k]
        if edge.any():                                                      # free side: the whole stencil
            G[edge, k] = _quadratic_gradient(P[edge] - mid[edge, None], valid[edge])
    qs = np.zeros((m, 3, 2, 3))
    cl = clamped & ~has_opp
    if cl.any():
        gref = np.einsum("mia,mic->mac", gL, x_ref_cst)                     # reference gradient (m, 2, 3)
        for k in range(3):
            rows = cl[:, k]
            Gc = np.zeros((int(rows.sum()), 2, N_STENCIL))
            sec = tang[rows, k] / ell[rows, k, None]
            Gc[:, :, k1[k]] += sec
            Gc[:, :, k0[k]] -= sec
            G[rows, k] = Gc
            dn = np.einsum("ma,mac->mc", nrm[rows, k], gref[rows])           # held normal derivative
            qs[rows, k] = nrm[rows, k][:, :, None] * dn[:, None, :]
    return G, qs, twoA, ell, nrm


def shell_operator(P, valid, has_opp, clamped, x_ref_cst):
    """Curvature operators of the shell triangles.

    Each side gradient ∇φ|_k = Σ_β e_β g_β is split into its parts along the side normal,
    g_n = Σ_β n_β g_β, and along the side, g_s = Σ_β s_β g_β, so that
    ``(n_α g_β + n_β g_α) · t = 2 n_α n_β (t · g_n) + (n_α s_β + n_β s_α)(t · g_s)``. The
    tangential part stays linear in t (weights ``Ws``); the normal part becomes the side
    rotation ψ_k (:func:`side_rotation_vectors`), whose operator is ``R``, ``qr``, ``Ar``.

    Parameters
    ----------
    P : (m, 12, 2) float
        Rest coordinates of the stencil (:func:`_stencil`) in each central triangle's
        frame, the central triangle counter-clockwise.
    valid : (m, 12) bool
        Stencil slots that hold a vertex.
    has_opp : (m, 3) bool
        Sides with a neighbour.
    clamped : (m, 3) bool
        Boundary sides whose normal derivative is held at its reference value.
    x_ref_cst : (m, 3, 3) float
        Reference positions of the central vertices (their linear interpolation gives the
        clamped normal derivatives).

    Returns
    -------
    Ws : (m, 3, 12) float
        Tangential curvature weights (1/mm²): the linear part t · Σ_j Ws[c, j] x_j of κ_c.
    R : (m, 3, 12) float
        Side rotation vectors r_k = Σ_j R[k, j] x_j + qr[k] (dimensionless).
    qr : (m, 3, 3) float
        Their constant part (clamped sides only).
    Ar : (m, 3, 3) float
        Weight (1/mm) of the side angle φ_k in κ_c: κ_c = t · Σ_j Ws[c, j] x_j + Σ_k Ar[c, k] φ_k.
    area : (m,) float
    """
    G, qs, twoA, ell, nrm = _side_gradients(P, valid, has_opp, clamped, x_ref_cst)
    tang = np.stack([-nrm[..., 1], nrm[..., 0]], 2)                         # side tangents s
    Gn = np.einsum("mka,mkaj->mkj", nrm, G)
    Gs = np.einsum("mka,mkaj->mkj", tang, G)
    qn = np.einsum("mka,mkac->mkc", nrm, qs)                                # (qs has no tangential part)
    # interior side: the neighbour's slope 2 g_n − g_n,CST (the midpoint gradient is the mean of the two
    # triangles' slopes), whose angle is halved; boundary side: the side's own slope, angle as is
    gL = _area_gradients(P[:, :3])[1]
    inner = has_opp[:, :, None]
    R = np.where(inner, 2.0 * Gn, Gn)
    R[:, :, :3] -= np.where(inner, np.einsum("mka,mia->mki", nrm, gL), 0.0)
    half = np.where(has_opp, 0.5, 1.0)
    w = ell / twoA[:, None]                                                 # ℓ_k / (2A)
    m = len(P)
    Ws = np.empty((m, 3, N_STENCIL))
    Ar = np.empty((m, 3, 3))
    for c, (a, b, f) in enumerate(_VOIGT):
        ns = nrm[:, :, a] * tang[:, :, b] + nrm[:, :, b] * tang[:, :, a]
        Ws[:, c] = f * np.einsum("mk,mk,mkj->mj", w, ns, Gs)
        Ar[:, c] = f * 2.0 * w * nrm[:, :, a] * nrm[:, :, b] * half
    return Ws, R, qn, Ar, 0.5 * twoA


#: singular values of the stencil's (scaled) quadratic basis below this fraction of the largest count as
#: zero: the stencil then does not determine a quadratic (near boundaries) and its fit interpolates
_FIT_RANK_RTOL = 1e-9


def _fit_residual_projector(P, valid):
    """S = I − V V⁺ (m, 12, 12): the residual of the least-squares quadratic through each stencil.

    V is the quadratic basis (1, x, y, x², xy, y²) at the valid slots (centred on the triangle's
    centroid, scaled by the stencil's RMS radius; the projector does not depend on either). S w is
    zero exactly when the nodal values w are those of a quadratic; rows and columns of missing slots
    are zero.
    """
    X = P - P[:, :3].mean(1, keepdims=True)
    r2 = np.where(valid, np.einsum("msa,msa->ms", X, X), 0.0)
    X = X / np.sqrt(r2.sum(1) / valid.sum(1))[:, None, None]
    V = np.stack([np.ones_like(X[..., 0]), X[..., 0], X[..., 1], X[..., 0] ** 2, X[..., 0] * X[..., 1],
                  X[..., 1] ** 2], 2) * valid[..., None]
    U, sv, _ = np.linalg.svd(V, full_matrices=False)                     # U (m, 12, 6)
    U = U * (sv > _FIT_RANK_RTOL * sv[:, :1])[:, None, :]
    S = np.eye(N_STENCIL) * valid[:, :, None] - np.einsum("mia,mja->mij", U, U)
    return S * valid[:, :, None] * valid[:, None, :]


def stabilisation_operator(P, valid, has_opp):
    """Weights ``Wh`` (m, 3, 12) of the stabilisation curvature ρ = t · Σ_j Wh[:, j] x_j (Voigt, 1/mm²).

    The element's curvature comes from least-squares quadratics, which filter out a field that
    varies from node to node (a single-node bump keeps only a fraction of its curvature), so such a
    field is nearly free: a soft mode. Following the physical hourglass stabilisation of
    under-integrated elements (Belytschko & Bindeman 1991, CMAME 88; Belytschko et al. 1984,
    CMAME 43), the part of the field that the consistent operator cannot see is given the stiffness
    of a full-order operator: here the part r = S w (:func:`_fit_residual_projector`) of the normal
    heights w = t · x that the quadratic fit through the triangle's 12-node stencil misses gets the
    curvature of the basic shell triangle of Oñate & Zárate (2000, IJNME 47) -- the jumps of the
    linear interpolation's slope across the triangle's interior sides,
    ``K(r) = Σ_k (ℓ_k / 2A) δ_k(r) n_k n_kᵀ`` with ``δ_k = n_k · (∇r_lin,neighbour − ∇r_lin,central)``
    -- and the energy ``½ ρᵀ A D ρ`` with the element's own ``A D``. No free coefficient: it is the
    plate-element energy of the residual. It is zero for every quadratic field (so the patch tests
    stay exact) and for rigid motions (S kills linear fields); on a smooth field it is O(h²) of the
    bending energy (the residual is O(h³ ∇³w)).

    Parameters
    ----------
    P : (m, 12, 2) float
        Stencil rest coordinates (:func:`_stencil`).
    valid : (m, 12) bool
    has_opp : (m, 3) bool
        Sides with a neighbour (a boundary side carries no hinge, as in the plate element).
    """
    uv = P[:, :3]
    twoA, gL = _area_gradients(uv)
    k0, k1 = np.arange(3), (np.arange(3) + 1) % 3
    d = uv[:, k1] - uv[:, k0]
    ell = np.linalg.norm(d, axis=2)
    nrm = np.stack([d[..., 1], -d[..., 0]], 2) / ell[:, :, None]          # outward side normals
    m = len(P)
    Hk = np.zeros((m, 3, N_STENCIL))                                      # linear slope jumps δ_k
    Hk[:, :, :3] = -np.einsum("mka,mia->mki", nrm, gL)
    for k in range(3):
        tri = np.stack([uv[:, k1[k]], uv[:, k0[k]], P[:, 3 + k]], 1)      # the neighbour, counter-clockwise
        tw, gn = _area_gradients(np.where(has_opp[:, k, None, None], tri, uv))
        w = np.einsum("ma,mia->mi", nrm[:, k], gn) * has_opp[:, k, None]
        Hk[:, k, k1[k]] += w[:, 0]
        Hk[:, k, k0[k]] += w[:, 1]
        Hk[:, k, 3 + k] += w[:, 2]
    Hk *= has_opp[:, :, None]
    HS = np.einsum("mki,mij->mkj", Hk, _fit_residual_projector(P, valid))
    wk = ell / twoA[:, None]
    Wh = np.empty((m, 3, N_STENCIL))
    for c, (a, b, f) in enumerate(_VOIGT):
        Wh[:, c] = f * np.einsum("mk,mkj->mj", wk * nrm[:, :, a] * nrm[:, :, b], HS)
    return Wh


# ------------------------------------------------------------------------- energy
def _skew(v):
    """Batch of cross-product matrices ``[v]x`` (..., 3, 3)."""
    out = np.zeros(v.shape[:-1] + (3, 3))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


#: central vertices (A, B, C) of the hinge of side k: the side's ends and the opposite vertex
_SIDE_HINGE = np.array([[k, (k + 1) % 3, (k + 2) % 3] for k in range(3)])


def _side_angles(X, R, qr, hessian):
    """Side angles φ_k (m, 3) with derivatives: the signed angle, about the side, from the central
    triangle's outward in-plane normal to the rotation vector r_k (positive towards its normal t).

    It is the fold angle of the hinge (A, B; C, A + r_k) with A, B the side's ends and C the
    opposite vertex, π − θ for :func:`~wovenscan.solver.elements.dihedral`'s θ, so φ ∈ (−π, π].
    Returns φ, its gradient (m, 3, 4, 3) and Hessian (m, 3, 12, 12) or None, with respect to
    (A, B, C, D = A + r_k).
    """
    m = len(X)
    r = np.einsum("mkj,mjd->mkd", R, X) + qr
    abc = X[:, _SIDE_HINGE]                                     # (m, 3, 3, 3)
    n = np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
    t = n / np.linalg.norm(n, axis=1)[:, None]
    e = abc[:, :, 1] - abc[:, :, 0]
    mk = np.cross(e / np.linalg.norm(e, axis=2)[:, :, None], t[:, None])     # outward in-plane normals
    phi = np.arctan2(np.einsum("mkd,md->mk", r, t), np.einsum("mkd,mkd->mk", r, mk))  # (accurate near 0)
    pts = [abc[:, :, i].reshape(-1, 3) for i in range(3)]
    _, g, H = el.dihedral(pts[0], pts[1], pts[2], pts[0] + r.reshape(-1, 3), hessian=hessian)
    return phi, -g.reshape(m, 3, 4, 3), None if H is None else -H.reshape(m, 3, 12, 12)


def _side_chain(R):
    """Coefficients (m, 3, 4, p) of the stencil positions in the hinge points (A, B, C, A + r_k)."""
    m, _, p = R.shape
    c = np.zeros((m, 3, 4, p))
    k = np.arange(3)
    c[:, k, 0, _SIDE_HINGE[:, 0]] = 1.0
    c[:, k, 1, _SIDE_HINGE[:, 1]] = 1.0
    c[:, k, 2, _SIDE_HINGE[:, 2]] = 1.0
    c[:, :, 3] = R
    c[:, k, 3, _SIDE_HINGE[:, 0]] += 1.0
    return c


def _stencil_frame(x, shells):
    """Stencil positions X (m, p, 3) and the unit normals t (m, 3) of the central triangles."""
    X = np.asarray(x, float).reshape(-1, 3)[shells.nodes]
    n = np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
    return X, n / np.linalg.norm(n, axis=1)[:, None]


def shell_curvature(x, shells) -> np.ndarray:
    """Curvatures (m, 3), Voigt κ11, κ22, 2κ12 (1/mm), of the :class:`ShellSet` at positions x (n, 3)."""
    X, t = _stencil_frame(x, shells)
    phi = _side_angles(X, shells.R, shells.qr, False)[0]
    return np.einsum("mcj,mjd,md->mc", shells.Ws, X, t) + np.einsum("mck,mk->mc", shells.Ar, phi)


def stabilisation_curvature(x, shells) -> np.ndarray:
    """Stabilisation curvatures ρ (m, 3), Voigt (1/mm), of the :class:`ShellSet` at positions x (n, 3)
    (:func:`stabilisation_operator`; without its rest value ``rho0``)."""
    X, t = _stencil_frame(x, shells)
    return np.einsum("mcj,mjd,md->mc", shells.Wh, X, t)


def shell_energy(x, nodes, Ws, R, qr, Ar, kappa0, Dm, Wh, rho0, *, hessian: bool = True, geometric: bool = True):
    """Bending energy of EBST triangles with exact gradient and Hessian (numpy reference).

    κ_c = t · Σ_j Ws[c, j] x_j + Σ_k Ar[c, k] φ_k, with φ_k the side angles of
    :func:`_side_angles`, and the stabilisation curvature ρ_c = t · Σ_j Wh[c, j] x_j
    (:func:`stabilisation_operator`); energy ½ (κ − κ0)ᵀ Dm (κ − κ0) + ½ (ρ − ρ0)ᵀ Dm (ρ − ρ0).

    Parameters
    ----------
    x : (N, 3) float
        Positions.
    nodes, Ws, R, qr, Ar, kappa0, Dm, Wh, rho0
        As in :class:`ShellSet` (m elements).
    hessian : bool
        Return the (m, 3p, 3p) element Hessians (p = 12 stencil nodes).
    geometric : bool
        Include the terms from the change of the normal and of the side angles' gradients
        (zero at a moment-free state).

    Returns
    -------
    energy : (m,) float
    grad : (m, 3p) float
    hess : (m, 3p, 3p) float or None
    kappa : (m, 3) float
        Curvatures (Voigt κ11, κ22, 2κ12).
    """
    m, p = nodes.shape
    X = x[nodes]                                                # (m, p, 3)
    W = np.concatenate([Ws, Wh], 1)                             # κ's linear part, then ρ (m, 6, p)
    Q = np.einsum("mcj,mjd->mcd", W, X)                         # (m, 6, 3)
    a, b = X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]
    n = np.cross(a, b)
    nn = np.linalg.norm(n, axis=1)
    t = n / nn[:, None]
    phi, gphi, Hphi = _side_angles(X, R, qr, hessian and geometric)
    tau = np.einsum("mcd,md->mc", Q, t)
    kappa = tau[:, :3] + np.einsum("mck,mk->mc", Ar, phi)
    e = np.concatenate([kappa - kappa0, tau[:, 3:] - rho0], 1)
    M = np.concatenate([np.einsum("mcd,md->mc", Dm, e[:, :3]), np.einsum("mcd,md->mc", Dm, e[:, 3:])], 1)
    energy = 0.5 * np.einsum("mc,mc->m", e, M)
    J = np.stack([_skew(b - a), -_skew(b), _skew(a)], 1)        # ∂n/∂x_v (m, 3, 3, 3)
    P = (Q - tau[:, :, None] * t[:, None, :]) / nn[:, None, None]   # ∂τ_c/∂n (m, 6, 3)
    chain = _side_chain(R)                                      # (m, 3, 4, p)
    dphi = np.einsum("mkaj,mkai->mkji", chain, gphi)            # ∂φ_k/∂x_j (m, 3, p, 3)
    dk = W[:, :, :, None] * t[:, None, None, :]
    dk[:, :3] += np.einsum("mck,mkji->mcji", Ar, dphi)
    dk[:, :, :3] += np.einsum("mvdi,mcd->mcvi", J, P)
    dk = dk.reshape(m, 6, 3 * p)
    grad = np.einsum("mc,mci->mi", M, dk)
    if not hessian:
        return energy, grad, None, kappa
    hess = sum(np.einsum("mci,mcd,mdj->mij", dk[:, c], Dm, dk[:, c]) for c in (slice(0, 3), slice(3, 6)))
    if geometric:
        hess += _normal_hessian(M, W, Q, t, nn, J)
        ab = np.einsum("mc,mck->mk", M[:, :3], Ar)              # moment on each side angle
        H4 = Hphi.reshape(m, 3, 4, 3, 4, 3)
        hess += np.einsum("mk,mkaj,mkaibe,mkbl->mjile", ab, chain, H4, chain).reshape(m, 3 * p, 3 * p)
    return energy, grad, hess, kappa


def _normal_hessian(M, W, Q, t, nn, J):
    """Σ_c M_c ∂²τ_c over the normal-projected terms τ_c = t · Q_c (κ's and ρ's): the Hessian of t · Q̄ with Q̄ = Σ_c M_c Q_c (m, 3p, 3p)."""
    m, p = W.shape[0], W.shape[2]
    Qb = np.einsum("mc,mcd->md", M, Q)
    Wb = np.einsum("mc,mcj->mj", M, W)
    kb = np.einsum("md,md->m", Qb, t)
    eye = np.eye(3)
    F = (-(Qb[:, :, None] * t[:, None, :] + t[:, :, None] * Qb[:, None, :]) - kb[:, None, None] * eye
         + 3.0 * kb[:, None, None] * t[:, :, None] * t[:, None, :]) / (nn * nn)[:, None, None]
    H = np.zeros((m, p, 3, p, 3))
    H[:, :3, :, :3, :] = np.einsum("mudi,mde,mvej->muivj", J, F, J)
    S = _skew((Qb - kb[:, None] * t) / nn[:, None])
    for (u, v, s) in ((1, 2, -1.0), (2, 1, 1.0), (1, 0, 1.0), (0, 1, -1.0), (0, 2, 1.0), (2, 0, -1.0)):
        H[:, u, :, v, :] += s * S
    Pn = (eye - t[:, :, None] * t[:, None, :]) / nn[:, None, None]
    dt = np.einsum("mde,mvej->mvdj", Pn, J)                     # ∂t/∂x_v (m, 3, 3, 3)
    cross = Wb[:, :, None, None, None] * dt[:, None]            # (m, j, v, d, jcomp)
    H[:, :, :, :3, :] += np.transpose(cross, (0, 1, 3, 2, 4))
    H[:, :3, :, :, :] += np.transpose(cross, (0, 2, 4, 1, 3))
    return H.reshape(m, 3 * p, 3 * p)


# ------------------------------------------------------------------------- builder
def side_neighbours(faces, inv, counts, usable):
    """Neighbour across each side of each triangle.

    Parameters
    ----------
    faces : (m, 3) int
    inv : (3m,) int
        Unique-edge index of half-edge (f, k) = (v_k, v_k+1), row-major (``mesh_edges``).
    counts : (e,) int
        Faces per unique edge.
    usable : (e,) bool
        Edges across which the patch may extend (manifold, not a crease).

    Returns
    -------
    nbr : (m, 3) int
        Neighbouring face across side k, −1 where none.
    nbr_local : (m, 3) int
        Local index (0..2) of the opposite vertex in that face.
    """
    m = len(faces)
    ok = (counts[inv] == 2) & usable[inv]
    he = np.flatnonzero(ok)
    order = np.argsort(inv[he], kind="stable")
    pairs = he[order].reshape(-1, 2)
    nbr = np.full(3 * m, -1, np.int64)
    nbr_local = np.zeros(3 * m, np.int64)
    nbr[pairs[:, 0]], nbr[pairs[:, 1]] = pairs[:, 1] // 3, pairs[:, 0] // 3
    nbr_local[pairs[:, 0]] = (pairs[:, 1] % 3 + 2) % 3
    nbr_local[pairs[:, 1]] = (pairs[:, 0] % 3 + 2) % 3
    return nbr.reshape(m, 3), nbr_local.reshape(m, 3)


def _ccw(uv):
    """Rest triangles made counter-clockwise by mirroring u where needed (energy unchanged)."""
    x, y = uv[..., 0], uv[..., 1]
    twoA = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    out = uv.copy()
    out[twoA < 0, :, 0] *= -1.0
    return out


def _stencil(faces, uv, nbr, nbr_local):
    """Stencil vertices of every triangle and their rest coordinates in its frame.

    The neighbours' rest triangles are unfolded across the shared sides (isometric
    development of the two rings), so the stencil of a curved reference lies flat in
    the central triangle's plane.

    Returns
    -------
    nodes : (m, 12) int
    P : (m, 12, 2) float
    valid : (m, 12) bool
    """
    m = len(faces)
    uvc = _ccw(uv)
    nodes = np.repeat(faces[:, :1], N_STENCIL, axis=1)
    nodes[:, :3] = faces
    P = np.zeros((m, N_STENCIL, 2))
    P[:, :3] = uvc
    valid = np.zeros((m, N_STENCIL), bool)
    valid[:, :3] = True
    rows = np.arange(m)
    for k in range(3):
        has = nbr[:, k] >= 0
        g, lo = np.where(has, nbr[:, k], 0), nbr_local[:, k]
        ends = uvc[:, [k, (k + 1) % 3]]
        # the side (v_k, v_k+1) appears in g as (g_lo+2, g_lo+1)
        po = _unfold(ends, uv[g], (lo + 2) % 3, (lo + 1) % 3, lo)
        nodes[has, 3 + k], P[:, 3 + k], valid[:, 3 + k] = faces[g[has], lo[has]], po, has
        # g in the central frame, counter-clockwise: (g_lo, g_lo+1, g_lo+2) = (o, v_k+1, v_k)
        Pg = np.empty((m, 3, 2))
        Pg[rows, lo] = po
        Pg[rows, (lo + 1) % 3] = uvc[:, (k + 1) % 3]
        Pg[rows, (lo + 2) % 3] = uvc[:, k]
        for s_, j in enumerate((lo, (lo + 2) % 3)):           # g's other two sides
            h, lh = nbr[g, j], nbr_local[g, j]
            ok = has & (h >= 0)
            h0 = np.where(ok, h, 0)
            pe = Pg[rows[:, None], np.stack([j, (j + 1) % 3], 1)]
            jj, jn = (lh + 2) % 3, (lh + 1) % 3
            slot = 6 + 2 * k + s_
            nodes[ok, slot] = faces[h0[ok], lh[ok]]
            P[:, slot] = _unfold(pe, uv[h0], jj, jn, lh)
            valid[:, slot] = ok
    return nodes, P, valid


def shell_set(faces, uv, x, D_face, nu, nbr, nbr_local, *, clamped=None, stress_free: bool = False,
              stabilised: bool = True) -> ShellSet:
    """Shell bending set of a triangulated sheet.

    Parameters
    ----------
    faces : (m, 3) int
    uv : (m, 3, 2) float
        Rest coordinates of each face (its rest metric).
    x : (n, 3) float
        Reference positions (clamped slopes, and the rest curvature if ``stress_free``).
    D_face : (m,) float
        Bending modulus per face (N·mm).
    nu : float
    nbr, nbr_local : (m, 3) int
        From :func:`side_neighbours`.
    clamped : (m, 3) bool, optional
        Boundary sides with clamped slope (clamped or symmetry edges).
    stress_free : bool
        Rest curvature = the curvature of ``x`` (stress-free curved reference); otherwise 0
        (the flat development is the rest state).
    stabilised : bool
        Add the fit-residual stabilisation (:func:`stabilisation_operator`); False leaves
        ``Wh`` zero, the element without it (kept for comparison).
    """
    faces = np.asarray(faces, np.int64)
    uv = np.asarray(uv, float)
    m = len(faces)
    has = nbr >= 0
    nodes, P, valid = _stencil(faces, uv, nbr, nbr_local)
    cl = np.zeros((m, 3), bool) if clamped is None else np.asarray(clamped, bool) & ~has
    Ws, R, qr, Ar, area = shell_operator(P, valid, has, cl, x[faces])
    iso = np.array([[1.0, nu, 0.0], [nu, 1.0, 0.0], [0.0, 0.0, 0.5 * (1.0 - nu)]])
    Dm = (area * np.asarray(D_face, float))[:, None, None] * iso
    Wh = stabilisation_operator(P, valid, has) if stabilised else np.zeros_like(Ws)
    shells = ShellSet(nodes, Ws, R, qr, Ar, np.zeros((m, 3)), Dm, Wh, np.zeros((m, 3)))
    if stress_free:
        shells.kappa0 = shell_curvature(x, shells)
        shells.rho0 = stabilisation_curvature(x, shells)
    return shells
