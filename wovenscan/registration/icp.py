"""Robust point-to-plane ICP in float64 (vectorized Gauss-Newton) and its Hessian.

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
    for it in range(1, max_iter + 1):
        X = src @ T[:3, :3].T + T[:3, 3]
        d, idx = tree.query(X, distance_upper_bound=max_dist, workers=-1)
        ok = np.isfinite(d)
        if ok.sum() < npar + 1:
            break
        Xo = X[ok]
        n = tgt_normals[idx[ok]]
        r = np.einsum("ij,ij->i", Xo - tgt[idx[ok]], n)
        mad = 1.4826 * np.median(np.abs(r - np.median(r)))
        c = float(np.clip(mad_factor * mad, c_min, max_dist))
        w = _tukey(r, c)
        J = np.empty((len(r), npar))
        J[:, :3] = np.cross(Xo, n) / L
        J[:, 3:6] = n
        if estimate_scale:
            J[:, 6] = np.einsum("ij,ij->i", Xo, n) / L
        Jw = J * w[:, None]
        H = Jw.T @ J
        g = Jw.T @ r
        sw = float(w.sum())
        rmse = float(np.sqrt(np.sum(w * r * r) / max(sw, 1e-300)))
        hist.append(rmse)
        H6 = H[:6, :6]
        evH, VH = np.linalg.eigh(H6)
        evals = evH / max(evH[-1], 1e-300)
        evecs = VH
        good = evals >= degenerate_rel
        degen = np.flatnonzero(~good)
        # solve only in the well-conditioned subspace of the rigid part
        B = VH[:, good]
        if estimate_scale:
            B = np.block([[B, np.zeros((6, 1))], [np.zeros((1, B.shape[1])), np.ones((1, 1))]])
        Hr = B.T @ H @ B
        delta = -(B @ np.linalg.solve(Hr, B.T @ g))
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
    return ICPResult(matrix=T, scale=scale, iterations=it, converged=converged, rmse=rmse,
                     hessian_eigenvalues=evals, hessian_eigenvectors=evecs, degenerate=degen,
                     length=L, history=hist)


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
