"""Sparse direct solvers of symmetric stiffness matrices.

One interface, several backends (:mod:`wovenscan.sparse.backends`)::

    fac = analyze(K, coords, dof_node=dof_node)   # ordering + symbolic, once per pattern
    info = fac.factor(K)                          # numeric (FactorInfo)
    x = fac.solve(b)
    fac.refactor(K_next)                          # same pattern, new values

and a checked one-shot :func:`solve` with a fallback chain (:mod:`wovenscan.sparse.direct`);
:func:`solve_checked` returns the solution with how it was obtained (:class:`SolveResult`).

Modules
-------
- :mod:`~wovenscan.sparse.backends` -- :func:`analyze`, :class:`Factorization`,
  :class:`FactorInfo`, the backends (ours, CHOLMOD, PARDISO, SuperLU) and the default.
- :mod:`~wovenscan.sparse.direct` -- :func:`solve`, :func:`solve_checked`, :func:`factorize`.
- :mod:`~wovenscan.sparse.ordering` -- nested dissection from node coordinates.
- :mod:`~wovenscan.sparse.multifrontal` -- our multifrontal Cholesky.
- :mod:`~wovenscan.sparse._ldl` -- our supernodal LDLᵀ (inertia, pattern reuse).
- :mod:`~wovenscan.sparse.threads` -- BLAS thread counts (threadpoolctl).
- :mod:`~wovenscan.sparse._frontal` -- the compiled kernels of the multifrontal path.
"""

from .backends import (CHOLMOD_ORDERINGS, ND_MIN_DOFS, PREFERENCE, FactorInfo, Factorization, analyze,
                       available_backends, check_backend, default_backend, minimum_degree, use_backend)
from .direct import RESIDUAL_RTOL, Factor, SolveInfo, SolveResult, factorize, solve, solve_checked
from .multifrontal import MultifrontalCholesky
from .ordering import dissection_order, dissection_tree, dof_permutation, nested_dissection, node_graph
from .threads import blas_threads, default_threads

__all__ = ["CHOLMOD_ORDERINGS", "ND_MIN_DOFS", "PREFERENCE", "RESIDUAL_RTOL", "Factor", "FactorInfo",
           "Factorization", "MultifrontalCholesky", "SolveInfo", "SolveResult", "analyze", "available_backends",
           "blas_threads", "check_backend", "default_backend", "default_threads", "dissection_order",
           "dissection_tree", "dof_permutation", "factorize", "minimum_degree", "nested_dissection",
           "node_graph", "solve", "solve_checked", "use_backend"]
