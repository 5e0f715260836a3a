"""Deviation between a simulated mesh and a scanned surface (exact distances, δ/L̄).

- :func:`point_to_mesh_distance` / :class:`MeshDistance`: exact float64 point-to-mesh
  distances (closest points, faces, barycentrics, feature types);
- :func:`point_to_cloud_distance` / :class:`CloudSurface`: distance to a point-cloud
  surface model (local quadric or plane fit) with a measured error;
- :func:`compute_deviation`: δ and δ/L̄ per node, statistics, coverage, both directions;
- :func:`write_deviation_outputs`: PNG map, PLY/VTP with δ per node, JSON summary;
- :func:`shape_distance`: two solved shapes of one prototype compared up to a rigid motion.
"""

from .deviation import DeviationResult, compute_deviation  # noqa: F401
from .distance import (  # noqa: F401
    FEATURE_NAMES, DistanceResult, MeshDistance, closest_point_on_triangles, point_to_mesh_distance,
)
from .output import write_deviation_outputs  # noqa: F401
from .cloud_surface import SURFACE_MODELS, CloudDistanceResult, CloudSurface, point_to_cloud_distance  # noqa: F401
from .shape import shape_distance  # noqa: F401
