"""The results folder: written only where wovenscan owns it, swapped in atomically.

A results folder is replaced as a whole (built in a temporary folder beside it, then
renamed onto it), so replacing one deletes whatever it held. It is therefore replaced
only when wovenscan made it: a marker file (:data:`MARKER`) lists every file the run
wrote, and a folder is replaceable only when it holds nothing else
(:func:`check_out_dir`). A folder holding any other file, the scan folder itself, or a
folder holding one of the scene's inputs or its cache is refused before anything runs.

Temporary folders of a run that was killed (``.results.tmp-*``, ``.results.old-*``) are
removed by a later run only when they carry the marker and are stale: their run's
process is gone (same host) or they are older than :data:`STALE_SECONDS`.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import socket
import tempfile
import time
from pathlib import Path
from typing import Iterable, Iterator

from ..errors import PipelineError
from ..files import default_mode

#: marker file in every results folder (and temporary results folder) wovenscan writes
MARKER = ".wovenscan-results"
#: a marked temporary folder of a run on another host is stale after this long (s)
STALE_SECONDS = 7 * 24 * 3600.0
#: files a results folder written before the marker existed may hold besides its listing
_LEGACY_EXTRA = {"metrics.json", "report.html", ".wovenscan-report-key"}


def _files(folder: Path) -> list[str]:
    """Every non-directory entry under ``folder`` (relative POSIX paths, sorted)."""
    out = []
    for root, dirs, names in os.walk(folder, followlinks=False):
        base = Path(root)
        for d in list(dirs):  # a symlinked folder is an entry, not something to walk
            if (base / d).is_symlink():
                names.append(d)
                dirs.remove(d)
        out += [(base / n).relative_to(folder).as_posix() for n in names]
    return sorted(out)


def _read_marker(folder: Path) -> dict | None:
    try:
        doc = json.loads((folder / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return doc if isinstance(doc, dict) and doc.get("wovenscan_results") == 1 else None


def _listed(folder: Path) -> set | None:
    """The files wovenscan recorded writing into ``folder`` (None: not a wovenscan folder)."""
    doc = _read_marker(folder)
    if doc is not None:
        return {str(f) for f in doc.get("files", [])} | {MARKER}
    # a results folder written before the marker: its metrics.json lists its files
    if not (folder / ".wovenscan-report-key").is_file():
        return None
    try:
        files = json.loads((folder / "metrics.json").read_text(encoding="utf-8"))["files"]
    except (OSError, ValueError, KeyError, TypeError, UnicodeDecodeError):
        return None
    return {str(f) for f in files} | _LEGACY_EXTRA


def _inside(path: Path, root: Path) -> bool:
    try:
        path.relative_to(root)
        return True
    except ValueError:
        return False


def check_out_dir(out, *, folder=None, inputs: Iterable = (), cache_dir=None) -> Path:
    """Refuse a results folder that replacing would lose anything in.

    Parameters
    ----------
    out : path-like
        The results folder asked for.
    folder : path-like, optional
        The scan folder (``out`` may be inside it, never it or above it).
    inputs : iterable of path-like
        The scene's input files (scans, force records, the manifest): none may lie in ``out``.
    cache_dir : path-like, optional
        The stage cache: it may not lie in ``out`` either.

    Returns
    -------
    Path
        ``out``.

    Raises
    ------
    PipelineError
        Naming ``out`` and what it holds (or what it is).
    """
    out = Path(out)
    real = out.resolve()
    scan_folder = None if folder is None else Path(folder).resolve()
    if scan_folder is not None and _inside(scan_folder, real):
        what = "is the scan folder" if real == scan_folder else "contains the scan folder"
        raise PipelineError(f"results folder {out}: {what} {folder}; results need a "
                            f"folder of their own (default {Path(folder) / 'results'})")
    for p in list(inputs) + ([cache_dir] if cache_dir is not None else []):
        if _inside(Path(p).resolve(), real):
            raise PipelineError(f"results folder {out}: holds the scene's {Path(p).name} "
                                f"({p}); results need a folder of their own (--out)")
    if out.is_symlink() or (out.exists() and not out.is_dir()):
        raise PipelineError(f"results folder {out}: exists and is not a folder")
    if out.is_dir():
        present = _files(out)
        listed = _listed(out)
        if present and listed is None:
            more = " and more" if len(present) > 1 else ""
            raise PipelineError(f"results folder {out}: was not made by wovenscan (it holds "
                                f"{present[0]!r}{more}); choose an empty or new folder (--out)")
        foreign = [f for f in present if f not in (listed or set())]
        if foreign:
            more = f" (and {len(foreign) - 1} more)" if len(foreign) > 1 else ""
            raise PipelineError(f"results folder {out}: holds {foreign[0]!r}, which wovenscan "
                                f"did not write{more}; move it away or choose another folder "
                                f"(--out)")
    return out


def results_complete(out) -> bool:
    """Whether ``out`` is a wovenscan results folder with every file it lists present
    (a deleted ``report.html`` or map makes the report stage run again)."""
    out = Path(out)
    listed = _listed(out) if out.is_dir() else None
    return listed is not None and all((out / f).is_file() for f in listed)


def _write_marker(folder: Path, files: list) -> None:
    doc = {"wovenscan_results": 1, "pid": os.getpid(), "host": socket.gethostname(),
           "created": time.time(), "files": files}
    (folder / MARKER).write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")


def _alive(pid) -> bool:
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError, TypeError):
        return True  # another user's process, or an unreadable pid: keep it
    return True


def clean_stale(path: Path, *, now: float | None = None) -> list[Path]:
    """Remove stale temporary folders a killed run left beside ``path``; return them.

    Only folders named like this module's temporaries that carry the marker are
    candidates: a folder without it is the user's and is never touched.
    """
    now = time.time() if now is None else now
    host = socket.gethostname()
    removed = []
    for p in sorted(path.parent.glob(f".{path.name}.*-*")):
        kind = p.name[len(path.name) + 2:].split("-", 1)[0]
        if kind not in ("tmp", "old") or p.is_symlink() or not p.is_dir():
            continue
        doc = _read_marker(p)
        if doc is None:
            continue
        gone = doc.get("host") == host and not _alive(doc.get("pid"))
        try:
            old = now - float(doc.get("created", now)) > STALE_SECONDS
        except (TypeError, ValueError):
            old = False
        if gone or old:
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def _make_temp(path: Path, kind: str) -> Path:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{path.name}.{kind}-", dir=path.parent))
    except OSError as exc:
        raise PipelineError(f"cannot write the results folder {path}: "
                            f"{exc.strerror or exc}; choose a writable one with --out") from None


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike) -> Iterator[Path]:
    """Yield an empty temporary folder next to ``path``; swap it in on success.

    The temporary folder carries the marker from the start (so a killed run's leftover
    is recognisably ours); on success the marker lists every file written, the old
    folder (if any, and only if :func:`check_out_dir` accepts it) is renamed aside, the
    new one renamed onto ``path``, and the old one removed. On an exception the
    temporary folder is removed and ``path`` is untouched.

    Raises
    ------
    PipelineError
        ``path`` holds files wovenscan did not write, or cannot be written.
    """
    path = Path(path)
    if path.parent.is_dir():
        clean_stale(path)
    tmp = _make_temp(path, "tmp")
    try:
        _write_marker(tmp, [])
        yield tmp
        _write_marker(tmp, [f for f in _files(tmp) if f != MARKER])
        os.chmod(tmp, default_mode(directory=True))  # mkdtemp's 0700 -> what mkdir gives
        old = None
        if path.exists() or path.is_symlink():
            check_out_dir(path)  # re-checked: files may have appeared meanwhile
            old = _make_temp(path, "old")
            os.rmdir(old)
            os.replace(path, old)
        try:
            os.replace(tmp, path)
        except OSError:
            if old is not None:  # put the previous results back
                os.replace(old, path)
            raise
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
