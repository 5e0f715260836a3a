"""Deviation between a simulated mesh and a scanned surface (exact distances, δ/L̄)."""

from .distance import (  # noqa: F401
    FEATURE_NAMES, DistanceResult, MeshDistance, closest_point_on_triangles, point_to_mesh_distance,
)
