"""Compiled kernels run over independent index ranges on a few Python threads.

numba's ``parallel=True`` (parfors) multiplies the compile time of a large kernel: the
quadric fit compiles in 23.8 s CPU as a parfor and in 14.5 s as a serial kernel, for the
same run time (``pipelines/results/coldstart_profile.md``). A serial kernel that
releases the GIL (``@njit(nogil=True)``), called on disjoint ranges of its work items
from a thread pool, runs on every core as well and compiles like any serial kernel; it
also never starts numba's threading layer (nor its TBB probe).

Each range is computed on its own (the kernels write disjoint rows of their outputs), so
the result does not depend on the number of threads.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

from .errors import InputError


def num_threads(workers=-1) -> int:
    """Threads for ``workers``: ``-1``/``None`` all (``NUMBA_NUM_THREADS``, the cores by
    default), else ``1..`` that many, at most all."""
    import numba

    w = check_workers(workers)
    top = int(numba.config.NUMBA_NUM_THREADS)
    return top if w == -1 else min(w, top)


def check_workers(workers) -> int:
    """``workers`` as an int: ``-1`` (``None`` too) for all cores, else ``1..``."""
    if workers is None or workers == -1:
        return -1
    w = int(workers)
    if w < 1:
        raise InputError(f"workers: expected -1 (all cores) or a positive integer, got {workers!r}")
    return w


def run_ranges(kernel, args: tuple, n: int, *, threads: int, parts: int | None = None) -> None:
    """Call ``kernel(*args, lo, hi)`` over ``[0, n)`` split into ranges.

    Parameters
    ----------
    kernel : callable
        A ``nogil`` numba kernel that processes items ``lo <= i < hi`` and writes its
        results into arrays among ``args``.
    args : tuple
        Leading arguments of every call.
    n : int
        Number of work items.
    threads : int
        Threads to use; with 1 (or one range) the kernel is called once on ``[0, n)``.
    parts : int, optional
        Ranges handed out to the threads as they free up (default ``4 * threads``);
        smaller ranges balance uneven items better.
    """
    if n <= 0:
        return
    parts = min(n, max(1, parts if parts is not None else 4 * threads))
    if threads <= 1 or parts == 1:
        kernel(*args, 0, n)
        return
    bounds = [(p * n // parts, (p + 1) * n // parts) for p in range(parts)]
    with ThreadPoolExecutor(max_workers=min(threads, parts)) as pool:
        for fut in [pool.submit(kernel, *args, lo, hi) for lo, hi in bounds]:
            fut.result()
