"""Damage measure P_norm and |H|^5% along a loading history.

``P_norm = | |H|^5%_unloaded - |H|^5%_initial | / |H|^5%_initial`` (DESIGN.md), with both
curvatures estimated by the same method and the same neighbourhood radius, over the
region the two (registered) scans share. When ``|H|^5%_initial`` is below
``TOL.pnorm_min_rel_initial * |H|_yield`` (e.g. a flat Bi4) the ratio means nothing:
:func:`damage` raises :class:`~wovenscan.errors.CurvatureError`, or with
``on_flat="flag"`` returns a result flagged ``meaningful=False``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from ..errors import CurvatureError, InputError
from ..tolerances import TOL
from ..validation import check_choice
from .estimators import estimate_curvature
from .metrics import MYLAR, CurvatureMetrics, curvature_metrics


@dataclass(frozen=True)
class DamageResult:
    """P_norm between an initial and an after-unloading scan.

    Attributes
    ----------
    p_norm : float
    p_norm_std : float
        Propagated from the bootstrap standard deviations of both |H|^5%.
    h_abs_top5_initial, h_abs_top5_unloaded : float
    h_yield : float
    meaningful : bool
        False when |H|^5%_initial is too close to zero (see ``flags``).
    flags : list of str
    radius_mm : float
        The radius used on both scans.
    method : str
    matrix : (4, 4) list
        ``T_initial_from_unloaded`` applied to the unloaded scan.
    overlap_initial, overlap_unloaded : float
        Fraction of each scan's nodes within the overlap used.
    initial, unloaded : CurvatureMetrics
    registration : dict or None
        Registration diagnostics (rmse, fitness, ...) when it was run here.
    """

    p_norm: float
    p_norm_std: float
    h_abs_top5_initial: float
    h_abs_top5_unloaded: float
    h_yield: float
    meaningful: bool
    flags: list
    radius_mm: float
    method: str
    matrix: list
    overlap_initial: float
    overlap_unloaded: float
    initial: CurvatureMetrics
    unloaded: CurvatureMetrics
    registration: dict | None = None
    curvature_initial: object = field(default=None, repr=False, compare=False)
    curvature_unloaded: object = field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        return {
            "p_norm": self.p_norm, "p_norm_std": self.p_norm_std,
            "h_abs_top5_initial": self.h_abs_top5_initial,
            "h_abs_top5_unloaded": self.h_abs_top5_unloaded, "h_yield": self.h_yield,
            "meaningful": self.meaningful, "flags": list(self.flags), "radius_mm": self.radius_mm,
            "method": self.method, "matrix": self.matrix,
            "overlap_initial": self.overlap_initial, "overlap_unloaded": self.overlap_unloaded,
            "initial": self.initial.to_dict(), "unloaded": self.unloaded.to_dict(),
            "registration": self.registration,
            "units": {"h_abs_top5_initial": "1/mm", "h_abs_top5_unloaded": "1/mm", "h_yield": "1/mm",
                      "radius_mm": "mm", "p_norm": "1"},
        }


#: prefix of the flag "P_norm indistinguishable from zero" (a finding, not a fault:
#: reported beside P_norm, logged at info level, never a warning)
NOT_SIGNIFICANT = "not_significant: "


def p_norm_from_metrics(initial: CurvatureMetrics, unloaded: CurvatureMetrics, *,
                        min_rel_initial: float | None = None, on_flat: str = "raise"):
    """``(p_norm, p_norm_std, meaningful, flags)`` from two metrics objects.

    Flags: ``"initial_near_zero: ..."`` (P_norm meaningless; with ``on_flat="flag"``)
    and ``NOT_SIGNIFICANT + ...`` when P_norm is below twice its standard uncertainty.
    """
    check_choice(on_flat, ("raise", "flag"), "on_flat")
    rel = TOL.pnorm_min_rel_initial if min_rel_initial is None else float(min_rel_initial)
    hi, hu = initial.h_abs_top5_mean, unloaded.h_abs_top5_mean
    hy = initial.h_yield
    flags = []
    meaningful = True
    if not (hi > rel * hy):
        msg = (f"|H|^5%_initial = {hi:.4g} 1/mm is below {rel:g} x |H|_yield "
               f"({rel * hy:.4g} 1/mm): the initial surface is nearly flat, so P_norm "
               f"(a ratio to it) is meaningless")
        if on_flat == "raise":
            raise CurvatureError(msg)
        flags.append("initial_near_zero: " + msg)
        meaningful = False
    if hi > 0:
        p = abs(hu - hi) / hi
        # d p / d hu = sign / hi ; d p / d hi = -hu / hi^2 * sign
        si, su = initial.h_abs_top5_std, unloaded.h_abs_top5_std
        pstd = math.sqrt((su / hi) ** 2 + (hu * si / hi**2) ** 2) if np.isfinite(si + su) else float("nan")
    else:
        p, pstd = float("inf"), float("nan")
    if np.isfinite(p) and np.isfinite(pstd) and p < 2 * pstd:
        flags.append(f"{NOT_SIGNIFICANT}P_norm = {p:.3g} is below twice its standard uncertainty "
                     f"(2 x {pstd:.3g} = {2 * pstd:.3g}): the after-unloading |H|^5% does not "
                     f"differ measurably from the initial one")
    return float(p), float(pstd), meaningful, flags


def _overlap_mask(a: np.ndarray, b: np.ndarray, dmax: float) -> np.ndarray:
    d, _ = cKDTree(b).query(a, k=1, distance_upper_bound=dmax)
    return np.isfinite(d)


def damage(initial, unloaded, *, radius: float | None = None, method: str = "quadric",
           matrix=None, register: bool = False, registration_config=None,
           overlap: bool = True, overlap_distance: float | None = None,
           E: float = MYLAR["E"], thickness: float = MYLAR["thickness"],
           sigma_y: float = MYLAR["sigma_y"], woven: bool = True, h_yield: float | None = None,
           min_rel_initial: float | None = None, on_flat: str = "raise", seed: int = 0,
           **estimator_options) -> DamageResult:
    """P_norm between an initial and an after-unloading scan.

    Parameters
    ----------
    initial, unloaded : Scan (or (points, faces) / (n, 3) array)
        Surfaces in mm.
    radius : float, optional
        Neighbourhood radius (mm) used on *both* scans; default: chosen automatically
        on the initial scan and reused for the unloaded one.
    method : {"quadric", "cotan"}
    matrix : (4, 4) array_like, optional
        ``T_initial_from_unloaded``: applied to the unloaded scan (already registered
        inputs need none).
    register : bool
        Register the unloaded scan to the initial one with
        :func:`wovenscan.registration.register` (ignored when ``matrix`` is given).
    overlap : bool
        Compare only the region both scans cover: nodes within ``overlap_distance`` of
        the other scan.
    overlap_distance : float, optional
        mm; default the larger of 3 x the sampling spacing and 5% of the initial scan's
        bounding-box diagonal (residual deformation after unloading stays inside).
    E, thickness, sigma_y, woven, h_yield :
        Yield threshold, see :func:`~wovenscan.curvature.curvature_metrics`.
    min_rel_initial : float, optional
        Default ``TOL.pnorm_min_rel_initial``.
    on_flat : {"raise", "flag"}
        What to do when |H|^5%_initial is too close to zero.
    **estimator_options
        Passed to :func:`~wovenscan.curvature.estimate_curvature`.

    Returns
    -------
    DamageResult
    """
    from .estimators import _unpack_surface

    check_choice(on_flat, ("raise", "flag"), "on_flat")
    T, reg_info = _unloaded_pose(initial, unloaded, matrix, register, registration_config)
    pi, fi, ni, _ = _unpack_surface(initial)
    pu, fu, nu, _ = _unpack_surface(unloaded)
    pu = pu @ T[:3, :3].T + T[:3, 3]
    if nu is not None:
        nu = nu @ T[:3, :3].T
    ci = estimate_curvature((pi, fi) if fi is not None else pi, method=method, radius=radius,
                            normals=ni, seed=seed, **estimator_options)
    r = ci.radius_mm if method == "quadric" else None
    cu = estimate_curvature((pu, fu) if fu is not None else pu, method=method, radius=r,
                            normals=nu, seed=seed, **estimator_options)
    mi = mu = None
    if overlap:
        mi, mu = _overlap_masks(pi, pu, ci, cu, overlap_distance)
    kw = dict(E=E, thickness=thickness, sigma_y=sigma_y, woven=woven, h_yield=h_yield, seed=seed)
    m_i = curvature_metrics(ci, mask=mi, exclude_boundary=(method == "cotan"), **kw)
    m_u = curvature_metrics(cu, mask=mu, exclude_boundary=(method == "cotan"), **kw)
    p, pstd, meaningful, flags = p_norm_from_metrics(m_i, m_u, min_rel_initial=min_rel_initial,
                                                     on_flat=on_flat)
    return DamageResult(
        p_norm=p, p_norm_std=pstd, h_abs_top5_initial=m_i.h_abs_top5_mean,
        h_abs_top5_unloaded=m_u.h_abs_top5_mean, h_yield=m_i.h_yield, meaningful=meaningful,
        flags=flags, radius_mm=float(ci.radius_mm), method=method, matrix=T.tolist(),
        overlap_initial=float(1.0 if mi is None else mi.mean()),
        overlap_unloaded=float(1.0 if mu is None else mu.mean()),
        initial=m_i, unloaded=m_u, registration=reg_info, curvature_initial=ci, curvature_unloaded=cu)


def _unloaded_pose(initial, unloaded, matrix, register: bool, registration_config):
    """``T_initial_from_unloaded`` (given, registered, or the identity) and the
    registration's diagnostics (None unless registered)."""
    reg_info = None
    T = np.eye(4)
    if matrix is not None:
        T = np.asarray(matrix, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise InputError(f"matrix: expected a finite 4x4 matrix, got shape {T.shape}")
    elif register:
        from ..registration import register as _register

        res = _register(unloaded, initial, registration_config)
        T = np.asarray(res.matrix, dtype=np.float64)
        reg_info = {k: getattr(res, k) for k in ("rmse", "fitness", "iterations", "converged")
                    if hasattr(res, k)}
    return T, reg_info


def _overlap_masks(pi, pu, ci, cu, overlap_distance):
    """Nodes of each scan within the overlap distance of the other; refused if either is empty."""
    if overlap_distance is None:
        diag = float(np.linalg.norm(pi.max(0) - pi.min(0)))
        dmax = max(3.0 * max(ci.spacing_mm, cu.spacing_mm), 0.05 * diag)
    else:
        dmax = float(overlap_distance)
    mi = _overlap_mask(pi, pu, dmax)
    mu = _overlap_mask(pu, pi, dmax)
    if not mi.any() or not mu.any():
        raise CurvatureError("damage: the initial and unloaded scans do not overlap "
                             f"(no node within {dmax:.3g} mm of the other); register them first")
    return mi, mu


@dataclass(frozen=True)
class HistoryResult:
    """|H|^5% along a loading history.

    Attributes
    ----------
    displacement : (k,) float
        Δ per scan (mm); the after-unloading scan carries its own Δ (often 0).
    states : list of str
        "initial", "loaded" or "unloaded" per scan.
    h_abs_top5 : (k,) float
    h_abs_top5_std : (k,) float
    area_fraction_above_yield : (k,) float
    h_yield : float
    radius_mm : float
    p_norm : float or None
        When the history has an initial and an unloaded scan.
    labels : list of str
    """

    displacement: np.ndarray
    states: list
    h_abs_top5: np.ndarray
    h_abs_top5_std: np.ndarray
    area_fraction_above_yield: np.ndarray
    h_yield: float
    radius_mm: float
    p_norm: float | None
    labels: list

    def to_dict(self) -> dict:
        return {"displacement": self.displacement.tolist(), "states": list(self.states),
                "h_abs_top5": self.h_abs_top5.tolist(), "h_abs_top5_std": self.h_abs_top5_std.tolist(),
                "area_fraction_above_yield": self.area_fraction_above_yield.tolist(),
                "h_yield": self.h_yield, "radius_mm": self.radius_mm, "p_norm": self.p_norm,
                "labels": list(self.labels)}


def loading_history(scans, *, radius: float | None = None, method: str = "quadric",
                    E: float = MYLAR["E"], thickness: float = MYLAR["thickness"],
                    sigma_y: float = MYLAR["sigma_y"], woven: bool = True, seed: int = 0,
                    **estimator_options) -> HistoryResult:
    """|H|^5% for each scan of a loading history, all with one radius.

    Parameters
    ----------
    scans : sequence of (state, displacement, surface) or (state, displacement, surface, label)
        ``state`` in {"initial", "loaded", "unloaded"}; the radius (if not given) is
        chosen on the first "initial" scan (or the first scan).
    """
    items = list(scans)
    if not items:
        raise InputError("scans: empty loading history")
    parsed = []
    for k, it in enumerate(items):
        if len(it) not in (3, 4):
            raise InputError(f"scans[{k}]: expected (state, displacement, surface[, label])")
        state = check_choice(str(it[0]), ("initial", "loaded", "unloaded"), f"scans[{k}].state")
        disp = float("nan") if it[1] is None else float(it[1])
        label = it[3] if len(it) == 4 else f"{state} {disp:g} mm"
        parsed.append((state, disp, it[2], str(label)))
    first = next((i for i, p in enumerate(parsed) if p[0] == "initial"), 0)
    results = [None] * len(parsed)
    results[first] = estimate_curvature(parsed[first][2], method=method, radius=radius, seed=seed,
                                        **estimator_options)
    r = results[first].radius_mm if method == "quadric" else None
    for i, p in enumerate(parsed):
        if results[i] is None:
            results[i] = estimate_curvature(p[2], method=method, radius=r, seed=seed, **estimator_options)
    mets = [curvature_metrics(c, E=E, thickness=thickness, sigma_y=sigma_y, woven=woven, seed=seed,
                              exclude_boundary=(method == "cotan")) for c in results]
    pn = None
    ui = [i for i, p in enumerate(parsed) if p[0] == "unloaded"]
    if parsed[first][0] == "initial" and ui:
        pn, _, ok, _ = p_norm_from_metrics(mets[first], mets[ui[-1]], on_flat="flag")
        pn = pn if ok else None
    return HistoryResult(
        displacement=np.array([p[1] for p in parsed]), states=[p[0] for p in parsed],
        h_abs_top5=np.array([m.h_abs_top5_mean for m in mets]),
        h_abs_top5_std=np.array([m.h_abs_top5_std for m in mets]),
        area_fraction_above_yield=np.array([m.area_fraction_above_yield for m in mets]),
        h_yield=mets[0].h_yield, radius_mm=float(results[first].radius_mm), p_norm=pn,
        labels=[p[3] for p in parsed])


def plot_history(history: HistoryResult, path, *, title: str = "", compare=None):
    """Plot |H|^5% against Δ like the paper's Fig. 2d (PNG, written atomically).

    Loaded states are joined by a line in loading order; the initial and after-unloading
    values are marked, the yield curvature drawn as a dashed line, error bars are the
    bootstrap standard deviations. ``compare`` may be a second :class:`HistoryResult`
    (e.g. the continuous counterpart) drawn in another colour.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from ..files import atomic_path

    fig, ax = plt.subplots(figsize=(5.0, 3.6), dpi=150)
    for hist, colour, name in ((history, "tab:blue", "woven"), (compare, "tab:red", "continuous")):
        if hist is None:
            continue
        st = np.array(hist.states)
        x = np.where(np.isfinite(hist.displacement), hist.displacement, 0.0)
        y, e = hist.h_abs_top5, np.nan_to_num(hist.h_abs_top5_std)
        order = np.flatnonzero(st != "unloaded")
        ax.errorbar(x[order], y[order], yerr=e[order], color=colour, marker="o", ms=4,
                    capsize=2, label=f"{name} (loading)" if compare is not None else "loading")
        un = np.flatnonzero(st == "unloaded")
        if un.size:
            ax.errorbar(x[un], y[un], yerr=e[un], color=colour, marker="s", mfc="white", ls="none",
                        capsize=2, label="after unloading")
        if hist.p_norm is not None:
            ax.annotate(f"P_norm = {hist.p_norm:.2f}", xy=(0.02, 0.92 if hist is history else 0.84),
                        xycoords="axes fraction", color=colour, fontsize=8)
    ax.axhline(history.h_yield, color="k", ls="--", lw=0.8, label="|H|_yield")
    ax.set_xlabel("Δ [mm]")
    ax.set_ylabel("|H|$^{5\\%}$ [1/mm]")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return path
