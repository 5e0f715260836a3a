"""Import path of :mod:`wovenscan.sparse._frontal` (the compiled kernels of the
multifrontal Cholesky and of the ordering) under the solver."""

from ..sparse._frontal import *  # noqa: F401,F403
from ..sparse._frontal import SCAN_SAMPLE, lapack_addresses  # noqa: F401
