"""wovenscan: scan-to-analysis geometry pipeline for woven corner metamaterials.

Subpackages (one per concept):

- :mod:`wovenscan.io` -- scan readers/writers (one format registry), scan-folder manifests
- :mod:`wovenscan.geometry` -- Bi_n corners, ribbons, developments, meshes, assemblies
- :mod:`wovenscan.solver` -- bar-and-hinge elements, calibration, linear/nonlinear solvers
- :mod:`wovenscan.registration` -- preprocessing, global + ICP registration, deviation
- :mod:`wovenscan.curvature` -- mean-curvature estimators, |H|^5%, P_norm, regression
- :mod:`wovenscan.pipeline` -- scene stage graph, cache, report, batch execution

Shared pieces: :mod:`wovenscan.errors` (error hierarchy), :mod:`wovenscan.tolerances`
(the one tolerances object), :mod:`wovenscan.validation` (input coercion/checks),
:mod:`wovenscan.units` (unit conversion, millimetres inside), :mod:`wovenscan.files`
(atomic writes, content hashes).
"""

__version__ = "0.1.0"

from .errors import WovenscanError  # noqa: E402,F401
from .tolerances import TOL, Tolerances  # noqa: E402,F401
