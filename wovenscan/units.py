"""Length units. Millimetres inside the pipeline."""

from __future__ import annotations

import numpy as np

from .errors import UnitError
from .validation import did_you_mean

#: millimetres per unit
MM_PER_UNIT = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4}

_ALIASES = {
    "millimeter": "mm", "millimetre": "mm", "millimeters": "mm", "millimetres": "mm",
    "centimeter": "cm", "centimetre": "cm", "centimeters": "cm", "centimetres": "cm",
    "meter": "m", "metre": "m", "meters": "m", "metres": "m",
    "inch": "in", "inches": "in",
}


def normalize_unit(unit: str, name: str = "unit") -> str:
    """Return the canonical unit name (``mm``, ``cm``, ``m``, ``in``)."""
    u = str(unit).strip().lower()
    u = _ALIASES.get(u, u)
    if u not in MM_PER_UNIT:
        raise UnitError(f"{name}: unknown unit {unit!r}{did_you_mean(u, MM_PER_UNIT)}; "
                        f"use one of {', '.join(MM_PER_UNIT)}")
    return u


def scale_to_mm(unit: str) -> float:
    """Millimetres per ``unit``."""
    return MM_PER_UNIT[normalize_unit(unit)]


def guess_unit(points: np.ndarray) -> str:
    """Guess a scan's unit from its bounding-box diagonal.

    The objects this pipeline sees (corners, columns, metasurfaces, prototypes on a
    table) measure roughly 20 mm to 2 m. A diagonal below 5 (units) is read as metres,
    one in [5, 2000) as millimetres (cm and inches are never guessed), anything larger
    as millimetres too. The guess is a heuristic: callers warn and record it.
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.size == 0:
        return "mm"
    diag = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    return "m" if diag < 5.0 else "mm"
