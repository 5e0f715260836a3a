"""Shape measures of solved corners (sector angle, global Gaussian curvature, height/width, waves)."""

from __future__ import annotations

import numpy as np


# ================================================================== shape measures
def vertex_normals(x, faces):
    cr = np.cross(x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]])
    nrm = np.zeros_like(x)
    for c in range(3):
        np.add.at(nrm, faces[:, c], cr)
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    return nrm / np.where(ln > 0, ln, 1.0)


def centre_angle_sum(x, faces, centre) -> float:
    """Sum (deg) of the 3D corner angles of the faces at ``centre`` (the sector angle
    of the solved shape; 360 minus it is the concentrated angle defect)."""
    f = faces[(faces == centre).any(1)]
    k = np.argmax(f == centre, axis=1)
    a = x[f[np.arange(len(f)), k]]
    b = x[f[np.arange(len(f)), (k + 1) % 3]]
    c = x[f[np.arange(len(f)), (k + 2) % 3]]
    u, w = b - a, c - a
    cosang = np.einsum("ij,ij->i", u, w) / (np.linalg.norm(u, axis=1) * np.linalg.norm(w, axis=1))
    return float(np.degrees(np.arccos(np.clip(cosang, -1, 1))).sum())


def corner_axis(sheet, x) -> np.ndarray:
    """Axis of a corner: centre -> centroid of the far patch corners (cones, n < 4), else
    the centre's vertex normal (flat and saddle-like corners)."""
    n = int(sheet.meta["n"])
    c = x[sheet.centre]
    if n < 4:
        far = np.asarray(sheet.meta["patch_far_corners"])
        d = x[far].mean(0) - c
    else:
        d = vertex_normals(x, sheet.faces)[sheet.centre]
    return d / np.linalg.norm(d)


def local_frame(axis):
    a = np.asarray(axis, float)
    t = np.eye(3)[np.argmin(np.abs(a))]
    e1 = np.cross(a, t)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    return e1, e2, a


def quadric_gaussian_curvature(x, centre, axis, radius) -> float:
    """Gaussian curvature of the least-squares quadric z = a x^2 + b xy + c y^2 + d x +
    e y + f fitted to the vertices within ``radius`` of ``centre`` (the centre vertex
    itself excluded), z along ``axis``: K = (4ac - b^2)/(1 + d^2 + e^2)^2 at the origin.
    A smoothed, finite-patch reading of the curvature *away from* the singular centre."""
    e1, e2, a = local_frame(axis)
    r = x - x[centre]
    dist = np.linalg.norm(r, axis=1)
    sel = (dist > 1e-9) & (dist <= radius)
    p, q, z = r[sel] @ e1, r[sel] @ e2, r[sel] @ a
    A = np.stack([p * p, p * q, q * q, p, q, np.ones_like(p)], axis=1)
    co, *_ = np.linalg.lstsq(A, z, rcond=None)
    aa, bb, cc, dd, ee, _ = co
    return float((4 * aa * cc - bb * bb) / (1 + dd * dd + ee * ee) ** 2)


def height_width(x, axis):
    """(height along ``axis``, width = largest in-plane extent (principal axes))."""
    e1, e2, a = local_frame(axis)
    hgt = float(np.ptp(x @ a))
    P = np.stack([x @ e1, x @ e2], axis=1)
    P = P - P.mean(0)
    _, _, vt = np.linalg.svd(P, full_matrices=False)
    w = float(max(np.ptp(P @ vt[0]), np.ptp(P @ vt[1])))
    return hgt, w


def wave_number(sheet, x, axis, kmax: int = 5) -> tuple[int, float]:
    """Number of waves of the height around the centre: dominant Fourier mode k of the
    height along ``axis`` versus azimuth, for vertices at development radius
    0.4..0.8 L-bar. Returns (k, dominance = |c_k| / sum |c_j|)."""
    r_dev = np.asarray(sheet.meta["vertex_r"])
    L = float(sheet.lbar)
    sel = (r_dev > 0.4 * L) & (r_dev < 0.8 * L)
    e1, e2, a = local_frame(axis)
    rr = x[sel] - x[sheet.centre]
    z = rr @ a
    z = z - z.mean()
    phi = np.arctan2(rr @ e2, rr @ e1)
    amps = np.array([abs(np.mean(z * np.exp(-1j * k * phi))) for k in range(1, kmax + 1)])
    k = int(np.argmax(amps)) + 1
    return k, float(amps[k - 1] / max(amps.sum(), 1e-300))


