"""Mean curvature of scanned surfaces, yield maps, |H|^5%, P_norm, metric regression.

- :func:`estimate_curvature` -- per-node H, k1, k2 by a robust local quadric fit
  (``"quadric"``, meshes and clouds) or the cotangent Laplacian (``"cotan"``).
- :func:`curvature_metrics` -- |H|_yield, area above yield, |H|^5% (+ area-weighted,
  + uncertainty), median |H|.
- :func:`damage` / :func:`damage_from_metrics` -- P_norm between initial and unloaded scans;
  :func:`loading_history` and :func:`plot_history` for |H|^5% along a loading history.
- :mod:`wovenscan.curvature.regress` -- baselines of metrics with tolerances.
- :mod:`wovenscan.curvature.surfaces` -- analytic test surfaces with exact curvature.
"""

from .estimators import METHODS, CurvatureResult, choose_radius, estimate_curvature, estimate_noise  # noqa: F401
from .metrics import (MYLAR, CurvatureMetrics, bending_thickness, curvature_metrics,  # noqa: F401
                      render_curvature_map, top_mean, top_mean_area, yield_curvature)
from .damage import (DamageResult, HistoryResult, damage, loading_history,  # noqa: F401
                     p_norm_from_metrics, plot_history)
from . import surfaces  # noqa: F401,E402  (regress: import wovenscan.curvature.regress)
