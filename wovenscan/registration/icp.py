"""Point-to-plane ICP in float64 (vectorized Gauss-Newton): robust, with its Hessian, and exact.

Used for the final refinement of :func:`wovenscan.registration.register`: both clouds
are centred first, so absolute coordinates (1e6 mm offsets) never lose precision. The
robust kernel is Tukey's biweight with an adaptive width (a multiple of the MAD of the
residuals, clamped to ``[c_min, max_dist]``). Directions in which the normal equations
are (nearly) singular -- sliding along a plane, spinning a surface of revolution -- are
detected from the eigenvalues of the 6x6 Gauss-Newton Hessian and left untouched.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._common import rotvec_to_matrix


@dataclass
class ICPResult:
    """Result of :func:`robust_point_to_plane`.

    Attributes
    ----------
    matrix : (4, 4) float
        Transform (rigid, or similarity when scale was estimated) of the source points
        into the target frame (both in the centred coordinates they were given in).
    scale : float
        NaN when scale was asked for but is not determined (a self-similar surface: a
        cone about its apex, a plane).
    iterations : int
    converged : bool
    rmse : float
        Weighted RMS point-to-plane residual at the end (mm).
    hessian_eigenvalues : (6,) float
        Eigenvalues of the normalised Gauss-Newton Hessian, ascending (relative to the max).
    hessian_eigenvectors : (6, 6) float
        Columns: (rotation about the target origin scaled by the length ``L``, translation).
    degenerate : (k,) int
        Indices (into the eigen-decomposition) of the degenerate directions.
    length : float
        The length ``L`` used to make rotations and translations commensurate.
    history : list of float
    """

    matrix: np.ndarray
    scale: float
    iterations: int
    converged: bool
    rmse: float
    hessian_eigenvalues: np.ndarray
    hessian_eigenvectors: np.ndarray
    degenerate: np.ndarray
    length: float
    history: list = field(default_factory=list)


def _tukey(r: np.ndarray, c: float) -> np.ndarray:
    u = r / c
    w = (1.0 - u * u) ** 2
    w[np.abs(u) >= 1.0] = 0.0
    return w


def robust_point_to_plane(src: np.ndarray, tree, tgt: np.ndarray, tgt_normals: np.ndarray,
                          init: np.ndarray, *, max_dist: float, c_min: float,
                          max_iter: int = 30, rtol: float = 1e-7, degenerate_rel: float = 1e-3,
                          estimate_scale: bool = False, length: float | None = None,
                          mad_factor: float = 4.685) -> ICPResult:
    """Robust point-to-plane Gauss-Newton ICP (Tukey kernel), float64, vectorized.

    Parameters
    ----------
    src : (n, 3) float
        Source points (centred).
    tree : scipy.spatial.cKDTree
        Tree of ``tgt``.
    tgt, tgt_normals : (m, 3) float
        Target points (centred) and unit normals.
    init : (4, 4) float
        Initial transform.
    max_dist : float
        Correspondences farther than this (mm) are ignored.
    c_min : float
        Lower bound of the Tukey width (mm), e.g. the target's sampling spacing.
    degenerate_rel : float
        Eigenvalues of the normalised Hessian below ``degenerate_rel * max`` are degenerate.
    estimate_scale : bool
        Also estimate an isotropic scale (7 parameters).
    length : float, optional
        Length making rotations commensurate with translations (default: RMS radius of src).
    """
    T = np.array(init, dtype=np.float64)
    L = float(length) if length else float(np.sqrt(np.mean(np.sum(src**2, 1)))) or 1.0
    npar = 7 if estimate_scale else 6
    hist: list[float] = []
    converged = False
    it = 0
    evals = np.ones(6)
    evecs = np.eye(6)
    degen = np.zeros(0, dtype=np.int64)
    rmse = np.inf
    scale_free = False
    for it in range(1, max_iter + 1):
        X = src @ T[:3, :3].T + T[:3, 3]
        d, idx = tree.query(X, distance_upper_bound=max_dist, workers=-1)
        ok = np.isfinite(d)
        if ok.sum() < npar + 1:
            break
        r, w, J, c = _tukey_rows(X[ok], tgt[idx[ok]], tgt_normals[idx[ok]], L, estimate_scale,
                                 c_min, max_dist, mad_factor)
        Jw = J * w[:, None]
        H = Jw.T @ J
        g = Jw.T @ r
        sw = float(w.sum())
        rmse = float(np.sqrt(np.sum(w * r * r) / max(sw, 1e-300)))
        hist.append(rmse)
        delta, evals, evecs, degen, free = _subspace_step(H, g, npar, degenerate_rel)
        if npar == 7:
            scale_free = free
        w_rot = delta[:3] / L
        dT = np.eye(4)
        sc = 1.0 + (delta[6] / L if estimate_scale else 0.0)
        dT[:3, :3] = sc * rotvec_to_matrix(w_rot)
        dT[:3, 3] = delta[3:6]
        T = dT @ T
        step = max(float(np.linalg.norm(w_rot)) * L, float(np.linalg.norm(delta[3:6])))
        if step < rtol * L or (len(hist) > 1 and abs(hist[-2] - hist[-1]) <= rtol * max(hist[-1], 1e-300)
                               and step < 1e-3 * c):
            converged = True
            break
    scale = float(np.cbrt(np.linalg.det(T[:3, :3])))
    if scale_free:
        scale = float("nan")
    return ICPResult(matrix=T, scale=scale, iterations=it, converged=converged, rmse=rmse,
                     hessian_eigenvalues=evals, hessian_eigenvectors=evecs, degenerate=degen,
                     length=L, history=hist)


def _tukey_rows(Xo, Q, n, L: float, estimate_scale: bool, c_min: float, max_dist: float,
                mad_factor: float):
    """Point-to-plane residuals of the matched points, their Tukey weights (width from the
    MAD, clipped to ``[c_min, max_dist]``), the Jacobian rows and the width."""
    r = np.einsum("ij,ij->i", Xo - Q, n)
    mad = 1.4826 * np.median(np.abs(r - np.median(r)))
    c = float(np.clip(mad_factor * mad, c_min, max_dist))
    w = _tukey(r, c)
    J = np.empty((len(r), 7 if estimate_scale else 6))
    J[:, :3] = np.cross(Xo, n) / L
    J[:, 3:6] = n
    if estimate_scale:
        J[:, 6] = np.einsum("ij,ij->i", Xo, n) / L
    return r, w, J, c


def _subspace_step(H, g, npar: int, degenerate_rel: float):
    """Gauss-Newton step solved only in the well-conditioned subspace of ``H`` (of all
    parameters when scaling), the normalised eigenpairs of the 6x6 rigid block, its
    degenerate directions, and whether the scale is left free (7 parameters)."""
    H6 = H[:6, :6]
    evH, VH = np.linalg.eigh(H6)
    evals = evH / max(evH[-1], 1e-300)
    degen = np.flatnonzero(evals < degenerate_rel)
    evA, VA = (evH, VH) if npar == 6 else np.linalg.eigh(H)
    good = evA >= degenerate_rel * evA[-1]
    B = VA[:, good]
    delta = -(B @ ((B.T @ g) / evA[good]))
    free = False
    if npar == 7:
        bad = VA[:, ~good]
        free = bool(bad.size and np.max(np.abs(bad[6])) > 0.1)
    return delta, evals, VH, degen, free


@dataclass
class SurfaceICPResult:
    """Result of :func:`point_to_surface_icp`.

    Attributes
    ----------
    rotation : (3, 3) float
    translation : (3,) float
        The pose ``p -> rotation @ p + translation`` of the source points.
    iterations : int
    converged : bool
        The last Gauss-Newton step was below ``step_rtol * length``.
    """

    rotation: np.ndarray
    translation: np.ndarray
    iterations: int
    converged: bool


def point_to_surface_icp(points: np.ndarray, closest, *, length: float, iterations: int = 50,
                         point_weight: float = 0.01, step_rtol: float | None = None) -> SurfaceICPResult:
    """Point-to-plane Gauss-Newton ICP against an exact closest-point function, from the identity.

    Each iteration linearises the rigid motion (rotation vector ``w``, translation ``t``)
    and solves in the least-squares sense the point-to-plane rows
    ``(p x n) . w + n . t = (q - p) . n`` (Chen & Medioni 1992) together with
    ``point_weight`` times the point-to-point rows ``w x p + t = q - p`` (Besl & McKay 1992),
    which hold the directions a symmetric surface leaves free (sliding, spinning) in
    check. Unlike :func:`robust_point_to_plane` there is no robust kernel and no
    correspondence cut-off: it is meant for two shapes already close (two solves of one
    corner on different meshes), with exact closest points on the target surface.

    Parameters
    ----------
    points : (n, 3) float
        Source points; centre them first (the rotation is about the origin).
    closest : callable
        ``closest(X) -> (Q, N)``: closest points ``(n, 3)`` on the target surface and the
        target's unit normals there ``(n, 3)``.
    length : float
        Model size (mm): the loop stops when ``|w| length + |t| < step_rtol length``.
    iterations : int
        Most Gauss-Newton steps.
    point_weight : float
        Weight of the point-to-point rows relative to the point-to-plane rows.
    step_rtol : float, optional
        Default :attr:`wovenscan.tolerances.Tolerances.icp_step_rtol`.
    """
    from ..primitives import rotvec_to_matrix
    from ..tolerances import TOL

    step_rtol = TOL.icp_step_rtol if step_rtol is None else float(step_rtol)

    P = np.asarray(points, dtype=np.float64)
    m = len(P)
    R, t = np.eye(3), np.zeros(3)
    eye = np.broadcast_to(np.eye(3), (m, 3, 3))
    it, converged = 0, False
    for it in range(1, iterations + 1):
        Pt = P @ R.T + t
        Q, n = closest(Pt)
        r = Q - Pt
        A_pl = np.hstack([np.cross(Pt, n), n])
        b_pl = np.einsum("ij,ij->i", r, n)
        # point-to-point rows: omega x p + t = r  ->  [-[p]_x, I] x = r
        px = np.zeros((m, 3, 3))
        px[:, 0, 1], px[:, 0, 2] = Pt[:, 2], -Pt[:, 1]
        px[:, 1, 0], px[:, 1, 2] = -Pt[:, 2], Pt[:, 0]
        px[:, 2, 0], px[:, 2, 1] = Pt[:, 1], -Pt[:, 0]
        A_pt = np.concatenate([px, eye], axis=2).reshape(-1, 6)
        A = np.vstack([A_pl, point_weight * A_pt])
        b = np.concatenate([b_pl, point_weight * r.reshape(-1)])
        x, *_ = np.linalg.lstsq(A, b, rcond=None)
        dR = rotvec_to_matrix(x[:3])
        R, t = dR @ R, dR @ t + x[3:]
        if np.linalg.norm(x[:3]) * length + np.linalg.norm(x[3:]) < step_rtol * length:
            converged = True
            break
    return SurfaceICPResult(rotation=R, translation=t, iterations=it, converged=converged)


def describe_degenerate(res: ICPResult, frame: np.ndarray | None = None) -> list[dict]:
    """Human-readable degenerate directions: kind, unit axis (target frame), eigenvalue."""
    out = []
    for i in res.degenerate:
        v = res.hessian_eigenvectors[:, i]
        rot, tr = v[:3], v[3:]
        nr, nt = float(np.linalg.norm(rot)), float(np.linalg.norm(tr))
        kind = "rotation" if nr > 0.9 else "translation" if nt > 0.9 else "mixed"
        axis = rot / nr if nr >= nt else tr / nt
        if frame is not None:
            axis = frame @ axis
        out.append({"kind": kind, "axis": axis.tolist(), "eigenvalue_rel": float(res.hessian_eigenvalues[i]),
                    "rotation_part": rot.tolist(), "translation_part": tr.tolist()})
    return out


def resolve_degenerate(src: np.ndarray, tree, tgt: np.ndarray, res: ICPResult, *, max_dist: float,
                       fit_dist: float, max_iter: int = 30, min_drop: float = 0.005):
    """Move along point-to-plane-degenerate directions by point-to-point alignment.

    Sliding a surface along itself (a cone about its axis, a sheet in its plane) leaves
    point-to-plane residuals unchanged, but a scan whose outline matches the reference's
    outline is still pinned by its boundary: points pushed past the reference's edge get
    a point-to-point residual. This Gauss-Newton loop moves only inside the degenerate
    subspace of ``res`` using point-to-point residuals (Tukey, width ``max_dist``), then
    checks each direction: it is *resolved* when stepping ``3 x fit_dist`` (or the
    matching angle) to either side loses at least ``min_drop`` of the fitness (fraction of
    points within ``fit_dist``). Unresolved directions are reset to ``res.matrix``.

    Returns
    -------
    matrix : (4, 4) float
    resolved : (k,) bool
        Per degenerate direction (order of ``res.degenerate``).
    bound : (k,) float
        Smallest tested step (in the scaled units: mm, or mm of arc at the length ``L``)
        that still costs ``min_drop`` of fitness on both sides: a conservative bound of
        what the outline pins down (``inf`` where unresolved).
    iterations : int
    """
    T0 = res.matrix
    L = res.length
    Bd = res.hessian_eigenvectors[:, res.degenerate]
    k = Bd.shape[1]
    if k == 0:
        return T0, np.zeros(0, bool), np.zeros(0), 0
    T, it = _slide(src, tree, tgt, T0, Bd, L, max_dist, fit_dist, max_iter)
    resolved, uncertainty = _pinned(src, tree, T, Bd, L, fit_dist, min_drop)
    if not resolved.all():
        # undo the motion along unresolved directions: project the total motion
        Tr = T @ np.linalg.inv(T0)
        th = np.concatenate([_log_rot(Tr[:3, :3]) * L, Tr[:3, 3]])
        a_tot = Bd.T @ th
        a_tot[~resolved] = 0.0
        T = _move(T0, a_tot, Bd, L)
    return T, resolved, uncertainty, it


def _move(T, a, Bd, L):
    """``T`` moved by ``a`` along the degenerate directions ``Bd`` (rotations scaled by L)."""
    th = Bd @ a
    dT = np.eye(4)
    dT[:3, :3] = rotvec_to_matrix(th[:3] / L)
    dT[:3, 3] = th[3:]
    return dT @ T


def _fitness(T, src, tree, fit_dist):
    """Fraction of the posed source points within ``fit_dist`` of the target."""
    d, _ = tree.query(src @ T[:3, :3].T + T[:3, 3], distance_upper_bound=fit_dist, workers=-1)
    return float(np.isfinite(d).mean())


def _objective(T, src, tree, max_dist):
    """Mean squared point-to-point distance, capped at ``max_dist``."""
    d, _ = tree.query(src @ T[:3, :3].T + T[:3, 3], distance_upper_bound=max_dist, workers=-1)
    d = np.where(np.isfinite(d), d, max_dist)
    return float(np.mean(d * d))


def _slide(src, tree, tgt, T0, Bd, L, max_dist, fit_dist, max_iter):
    """Point-to-point Gauss-Newton inside the degenerate subspace, with a line search."""
    k = Bd.shape[1]
    T = T0
    f_cur = _objective(T, src, tree, max_dist)
    it = 0
    for it in range(1, max_iter + 1):
        X = src @ T[:3, :3].T + T[:3, 3]
        d, idx = tree.query(X, distance_upper_bound=max_dist, workers=-1)
        ok = np.isfinite(d)
        if ok.sum() < 10:
            break
        Xo = X[ok]
        e = Xo - tgt[idx[ok]]
        # JB[i, :, j] = d e_i / d a_j = (b_rot_j x X_i) / L + b_tr_j
        JB = np.stack([np.cross(Bd[:3, j], Xo) / L + Bd[3:, j] for j in range(k)], axis=2)
        A = np.einsum("iaj,iak->jk", JB, JB)
        b = np.einsum("iaj,ia->j", JB, e)
        a = -np.linalg.solve(A + 1e-12 * np.trace(A) * np.eye(k), b)
        # point-to-point steps are far too short where only the outline pulls: line search
        best_s, best_f = 0.0, f_cur
        for sc in (0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 64.0, 128.0, 256.0):
            f_try = _objective(_move(T, sc * a, Bd, L), src, tree, max_dist)
            if f_try < best_f:
                best_s, best_f = sc, f_try
            elif sc >= 1.0 and f_try > best_f:
                break
        if best_s == 0.0:
            break
        T = _move(T, best_s * a, Bd, L)
        f_cur = best_f
        if np.linalg.norm(best_s * a) < 1e-4 * fit_dist:
            break
    return T, it


def _pinned(src, tree, T, Bd, L, fit_dist, min_drop):
    """Per degenerate direction: whether stepping to either side loses ``min_drop`` of the
    fitness, and the smallest such step tried (``inf`` where none)."""
    k = Bd.shape[1]
    f0 = _fitness(T, src, tree, fit_dist)
    resolved = np.zeros(k, bool)
    uncertainty = np.full(k, np.inf)
    for j in range(k):
        e_j = np.zeros(k)
        e_j[j] = 1.0
        step = 3.0 * fit_dist
        while step > fit_dist / 64:
            drops = [f0 - _fitness(_move(T, s * step * e_j, Bd, L), src, tree, fit_dist) for s in (1.0, -1.0)]
            if min(drops) < min_drop:
                break
            resolved[j] = True
            uncertainty[j] = step
            step /= 2.0
    return resolved, uncertainty


def _log_rot(R: np.ndarray) -> np.ndarray:
    """Rotation vector of a rotation matrix."""
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    th = np.arccos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-9:
        return v / 2.0
    return v * th / (2.0 * np.sin(th))
