"""Woven geometry: Bi_n corners, ribbons, developments, meshes and assemblies."""

from .sheet import REGION_GAP, REGION_OVERLAP, REGION_SINGLE, SheetMesh  # noqa: F401
from .corner import (  # noqa: F401
    CompatibilitySolution, Corner, RibbonGroup, solve_compatibility,
)
from .ribbons import RibbonLayout, ribbon_layout  # noqa: F401
from .mesh import corner_mesh, corner_quad_mesh, seam_grid, uv_areas  # noqa: F401
