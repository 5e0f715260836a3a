"""The scene pipeline: stage graph, on-disk cache, report, batch execution.

``process(folder)`` reads a scan folder's manifest, plans the minimal set of stages its
analyses need, runs them (reusing cached results) and writes ``results/``.
``batch(roots)`` does that for many folders in parallel (local processes or Dask);
``run_tasks(fn, items)`` is the generic executor behind it.

Submodules are imported lazily so ``import wovenscan.pipeline`` stays light and a
curvature-only scene never imports the solver.
"""

from __future__ import annotations

import importlib

_LAZY = {
    "process": "wovenscan.pipeline.scene",
    "plan_scene": "wovenscan.pipeline.scene",
    "ProcessResult": "wovenscan.pipeline.scene",
    "batch": "wovenscan.pipeline.executor",
    "run_tasks": "wovenscan.pipeline.executor",
    "BatchResult": "wovenscan.pipeline.executor",
    "TaskOutcome": "wovenscan.pipeline.executor",
    "LocalPool": "wovenscan.pipeline.executor",
    "estimate_folder": "wovenscan.pipeline.executor",
    "stage_code_hash": "wovenscan.pipeline.codehash",
    "analyse_force_displacement": "wovenscan.forcedisp.analysis",
    "ForceDisplacementResult": "wovenscan.forcedisp.analysis",
    "read_force_displacement_csv": "wovenscan.forcedisp.analysis",
}

__all__ = sorted(_LAZY)


def __getattr__(name):
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'wovenscan.pipeline' has no attribute {name!r}")
    return getattr(importlib.import_module(mod), name)
