"""The package's layers: lower layers import nothing from the layers above them.

Truth: the import statements themselves (read with ``ast``, so that an import hidden in
a function or behind ``try`` counts too), and a fresh interpreter's ``sys.modules``
after reading a manifest that names an assembly.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "wovenscan"
#: subpackages above the I/O layer
ABOVE_IO = ("geometry", "curvature", "deviation", "registration", "scanner", "solver", "pipeline", "cli")


def _imported_subpackages(path: Path) -> set[str]:
    """First components of every ``wovenscan.X`` a module imports (relative or absolute)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    depth = len(path.relative_to(PKG).parts) - 1  # 1 for wovenscan/io/x.py
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                if node.level <= depth:
                    continue  # inside the same subpackage
                mod = (node.module or "").split(".")[0]
                names = [mod] if mod else [a.name for a in node.names]
                out.update(names)
            elif node.module and node.module.startswith("wovenscan."):
                out.add(node.module.split(".")[1])
        elif isinstance(node, ast.Import):
            out.update(a.name.split(".")[1] for a in node.names if a.name.startswith("wovenscan."))
    return out


@pytest.mark.parametrize("path", sorted((PKG / "io").glob("*.py")), ids=lambda p: p.name)
def test_io_imports_nothing_above_it(path):
    assert not (_imported_subpackages(path) & set(ABOVE_IO))


@pytest.mark.parametrize("name", ["primitives.py", "materials.py", "catalog.py", "tolerances.py",
                                  "units.py", "errors.py"])
def test_bottom_modules_import_no_subpackage(name):
    assert not (_imported_subpackages(PKG / name) & set(ABOVE_IO + ("io",)))


def test_reading_a_manifest_imports_no_geometry(tmp_path):
    (tmp_path / "scene.toml").write_text('[prototype]\nassembly = "column8"\n')
    code = ("import sys, wovenscan.io as io; m = io.read_manifest(sys.argv[1]); "
            "assert m.prototype.assembly == 'column8'; "
            "print(sorted(k for k in sys.modules if k.startswith('wovenscan.geometry')))")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True,
                         check=True, cwd=PKG.parent)
    assert out.stdout.strip() == "[]"


def test_catalog_names_are_the_ones_geometry_builds():
    from wovenscan import catalog, geometry
    from wovenscan.io.manifest import known_assemblies

    assert geometry.ASSEMBLY_NAMES is catalog.ASSEMBLY_NAMES
    assert set(known_assemblies()) == set(catalog.ASSEMBLY_NAMES) | {"metasurface"}
    assert "patch lengths" in catalog.PROTOTYPE_CHECKS
