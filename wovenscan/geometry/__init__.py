"""Woven geometry: Bi_n corners, ribbons, developments, meshes and assemblies."""

from .sheet import REGION_GAP, REGION_OVERLAP, REGION_SINGLE, SheetMesh  # noqa: F401
