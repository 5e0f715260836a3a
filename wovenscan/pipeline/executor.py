"""Batch execution: many scan folders (or any tasks) on local processes or a Dask cluster.

:func:`run_tasks` is the generic executor (the metasurface design search uses it too):
the same picklable ``fn`` is applied to every item either in local worker processes
(:class:`concurrent.futures.ProcessPoolExecutor`, the default), in this process
(``workers=0``), or on an existing Dask distributed cluster (``scheduler=ADDRESS``).
A task that raises does not stop the others: its outcome records the error.

:func:`batch` runs :func:`~wovenscan.pipeline.scene.process` over scan folders.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from ..errors import InputError, PipelineError, WovenscanError
from ..validation import check_positive


@dataclass
class TaskOutcome:
    """One task's outcome.

    Attributes
    ----------
    item : object
        The task's input.
    ok : bool
    value : object
        ``fn(item)`` when ``ok``.
    error : str
        One-line error message when not ``ok`` (WovenscanError text, or
        ``"TypeName: message"`` for other exceptions).
    seconds : float
        Wall time of the task on its worker.
    """

    item: Any
    ok: bool
    value: Any = None
    error: str = ""
    seconds: float = 0.0


def _one_line(exc: BaseException) -> str:
    msg = " ".join(str(exc).split())
    if isinstance(exc, WovenscanError):
        return msg or type(exc).__name__
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


def _call(fn: Callable, item) -> tuple:
    """Run one task on a worker; never raises (errors come back as text)."""
    t0 = time.perf_counter()
    try:
        return True, fn(item), "", time.perf_counter() - t0
    except Exception as exc:  # the outcome records it; other tasks go on
        return False, None, _one_line(exc), time.perf_counter() - t0


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


@contextlib.contextmanager
def _thread_limits(threads: int):
    """Worker processes inherit ``threads`` BLAS/OpenMP threads each (so ``workers``
    processes do not oversubscribe the cores); variables the user set are kept."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    try:
        for k in _THREAD_VARS:
            if saved[k] is None:
                os.environ[k] = str(int(threads))
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)


def _progress(total: int, desc: str, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc or "tasks", unit="task", file=sys.stderr,
                dynamic_ncols=True, leave=True)


def run_tasks(fn: Callable, items: Iterable, *, workers: int = 2, scheduler=None,
              progress: bool = False, desc: str = "",
              connect_timeout: float = 20.0) -> list[TaskOutcome]:
    """Apply ``fn`` to every item in parallel; outcomes in the order of ``items``.

    Parameters
    ----------
    fn : callable
        ``fn(item) -> value``; must be picklable (a module-level function) for the
        local process pool; Dask also accepts closures (cloudpickle).
    items : iterable
    workers : int
        Local worker processes (``0``: run in this process, serially). Ignored with
        ``scheduler``.
    scheduler : str or dask.distributed.Client, optional
        Address of a running Dask scheduler (``"tcp://host:8786"``), or a Client.
    progress : bool
        Show a tqdm progress bar on stderr.
    desc : str
        Progress bar label.
    connect_timeout : float
        Seconds to wait for the Dask scheduler.

    Returns
    -------
    outcomes : list of TaskOutcome

    Raises
    ------
    PipelineError
        The Dask scheduler cannot be reached.
    """
    items = list(items)
    n = len(items)
    out: list[TaskOutcome | None] = [None] * n
    bar = _progress(n, desc, progress)

    def done(i: int, res: tuple):
        ok, value, err, secs = res
        out[i] = TaskOutcome(item=items[i], ok=ok, value=value, error=err, seconds=secs)
        if bar is not None:
            bar.update(1)
            if not ok:
                bar.write(f"failed: {items[i]}: {err}", file=sys.stderr)

    try:
        if n == 0:
            return []
        if scheduler is not None:
            _run_dask(fn, items, scheduler, done, connect_timeout)
        else:
            workers = int(check_positive(workers, "workers", allow_zero=True))
            if workers == 0:
                for i, it in enumerate(items):
                    done(i, _call(fn, it))
            else:
                ctx = multiprocessing.get_context("spawn")
                with _thread_limits(max(1, (os.cpu_count() or 1) // min(workers, n))), \
                        ProcessPoolExecutor(max_workers=min(workers, n), mp_context=ctx) as ex:
                    futs = {ex.submit(_call, fn, it): i for i, it in enumerate(items)}
                    for fut in as_completed(futs):
                        i = futs[fut]
                        try:
                            res = fut.result()
                        except Exception as exc:  # worker died (killed, out of memory)
                            res = (False, None, f"worker failed: {_one_line(exc)}", 0.0)
                        done(i, res)
    finally:
        if bar is not None:
            bar.close()
    return out  # type: ignore[return-value]


def _run_dask(fn, items, scheduler, done, connect_timeout: float = 20.0) -> None:
    try:
        from dask.distributed import Client, as_completed as dask_completed
    except ImportError:  # pragma: no cover - dask is the "cluster" extra
        raise PipelineError("batch: --scheduler needs dask.distributed "
                            "(pip install 'wovenscan[cluster]')") from None
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout=f"{float(connect_timeout)}s") if own else scheduler
    except Exception as exc:
        raise PipelineError(f"batch: cannot connect to the Dask scheduler {scheduler!r} "
                            f"({_one_line(exc)})") from None
    try:
        futs = client.map(_call, [fn] * len(items), items, pure=False)
        index = {f.key: i for i, f in enumerate(futs)}
        for fut in dask_completed(futs):
            i = index[fut.key]
            try:
                res = fut.result()
            except Exception as exc:  # worker lost
                res = (False, None, f"worker failed: {_one_line(exc)}", 0.0)
            done(i, res)
    finally:
        if own:
            client.close()


# ---- scan-folder batches -------------------------------------------------------------

@dataclass
class BatchResult:
    """Outcome of :func:`batch`: one :class:`TaskOutcome` per scan folder."""

    outcomes: list = field(default_factory=list)
    seconds: float = 0.0

    @property
    def ok(self) -> list:
        return [o for o in self.outcomes if o.ok]

    @property
    def failed(self) -> list:
        return [o for o in self.outcomes if not o.ok]


def find_scene_folders(roots: Iterable) -> list[Path]:
    """Scan folders under ``roots``: a root holding ``scene.toml``, or its sub-folders that do.

    Hidden folders (``.wovenscan-cache``, temp results) and ``results`` are skipped. A
    root with no scene at all is returned as is (processing it reports the problem).
    """
    found: list[Path] = []
    for root in roots:
        root = Path(root)
        if (root / "scene.toml").is_file() or not root.is_dir():
            found.append(root)
            continue
        sub = sorted(p.parent for p in root.rglob("scene.toml")
                     if not any(part.startswith(".") or part == "results"
                                for part in p.relative_to(root).parts[:-1]))
        found.extend(sub if sub else [root])
    return list(dict.fromkeys(found))


@dataclass(frozen=True)
class ProcessTask:
    """A picklable ``process`` call for one folder (for :func:`run_tasks`)."""

    force: bool = False
    pictures: bool = True

    def __call__(self, folder) -> dict:
        from .scene import process

        res = process(folder, force=self.force, pictures=self.pictures)
        return {"folder": str(res.folder), "report": str(res.report),
                "computed": list(res.computed), "reused": list(res.reused),
                "metrics": res.metrics}


def batch(roots, *, workers: int = 2, scheduler=None, force: bool = False,
          pictures: bool = True, progress: bool = False) -> BatchResult:
    """Process many scan folders; failed folders do not stop the others.

    Parameters
    ----------
    roots : iterable of path-like
        Scan folders, or folders containing scan folders (see :func:`find_scene_folders`).
    workers : int
        Local worker processes (0: in this process); ignored with ``scheduler``.
    scheduler : str or dask.distributed.Client, optional
        Dask scheduler address: the same tasks run on that cluster.
    force, pictures : bool
        Passed to :func:`~wovenscan.pipeline.scene.process`.
    progress : bool
        tqdm progress bar on stderr.

    Returns
    -------
    BatchResult
    """
    roots = [roots] if isinstance(roots, (str, Path)) else list(roots)
    if not roots:
        raise InputError("batch: no folders given")
    folders = find_scene_folders(roots)
    t0 = time.perf_counter()
    outcomes = run_tasks(ProcessTask(force=force, pictures=pictures), [str(f) for f in folders],
                         workers=workers, scheduler=scheduler, progress=progress,
                         desc="scan folders")
    return BatchResult(outcomes=outcomes, seconds=time.perf_counter() - t0)
