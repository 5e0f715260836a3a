"""Bar-and-hinge solver: elements, calibrated sheet models, supports, (non)linear solvers.

Public API
----------
- :class:`Model`, :func:`model_from_mesh`, :func:`sheet_model` -- models;
- :func:`make_supports`, :func:`nodal_load`, :func:`distributed_load` -- boundary conditions;
- :func:`plate_compression`, :func:`three_point_bending` -- test set-ups on physical regions
  (bonded rigid plates, line supports, line loads; :mod:`wovenscan.solver.setups`);
- :func:`linear_solve`, :func:`newton_solve`, :func:`displacement_control`,
  :func:`arc_length`, :func:`minimize_energy` -- solvers (results: :class:`SolveResult`,
  :class:`LinearResult`);
- :func:`rest_shape`, :func:`linear_stiffness` -- corners (self-morphing rest shapes, K_0);
- :func:`read_obj_panels`, :func:`read_fold`, :func:`fold_model`, :func:`merlin_n5b8` -- inputs.
"""

from .model import (BarSet, HingeSet, MembraneSet, Model, PlateSet, SectionMaterial,  # noqa: F401
                    bending_modulus, hinge_stiffness, model_from_mesh)
from .sheetmodel import sheet_model  # noqa: F401
from .solve import (LinearResult, SolveResult, Supports, arc_length, displacement_control,  # noqa: F401
                    distributed_load, linear_solve, make_supports, minimize_energy, newton_solve,
                    nodal_load)

from .setups import (SetupStiffness, line_load, line_nodes, plane_nodes, plate_compression,  # noqa: F401
                     restrain_rigid_modes, three_point_bending)

from .inputs import FoldPattern, fold_model, merlin_n5b8, read_fold, read_obj_panels  # noqa: F401

# corner-level API (uses the geometry module's meshes)
from .corner_analysis import RestShapeResult, StiffnessResult, linear_stiffness, rest_shape  # noqa: F401
