"""Sparse direct solvers of symmetric stiffness matrices behind one interface.

:func:`analyze` does the part that depends on the sparsity pattern only (ordering,
symbolic factorisation) and returns a :class:`Factorization`; its
:meth:`~Factorization.factor` / :meth:`~Factorization.refactor` factorise values of
that pattern (a Newton loop analyses once and refactors per step) and
:meth:`~Factorization.solve` solves with the last factor. Every factorisation reports
a :class:`FactorInfo`.

Backends (:func:`available_backends`):

- ``"multifrontal"`` (ours, always present): the nested-dissection multifrontal
  Cholesky (:mod:`wovenscan.sparse.multifrontal`) where node coordinates are given and
  the matrix has at least :data:`ND_MIN_DOFS` rows, else -- and wherever the inertia is
  asked for -- the supernodal LDLᵀ on a minimum-degree ordering
  (:mod:`wovenscan.sparse._ldl`).
- ``"cholmod"``: CHOLMOD's supernodal Cholesky (Chen, Davis, Hager & Rajamanickam
  2008, ACM Trans. Math. Softw. 35(3) 22) through scikit-sparse, ordering ``"amd"``,
  ``"metis"`` or ``"nesdis"`` (CHOLMOD's nested dissection on METIS bisections); with
  ``inertia=True`` its simplicial LDLᵀ without pivoting (the pivots D give the inertia,
  as ours do; compiled C, nothing to compile on a first run, but slower to refactor
  than ours at every size measured: ``pipelines/results/inertia_backends.md``).
- ``"pardiso"``: MKL PARDISO through pypardiso (Schenk & Gärtner 2004, Future Gener.
  Comput. Syst. 20(3) 475), symmetric positive definite or, with ``indefinite=True``,
  symmetric indefinite with Bunch--Kaufman pivoting; an optional extra.
- ``"superlu"``: scipy's SuperLU (Li 2005, ACM Trans. Math. Softw. 31(3) 302),
  minimum degree on Aᵀ+A with diagonal pivots, or (``ordering="colamd"``) COLAMD with
  partial pivoting for indefinite matrices.

The default (:func:`default_backend`) is the first installed one of
:data:`PREFERENCE`, the order measured by ``pipelines/bench_solver.py --peers`` on the
project's meshes (``pipelines/results/solver_peers.md``). :func:`use_backend` sets the
backend for the calls made inside a ``with`` block (the CLI's ``--solver``).
"""

from __future__ import annotations

import contextlib
import contextvars
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SolverError
from .multifrontal import _csc

#: backends in the order of their measured order + factor + solve times on the Bi3
#: stiffness from 1e3 to 1e5 nodes (``pipelines/results/solver_peers.md``; ours and
#: PARDISO trade places at 1e5 nodes with the machine's load, CHOLMOD is behind both)
PREFERENCE = ("multifrontal", "pardiso", "cholmod", "superlu")
#: below this many DOFs ``"multifrontal"`` uses its supernodal LDLᵀ: the per-front
#: overhead of the multifrontal tree outweighs its BLAS-3 speed on small systems
ND_MIN_DOFS = 6000
#: CHOLMOD orderings (scikit-sparse's ``ordering_method``)
CHOLMOD_ORDERINGS = ("amd", "metis", "nesdis", "best")

_ACTIVE = contextvars.ContextVar("wovenscan_sparse_backend", default=None)


@dataclass
class FactorInfo:
    """What a factorisation did.

    Attributes
    ----------
    backend : str
        Backend name (:data:`PREFERENCE`).
    method : str
        The factorisation and its ordering, e.g. "multifrontal-nd", "ldl-mmd",
        "cholmod-amd", "pardiso-spd", "superlu-mmd".
    n : int
        Rows of the matrix.
    fill : int
        Nonzeros of the factor(s) (L, or L + U for SuperLU); -1 where the backend does
        not report it.
    positive_definite : bool or None
        Whether the factor certifies that the matrix is positive definite (a Cholesky
        that succeeded, or an LDLᵀ without a pivot ≤ 0); None where it cannot tell.
    negative_pivots : int or None
        Pivots ≤ 0 of an LDLᵀ (the matrix's non-positive eigenvalues, by Sylvester's
        law of inertia); None for the other factorisations.
    times : dict
        Seconds per phase ("analyze", "factor" and the backend's own).
    """

    backend: str
    method: str
    n: int
    fill: int = -1
    positive_definite: bool | None = None
    negative_pivots: int | None = None
    times: dict = field(default_factory=dict)


# ============================================================================ backends
class _Backend:
    """One backend's analysis and factor (subclasses implement the three phases)."""

    name = ""

    @staticmethod
    def installed() -> bool:
        return True

    def __init__(self, K: sp.csc_matrix, coords, dof_node, options: dict):
        self.n = K.shape[0]
        self.pattern = (K.indptr, K.indices)  # the caller's arrays (no copy)
        self.options = options
        self.method = self.name
        self.fill = -1
        self.times: dict = {}

    def factor(self, K: sp.csc_matrix) -> tuple:
        """Numeric factorisation; returns (positive_definite, negative_pivots)."""
        raise NotImplementedError

    def matches(self, indptr, indices) -> bool:
        """Whether a CSR/CSC structure is the analysed one."""
        p, i = self.pattern
        return (indptr is p and indices is i) or (len(indptr) == len(p) and len(indices) == len(i)
                                                  and np.array_equal(indptr, p) and np.array_equal(indices, i))

    def solve(self, b: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class _Multifrontal(_Backend):
    name = "multifrontal"

    def __init__(self, K, coords, dof_node, options):
        super().__init__(K, coords, dof_node, options)
        nd = coords is not None and dof_node is not None and not options.get("inertia") and (
            self.n >= ND_MIN_DOFS or options.get("ordering") == "nd")
        t0 = time.perf_counter()
        if nd:
            from .multifrontal import MultifrontalCholesky
            from .ordering import dissection_order

            perm, key, depth = dissection_order(K, coords, dof_node, leaf=options.get("leaf"))
            t1 = time.perf_counter()
            self._mf = MultifrontalCholesky(K, key, depth, perm=perm, threads=options.get("threads"),
                                            numeric=False)
            self.perm, self.method, self.fill = perm, "multifrontal-nd", self._mf.fill
            self.times = {"order": t1 - t0, "symbolic": self._mf.times["symbolic"]}
        else:
            from ._ldl import SupernodalLDL

            self._mf = None
            self.ldl = SupernodalLDL(K.indptr, K.indices, minimum_degree(K))
            self.method, self.fill = "ldl-mmd", self.ldl.nnz_L
            self.times = {"order_symbolic": time.perf_counter() - t0}

    def factor(self, K):
        if self._mf is not None:
            self._mf.refactor(K)
            self.times["numeric"] = self._mf.times["numeric"]
            return True, None
        if not self.ldl.factor(K.data):
            raise SolverError("LDLᵀ: zero or non-finite pivot (singular or too indefinite for a factor "
                              "without pivoting)")
        neg = int((self.ldl.D <= 0).sum())
        return neg == 0, neg

    def matches(self, indptr, indices) -> bool:
        return self.ldl.matches(indptr, indices) if self._mf is None else super().matches(indptr, indices)

    @property
    def pivots(self):
        return None if self._mf is not None else self.ldl.D

    def solve(self, b):
        if self._mf is None:
            return self.ldl.substitute(b)
        y = self._mf.solve(b[self.perm])
        x = np.empty_like(y)
        x[self.perm] = y
        return x


class _Cholmod(_Backend):
    name = "cholmod"

    @staticmethod
    def installed() -> bool:
        return _importable("sksparse.cholmod")

    def __init__(self, K, coords, dof_node, options):
        super().__init__(K, coords, dof_node, options)
        from sksparse import cholmod

        ordering = options.get("ordering") or "amd"
        if ordering not in CHOLMOD_ORDERINGS:
            raise SolverError(f"cholmod: unknown ordering {ordering!r}; use one of {', '.join(CHOLMOD_ORDERINGS)}")
        self.inertia = bool(options.get("inertia"))
        t0 = time.perf_counter()
        self._f = cholmod.analyze(K, mode="simplicial" if self.inertia else "supernodal", ordering_method=ordering)
        self.method = f"cholmod-ldl-{ordering}" if self.inertia else f"cholmod-{ordering}"
        self.times = {"analyze": time.perf_counter() - t0}
        self.D = None

    def factor(self, K):
        from sksparse.cholmod import CholmodNotPositiveDefiniteError

        try:
            self._f.cholesky_inplace(K)
        except CholmodNotPositiveDefiniteError as exc:
            # LDLᵀ: a zero pivot (CHOLMOD reports it as "not positive definite")
            self.D = None
            what = "a zero pivot (singular or too indefinite for a factor without pivoting)" if self.inertia \
                else "matrix is not positive definite"
            raise SolverError(f"{what} (CHOLMOD: {exc})") from None
        if not self.inertia:
            return True, None
        self.D = self._f.D()
        if not np.isfinite(self.D).all():
            raise SolverError("LDLᵀ (CHOLMOD): non-finite pivot")
        neg = int((self.D <= 0).sum())
        return neg == 0, neg

    @property
    def pivots(self):
        return self.D

    def solve(self, b):
        return self._f(b)


class _Pardiso(_Backend):
    name = "pardiso"

    @staticmethod
    def installed() -> bool:
        return _importable("pypardiso")

    def __init__(self, K, coords, dof_node, options):
        super().__init__(K, coords, dof_node, options)
        from pypardiso import PyPardisoSolver

        indefinite = bool(options.get("indefinite"))
        # PARDISO's symmetric types read the upper triangle of a CSR matrix
        self._solver = PyPardisoSolver(mtype=-2 if indefinite else 2)
        self._solver.set_statistical_info_off()
        self.method = "pardiso-indefinite" if indefinite else "pardiso-spd"
        self._A = None

    def factor(self, K):
        from pypardiso.pardiso_wrapper import PyPardisoError

        self._A = sp.triu(K, format="csr")
        self._A.sort_indices()
        try:
            self._solver.factorize(self._A)
        except PyPardisoError as exc:
            raise SolverError(f"matrix is not positive definite or singular (PARDISO: {exc})") from None
        return (None if self.options.get("indefinite") else True), None

    def solve(self, b):
        return self._solver.solve(self._A, np.asarray(b, np.float64))

    def __del__(self):  # MKL keeps the factor until told to release it
        try:
            self._solver.free_memory(everything=True)
        except Exception:  # noqa: BLE001 - interpreter shutdown, a failed factorisation
            pass


class _SuperLU(_Backend):
    name = "superlu"

    def __init__(self, K, coords, dof_node, options):
        super().__init__(K, coords, dof_node, options)
        self.ordering = options.get("ordering") or "mmd"
        if self.ordering not in ("mmd", "colamd"):
            raise SolverError(f"superlu: unknown ordering {self.ordering!r}; use 'mmd' or 'colamd'")
        self.method = f"superlu-{self.ordering}"

    def factor(self, K):
        try:
            if self.ordering == "mmd":
                self._lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                     options={"SymmetricMode": True})
            else:
                self._lu = spla.splu(K, permc_spec="COLAMD")
        except RuntimeError as exc:
            raise SolverError(f"stiffness matrix is singular ({exc}); check the supports "
                              "(rigid-body modes or mechanisms)") from None
        self.fill = int(self._lu.L.nnz + self._lu.U.nnz)
        return None, None

    def solve(self, b):
        return self._lu.solve(b)


_BACKENDS = {c.name: c for c in (_Multifrontal, _Cholmod, _Pardiso, _SuperLU)}


def _importable(module: str) -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def minimum_degree(K: sp.spmatrix) -> np.ndarray:
    """Minimum-degree ordering on Aᵀ+A (SuperLU's, from one symmetric-mode
    factorisation; George & Liu 1989, SIAM Rev. 31(1) 1); reverse Cuthill--McKee
    where that factorisation fails. Returns ``perm`` (row ``perm[k]`` eliminated k-th)."""
    Kc = _csc(K)
    try:
        lu = spla.splu(Kc, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
        return np.argsort(lu.perm_c)
    except RuntimeError:
        from scipy.sparse.csgraph import reverse_cuthill_mckee

        return np.asarray(reverse_cuthill_mckee(sp.csr_matrix(Kc), symmetric_mode=True), np.int64)


# ============================================================================ interface
def available_backends() -> tuple:
    """Names of the installed backends, in :data:`PREFERENCE` order."""
    return tuple(name for name in PREFERENCE if _BACKENDS[name].installed())


def default_backend() -> str:
    """The backend used where none is named: the one set by :func:`use_backend`, else the
    first installed one of :data:`PREFERENCE`."""
    return _ACTIVE.get() or available_backends()[0]


def check_backend(name: str) -> str:
    """``name`` if it is a known, installed backend; else a :class:`SolverError` naming
    the installed ones."""
    if name not in _BACKENDS:
        raise SolverError(f"solver: unknown backend {name!r}; use one of {', '.join(PREFERENCE)}")
    if not _BACKENDS[name].installed():
        raise SolverError(f"solver: backend {name!r} is not installed here (installed: "
                          f"{', '.join(available_backends())})")
    return name


@contextlib.contextmanager
def use_backend(name: str | None):
    """Within the block, :func:`analyze` and :func:`wovenscan.sparse.solve` use backend
    ``name`` where the caller names none (None: the default)."""
    token = _ACTIVE.set(check_backend(name) if name is not None else None)
    try:
        yield
    finally:
        _ACTIVE.reset(token)


class Factorization:
    """The analysis of one sparsity pattern and the last factor of values on it.

    Made by :func:`analyze`. ``factor(K)`` / ``refactor(K)`` factorise a matrix of the
    analysed pattern, ``solve(b)`` solves with the last factor.

    Attributes
    ----------
    backend : str
    n : int
    info : FactorInfo or None
        Of the last factorisation (None before the first).
    """

    def __init__(self, impl: _Backend, analyze_s: float):
        self._impl = impl
        self.backend = impl.name
        self.n = impl.n
        self._analyze_s = analyze_s
        self.info: FactorInfo | None = None

    def factor(self, K) -> FactorInfo:
        """Factorise K (the analysed pattern, new values).

        Parameters
        ----------
        K : (n, n) sparse or (nnz,) float
            A matrix of the analysed pattern, or its values in the analysed
            matrix's ``data`` order (saves building a matrix in a Newton loop).

        Raises
        ------
        SolverError
            K has another shape, or the factorisation failed (not positive definite for
            a Cholesky, a zero pivot, singular).
        """
        t0 = time.perf_counter()
        if isinstance(K, np.ndarray):
            indptr, indices = self._impl.pattern
            if K.shape != indices.shape:
                raise SolverError(f"K: expected {len(indices)} values (the analysed pattern), got {K.shape}")
            Kc = sp.csc_matrix((K, indices, indptr), shape=(self.n, self.n))
        else:
            Kc = _csc(K)
        if Kc.shape != (self.n, self.n):
            raise SolverError(f"K: expected shape ({self.n}, {self.n}) (the analysed pattern), got {Kc.shape}")
        pd, neg = self._impl.factor(Kc)
        impl = self._impl
        times = {"analyze": self._analyze_s, "factor": time.perf_counter() - t0, **impl.times}
        self.info = FactorInfo(impl.name, impl.method, self.n, impl.fill, pd, neg, times)
        return self.info

    refactor = factor

    def matches(self, indptr, indices) -> bool:
        """Whether a CSR (= CSC, symmetric) structure is the analysed pattern."""
        return self._impl.matches(indptr, indices)

    @property
    def pivots(self) -> np.ndarray | None:
        """(n,) pivots D of the last LDLᵀ factor (in elimination order); None for the
        Cholesky and LU factorisations."""
        return getattr(self._impl, "pivots", None)

    def solve(self, b: np.ndarray) -> np.ndarray:
        """x with K x = b for the last factored K; b (n,) or (n, k)."""
        if self.info is None:
            raise SolverError("Factorization.solve: factor a matrix first")
        b = np.asarray(b, np.float64)
        if b.shape[:1] != (self.n,):
            raise SolverError(f"b: expected {self.n} rows, got {b.shape[0] if b.ndim else 0}")
        return self._impl.solve(b)


def analyze(K: sp.spmatrix, coords: np.ndarray | None = None, *, dof_node: np.ndarray | None = None,
            backend: str | None = None, **options) -> Factorization:
    """Analyse the sparsity pattern of a symmetric matrix for repeated factorisation.

    Parameters
    ----------
    K : (m, m) sparse
        Symmetric matrix, both triangles stored (its values are not used here).
    coords : (n, 3) float, optional
        Node coordinates (mm), for the nested-dissection ordering of ``"multifrontal"``.
    dof_node : (m,) int, optional
        Node (row of ``coords``) of each row of K; needed with ``coords``.
    backend : str, optional
        One of :func:`available_backends`; default :func:`default_backend`.
    **options
        ``ordering`` (``"multifrontal"``: "nd" forces nested dissection on any size;
        ``"cholmod"``: :data:`CHOLMOD_ORDERINGS`; ``"superlu"``: "mmd" or "colamd"),
        ``inertia`` (``"multifrontal"``: our LDLᵀ, ``"cholmod"``: CHOLMOD's simplicial
        LDLᵀ; their pivots count the negative eigenvalues), ``indefinite`` (``"pardiso"``: Bunch--Kaufman pivoting),
        ``threads`` and ``leaf`` (nested dissection, :mod:`wovenscan.sparse.multifrontal`).

    Returns
    -------
    Factorization

    Raises
    ------
    SolverError
        Unknown or missing backend, bad ``coords`` / ``dof_node``.
    """
    name = check_backend(backend) if backend is not None else default_backend()
    Kc = _csc(K)
    if Kc.shape[0] != Kc.shape[1]:
        raise SolverError(f"K: expected a square matrix, got shape {Kc.shape}")
    t0 = time.perf_counter()
    impl = _BACKENDS[name](Kc, coords, dof_node, options)
    return Factorization(impl, time.perf_counter() - t0)
