"""The compiled kernels of the multifrontal Cholesky, now :mod:`wovenscan.sparse._frontal`;
this module keeps the old import path."""

from ..sparse._frontal import *  # noqa: F401,F403
from ..sparse._frontal import SCAN_SAMPLE, lapack_addresses  # noqa: F401
