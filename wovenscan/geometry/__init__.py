"""Woven geometry: Bi_n corners, ribbons, developments, meshes, assemblies, mesh adaptivity."""

from .sheet import REGION_GAP, REGION_OVERLAP, REGION_SINGLE, SheetMesh  # noqa: F401
from .corner import (  # noqa: F401
    CompatibilitySolution, Corner, RibbonGroup, solve_compatibility,
)
from .ribbons import RibbonLayout, ribbon_layout  # noqa: F401
from .mesh import corner_mesh, corner_quad_mesh, seam_grid, uv_areas  # noqa: F401
from .assembly import (  # noqa: F401
    ASSEMBLY_NAMES, SURFACE_I, Assembly, Joint, Unit, assembly_mesh, build_assembly, column8,
    column_bi2, elbow, half_column, metasurface, open_corner,
)
from .export import export_sheet  # noqa: F401
from .refine import refine  # noqa: F401
from .adaptive import AdaptiveResult, choose_mesh_size  # noqa: F401
