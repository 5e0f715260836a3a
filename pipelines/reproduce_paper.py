#!/usr/bin/env python
"""Reproduce the paper's simulated results from first principles, with mesh convergence.

Run::

    .venv/bin/python pipelines/reproduce_paper.py [--quick] [--out pipelines/results]
                                                  [--only 1,2,3,...]

Every quantity is computed with the bundled geometry (:mod:`wovenscan.geometry`) and
bar-and-hinge solver (:mod:`wovenscan.solver`) at a sequence of halving mesh sizes
``h`` and reported at the finest one with a Richardson estimate of its discretisation
error (see :func:`richardson`). Nothing is tuned to the paper's numbers: the geometry
is the paper's (five 13 mm Mylar ribbons per group, 65 mm patch sides, t = 0.1905 mm,
E = 4.9 GPa, nu = 0.38), the section properties are DESIGN.md's effective ones.

Outputs under ``--out``: ``paper_table.csv``, ``paper_table.md`` (the table
quantity | paper | wovenscan | mesh h used | estimated discretisation error, with the
notes and the boundary conditions used), ``paper_convergence.csv`` (every level),
``paper_rest_shapes.png``, ``paper_convergence.png``, ``paper_sensitivity.png``,
``paper_details.json``; the discussion beside the table is ``paper_discussion.md``
(hand-written, linked from the table, never rewritten).

The work lives in :mod:`pipelines.paper`, one script per reproduced quantity (each runs
alone, e.g. ``python -m pipelines.paper.column``, which is ``--only col``):

- ``rest_shapes`` (item 1), ``bi3_stiffness`` (2), ``column`` (col), ``boundary_variant``
  (bc), ``k0_norm`` (3), ``sensitivity`` (4), ``woven_arm`` (5), ``metasurfaces`` (6),
  ``compression`` (7);
- shared: ``convergence`` (Richardson estimates, convergence plot), ``stiffness``
  (corner K_0 runs), ``shapes`` (shape measures), ``table`` (the table writer),
  ``run`` (the driver this entry point calls).

Mesh sizes: the corner meshes are ribbon-aligned (every ribbon edge and centreline is
a grid line), so with 13 mm ribbons the coarsest grid has 6.5 mm cells and any h >= 6.5
gives the same mesh; the levels are therefore h = 6.5, 3.25 (quick) and 6.5, 3.25,
1.625 (full).
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

# the names other scripts and tests import from here
from pipelines.paper.convergence import richardson  # noqa: E402,F401
from pipelines.paper.run import main  # noqa: E402
from pipelines.paper.shapes import (centre_angle_sum, corner_axis, height_width,  # noqa: E402,F401
                                    quadric_gaussian_curvature, wave_number)

if __name__ == "__main__":
    sys.exit(main())
