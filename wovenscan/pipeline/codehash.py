"""Source-code hashes of stage implementations (part of every cache key).

A stage's results depend on the code that computes them. :func:`stage_code_hash` hashes
the source files of the stage's implementation module and of every ``wovenscan``
module it imports, transitively (imports inside functions included, found by parsing
the source with :mod:`ast`; nothing is imported). Editing the solver therefore changes
the keys of the rest-shape and stiffness stages but not of curvature, whose import
closure does not reach :mod:`wovenscan.solver`.

Within the implementation module itself only the imports of the named function, of the
module-level code and of the module's functions it calls (transitively) count, so the
``load`` stage does not depend on the registration code that ``preprocess`` (in the
same module) imports. The module's own file is always hashed in full.

:func:`source_hash` (one file's SHA-256) is looked up at call time, so tests can
substitute it to simulate an edited module without touching real files.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import re
from functools import lru_cache
from pathlib import Path

TOP = "wovenscan"
_ROOT = Path(__file__).resolve().parents[1]  # .../wovenscan


@lru_cache(maxsize=None)
def _module_file(name: str) -> Path | None:
    """The source file of module ``name`` (``.py`` or package ``__init__.py``), or None."""
    if name == TOP or name.startswith(TOP + "."):
        rel = name.split(".")[1:]
        base = _ROOT.joinpath(*rel) if rel else _ROOT
        if base.is_dir() and (base / "__init__.py").is_file():
            return base / "__init__.py"
        f = base.with_suffix(".py")
        return f if rel and f.is_file() else None
    try:  # a module outside the package (e.g. a test's substitute stage bodies)
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        return None
    origin = getattr(spec, "origin", None) if spec is not None else None
    return Path(origin) if origin and origin.endswith(".py") else None


def _is_package(name: str, path: Path) -> bool:
    return path.name == "__init__.py"


def _absolute(module: str, is_pkg: bool, level: int, name: str | None) -> str | None:
    if not level:
        return name or None
    parts = module.split(".")
    base = parts if is_pkg else parts[:-1]
    up = level - 1
    base = base[:len(base) - up] if up else base
    if not base:
        return None
    return ".".join(base + ([name] if name else []))


def _expand(candidates) -> list[str]:
    """The ``wovenscan`` modules among ``candidates`` plus their parent packages
    (importing a.b.c runs a/__init__ and a/b/__init__ too)."""
    names = []
    for name in candidates:
        if not (name == TOP or name.startswith(TOP + ".")):
            continue
        parts = name.split(".")
        for k in range(1, len(parts) + 1):
            sub = ".".join(parts[:k])
            if _module_file(sub) is not None:
                names.append(sub)
    return names


def _resolve(module: str, is_pkg: bool, node: ast.AST) -> list[str]:
    """Absolute ``wovenscan.*`` module names an import statement may load."""
    out: list[str] = []
    if isinstance(node, ast.Import):
        out = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom):
        pkg = _absolute(module, is_pkg, node.level, node.module)
        if pkg is None:
            return []
        out = [pkg] + [f"{pkg}.{a.name}" for a in node.names if a.name != "*"]
    return _expand(out)


#: import statements, found textually (fast; a docstring line that looks like an import
#: can only add a dependency, never hide one)
_IMPORT_RE = re.compile(
    r"^[ \t]*(?:from[ \t]+(\.*)([\w.]*)[ \t]+import[ \t]+(\([^)]*\)|[^\n#;]*)"
    r"|import[ \t]+([^\n#;]*))", re.M)


def _scan_imports(text: str, module: str, is_pkg: bool) -> set:
    out = []
    for dots, name, what, plain in _IMPORT_RE.findall(text):
        if plain:
            out += [w.split(" as ")[0].strip() for w in plain.split(",")]
            continue
        pkg = _absolute(module, is_pkg, len(dots), name or None)
        if pkg is None:
            continue
        out.append(pkg)
        for w in what.strip("() \t\n").replace("\n", " ").split(","):
            w = w.split(" as ")[0].strip().strip("()\\ ")
            if w and w != "*" and w.isidentifier():
                out.append(f"{pkg}.{w}")
    return set(_expand(out))


@lru_cache(maxsize=None)
def _parse(path: str) -> ast.Module:
    return ast.parse(Path(path).read_text(encoding="utf-8"), filename=path)


def _imports_of(tree: ast.AST, module: str, is_pkg: bool) -> set:
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            out.update(_resolve(module, is_pkg, node))
    return out


@lru_cache(maxsize=None)
def _module_imports(module: str) -> frozenset:
    """Every ``wovenscan`` module the whole module ``module`` may import."""
    path = _module_file(module)
    if path is None:
        return frozenset()
    text = path.read_text(encoding="utf-8", errors="replace")
    return frozenset(_scan_imports(text, module, _is_package(module, path)))


@lru_cache(maxsize=None)
def _function_imports(module: str, function: str) -> frozenset:
    """Imports reached by ``module.function``: module-level code, the function and the
    module's functions/classes it names (transitively)."""
    path = _module_file(module)
    if path is None:
        return frozenset()
    tree = _parse(str(path))
    is_pkg = _is_package(module, path)
    defs = {n.name: n for n in tree.body
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))}
    if function not in defs:
        return _module_imports(module)
    out = set()
    for n in tree.body:  # module-level statements (not the bodies of defs)
        if not isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.update(_imports_of(n, module, is_pkg))
    seen, todo = set(), [function]
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        seen.add(name)
        node = defs[name]
        out.update(_imports_of(node, module, is_pkg))
        for sub in ast.walk(node):
            if isinstance(sub, ast.Name) and sub.id in defs and sub.id not in seen:
                todo.append(sub.id)
    return frozenset(out)


@lru_cache(maxsize=None)
def code_closure(impl: str) -> tuple:
    """Sorted source files an implementation ``"module:function"`` depends on.

    Returns
    -------
    files : tuple of str
        Absolute paths: the implementation's module and every ``wovenscan`` module in
        its import closure.
    """
    module, _, function = impl.partition(":")
    first = _function_imports(module, function) if function else _module_imports(module)
    mods = {module}
    todo = list(first)
    while todo:
        m = todo.pop()
        if m in mods:
            continue
        mods.add(m)
        todo.extend(_module_imports(m) - mods)
    files = {str(p) for p in (_module_file(m) for m in mods) if p is not None}
    return tuple(sorted(files))


_FILE_MEMO: dict = {}


def source_hash(path: str) -> str:
    """SHA-256 of one source file (memoised by size and mtime within a process)."""
    p = Path(path)
    st = p.stat()
    memo = (str(p), st.st_size, st.st_mtime_ns)
    h = _FILE_MEMO.get(memo)
    if h is None:
        h = _FILE_MEMO[memo] = hashlib.sha256(p.read_bytes()).hexdigest()
    return h


def stage_code_hash(impl: str) -> str:
    """One hash of the source of everything ``impl`` (``"module:function"``) depends on.

    Paths inside the package are hashed relative to it, so the hash does not depend on
    where the package is installed.
    """
    h = hashlib.sha256()
    for f in code_closure(impl):
        try:
            rel = Path(f).resolve().relative_to(_ROOT.parent).as_posix()
        except ValueError:
            rel = Path(f).name
        h.update(rel.encode() + b"\0" + source_hash(f).encode() + b"\n")
    return h.hexdigest()[:32]
