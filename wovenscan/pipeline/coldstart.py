"""Which compiled (numba) kernels a run will compile because their cache is missing.

numba compiles each ``@njit(cache=True)`` kernel on its first call and stores the
machine code in ``NUMBA_CACHE_DIR`` when set, else beside the source (``__pycache__``),
else, where the installed package is not writable, in the user's cache folder
(``$XDG_CACHE_HOME/numba``, by default ``~/.cache/numba``); every later process loads
it in well under a second. On a fresh install that first compile is most of the first
``process``, so the CLI says so before it starts instead of appearing to hang.
"""

from __future__ import annotations

import importlib
import os

#: kernel modules per analysis of the manifest (``[analyses] wanted``); solver._frontal
#: compiles only for large solves (above 5e4 DOFs), not in a sample scene
KERNELS = {
    "curvature": ("wovenscan.curvature._kernels",),
    "damage": ("wovenscan.curvature._kernels",),
    "validation": ("wovenscan.solver._kernels",
                   "wovenscan.deviation._bvh"),
    "stiffness": ("wovenscan.solver._kernels",),
}


def _dispatchers(module_name: str) -> list:
    """The cached, separately compiled kernels of a module (``inline="always"`` helpers
    are compiled into their callers and never get a cache entry of their own)."""
    from numba.core.registry import CPUDispatcher

    mod = importlib.import_module(module_name)
    return [obj for obj in vars(mod).values()
            if isinstance(obj, CPUDispatcher) and obj.targetoptions.get("inline") != "always"]


def kernel_cache_dirs(analyses=("curvature", "validation", "stiffness")) -> list[str]:
    """The folders that hold (or will hold) the kernels of these analyses; empty when
    numba's cache layout cannot be read."""
    try:
        return sorted({d._cache._cache_path for name in {m for a in analyses for m in KERNELS.get(a, ())}
                       for d in _dispatchers(name)})
    except Exception:  # noqa: BLE001 - numba internals changed
        return []


def uncompiled_kernels(analyses) -> list[str]:
    """The kernel modules the analyses use of which no kernel is cached yet.

    A module counts as compiled once any of its cached kernels has a cache entry (a
    module's kernels are compiled together on the first run; ``inline="always"``
    helpers and kernels a run does not need never get one). Empty when everything is
    compiled, or when numba's cache layout cannot be read (the notice is a courtesy,
    never a reason to fail).
    """
    modules = sorted({m for a in analyses for m in KERNELS.get(a, ())})
    out = []
    try:
        for name in modules:
            index = [getattr(getattr(getattr(obj, "_cache", None), "_cache_file", None),
                             "_index_path", None)
                     for obj in _dispatchers(name)]
            index = [p for p in index if p is not None]
            if index and not any(os.path.exists(p) for p in index):
                out.append(name)
    except Exception:  # noqa: BLE001 - numba internals changed: say nothing
        return []
    return out
