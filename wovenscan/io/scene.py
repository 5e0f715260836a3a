"""Scan folders: a starter ``scene.toml`` from the files found (``wovenscan init``) and a
check of a manifest and its files without computing anything (``wovenscan check``)."""

from __future__ import annotations

import re
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..catalog import PROTOTYPE_CHECKS
from ..errors import ManifestError, WovenscanError
from ..units import scale_to_mm
from ..validation import did_you_mean
from .core import probe_scan, read_scan
from ..materials import Material
from .manifest import ANALYSES, MANIFEST_NAME, Ribbons, SceneManifest, known_assemblies, read_manifest
from .registry import FORMATS
from .toml_writer import dumps_toml

_SKIP_DIRS = {"out", "output", "results", "wovenscan_out", "__pycache__"}
_FORCE_RE = re.compile(r"force|load|\bf\b|newton|kgf|lbf", re.IGNORECASE)
_DISP_RE = re.compile(r"disp|extension|stroke|deflect|position|travel|delta|\bu\b|\bd\b", re.IGNORECASE)
_UNIT_IN_NAME = re.compile(r"[\(\[]\s*([A-Za-z]+)\s*[\)\]]")


def guess_state(name: str) -> str | None:
    """Scan state from a file name (``initial``, ``loaded``, ``unloaded``) or None."""
    s = name.lower()
    if re.search(r"unload|after|releas|post|recover|final", s):
        return "unloaded"
    if re.search(r"(?<!un)load|deform|compress|press|bend|push", s):
        return "loaded"
    if re.search(r"init|before|rest|undeform|\bpre|ref|origin|start", s):
        return "initial"
    return None


def guess_displacement(name: str) -> float | None:
    """A displacement in mm written in a file name (``loaded_10mm`` -> 10.0)."""
    m = re.search(r"(\d+(?:[.p]\d+)?)\s*mm", name.lower())
    return float(m.group(1).replace("p", ".")) if m else None


def _header_cells(path: Path) -> list[str] | None:
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as fh:
            for _ in range(50):
                line = fh.readline()
                if not line:
                    return None
                s = line.strip()
                if s and not s.startswith("#"):
                    break
            else:
                return None
    except OSError:
        return None
    for sep in (",", ";", "\t"):
        if sep in s:
            return [c.strip().strip('"').strip("'") for c in s.split(sep)]
    return s.split()


def _column_unit(name: str) -> str | None:
    m = _UNIT_IN_NAME.search(name)
    if m:
        return m.group(1)
    m = re.search(r"_(mm|cm|m|in|n|kn|mn|lbf)$", name.lower())
    return m.group(1) if m else None


def force_displacement_columns(cells: list[str]) -> tuple[str, str] | None:
    """(displacement column, force column) of a CSV header, or None."""
    disp = [c for c in cells if _DISP_RE.search(c) and not _FORCE_RE.search(c)]
    force = [c for c in cells if _FORCE_RE.search(c)]
    if disp and force:
        return disp[0], force[0]
    return None


def _iter_files(folder: Path, depth: int = 2):
    for p in sorted(folder.iterdir()):
        if p.name.startswith((".", "_")):
            continue
        if p.is_dir():
            if depth > 1 and p.name.lower() not in _SKIP_DIRS:
                yield from _iter_files(p, depth - 1)
        elif p.is_file():
            yield p


@dataclass
class StarterManifest:
    """Result of :func:`starter_manifest`."""

    text: str
    doc: dict
    notes: list = field(default_factory=list)


def starter_manifest(folder) -> StarterManifest:
    """Draft a ``scene.toml`` for the files in ``folder`` (nothing is written).

    Scans are found by extension (every registered format; images only where an
    intrinsics file makes them depth images; OBJ textures excluded); states and
    displacements are guessed from file names, units from each scan's bounding box; a
    CSV whose header names a force and a displacement column becomes the
    force–displacement table. Every guess is marked with a comment.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ManifestError(f"{folder}: not a folder")
    files = list(_iter_files(folder))
    notes: list[str] = []
    comments: dict = {}
    scans, fd = _listed_files(folder, files, notes, comments)
    name = folder.resolve().name
    proto = _guessed_prototype(name, comments)
    doc: dict = {"name": name, "prototype": proto}
    if scans:
        doc["scans"] = scans
    else:
        notes.append("no scan files found")
    if fd is not None:
        doc["force_displacement"] = fd
    if "corner" in proto and any(s.get("displacement") is not None for s in scans):
        # loaded scans at known displacements: simulate the test to compare them with
        doc["test"] = {"plates": "both", "load": "axial", "unload": True, "plastic": True}
        comments["test.plates"] = ("the paper's set-up (jaws at the vertices, two flat plates): check; "
                                   "clamp_radius, max_displacement and steps are optional")
    doc["analyses"] = {"wanted": _wanted(scans, fd)}
    comments["analyses.wanted"] = f"any of: {', '.join(ANALYSES)}"
    header = (f"scene.toml for {name}: written by 'wovenscan init'. Check every line marked\n"
              f"'check' or 'TODO', then run 'wovenscan check {folder}'. Lengths in mm, E and sigma_y in MPa.")
    return StarterManifest(text=dumps_toml(doc, comments, header), doc=doc, notes=notes)


def _mtl_textures(files) -> set:
    """The image files OBJ material libraries name (textures, not depth images)."""
    from .obj import _parse_mtl

    textures = set()
    for p in files:
        if p.suffix.lower() == ".mtl":
            try:
                textures |= {(p.parent / t).resolve() for t in _parse_mtl(p).values()}
            except OSError:
                pass
    return textures


def _listed_files(folder: Path, files, notes: list, comments: dict):
    """The scan entries and the force-displacement table (or None) of a starter manifest."""
    from .depth import find_intrinsics

    textures = _mtl_textures(files)
    exts = FORMATS.extensions()
    scans, fd = [], None
    for p in files:
        rel = p.relative_to(folder).as_posix()
        ext = p.suffix.lower()
        if p.name == MANIFEST_NAME or ext not in exts:
            continue
        fmt = exts[ext]
        if fmt == "depth":
            if p.resolve() in textures:
                continue
            if find_intrinsics(p) is None:
                notes.append(f"{rel}: image without an intrinsics file; not listed")
                continue
        if fmt in ("csv", "xyz"):
            cells = _header_cells(p)
            cols = force_displacement_columns(cells) if cells else None
            if cols is not None:
                if fd is None:
                    fd = _force_displacement_entry(rel, cols)
                    comments["force_displacement"] = "columns guessed from the header: check"
                else:
                    notes.append(f"{rel}: another force-displacement table; not listed")
                continue
            if cells and not any(c.lower() in ("x", "y", "z") for c in cells) and not all(
                    re.match(r"^[-+.\deE]+$", c) for c in cells):
                notes.append(f"{rel}: a table that is neither a point list nor force-displacement; not listed")
                continue
        scans.append(_scan_entry(p, rel, len(scans), scans, notes, comments))
    return scans, fd


def _force_displacement_entry(rel: str, cols) -> dict:
    fd = {"file": rel, "displacement_column": cols[0], "force_column": cols[1]}
    du, fu = _column_unit(cols[0]), _column_unit(cols[1])
    fd["displacement_unit"] = {"in": "in", "cm": "cm", "m": "m"}.get((du or "mm").lower(), "mm")
    fd["force_unit"] = {"kn": "kN", "mn": "mN", "lbf": "lbf"}.get((fu or "N").lower(), "N")
    return fd


def _scan_entry(p: Path, rel: str, i: int, scans: list, notes: list, comments: dict) -> dict:
    """Scan ``i``: name, file, state and displacement guessed from the name, unit from the file."""
    entry = {"name": p.stem if p.stem not in {s["name"] for s in scans} else rel.replace("/", "_"),
             "file": rel}
    state = guess_state(p.stem)
    entry["state"] = state or "initial"
    if state is None:
        comments[f"scans[{i}].state"] = "could not tell from the name: check"
    disp = guess_displacement(p.stem)
    if disp is not None and entry["state"] == "loaded":
        entry["displacement"] = disp
        comments[f"scans[{i}].displacement"] = "mm, from the file name"
    elif entry["state"] == "loaded":
        comments[f"scans[{i}].state"] = "set displacement = ... (mm)"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sc = read_scan(p)
        entry["unit"] = sc.unit
        if sc.unit_guessed:
            lo, hi = sc.bounds()
            diag = float(((hi - lo) ** 2).sum() ** 0.5) / scale_to_mm(sc.unit)
            comments[f"scans[{i}].unit"] = f"guessed from the bounding box (diagonal {diag:.4g} {sc.unit}): check"
    except WovenscanError as exc:
        comments[f"scans[{i}].file"] = f"cannot be read: {' '.join(str(exc).split())[:120]}"
        notes.append(f"{rel}: cannot be read ({exc})")
    return entry


def _guessed_prototype(name: str, comments: dict) -> dict:
    """The [prototype] table guessed from the folder name, with the default ribbons and material."""
    proto: dict = {}
    m = re.search(r"bi([2-8])", name.lower())
    asm = [a for a in known_assemblies() if a.lower() in name.lower()]
    if m:
        proto["corner"] = f"Bi{m.group(1)}"
        comments["prototype.corner"] = "from the folder name: check"
    elif asm:
        proto["assembly"] = max(asm, key=len)
        comments["prototype.assembly"] = "from the folder name: check"
    else:
        proto["corner"] = "Bi3"
        comments["prototype.corner"] = "TODO: Bi2..Bi8 or assembly = NAME"
    woven = not re.search(r"cont|solid|shell", name.lower())
    proto["woven"] = woven
    comments["prototype.woven"] = "true: woven ribbons (thickness t); false: continuous sheet (2t)"
    proto["pins"] = 0
    proto["ribbons"] = asdict(Ribbons())
    comments.update({"prototype.ribbons.count": "ribbons per group", "prototype.ribbons.width": "mm",
                     "prototype.ribbons.thickness": "mm (t)", "prototype.ribbons.gap": "mm",
                     "prototype.ribbons.length": "mm"})
    proto["material"] = asdict(Material())
    comments.update({"prototype.material.E": "MPa (Mylar)", "prototype.material.sigma_y": "MPa"})
    return proto


def _wanted(scans: list, fd) -> list:
    """The analyses the files allow, in :data:`ANALYSES` order."""
    states = {s["state"] for s in scans}
    wanted = []
    if scans:
        wanted += ["validation", "curvature"]
    if {"initial", "unloaded"} <= states:
        wanted.append("damage")
    wanted.append("stiffness")
    if fd is not None:
        wanted.append("force_displacement")
    return [a for a in ANALYSES if a in wanted]


@dataclass
class FileCheck:
    """One file listed in a manifest and what a cheap look at it found."""

    name: str
    file: Path
    role: str
    ok: bool
    format: str = ""
    n_points: int | None = None
    n_faces: int | None = None
    bytes: int = 0
    problem: str = ""


@dataclass
class SceneCheck:
    """Result of :func:`check_scene`."""

    manifest: SceneManifest
    files: list = field(default_factory=list)
    warnings: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return all(f.ok for f in self.files)

    @property
    def problems(self) -> list:
        return [f.problem for f in self.files if not f.ok]


def check_force_displacement_csv(path: Path, disp_col: str, force_col: str) -> int:
    """Check a CSV's header names both columns and its rows are numeric; returns the row count."""
    from .pointlist import read_text_table

    names, vals, _, _ = read_text_table(path)
    if names is None:
        raise ManifestError(f"{path}: force-displacement CSV has no header row naming its columns")
    for col, what in ((disp_col, "displacement_column"), (force_col, "force_column")):
        if col not in names:
            raise ManifestError(f"{path}: {what} {col!r} is not a column{did_you_mean(col, names)}; "
                                f"columns: {', '.join(names)}")
    return int(vals.shape[0])


def check_scene(folder) -> SceneCheck:
    """Validate a scan folder's manifest and look cheaply at every file it lists.

    Raises :class:`ManifestError` for an invalid manifest; problems with the listed files
    are collected in the result (``ok`` False) so that all of them are reported at once.
    The prototype goes through the checks of :data:`wovenscan.catalog.PROTOTYPE_CHECKS`
    (importing :mod:`wovenscan.geometry` registers the compatibility condition).
    """
    man = read_manifest(folder)
    out = SceneCheck(manifest=man)
    proto = man.prototype
    for role, check in PROTOTYPE_CHECKS.items():  # registered by the geometry layer
        fc = FileCheck(name="prototype", file=man.path, role=role, ok=True, format="toml")
        try:
            if check(proto) is False:
                continue  # does not apply to this prototype
        except WovenscanError as exc:
            fc.ok, fc.problem = False, f"{man.path}: [prototype] " + " ".join(str(exc).split())
        out.files.append(fc)
    for s in man.scans:
        fc = FileCheck(name=s.name, file=s.file, role=f"scan ({s.state})", ok=True)
        try:
            info = probe_scan(s.file)
            fc.format, fc.bytes = info["format"], info["bytes"]
            fc.n_points, fc.n_faces = info.get("n_points"), info.get("n_faces")
            if fc.n_points == 0:
                fc.ok, fc.problem = False, f"{s.file}: zero points"
        except WovenscanError as exc:
            fc.ok, fc.problem = False, " ".join(str(exc).split())
        if s.unit is None:
            out.warnings.append(f"scan {s.name!r}: no unit given; it will be guessed from the bounding box")
        out.files.append(fc)
    if man.force_displacement is not None:
        fd = man.force_displacement
        fc = FileCheck(name="force_displacement", file=fd.file, role="force-displacement", ok=True,
                       format="csv")
        try:
            fc.bytes = fd.file.stat().st_size
            fc.n_points = check_force_displacement_csv(fd.file, fd.displacement_column, fd.force_column)
        except WovenscanError as exc:
            fc.ok, fc.problem = False, " ".join(str(exc).split())
        out.files.append(fc)
    return out
