"""One-shot direct solves with a residual check and a fallback chain.

:func:`solve` factorises K once and checks the backward error of the solution, with up
to :data:`REFINE_STEPS` steps of iterative refinement; where the factorisation fails
(not positive definite, singular) or the refined backward error still exceeds
:data:`RESIDUAL_RTOL`, the next factorisation of the chain is tried. The chain starts
with the backend asked for (:mod:`wovenscan.sparse.backends`), by default ours: the
nested-dissection multifrontal Cholesky where node coordinates are given and K has
:data:`~wovenscan.sparse.backends.ND_MIN_DOFS` rows or more (the fastest measured there,
``pipelines/results/solver_peers.md``), else SuperLU in symmetric mode; and goes on
with the fastest factorisations that can take a matrix the first refused, by measured
cost (``pipelines/results/solver_fallback.md``): below
:data:`SUPERLU_FIRST_MAX_DOFS` rows SuperLU with diagonal pivots, then PARDISO's
symmetric indefinite factorisation (where installed) and CHOLMOD's supernodal
Cholesky (where installed, unless the matrix was found indefinite); from there on
PARDISO (where installed), our own LDLᵀ on the same ordering, CHOLMOD, then SuperLU;
last SuperLU with partial pivoting (indefinite tangents near limit points).

:func:`factorize` / :class:`Factor` are the single factorisations of the chain by
their ordering names ("nd", "mmd", "colamd").
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import SolverError
from . import backends as bk
from .multifrontal import _csc
from .ordering import LEAF_NODES

#: normwise backward error ‖K x − b‖∞ / (‖K‖∞ ‖x‖∞ + ‖b‖∞) (Rigal & Gaches 1967; Higham
#: 2002, Thm 7.1) above which a factor is rejected: a stable factorisation stays near the
#: unit round-off whatever the conditioning, so only an unstable factor (LDLᵀ without
#: pivoting of an indefinite K) or a wrong one exceeds it. The relative residual
#: ‖K x − b‖/‖b‖ is no such test: it grows with the condition number (a thin plate's
#: membrane/bending ratio ~ (L/t)² puts every backend near 1e-8)
RESIDUAL_RTOL = 1e-8
#: steps of iterative refinement (x += K̃⁻¹(b − K x), Wilkinson 1963; Higham 2002, ch. 12)
#: before a factor whose backward error exceeds :data:`RESIDUAL_RTOL` is rejected: they
#: repair a factor that is stable enough to contract (a small pivot growth)
REFINE_STEPS = 2
#: relative residual ‖K x − b‖/‖b‖ above which the last factorisation's answer is refused
#: as no solution: a stable solve of a nonsingular K leaves at most ~ u·cond(K) (1e-3 at
#: cond 1e13), while b outside the range of a singular K (a mechanism, missing
#: supports) leaves a residual of order one whatever the factorisation
SINGULAR_RESIDUAL = 1e-2
#: rows below which a matrix ours refuses goes to SuperLU's symmetric mode before the
#: installed peers: there it costs less than PARDISO's indefinite analysis and
#: factorisation (which take ~0.3 s whatever the size below 1e4 rows), while above it
#: SuperLU's minimum-degree fill outgrows PARDISO's nested dissection (the two cross
#: near 6e4 rows on the plate of ``pipelines/bench_solver_fallback.py``)
SUPERLU_FIRST_MAX_DOFS = 60000


@dataclass
class Factor:
    """A factorisation of a symmetric matrix K, ready to solve.

    Attributes
    ----------
    method : str
        "multifrontal-nd" (nested-dissection multifrontal Cholesky), "superlu-mmd"
        (SuperLU, minimum degree on Aᵀ+A, diagonal pivots) or "superlu-colamd"
        (COLAMD, partial pivoting; indefinite matrices).
    fill : int
        Nonzeros of the factor(s): L for the Cholesky, L + U for SuperLU.
    perm : (m,) int or None
        DOF permutation (``perm[k]`` eliminated k-th) for "multifrontal-nd".
    times : dict
        Seconds per phase ("order", "factor" and the Cholesky's own phases).
    """

    method: str
    fill: int
    perm: np.ndarray | None = None
    times: dict = field(default_factory=dict)
    _impl: object = None

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x with K x = b; b (m,) or (m, k)."""
        b = np.asarray(b, np.float64)
        if self.perm is None:
            return self._impl.solve(b)
        y = self._impl.solve(b[self.perm])
        x = np.empty_like(y)
        x[self.perm] = y
        return x


def _resolve_ordering(ordering, m, coords, dof_node):
    if ordering not in ("auto", "nd", "mmd", "colamd"):
        raise SolverError(f"ordering: unknown value {ordering!r}; use 'auto', 'nd', 'mmd' or 'colamd'")
    if ordering == "auto":
        return "nd" if coords is not None and dof_node is not None and m >= bk.ND_MIN_DOFS else "mmd"
    if ordering == "nd" and (coords is None or dof_node is None):
        raise SolverError("ordering 'nd': needs coords (node coordinates) and dof_node (node of each DOF)")
    return ordering


def factorize(K: sp.spmatrix, *, coords: np.ndarray | None = None, dof_node: np.ndarray | None = None,
              ordering: str = "auto", leaf: int = LEAF_NODES, threads: int | None = None) -> Factor:
    """Factorise a symmetric stiffness matrix.

    Parameters
    ----------
    K : (m, m) sparse
        Symmetric matrix (CSR or CSC); positive definite for "nd".
    coords : (n, 3) float, optional
        Node coordinates (mm), for the nested-dissection ordering.
    dof_node : (m,) int, optional
        Node (row of ``coords``) of each DOF (row of K).
    ordering : {"auto", "nd", "mmd", "colamd"}
        "nd": nested dissection from ``coords`` and the multifrontal Cholesky;
        "mmd": SuperLU with minimum degree on Aᵀ+A and diagonal pivots (symmetric
        mode); "colamd": SuperLU with partial pivoting (indefinite matrices);
        "auto": "nd" when coordinates are given and K has at least
        :data:`~wovenscan.sparse.backends.ND_MIN_DOFS` rows, else "mmd".
    leaf : int
        Nested dissection: parts below this many nodes are not split.
    threads : int, optional
        "nd": worker and BLAS threads (default: OpenBLAS's own thread setting,
        :func:`~wovenscan.sparse.threads.default_threads`).

    Raises
    ------
    SolverError
        Bad arguments, a singular matrix, or (for "nd") a matrix that is not positive
        definite.
    """
    Kc = _csc(K)
    method = _resolve_ordering(ordering, Kc.shape[0], coords, dof_node)
    if method == "nd":
        fac = bk.analyze(Kc, coords, dof_node=dof_node, backend="multifrontal", ordering="nd", leaf=leaf,
                         threads=threads)
        info = fac.factor(Kc)
        return Factor(info.method, info.fill, fac._impl.perm, _legacy_times(info), fac._impl._mf)
    fac = bk.analyze(Kc, backend="superlu", ordering=method)
    info = fac.factor(Kc)
    return Factor(info.method, info.fill, None, _legacy_times(info), fac._impl._lu)


@dataclass
class SolveInfo:
    """How :func:`solve_checked` (and :func:`solve`) got its answer.

    Attributes
    ----------
    method : str
        The factorisation that was kept (:attr:`FactorInfo.method`).
    residual : float
        ‖K x − b‖ / ‖b‖.
    tried : list of str
        Factorisations tried before it, with the reason each was rejected.
    fill : int
    times : dict
    backend : str
        The backend of the kept factorisation.
    """

    method: str
    residual: float
    tried: list = field(default_factory=list)
    fill: int = 0
    times: dict = field(default_factory=dict)
    backend: str = ""


#: the steps of the fallback chain: (backend, options)
_STEPS = {"nd": ("multifrontal", {"ordering": "nd"}), "ldl": ("multifrontal", {"inertia": True}),
          "pardiso": ("pardiso", {"indefinite": True}), "pardiso-spd": ("pardiso", {}),
          "cholmod": ("cholmod", {"ordering": "amd"}), "mmd": ("superlu", {"ordering": "mmd"}),
          "colamd": ("superlu", {"ordering": "colamd"})}


def _chain(first: str, backend: str | None, m: int) -> list:
    """Step names of the fallback chain (:data:`_STEPS`) of an (m, m) matrix.

    No backend named: ``first`` (the resolved ordering) decides -- "nd" (large, with
    coordinates): ours, then the fallbacks (:func:`_fallbacks`); "mmd" (small, or no
    coordinates): SuperLU, then COLAMD.
    A backend named: that backend first ("multifrontal": "nd" or, small, our LDLᵀ),
    then the others in the same order.
    """
    if backend is None:
        if first == "nd":
            return ["nd"] + _fallbacks(m)
        return {"mmd": ["mmd", "colamd"], "colamd": ["colamd"]}[first]
    head = {"multifrontal": "nd" if first == "nd" else "ldl", "pardiso": "pardiso-spd", "cholmod": "cholmod",
            "superlu": "mmd"}[backend]
    return [head] + [s for s in _fallbacks(m) if s != head]


def _fallbacks(m: int) -> list:
    """The factorisations after ours, fastest first by measurement on matrices ours
    refuses (``pipelines/results/solver_fallback.md``): below
    :data:`SUPERLU_FIRST_MAX_DOFS` rows SuperLU's symmetric mode, then the installed
    peers (PARDISO's indefinite factorisation, CHOLMOD); from there on PARDISO where
    installed, then our own LDLᵀ on the same nested-dissection ordering (no pivoting:
    its answer passes the same backward-error test or the next step is tried; 1.4-1.5x
    our Cholesky at 1.2e5-3e5 rows, where SuperLU's fill grows faster), CHOLMOD,
    SuperLU; COLAMD with partial pivoting last."""
    peers = [s for s in ("pardiso", "cholmod") if bk._BACKENDS[_STEPS[s][0]].installed()]
    if m < SUPERLU_FIRST_MAX_DOFS:
        return ["mmd"] + peers + ["colamd"]
    return [s for s in ("pardiso",) if s in peers] + ["ldl"] + [s for s in ("cholmod",) if s in peers] + \
        ["mmd", "colamd"]


def _factor_step(step: str, K, coords, dof_node):
    name, opts = _STEPS[step]
    fac = bk.analyze(K, coords, dof_node=dof_node, backend=name, **opts)
    fac.factor(K)
    return fac


@dataclass
class SolveResult:
    """What :func:`solve_checked` returns.

    Attributes
    ----------
    x : (m,) or (m, k) float
        The solution of K x = b.
    info : SolveInfo
        How it was obtained (the factorisation kept, the residual, the ones rejected).
    """

    x: np.ndarray
    info: SolveInfo


def solve(K: sp.spmatrix, b: np.ndarray, *, coords: np.ndarray | None = None,
          dof_node: np.ndarray | None = None, ordering: str = "auto", info: bool = False,
          backend: str | None = None) -> np.ndarray:
    """Direct sparse solve of K x = b (b (m,) or (m, k)) with a residual check.

    :func:`solve_checked` is the same solve returning the solution with its
    :class:`SolveInfo`.

    Parameters
    ----------
    K : (m, m) sparse
        Symmetric matrix.
    b : (m,) or (m, k) float
    coords, dof_node :
        Node coordinates and the node of each DOF (nested dissection; see
        :func:`factorize`).
    ordering : {"auto", "nd", "mmd", "colamd"}
        First factorisation of our backend (:func:`factorize`).
    info : bool
        Deprecated: ``True`` returns the tuple ``(x, SolveInfo)`` with a
        :class:`DeprecationWarning`, for callers written before :func:`solve_checked`.
    backend : str, optional
        Start the chain with this backend (:func:`~wovenscan.sparse.backends.available_backends`);
        default: the one set by :func:`~wovenscan.sparse.backends.use_backend`, else ours.

    Returns
    -------
    x : (m,) or (m, k) float

    Raises
    ------
    SolverError
        K is singular (rigid-body modes or mechanisms), or every factorisation failed.
    """
    res = solve_checked(K, b, coords=coords, dof_node=dof_node, ordering=ordering, backend=backend)
    if info:
        warnings.warn("sparse.solve(..., info=True) is deprecated; use sparse.solve_checked(...), which returns "
                      "a SolveResult with .x and .info", DeprecationWarning, stacklevel=2)
        return res.x, res.info
    return res.x


def solve_checked(K: sp.spmatrix, b: np.ndarray, *, coords: np.ndarray | None = None,
                  dof_node: np.ndarray | None = None, ordering: str = "auto",
                  backend: str | None = None) -> SolveResult:
    """:func:`solve`, returning the solution with how it was obtained.

    Parameters are those of :func:`solve`.

    Returns
    -------
    SolveResult
        ``x`` (m,) or (m, k) and ``info`` (:class:`SolveInfo`).

    Raises
    ------
    SolverError
        K is singular (rigid-body modes or mechanisms), or every factorisation failed.
    """
    b = np.asarray(b, np.float64)
    Kc = _csc(K)
    backend = bk.check_backend(backend) if backend is not None else bk._ACTIVE.get()
    first = _resolve_ordering(ordering, Kc.shape[0], coords, dof_node)
    chain = _chain(first, backend, Kc.shape[0])
    bn = max(float(np.linalg.norm(b)), 1e-300)
    knorm = float(abs(Kc).sum(axis=1).max()) if Kc.nnz else 0.0        # ‖K‖∞
    tried = []
    for k, step in enumerate(chain):
        last = k == len(chain) - 1
        if step == "cholmod" and any("not positive definite" in t for t in tried):
            continue  # a Cholesky of an indefinite matrix fails as well
        try:
            fac = _factor_step(step, Kc, coords, dof_node)
        except SolverError as exc:
            if last:
                raise
            tried.append(f"{step}: {exc}")
            continue
        x = fac.solve(b)
        if not np.all(np.isfinite(x)):
            if last:
                raise SolverError("stiffness matrix is singular (non-finite solution); check the supports")
            tried.append(f"{step}: non-finite solution")
            continue
        x, eta = _refined(fac, Kc, b, x, knorm)
        if eta > RESIDUAL_RTOL and not last:
            tried.append(f"{step}: backward error {eta:.2e} > {RESIDUAL_RTOL:g}")
            continue
        res = float(np.linalg.norm(Kc @ x - b)) / bn
        if res > SINGULAR_RESIDUAL:
            if not last:
                tried.append(f"{step}: residual {res:.2e}")
                continue
            raise SolverError(f"stiffness matrix is singular (relative residual {res:.2g} of the best solve); check "
                              "the supports for rigid-body modes or mechanisms")
        return SolveResult(x, SolveInfo(fac.info.method, res, tried, fac.info.fill, _legacy_times(fac.info),
                                        fac.backend))


def _backward_error(K, x, b, r, knorm) -> float:
    """Normwise backward error ‖r‖∞ / (‖K‖∞ ‖x‖∞ + ‖b‖∞) of x (r = b − K x)."""
    den = knorm * float(np.abs(x).max(initial=0.0)) + float(np.abs(b).max(initial=0.0))
    return float(np.abs(r).max(initial=0.0)) / max(den, 1e-300)


def _refined(fac, K, b, x, knorm):
    """x after up to :data:`REFINE_STEPS` steps of iterative refinement while its backward
    error exceeds :data:`RESIDUAL_RTOL`, and that backward error. A step that does not
    lower it (a factor too far from K to contract) ends the refinement."""
    r = b - K @ x
    eta = _backward_error(K, x, b, r, knorm)
    for _ in range(REFINE_STEPS):
        if eta <= RESIDUAL_RTOL:
            break
        x_new = x + fac.solve(r)
        r_new = b - K @ x_new
        eta_new = _backward_error(K, x_new, b, r_new, knorm)
        if not eta_new < eta:
            break
        x, r, eta = x_new, r_new, eta_new
    return x, eta


def _legacy_times(fi: bk.FactorInfo) -> dict:
    """Phase times under the names :class:`Factor` uses ("order", "factor", "symbolic",
    "numeric" for the multifrontal Cholesky; "factor" alone for the others)."""
    t = fi.times
    if fi.method == "multifrontal-nd":
        return {"order": t["order"], "factor": t["analyze"] - t["order"] + t["factor"], "symbolic": t["symbolic"],
                "numeric": t["numeric"]}
    return {"factor": t["analyze"] + t["factor"]}
