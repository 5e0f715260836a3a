"""Force–displacement records of the test machine: reading, per-cycle analysis, plots.

:func:`analyse_force_displacement` splits a record into load cycles and reports K_0
(DESIGN.md: slope of the line fitted within the linear range), peak force, dissipated
energy and permanent set per cycle; :func:`read_force_displacement_csv` reads the
machine's CSV with the manifest's columns and units. The scene pipeline's
``force_displacement`` stage (:mod:`wovenscan.pipeline.impl_forcedisp`) calls these.
"""

from .analysis import (  # noqa: F401
    UNITS, CycleResult, ForceDisplacementData, ForceDisplacementResult,
    analyse_force_displacement, analyse_force_displacement_file, normalize_force_unit,
    plot_force_displacement, read_force_displacement_csv, turning_points,
)
