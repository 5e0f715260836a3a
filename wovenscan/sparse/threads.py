"""BLAS thread counts for the dense kernels of the sparse factorisations.

A multifrontal factorisation calls BLAS-3 on thousands of fronts, most of them a few
hundred rows or smaller: there a multi-threaded OpenBLAS spends more time waking and
synchronising its threads than computing (Amestoy, Duff & L'Excellent 2000, Comput.
Methods Appl. Mech. Eng. 184, 501, use tree parallelism below and node parallelism
only near the root for the same reason). So the fronts run on one BLAS thread each,
on one worker thread per core, and only the chain near the root, where nothing else
can run, gets every BLAS thread.

The OpenBLAS libraries loaded in the process are found by threadpoolctl
(:class:`threadpoolctl.ThreadpoolController`); their ``openblas_set_num_threads``
entry points are called directly (from the compiled kernels too, through their
addresses), because threadpoolctl's own setter is a no-op outside the thread that
first used it, and the front scheduler changes the count from its worker threads.
"""

from __future__ import annotations

import ctypes
import functools
import itertools

# the symbol names OpenBLAS builds use (plain, scipy's ``scipy_`` prefix, the 64-bit
# integer ``64_`` suffix), as threadpoolctl's OpenBLASController lists them
_PREFIXES = ("", "scipy_")
_SUFFIXES = ("", "64_", "_64")


@functools.cache
def openblas_handles() -> tuple:
    """(set, get) thread-count functions (ctypes) of every OpenBLAS library that
    threadpoolctl finds loaded, looked up once per process (after loading scipy's
    BLAS); empty where there is none (another BLAS, or one without these symbols)."""
    import scipy.linalg  # noqa: F401  (load scipy's BLAS before looking)
    from threadpoolctl import ThreadpoolController

    out = []
    for lc in ThreadpoolController().lib_controllers:
        if lc.internal_api != "openblas" or getattr(lc, "threading_layer", "") == "openmp":
            continue
        for prefix, suffix in itertools.product(_PREFIXES, _SUFFIXES):
            st = getattr(lc.dynlib, f"{prefix}openblas_set_num_threads{suffix}", None)
            gt = getattr(lc.dynlib, f"{prefix}openblas_get_num_threads{suffix}", None)
            if st is not None and gt is not None:
                st.argtypes, gt.restype = [ctypes.c_int], ctypes.c_int
                out.append((st, gt))
                break
    return tuple(out)


def setter_addresses():
    """int64 array of the addresses of the ``openblas_set_num_threads`` functions, for
    the compiled front kernels (:func:`wovenscan.sparse._frontal.factor_fronts`)."""
    import numpy as np

    return np.array([int(ctypes.cast(st, ctypes.c_void_p).value) for st, _ in openblas_handles()], np.int64)


class blas_threads:
    """Context manager: run the enclosed BLAS/LAPACK calls with ``n`` OpenBLAS threads.

    Restores every library's previous count on exit. Does nothing where no OpenBLAS
    library with a thread-count setter is loaded.
    """

    def __init__(self, n: int = 1):
        self.n = int(n)

    @staticmethod
    def handles() -> tuple:
        """The (set, get) thread-count functions (:func:`openblas_handles`)."""
        return openblas_handles()

    def __enter__(self):
        self._old = [(st, gt()) for st, gt in openblas_handles()]
        for st, _ in self._old:
            st(self.n)
        return self

    def set(self, n: int, *, force: bool = False):
        """Change the thread count inside the context (cheap when unchanged; ``force``:
        set it even so, after compiled code changed it behind the context's back)."""
        n = int(n)
        if n != self.n or force:
            self.n = n
            for st, _ in self._old:
                st(n)

    def __exit__(self, *exc):
        for st, old in self._old:
            st(old)
        return False


def default_threads() -> int:
    """BLAS threads for the large fronts: OpenBLAS's own setting (its default is the
    CPUs available; ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS``, as set for batch
    workers, or an outer :class:`blas_threads` lower it); 1 without OpenBLAS."""
    counts = [gt() for _, gt in openblas_handles()]
    return max(1, max(counts)) if counts else 1
