"""Scan preprocessing and registration onto a reference (mesh or point cloud).

- :func:`preprocess` / :class:`PreprocessConfig` / :class:`PreprocessResult`
- :func:`register` / :class:`RegistrationConfig` / :class:`RegistrationResult`
- :func:`prepare_reference` (index a reference once for many scans)
- :func:`robust_point_to_plane` (the float64 Gauss-Newton ICP used for refinement)
- :func:`point_to_surface_icp` (exact point-to-plane ICP between two close shapes)
"""

from .icp import ICPResult, SurfaceICPResult, point_to_surface_icp, robust_point_to_plane  # noqa: F401
from .preprocess import PreprocessConfig, PreprocessResult, PreprocessStep, preprocess  # noqa: F401
from .register import (Hypothesis, PreparedReference, RegistrationConfig,  # noqa: F401
                       RegistrationResult, prepare_reference, register)
