"""Scan I/O: one format registry, the :class:`Scan` data object, scene manifests.

Importing this package registers every format module into :data:`FORMATS`.
"""

from . import depth, e57, npz, obj, off, pcd, ply, pointlist, stl, vtp  # noqa: F401  (register formats)
from .core import ScanWarning, probe_scan, read_scan, write_scan  # noqa: F401
from .manifest import (  # noqa: F401
    ForceDisplacementEntry,
    Material,
    Prototype,
    Ribbons,
    ScanEntry,
    SceneManifest,
    read_manifest,
)
from .registry import FORMATS, FormatRegistry, FormatSpec, RawScan  # noqa: F401
from .scaninfo import MeshTopology, ScanInfo, mesh_topology, scan_info  # noqa: F401
from .scene import check_scene, starter_manifest  # noqa: F401
from .scan import Scan  # noqa: F401

__all__ = [
    "FORMATS", "FormatRegistry", "FormatSpec", "RawScan", "Scan", "ScanWarning",
    "read_scan", "write_scan", "probe_scan",
    "read_manifest", "SceneManifest", "Prototype", "Ribbons", "Material", "ScanEntry",
    "ForceDisplacementEntry", "check_scene", "starter_manifest",
    "scan_info", "ScanInfo", "mesh_topology", "MeshTopology",
]
