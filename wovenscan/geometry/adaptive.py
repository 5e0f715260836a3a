"""Adaptive modelling: the coarsest mesh whose estimated discretisation error meets a tolerance.

Richardson-type estimate from successive refinements ``h_k = h_0 / 2^k``: if a model
quantity behaves as ``Q(h) = Q* + C h^p``, then ``Q(h) - Q(h/2) = C h^p (1 - 2^-p)``, so
the error of the coarse level is

    e(h) ≈ d(Q(h), Q(h/2)) / (1 - 2^-p),

with ``d`` a distance (``|ΔK_0| / K_0``, or the largest node-to-surface distance
between the two shapes divided by L̄). With three or more levels the observed order
``p = log2(d_k / d_{k+1})`` replaces the assumed one (when it lies in [0.5, 4]). The
levels are evaluated coarse to fine and the first ``h`` with ``e(h) ≤ tol`` is chosen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

from ..errors import InputError
from ..validation import check_positive


@dataclass
class AdaptiveResult:
    """Chosen mesh size and its error estimate.

    Attributes
    ----------
    h : float
        Chosen (coarsest acceptable) mesh size, mm.
    estimate : float
        Estimated discretisation error of the quantity at ``h`` (units of ``tol``).
    tolerance : float
    met : bool
        False when even the finest level tried misses the tolerance (then ``h`` is the
        finest level and ``estimate`` its extrapolated error).
    order : float
        Convergence order used for the estimate (observed where available).
    value : object
        The model evaluated at ``h``.
    levels : list of dict
        ``{"h", "difference_to_next", "estimate"}`` for every level evaluated.
    values : list
        The evaluated models, coarse to fine.
    warnings : list of str
    """

    h: float
    estimate: float
    tolerance: float
    met: bool
    order: float
    value: Any
    levels: list = field(default_factory=list)
    values: list = field(default_factory=list, repr=False)
    warnings: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"h": self.h, "estimate": self.estimate, "tolerance": self.tolerance,
                "met": self.met, "order": self.order, "levels": self.levels,
                "warnings": list(self.warnings)}


def choose_mesh_size(evaluate: Callable[[float], Any], distance: Callable[[Any, Any], float], *,
                     h0: float, tol: float, order: float = 1.0, max_levels: int = 4,
                     ) -> AdaptiveResult:
    """Refine ``h0, h0/2, ...`` until a level's estimated error meets ``tol``.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(h) -> model`` (e.g. a solved rest shape at mesh size ``h``).
    distance : callable
        ``distance(coarse_model, fine_model) -> float``, in the units of ``tol``.
    h0 : float
        Coarsest mesh size tried (mm).
    tol : float
        Allowed discretisation error.
    order : float
        Assumed convergence order (used until three levels give an observed one).
    max_levels : int
        Most levels evaluated (>= 2).

    Returns
    -------
    AdaptiveResult
    """
    h0 = check_positive(h0, "h0")
    tol = check_positive(tol, "tol")
    order = check_positive(order, "order")
    if int(max_levels) < 2:
        raise InputError(f"max_levels: need at least 2 refinement levels, got {max_levels!r}")
    hs = [h0]
    values = [evaluate(h0)]
    diffs: list[float] = []
    levels: list[dict] = []
    p = order
    for k in range(int(max_levels) - 1):
        hs.append(hs[-1] / 2.0)
        values.append(evaluate(hs[-1]))
        d = float(distance(values[-2], values[-1]))
        if not math.isfinite(d) or d < 0:
            raise InputError(f"distance: expected a finite non-negative number between "
                             f"levels h={hs[-2]:g} and h={hs[-1]:g}, got {d!r}")
        diffs.append(d)
        if len(diffs) >= 2 and diffs[-1] > 0 and diffs[-2] > 0:
            p_obs = math.log2(diffs[-2] / diffs[-1])
            if 0.5 <= p_obs <= 4.0:
                p = p_obs
        est = d / (1.0 - 2.0 ** (-p))
        levels.append({"h": hs[-2], "difference_to_next": d, "estimate": est, "order": p})
        if est <= tol:
            return AdaptiveResult(h=hs[-2], estimate=est, tolerance=tol, met=True, order=p,
                                  value=values[-2], levels=levels, values=values)
    # not met: the finest level, with its error extrapolated one step
    est_fine = levels[-1]["estimate"] * 2.0 ** (-p)
    met = est_fine <= tol
    warn = [] if met else [
        f"adaptive mesh: estimated discretisation error {est_fine:.3g} at the finest "
        f"h={hs[-1]:g} mm still exceeds the tolerance {tol:g}: the simulated quantity "
        f"carries an error of about that size; allow a finer mesh ([analyses] max_levels, "
        f"each level about 4x the solver time) or, if the error is acceptable, raise the "
        f"tolerance (deviation_tolerance / stiffness_tolerance)"]
    levels.append({"h": hs[-1], "difference_to_next": None, "estimate": est_fine, "order": p})
    return AdaptiveResult(h=hs[-1], estimate=est_fine, tolerance=tol, met=met, order=p,
                          value=values[-1], levels=levels, values=values, warnings=warn)
