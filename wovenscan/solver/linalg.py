"""Import path of :mod:`wovenscan.sparse` under the solver: the nested-dissection
ordering, the multifrontal Cholesky and the checked ``factorize`` / ``solve`` by the
names the solver's callers use."""

from ..sparse.backends import ND_MIN_DOFS  # noqa: F401
from ..sparse.direct import (RESIDUAL_RTOL, Factor, SolveInfo, SolveResult, _resolve_ordering, factorize,  # noqa: F401
                             solve, solve_checked)
from ..sparse.multifrontal import (PARALLEL_FRONT_ROWS, PARALLEL_MIN_FLOPS, MultifrontalCholesky,  # noqa: F401
                                   _csc, _decode_keys, _first_fit, _iv_minus, _iv_union, _run_tasks,
                                   _split_tree, _tree)
from ..sparse.ordering import (CUT_DIRECTIONS, LEAF_NODES, _postorder, _subtree_size,  # noqa: F401
                               dissection_tree, dof_permutation, nested_dissection, node_graph)
from ..sparse.threads import blas_threads, default_threads  # noqa: F401
