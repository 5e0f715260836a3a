"""What the package builds, named once for every layer: assembly names and prototype checks.

The I/O layer validates manifests against these names without importing the geometry
layer above it (``io`` imports nothing above itself); the geometry layer builds exactly
these names (:func:`wovenscan.geometry.build_assembly`) and registers the physical
checks of a prototype (the edge-length compatibility condition of a corner's patch
sides) into :data:`PROTOTYPE_CHECKS` when it is imported, as the format modules register
into :data:`wovenscan.io.registry.FORMATS`.
"""

from __future__ import annotations

from collections.abc import Callable

#: assemblies the geometry layer builds by name (the paper's examples)
ASSEMBLY_NAMES = ("column8", "column8_rot45", "column_bi2", "half_column", "elbow", "arm",
                  "open_bi7", "open_bi8", "surface_I")
#: names a manifest may give as ``assembly``: the named builds and the metasurface
#: (built from a pattern)
MANIFEST_ASSEMBLIES = ASSEMBLY_NAMES + ("metasurface",)

#: name -> ``check(prototype)``: raises a :class:`~wovenscan.errors.WovenscanError` whose
#: message says what is wrong with a manifest's ``[prototype]`` (``prototype`` is a
#: :class:`wovenscan.io.manifest.Prototype`); filled by the layers that know the physics
PROTOTYPE_CHECKS: dict[str, Callable] = {}


def register_prototype_check(name: str, check: Callable) -> None:
    """Register (or replace) the prototype check ``name``."""
    PROTOTYPE_CHECKS[name] = check
