"""The one registry of scan file formats (meshio style).

Each reader/writer module (``ply``, ``stl``, ``obj``, ...) registers its format into the
module-level :data:`FORMATS` object when it is imported; :mod:`wovenscan.io` imports them
all. A reader returns a :class:`RawScan` in the file's own unit; :func:`wovenscan.io.read_scan`
validates it, converts it to millimetres and wraps it in a :class:`~wovenscan.io.scan.Scan`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import FormatError
from ..validation import did_you_mean


#: the UTF-8 byte-order mark some editors put in front of text files
UTF8_BOM = b"\xef\xbb\xbf"


def strip_bom(data: bytes, magic: bytes = b"") -> bytes:
    """``data`` without a leading UTF-8 BOM, where ``magic`` (the format's first bytes,
    e.g. ``b"ply"``) follows it: a binary file that happens to start with those bytes
    is left alone."""
    if data[:3] == UTF8_BOM and data[3:3 + len(magic)] == magic:
        return data[3:]
    return data

@dataclass
class RawScan:
    """What a reader returns: arrays in the file's own unit, not yet validated.

    Attributes
    ----------
    points : (n, 3) float
    faces : (m, 3) int or None
        Polygons already triangulated.
    normals, colors : (n, 3) float or None
        Colours as RGB in [0, 1].
    scalars : dict of str -> (n,) float
    unit : str or None
        Unit stated by the file itself (e.g. a ``comment unit mm`` line), if any.
    warnings : list of str
    """

    points: np.ndarray
    faces: np.ndarray | None = None
    normals: np.ndarray | None = None
    colors: np.ndarray | None = None
    scalars: dict = field(default_factory=dict)
    unit: str | None = None
    warnings: list = field(default_factory=list)


@dataclass(frozen=True)
class FormatSpec:
    """One registered file format.

    Attributes
    ----------
    name : str
        Registry key, e.g. ``"ply"``.
    extensions : tuple of str
        Lower-case suffixes with the dot, e.g. ``(".ply",)``.
    reader : callable ``(path, **options) -> RawScan`` or None
    writer : callable ``(scan, path, **options) -> None`` or None
        Writes a :class:`~wovenscan.io.scan.Scan` (mm) to ``path`` (already a temporary
        path; the caller renames it atomically).
    probe : callable ``(path) -> dict`` or None
        Cheap header read returning ``{"n_points": int, "n_faces": int|None}``.
    description : str
    """

    name: str
    extensions: tuple
    reader: Callable | None = None
    writer: Callable | None = None
    probe: Callable | None = None
    description: str = ""


class FormatRegistry(Mapping):
    """Dict-like registry ``name -> FormatSpec`` with lookup by file extension."""

    def __init__(self):
        self._specs: dict[str, FormatSpec] = {}

    # Mapping protocol --------------------------------------------------------------
    def __getitem__(self, name: str) -> FormatSpec:
        try:
            return self._specs[name]
        except KeyError:
            raise FormatError(f"unknown format {name!r}{did_you_mean(name, self._specs)}; "
                              f"known formats: {', '.join(sorted(self._specs))}") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._specs)

    def __len__(self) -> int:
        return len(self._specs)

    # registration ------------------------------------------------------------------
    def register(self, name: str, extensions, *, reader=None, writer=None, probe=None,
                 description: str = "") -> FormatSpec:
        """Add a format (called once by each format module at import)."""
        exts = tuple(e.lower() if e.startswith(".") else "." + e.lower() for e in extensions)
        if name in self._specs:
            raise ValueError(f"format {name!r} registered twice")
        spec = FormatSpec(name, exts, reader, writer, probe, description)
        self._specs[name] = spec
        return spec

    # lookup ------------------------------------------------------------------------
    def extensions(self) -> dict[str, str]:
        """Map of extension -> format name."""
        return {e: s.name for s in self._specs.values() for e in s.extensions}

    def for_path(self, path, fmt: str | None = None, *, mode: str = "read") -> FormatSpec:
        """The format of ``path`` (from ``fmt`` if given, else from its extension)."""
        path = Path(path)
        if fmt is not None:
            spec = self[str(fmt).lower().lstrip(".")] if str(fmt).lower().lstrip(".") in self._specs \
                else self._by_ext(path, "." + str(fmt).lower().lstrip("."), given=True)
        else:
            spec = self._by_ext(path, path.suffix.lower())
        fn = spec.reader if mode == "read" else spec.writer
        if fn is None:
            can = sorted(s.name for s in self._specs.values()
                         if (s.reader if mode == "read" else s.writer) is not None)
            verb = "read" if mode == "read" else "written"
            raise FormatError(f"{path}: format {spec.name!r} cannot be {verb}; formats that can: "
                              f"{', '.join(can)}")
        return spec

    def _by_ext(self, path: Path, ext: str, given: bool = False) -> FormatSpec:
        table = self.extensions()
        if ext in table:
            return self._specs[table[ext]]
        what = f"format {ext.lstrip('.')!r}" if given else (
            f"unknown extension {ext!r}" if ext else "no file extension")
        raise FormatError(f"{path}: {what}{did_you_mean(ext, table)}; "
                          f"known extensions: {' '.join(sorted(table))}")


#: the one registry of scan formats
FORMATS = FormatRegistry()
