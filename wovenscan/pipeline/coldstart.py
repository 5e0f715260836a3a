"""Which compiled (numba) kernels a run will compile because their cache is missing.

numba compiles each ``@njit(cache=True)`` kernel on its first call and stores the
machine code beside the source (``__pycache__``, or ``NUMBA_CACHE_DIR``); every later
process loads it in well under a second. On a fresh install that first compile is
most of the first ``process`` (a minute or more on 2 cores), so the CLI says so before
it starts instead of appearing to hang.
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
        from numba.core.registry import CPUDispatcher

        for name in modules:
            mod = importlib.import_module(name)
            index = [getattr(getattr(getattr(obj, "_cache", None), "_cache_file", None),
                             "_index_path", None)
                     for obj in vars(mod).values()
                     if isinstance(obj, CPUDispatcher) and obj.targetoptions.get("inline") != "always"]
            index = [p for p in index if p is not None]
            if index and not any(os.path.exists(p) for p in index):
                out.append(name)
    except Exception:  # noqa: BLE001 - numba internals changed: say nothing
        return []
    return out
