"""Curvature metrics of one surface: yield threshold, area above it, |H|^5%, uncertainty.

Definitions (``DESIGN.md``):

- yield curvature: a sheet of bending thickness h bent to principal curvature k has
  surface strain k h / 2, so it yields at ``k_y = 2 sigma_y / (E h)``; for a singly
  curved sheet ``H = k / 2``, hence the default threshold ``|H|_yield = sigma_y / (E h)``
  with ``h = t`` for woven ribbons and ``h = 2 t`` for the continuous shell. The
  ``factor`` argument of :func:`yield_curvature` makes the choice configurable
  (``factor=2`` gives the principal-curvature threshold ``k_y``).
- ``|H|^5%``: the mean of the top 5% of nodal |H| values (``ceil(0.05 n)`` nodes).
  The area-weighted variant is the area-weighted mean |H| over the highest-|H| nodes
  that make up 5% of the surface area.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from ..errors import CurvatureError, InputError
from ..materials import MYLAR as _MYLAR, MYLAR_THICKNESS
from ..validation import check_positive

#: Mylar defaults (:mod:`wovenscan.materials`) as a mapping: E (MPa), nu, sigma_y (MPa),
#: ribbon thickness t (mm)
MYLAR = {"E": _MYLAR.E, "nu": _MYLAR.nu, "sigma_y": _MYLAR.sigma_y, "thickness": MYLAR_THICKNESS}

TOP_FRACTION = 0.05


def bending_thickness(t: float, *, woven: bool = True) -> float:
    """Bending thickness h for the yield threshold: ``t`` (woven) or ``2 t`` (continuous)."""
    t = check_positive(t, "thickness")
    return t if woven else 2.0 * t


def yield_curvature(E: float, sigma_y: float, h: float, *, factor: float = 1.0) -> float:
    """``|H|_yield = factor * sigma_y / (E h)`` in 1/mm (E, sigma_y in MPa, h in mm)."""
    E = check_positive(E, "E")
    sigma_y = check_positive(sigma_y, "sigma_y")
    h = check_positive(h, "thickness")
    factor = check_positive(factor, "factor")
    return factor * sigma_y / (E * h)


def top_mean(values: np.ndarray, fraction: float = TOP_FRACTION) -> float:
    """Mean of the top ``fraction`` of ``values`` (at least one value)."""
    v = np.asarray(values, dtype=np.float64)
    k = max(1, int(math.ceil(fraction * len(v))))
    return float(np.mean(np.partition(v, len(v) - k)[len(v) - k:]))


def top_mean_area(values: np.ndarray, area: np.ndarray, fraction: float = TOP_FRACTION) -> float:
    """Area-weighted mean of the highest values covering ``fraction`` of the total area."""
    v = np.asarray(values, dtype=np.float64)
    a = np.asarray(area, dtype=np.float64)
    order = np.argsort(v)[::-1]
    va, aa = v[order], a[order]
    target = fraction * aa.sum()
    cum = np.cumsum(aa)
    k = int(np.searchsorted(cum, target)) + 1
    w = aa[:k].copy()
    w[-1] -= cum[k - 1] - target  # the last node counts only with the area still needed
    w = np.maximum(w, 0)
    if w.sum() <= 0:
        return float(va[0])
    return float(np.dot(w, va[:k]) / w.sum())


@dataclass(frozen=True)
class CurvatureMetrics:
    """Scalar curvature metrics of one surface (1/mm unless stated).

    Attributes
    ----------
    h_abs_top5_mean : float
        |H|^5%: mean of the top 5% of nodal |H|.
    h_abs_top5_mean_area : float
        Area-weighted variant (top 5% of the area).
    h_abs_top5_std : float
        Standard uncertainty of |H|^5%: ``sqrt(bootstrap^2 + noise^2)`` of the two below
        (the bootstrap alone understates it: neighbouring nodes share their fits).
    h_abs_top5_boot_std : float
        Bootstrap standard deviation of |H|^5% (resampling nodes).
    h_abs_top5_ci95 : tuple of float
        Bootstrap 2.5% and 97.5% percentiles.
    h_abs_top5_noise_std : float
        Standard deviation of |H|^5% from the estimator's noise model (per-node H_std
        over the top nodes, counting one independent value per fit neighbourhood).
    h_abs_median, h_abs_mean_area : float
    h_yield : float
        The yield threshold used.
    area_fraction_above_yield, node_fraction_above_yield : float
    area_above_yield : float
        mm^2.
    n_nodes, n_used : int
        Nodes in the surface and nodes used (valid and, if excluded, not on the boundary).
    parameters : dict
        E, sigma_y, thickness, h, woven, factor, exclude_boundary, n_bootstrap, seed.
    """

    h_abs_top5_mean: float
    h_abs_top5_mean_area: float
    h_abs_top5_std: float
    h_abs_top5_boot_std: float
    h_abs_top5_ci95: tuple
    h_abs_top5_noise_std: float
    h_abs_median: float
    h_abs_mean_area: float
    h_yield: float
    area_fraction_above_yield: float
    node_fraction_above_yield: float
    area_above_yield: float
    n_nodes: int
    n_used: int
    parameters: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["h_abs_top5_ci95"] = list(self.h_abs_top5_ci95)
        return d


def curvature_metrics(result, *, E: float = MYLAR["E"], thickness: float = MYLAR["thickness"],
                      sigma_y: float = MYLAR["sigma_y"], woven: bool = True, h: float | None = None,
                      factor: float = 1.0, h_yield: float | None = None, mask=None,
                      exclude_boundary: bool = False, n_bootstrap: int = 200,
                      seed: int = 0) -> CurvatureMetrics:
    """Metrics of a :class:`~wovenscan.curvature.CurvatureResult`.

    Parameters
    ----------
    result : CurvatureResult
    E, sigma_y : float
        Young's modulus and yield stress (MPa). Defaults: Mylar (DESIGN.md).
    thickness : float
        Ribbon thickness t (mm); the bending thickness is ``t`` (woven) or ``2 t``.
    woven : bool
    h : float, optional
        Bending thickness (mm), overriding the woven/continuous rule.
    factor : float
        Multiplier of ``sigma_y / (E h)`` (see :func:`yield_curvature`).
    h_yield : float, optional
        Threshold (1/mm) given directly, overriding E, sigma_y, thickness.
    mask : (n,) bool, optional
        Nodes to include (e.g. the region overlapping another scan).
    exclude_boundary : bool
        Leave boundary nodes out (always for ``cotan``, where they are NaN).
    n_bootstrap : int
        Bootstrap resamples for the |H|^5% uncertainty (0 to skip).
    seed : int

    Returns
    -------
    CurvatureMetrics

    Raises
    ------
    CurvatureError
        When no node is usable.
    """
    n = result.n
    if h_yield is None:
        hb = bending_thickness(thickness, woven=woven) if h is None else check_positive(h, "h")
        h_yield = yield_curvature(E, sigma_y, hb, factor=factor)
    else:
        h_yield = check_positive(h_yield, "h_yield")
        hb = float("nan") if h is None else float(h)
    use = _usable_nodes(result, mask, exclude_boundary)
    v = result.h_abs[use]
    a = result.area[use]
    a = np.where(np.isfinite(a) & (a > 0), a, 0.0)
    if a.sum() <= 0:
        a = np.ones_like(v)
    top = top_mean(v)
    top_a = top_mean_area(v, a)
    above = v > h_yield
    std, ci = _bootstrap_top(v, n_bootstrap, seed)
    noise_std = _noise_top(result, use, v, a)
    parts = [x for x in (std, noise_std) if np.isfinite(x)]
    total = float(np.sqrt(sum(x * x for x in parts))) if parts else float("nan")
    return CurvatureMetrics(
        h_abs_top5_mean=top, h_abs_top5_mean_area=top_a, h_abs_top5_std=total,
        h_abs_top5_boot_std=std, h_abs_top5_ci95=ci,
        h_abs_top5_noise_std=noise_std, h_abs_median=float(np.median(v)),
        h_abs_mean_area=float(np.dot(a, v) / a.sum()), h_yield=float(h_yield),
        area_fraction_above_yield=float(a[above].sum() / a.sum()),
        node_fraction_above_yield=float(above.mean()), area_above_yield=float(a[above].sum()),
        n_nodes=int(n), n_used=int(use.sum()),
        parameters={"E": E, "sigma_y": sigma_y, "thickness": thickness, "h": hb, "woven": woven,
                    "factor": factor, "exclude_boundary": exclude_boundary,
                    "n_bootstrap": n_bootstrap, "seed": seed, "top_fraction": TOP_FRACTION})


def _usable_nodes(result, mask, exclude_boundary: bool) -> np.ndarray:
    """Nodes with a finite |H|, in ``mask``, off the boundary where asked; refused if none."""
    n = result.n
    use = np.isfinite(result.h_abs)
    if exclude_boundary:
        use &= ~result.boundary
    if mask is not None:
        m = np.asarray(mask, dtype=bool).reshape(-1)
        if m.shape[0] != n:
            raise InputError(f"mask: expected {n} values, got {m.shape[0]}")
        use &= m
    if not use.any():
        raise CurvatureError(f"curvature metrics: no usable node among {n} "
                             f"(all NaN, masked or on the boundary)")
    return use


def _bootstrap_top(v: np.ndarray, n_bootstrap: int, seed: int):
    """Bootstrap (over nodes) standard deviation and 95 % interval of the top-5 % mean."""
    std, ci = float("nan"), (float("nan"), float("nan"))
    if n_bootstrap and len(v) > 1:
        rng = np.random.default_rng(seed)
        k = max(1, int(math.ceil(TOP_FRACTION * len(v))))
        boots = np.empty(n_bootstrap)
        for b in range(n_bootstrap):  # resamples, not nodes: each is one vectorized partition
            s = v[rng.integers(0, len(v), len(v))]
            boots[b] = np.mean(np.partition(s, len(s) - k)[len(s) - k:])
        std = float(boots.std(ddof=1))
        ci = (float(np.percentile(boots, 2.5)), float(np.percentile(boots, 97.5)))
    return std, ci


def _noise_top(result, use, v: np.ndarray, a: np.ndarray) -> float:
    """Noise model: mean H_std of the top nodes / sqrt(independent fits among them)."""
    noise_std = float("nan")
    hs = result.H_std[use]
    if np.isfinite(hs).any() and np.isfinite(result.radius_mm):
        k = max(1, int(math.ceil(TOP_FRACTION * len(v))))
        idx = np.argpartition(v, len(v) - k)[len(v) - k:]
        area_top = a[idx].sum()
        n_indep = max(1.0, area_top / (np.pi * result.radius_mm**2))
        noise_std = float(np.sqrt(np.nanmean(hs[idx] ** 2) / n_indep))
    return noise_std


def render_curvature_map(result, path, *, h_yield: float | None = None, title: str = "",
                         window_size=(1024, 768), view: str = "iso"):
    """PNG of |H| per node, 0 to ``h_yield`` (viridis) with the nodes above it in red
    (:func:`wovenscan.render.render_field_map`; written atomically)."""
    from ..render import curvature_scale, render_field_map

    h = np.asarray(result.h_abs, dtype=np.float64)
    top = float(np.nanmax(h)) if np.isfinite(h).any() else 1.0
    hy = float(h_yield) if h_yield is not None and np.isfinite(h_yield) and h_yield > 0 else top
    return render_field_map(result.points, result.faces, h, path, camera=view,
                            scale=curvature_scale(hy if hy > 0 else 1.0),
                            title=f"{title} (max |H| = {top:.3g} 1/mm)" if title else
                                  f"max |H| = {top:.3g} 1/mm", window=tuple(window_size))
