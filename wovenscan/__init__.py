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


def _numba_threading_layer() -> None:
    """Let numba's parallel kernels start on OpenMP rather than probe TBB first.

    numba tries ``tbb, omp, workqueue`` in turn; Debian 12's TBB (2021.8, interface
    12050) is older than numba needs, so the probe prints "The TBB threading layer is
    disabled" on every run and numba falls back to OpenMP anyway. Putting ``omp``
    first picks the same layer without the probe. A user's own
    ``NUMBA_THREADING_LAYER`` / ``NUMBA_THREADING_LAYER_PRIORITY`` wins.
    """
    import os
    import sys

    if "NUMBA_THREADING_LAYER" in os.environ or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ:
        return
    order = "omp workqueue tbb"
    numba = sys.modules.get("numba")
    if numba is None:
        os.environ["NUMBA_THREADING_LAYER_PRIORITY"] = order
    elif getattr(numba.config, "THREADING_LAYER", "default") == "default":
        numba.config.THREADING_LAYER_PRIORITY = order.split()


_numba_threading_layer()

from .errors import WovenscanError  # noqa: E402,F401
from .tolerances import TOL, Tolerances  # noqa: E402,F401
