"""``python -m wovenscan.pipeline.warmup``: compile (or load) the solver's kernels.

Run by :class:`wovenscan.pipeline.coldstart.WarmUp` in a second process on a first run:
the rest shape and axial K_0 of a coarse Bi3 corner (331 nodes; a few tenths of a
second once the kernels are compiled) call every kernel a scene's rest-shape and
stiffness stages call, with the same argument types, so numba compiles each once and
stores it in the shared kernel cache. No stage imports this module.
"""

from __future__ import annotations


def warm_up_solver() -> None:
    """Rest shape and axial K_0 of a Bi3 woven corner at h = 20 mm (results discarded)."""
    from .. import geometry, solver

    rest = solver.rest_shape(geometry.corner_mesh(3, h=20.0, woven=True))
    solver.linear_stiffness(rest.sheet, load="axial", rest=rest)


if __name__ == "__main__":
    warm_up_solver()
