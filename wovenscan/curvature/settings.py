"""One parameter set and one code path for a surface's curvature metrics.

``wovenscan process`` (the ``curvature`` and ``damage`` stages) and the standalone
``wovenscan curvature`` / ``wovenscan damage`` commands both build a
:class:`CurvatureSettings` and call :func:`surface_curvature`, so one scan with one
setting gives one |H|^5% whichever way it was computed.

The neighbourhood radius is a stated physical parameter, never chosen per scan: the
manifest's ``[options] curvature_radius`` (mm) or, by default,
``RADIUS_PER_RIBBON_WIDTH x`` the ribbon width (0.4 x 13 mm = 5.2 mm for the paper's
Mylar ribbons, Tu & Filipov), the scale of a ribbon's local buckling: a wider
neighbourhood averages the curvature concentrated at a crossing or a kink away, a much
narrower one fits the scanner's noise. Every scan of a scene and its baseline use the
same radius, so |H| of different states (and hence P_norm) compare like with like. The
automatic least-error radius of :func:`~wovenscan.curvature.choose_radius` is available
(``radius="auto"``) for surfaces that are not a prototype (analytic tests); the radius
used is recorded in every result either way.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from ..errors import InputError
from ..materials import RIBBON_WIDTH
from ..validation import check_choice, check_positive
from .metrics import MYLAR

#: default radius = this x the ribbon width (see the module docstring)
RADIUS_PER_RIBBON_WIDTH = 0.4
#: the paper's ribbon width (mm; :data:`wovenscan.materials.RIBBON_WIDTH`)
DEFAULT_RIBBON_WIDTH = RIBBON_WIDTH


@dataclass(frozen=True)
class CurvatureSettings:
    """Everything that fixes a surface's |H| map and metrics.

    Attributes
    ----------
    radius : float or "auto"
        Neighbourhood radius of the quadric fit (mm); ``"auto"``: least estimated error.
    radius_source : str
        Where the radius comes from (recorded in results), e.g.
        ``"default: 0.4 x ribbon width 13 mm"``.
    method : {"quadric", "cotan"}
    degree : {2, 3}
        Height-fit degree of the quadric method.
    E, sigma_y : float
        Young's modulus and yield stress (MPa) of the yield threshold.
    thickness : float
        Ribbon thickness t (mm); bending thickness t (woven) or 2t (continuous).
    woven : bool
    h_yield : float or None
        Threshold (1/mm) given directly, overriding E, sigma_y, thickness.
    seed : int
        Seed of the estimator's subsamples and of the bootstrap.
    """

    radius: float | str
    radius_source: str
    method: str = "quadric"
    degree: int = 2
    E: float = MYLAR["E"]
    sigma_y: float = MYLAR["sigma_y"]
    thickness: float = MYLAR["thickness"]
    woven: bool = True
    h_yield: float | None = None
    seed: int = 0

    def __post_init__(self):
        check_choice(self.method, ("quadric", "cotan"), "curvature method")
        if self.degree not in (2, 3):
            raise InputError(f"curvature degree: expected 2 or 3, got {self.degree!r}")
        if self.radius != "auto":
            object.__setattr__(self, "radius", check_positive(float(self.radius), "curvature radius"))

    @property
    def radius_mm(self) -> float | None:
        """The fixed radius in mm, or ``None`` for an automatic one."""
        return None if self.radius == "auto" else float(self.radius)

    def to_dict(self) -> dict:
        """Plain parameters (stage cache keys, ``curvature.json``, ``metrics.json``)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "CurvatureSettings":
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def default_radius(ribbon_width: float = DEFAULT_RIBBON_WIDTH) -> tuple[float, str]:
    """``(radius_mm, source)``: ``RADIUS_PER_RIBBON_WIDTH x ribbon_width``."""
    w = check_positive(ribbon_width, "ribbon width")
    return (round(RADIUS_PER_RIBBON_WIDTH * w, 6),
            f"default: {RADIUS_PER_RIBBON_WIDTH:g} x ribbon width {w:g} mm")


def settings_from_manifest(manifest) -> CurvatureSettings:
    """The scene's settings: prototype material and ribbons, ``[options]`` overrides."""
    opts = dict(manifest.options or {})
    proto = manifest.prototype
    radius = opts.get("curvature_radius")
    if radius is None:
        radius, source = default_radius(float(proto.ribbons.width))
    else:
        source = "manifest: [options] curvature_radius"
    mat = proto.material
    return CurvatureSettings(radius=float(radius), radius_source=source,
                             method=str(opts.get("curvature_method", "quadric")),
                             E=float(mat.E), sigma_y=float(mat.sigma_y),
                             thickness=float(proto.ribbons.thickness), woven=bool(proto.woven),
                             seed=int(opts.get("seed", 0)))


@dataclass(frozen=True, eq=False)
class SurfaceCurvature:
    """The |H| map of one surface and its metrics under one :class:`CurvatureSettings`.

    Attributes
    ----------
    result : CurvatureResult
        Per-node H, |H|, k1, k2, area, ... (n nodes).
    metrics : CurvatureMetrics
    settings : CurvatureSettings
    """

    result: object
    metrics: object
    settings: CurvatureSettings

    def record(self) -> dict:
        """JSON-ready metrics, the radius used and the settings (one layout everywhere)."""
        res, met = self.result, self.metrics
        doc = {k: v for k, v in met.to_dict().items() if k != "parameters"}
        doc.update({"method": res.method, "radius_mm": float(res.radius_mm),
                    "radius_source": self.settings.radius_source,
                    "noise_mm": float(res.noise_mm), "spacing_mm": float(res.spacing_mm),
                    "n_points": int(res.n), "n_boundary": int(res.boundary.sum()),
                    "settings": self.settings.to_dict(), "metric_parameters": met.parameters,
                    "units": dict(CURVATURE_UNITS)})
        return doc

    def node_scalars(self) -> dict:
        """Per-node fields, by the names every command writes (see :data:`NODE_FIELDS`)."""
        import numpy as np

        res, met = self.result, self.metrics
        return {"H": res.H, "h_abs": res.h_abs, "k1": res.k1, "k2": res.k2, "area": res.area,
                "boundary": res.boundary.astype(np.float64), "H_std": res.H_std,
                "above_yield": (res.h_abs > met.h_yield).astype(np.float64)}


#: units of the metrics in :meth:`SurfaceCurvature.record`
CURVATURE_UNITS = {
    "h_abs_top5_mean": "1/mm", "h_abs_top5_mean_area": "1/mm", "h_abs_top5_std": "1/mm",
    "h_abs_top5_boot_std": "1/mm", "h_abs_top5_ci95": "1/mm", "h_abs_top5_noise_std": "1/mm",
    "h_abs_median": "1/mm", "h_abs_mean_area": "1/mm", "h_yield": "1/mm",
    "area_fraction_above_yield": "1", "node_fraction_above_yield": "1",
    "area_above_yield": "mm^2", "radius_mm": "mm", "noise_mm": "mm", "spacing_mm": "mm",
}

#: per-node fields of a curvature result and their units
NODE_FIELDS = {"H": "1/mm", "h_abs": "1/mm", "k1": "1/mm", "k2": "1/mm", "area": "mm^2",
               "boundary": "1 (0/1)", "H_std": "1/mm", "above_yield": "1 (0/1)"}


def surface_curvature(scan, settings: CurvatureSettings) -> SurfaceCurvature:
    """|H| per node and the metrics of one (preprocessed) surface.

    Parameters
    ----------
    scan : Scan, (points, faces) tuple or (n, 3) array
        In mm.
    settings : CurvatureSettings

    Returns
    -------
    SurfaceCurvature
    """
    from .estimators import estimate_curvature
    from .metrics import curvature_metrics

    s = settings
    res = estimate_curvature(scan, method=s.method, radius=s.radius_mm, seed=s.seed,
                             degree=s.degree)
    met = curvature_metrics(res, E=s.E, thickness=s.thickness, sigma_y=s.sigma_y, woven=s.woven,
                            h_yield=s.h_yield, exclude_boundary=(s.method == "cotan"), seed=s.seed)
    return SurfaceCurvature(res, met, s)
