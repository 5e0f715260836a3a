"""The bar-and-hinge model: element sets, evaluation, section-property calibration.

A :class:`Model` holds reference coordinates ``x0`` and these element families:

- :class:`BarSet` -- independent bars (energy ``C·w(e)``, C = E·A·L, e the bar strain);
- :class:`MembraneSet` -- triangles whose three edge strains are coupled by the CST
  matrix (bars with a coupled law; reproduces Y = E·h and ν exactly);
- :class:`HingeSet` -- rotational springs across edges (bending inside panels, creases);
- :class:`PlateSet` -- coupled-hinge plate triangles (the earlier bending model);
- :class:`~wovenscan.solver.ebst.ShellSet` -- rotation-free shell triangles that pass the
  patch test on any mesh (the default bending of :func:`model_from_mesh`).

:meth:`Model.evaluate` returns energy, internal force and tangent stiffness at a state,
assembled with a :class:`~wovenscan.solver.blockpattern.BlockPattern` built once. Two
backends give the same numbers to round-off: ``numba`` (default) runs one fused compiled
kernel per family that scatters straight into the CSR ``data`` array through a
precomputed index map (:mod:`wovenscan.solver._kernels`); ``numpy`` is the vectorized
reference (:mod:`wovenscan.solver.elements`). The kernels read the element sets' arrays
converted once (float64/int64, contiguous): replace an array to change a model, or mutate
it in place only when it already has that type.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..errors import SolverError
from . import ebst
from . import elements as el
from .blockpattern import BlockPattern

_CHUNK = 65536
_BAR_PAIRS = np.array([[0, 1]])
_TRI_PAIRS = np.array([[0, 1], [1, 2], [2, 0]])
HINGE_BEND = 0
HINGE_FOLD = 1


@dataclass
class BarSet:
    """Independent bars.

    Attributes
    ----------
    nodes : (m, 2) int
    rest : (m,) float
        Rest lengths (mm).
    C : (m,) float
        E·A·L (N·mm); the energy is ``C·w(e)``.
    area : (m,) float
        Cross-section areas (mm²), for reporting.
    measure : {"engineering", "green"}
    law : {"linear", "ogden"}
    """

    nodes: np.ndarray
    rest: np.ndarray
    C: np.ndarray
    area: np.ndarray
    measure: str = "engineering"
    law: str = "linear"

    def __len__(self):
        return len(self.nodes)


@dataclass
class MembraneSet:
    """CST-coupled edge triangles (membrane).

    Attributes
    ----------
    nodes : (m, 3) int
    rest : (m, 3) float
        Rest lengths of edges (0,1), (1,2), (2,0).
    C : (m, 3, 3) float
        Edge-strain stiffness (N·mm), see :func:`~wovenscan.solver.elements.cst_matrix`.
    measure : {"engineering", "green"}
    """

    nodes: np.ndarray
    rest: np.ndarray
    C: np.ndarray
    measure: str = "engineering"

    def __len__(self):
        return len(self.nodes)


@dataclass
class HingeSet:
    """Rotational springs.

    Attributes
    ----------
    nodes : (m, 4) int
        (j, k, i, l): axis j→k, wings i, l (θ = π flat).
    theta0 : (m,) float
        Rest angles (rad).
    k : (m,) float
        Initial rotational stiffness (N·mm/rad).
    law : (m,) int
        0 linear, 1 enhanced (barriers), 2 superlinear.
    theta1, theta2 : (m,) float
        Barrier partition angles of the enhanced law (rad).
    kind : (m,) int
        :data:`HINGE_BEND` (panel bending) or :data:`HINGE_FOLD` (crease).
    """

    nodes: np.ndarray
    theta0: np.ndarray
    k: np.ndarray
    law: np.ndarray = None
    theta1: np.ndarray = None
    theta2: np.ndarray = None
    kind: np.ndarray = None

    LAWS = ("linear", "enhanced", "superlinear")

    def __post_init__(self):
        m = len(self.nodes)
        self.nodes = np.asarray(self.nodes, dtype=np.int64).reshape(m, 4)
        self.theta0 = np.asarray(self.theta0, dtype=np.float64).reshape(m)
        self.k = np.asarray(self.k, dtype=np.float64).reshape(m)
        self.law = np.zeros(m, np.int64) if self.law is None else np.asarray(self.law, np.int64).reshape(m)
        self.theta1 = np.full(m, np.pi / 4) if self.theta1 is None else np.broadcast_to(np.asarray(self.theta1, float), (m,)).copy()
        self.theta2 = np.full(m, 7 * np.pi / 4) if self.theta2 is None else np.broadcast_to(np.asarray(self.theta2, float), (m,)).copy()
        self.kind = np.zeros(m, np.int64) if self.kind is None else np.asarray(self.kind, np.int64).reshape(m)

    def __len__(self):
        return len(self.nodes)


@dataclass
class PlateSet:
    """Triangles whose bending energy couples the hinge angles of their three edges.

    Attributes
    ----------
    nodes : (m, 6) int
        (v0, v1, v2, o0, o1, o2), o_k the vertex opposite edge (v_k, v_k+1) in the
        neighbouring face.
    mask : (m, 3) bool
        Edges with a neighbour (a bending hinge).
    theta0 : (m, 3) float
        Rest angles (rad).
    C : (m, 3, 3) float
        Coupling matrix (N·mm), see :func:`~wovenscan.solver.elements.plate_matrix`.
    """

    nodes: np.ndarray
    mask: np.ndarray
    theta0: np.ndarray
    C: np.ndarray

    def __len__(self):
        return len(self.nodes)


@dataclass
class Evaluation:
    """Energy, internal force and tangent stiffness at one state.

    Attributes
    ----------
    energy : float
        Total stored energy (N·mm).
    parts : dict
        Energy per family: ``bars``, ``membranes`` (stretching), ``hinges``, ``plates``
        (bending) (N·mm).
    force : (3n,) float
        Internal force ∂U/∂x (N).
    K : scipy.sparse.csr_matrix or None
        Tangent stiffness ∂²U/∂x² (N/mm), full 3n × 3n.
    K_parts : dict or None
        ``stretch`` and ``bend`` tangent matrices when asked for.
    theta : (m_h,) float or None
        Hinge angles.
    """

    energy: float
    parts: dict
    force: np.ndarray
    K: sp.csr_matrix | None = None
    K_parts: dict | None = None
    theta: np.ndarray | None = None


@dataclass
class Model:
    """A bar-and-hinge model.

    Attributes
    ----------
    x0 : (n, 3) float
        Reference coordinates (mm); displacements are measured from them.
    bars, membranes, hinges : element sets or None
    meta : dict
        Calibration record (section properties used, mesh size, ...).
    """

    x0: np.ndarray
    bars: BarSet | None = None
    membranes: MembraneSet | None = None
    hinges: HingeSet | None = None
    meta: dict = field(default_factory=dict)
    plates: PlateSet | None = None
    shells: ebst.ShellSet | None = None

    #: default evaluation backend ("numba" kernels or the "numpy" reference)
    backend = "numba"

    def __post_init__(self):
        self.x0 = np.ascontiguousarray(np.asarray(self.x0, dtype=np.float64).reshape(-1, 3))
        self._pattern = None
        self._klayout = None

    @property
    def n_nodes(self) -> int:
        return len(self.x0)

    @property
    def n_dof(self) -> int:
        return 3 * len(self.x0)

    def families(self):
        out = []
        for name, s in (("bars", self.bars), ("membranes", self.membranes), ("hinges", self.hinges),
                        ("plates", self.plates), ("shells", self.shells)):
            if s is not None and len(s):
                out.append((name, s))
        return out

    @property
    def pattern(self) -> BlockPattern:
        if self._pattern is None:
            self._pattern = BlockPattern(self.n_nodes, [s.nodes for _, s in self.families()])
        return self._pattern

    # ------------------------------------------------------------------------------
    def evaluate(self, x=None, *, u=None, stiffness: bool = True, split: bool = False,
                 geometric: bool = True, backend: str | None = None) -> Evaluation:
        """Energy, internal force and (optionally) tangent stiffness.

        Parameters
        ----------
        x : (n, 3) float, optional
            Positions; or give ``u`` (3n,) displacements from ``x0``.
        stiffness : bool
            Assemble the tangent stiffness.
        split : bool
            Also return the stretching (bars + membranes) and bending (hinges) parts.
        geometric : bool
            Include the stress (initial-stress / geometric) terms of the tangent; False
            gives the material stiffness of the current geometry only.
        backend : {"numba", "numpy"}, optional
            ``numba`` (default, :data:`Model.backend`): fused compiled kernels that
            scatter straight into the CSR arrays (:mod:`wovenscan.solver._kernels`);
            ``numpy``: the vectorized reference implementation
            (:mod:`wovenscan.solver.elements`). Both give the same result to round-off.
        """
        if x is None:
            x = self.x0 if u is None else self.x0 + np.asarray(u, float).reshape(-1, 3)
        x = np.ascontiguousarray(np.asarray(x, dtype=np.float64).reshape(-1, 3))
        backend = self.backend if backend is None else backend
        if backend == "numba":
            return self._evaluate_kernels(x, stiffness, split, geometric)
        if backend != "numpy":
            raise SolverError(f"backend: unknown evaluation backend {backend!r}; choose 'numba' or 'numpy'")
        return self._evaluate_numpy(x, stiffness, split, geometric)

    def _evaluate_numpy(self, x, stiffness, split, geometric) -> Evaluation:
        """:meth:`evaluate` by the vectorized reference implementation, family by family in chunks."""
        n = len(x)
        force = np.zeros(3 * n)
        parts = {"bars": 0.0, "membranes": 0.0, "hinges": 0.0, "plates": 0.0, "shells": 0.0}
        contrib = {"stretch": [], "bend": []}
        theta_all = None
        for fam, (name, s) in enumerate(self.families()):
            m = len(s)
            if name == "hinges":
                theta_all = np.empty(m)
            chunk = _CHUNK // 4 if name in ("plates", "shells") else _CHUNK
            for c0 in range(0, m, chunk):
                rows = slice(c0, min(m, c0 + chunk))
                nodes = s.nodes[rows]
                e, g, H = self._family_energy(name, s, x, rows, stiffness, geometric, theta_all)
                parts[name] += float(e.sum())
                dofs = (3 * nodes[:, :, None] + np.arange(3)).reshape(len(nodes), -1)
                force += np.bincount(dofs.reshape(-1), weights=g.reshape(-1), minlength=3 * n)
                if stiffness:
                    arr = np.arange(rows.start, rows.stop)
                    contrib["bend" if name in ("hinges", "plates", "shells") else "stretch"].append((fam, arr, H))
        K = K_parts = None
        if stiffness:
            pat = self.pattern
            if split:
                bs = pat.assemble_blocks(contrib["stretch"])
                bb = pat.assemble_blocks(contrib["bend"])
                K_parts = {"stretch": pat.to_csr(bs), "bend": pat.to_csr(bb)}
                K = pat.to_csr(bs + bb)
            else:
                K = pat.to_csr(pat.assemble_blocks(contrib["stretch"] + contrib["bend"]))
        return Evaluation(energy=sum(parts.values()), parts=parts, force=force, K=K, K_parts=K_parts,
                          theta=theta_all)

    @staticmethod
    def _family_energy(name, s, x, rows, stiffness, geometric, theta_all):
        """Energies (k,), gradients (k, 3p) and Hessians (k, 3p, 3p) or None of the elements
        ``rows`` of one family (numpy reference); hinge angles go into ``theta_all``."""
        nodes = s.nodes[rows]
        if name == "bars":
            e, g, H, _ = el.group_energy(x, nodes, _BAR_PAIRS, s.rest[rows, None], s.C[rows, None, None],
                                         s.measure, stress_law=el.bar_law(s.law), hessian=stiffness,
                                         geometric=geometric)
        elif name == "membranes":
            e, g, H, _ = el.group_energy(x, nodes, _TRI_PAIRS, s.rest[rows], s.C[rows], s.measure,
                                         hessian=stiffness, geometric=geometric)
        elif name == "shells":
            e, g, H, _ = ebst.shell_energy(x, nodes, *s.operators(rows), hessian=stiffness, geometric=geometric)
        elif name == "plates":
            e, g, H, _ = el.coupled_hinge_energy(x, nodes, s.mask[rows], s.theta0[rows], s.C[rows],
                                                 hessian=stiffness, geometric=geometric)
        else:
            th, dth, d2th = el.dihedral(x[nodes[:, 0]], x[nodes[:, 1]], x[nodes[:, 2]], x[nodes[:, 3]],
                                        hessian=stiffness and geometric)
            theta_all[rows] = th
            M, dM, e = _hinge_moments(s, rows, th)
            g, H = M[:, None] * dth, None
            if stiffness:
                H = dM[:, None, None] * dth[:, :, None] * dth[:, None, :]
                if geometric:
                    H = H + M[:, None, None] * d2th
        return e, g, H

    def kernel_layout(self):
        """CSR structure of the full stiffness and the index maps of the kernels.

        Returns
        -------
        rowpos : (n_blocks, 3) int64
            Position in the CSR ``data`` of entry (r, 0) of node-pair block q (entries
            (r, 1), (r, 2) follow it).
        bmaps : list of (m_f, p_f²) int64
            Block of each node pair of each element, per family (order of :meth:`families`).
        indices, indptr : int32 arrays of the full 3n × 3n CSR matrix (sorted).
        """
        lay = getattr(self, "_klayout", None)
        pat = self.pattern
        if lay is None or lay[0] is not pat:
            nb = pat.n_blocks
            tmpl = pat.to_csr(np.arange(1, 9 * nb + 1, dtype=np.float64).reshape(nb, 3, 3))
            inv9 = np.empty(9 * nb, np.int64)
            inv9[tmpl.data.astype(np.int64) - 1] = np.arange(tmpl.nnz)
            rowpos = np.ascontiguousarray(inv9.reshape(nb, 3, 3)[:, :, 0])
            bmaps = [np.ascontiguousarray(mp, dtype=np.int64) for mp in pat.maps]
            lay = (pat, rowpos, bmaps, tmpl.indices, tmpl.indptr)
            self._klayout = lay
        return lay[1:]

    _KERNEL_FIELDS = {"bars": ("nodes", "rest", "C", "measure", "law"),
                      "membranes": ("nodes", "rest", "C", "measure"),
                      "plates": ("nodes", "mask", "theta0", "C"),
                      "shells": ("nodes",) + ebst.ShellSet.OPERATORS,
                      "hinges": ("nodes", "theta0", "k", "law", "theta1", "theta2")}

    def _kernel_args(self):
        """Per family: (name, set, kernel arguments as contiguous typed arrays). Cached; the
        cache is rebuilt whenever a set or one of its arrays is replaced."""
        fams = self.families()
        cached = getattr(self, "_kargs", None)
        if cached is not None and _same_sets(cached[0], fams):
            return cached[1]
        key = [(s, _FIELD_GETTERS[name](s)) for name, s in fams]
        from . import _kernels as kn

        out = []
        for name, s in fams:
            nodes = np.ascontiguousarray(s.nodes, dtype=np.int64)
            if name in ("bars", "membranes") and s.measure not in ("engineering", "green"):
                raise ValueError(f"measure: unknown strain measure {s.measure!r}")
            if name == "bars":
                if s.law not in ("linear", "ogden"):
                    raise ValueError(f"bar law: unknown law {s.law!r}")
                args = (nodes, _f64(s.rest), _f64(s.C), s.measure == "green",
                        kn.BAR_OGDEN if s.law == "ogden" else kn.BAR_LINEAR)
            elif name == "membranes":
                args = (nodes, _f64(s.rest), _f64(s.C), s.measure == "green")
            elif name == "plates":
                args = (nodes, np.ascontiguousarray(s.mask, dtype=np.bool_), _f64(s.theta0), _f64(s.C))
            elif name == "shells":
                args = (nodes,) + tuple(map(_f64, s.operators()))
            else:
                args = (nodes, _f64(s.theta0), _f64(s.k), np.ascontiguousarray(s.law, np.int64), _f64(s.theta1),
                        _f64(s.theta2))
            out.append((name, s, args))
        self._kargs = (key, out)
        return out

    def _evaluate_kernels(self, x, stiffness, split, geometric, raw=False) -> Evaluation:
        from . import _kernels as kn

        n = len(x)
        n3 = 3 * n
        force = np.zeros(n3)
        parts = {"bars": 0.0, "membranes": 0.0, "hinges": 0.0, "plates": 0.0, "shells": 0.0}
        theta_all = None
        if stiffness:
            rowpos, bmaps, indices, indptr = self.kernel_layout()
            ds = np.zeros(len(indices))
            db = np.zeros(len(indices)) if split else ds
        else:
            rowpos, ds, db = _NO_I2, _NO_F, _NO_F
        for fam, (name, s, args) in enumerate(self._kernel_args()):
            bmap = bmaps[fam] if stiffness else _NO_I2
            if name == "bars":
                e = kn.bars_kernel(x, *args, stiffness, geometric, force, ds, rowpos, bmap)
            elif name == "membranes":
                e = kn.membranes_kernel(x, *args, stiffness, geometric, force, ds, rowpos, bmap)
            elif name == "plates":
                e = kn.plates_kernel(x, *args, stiffness, geometric, force, db, rowpos, bmap)
            elif name == "shells":
                e = kn.shells_kernel(x, *args, stiffness, geometric, force, db, rowpos, bmap)
            else:
                theta_all = np.empty(len(s))
                e = kn.hinges_kernel(x, *args, stiffness, geometric, force, db, rowpos, bmap, theta_all)
            parts[name] += float(e)
        K = K_parts = None
        if raw:
            # for the solvers: the CSR data of the full tangent (structure: kernel_layout)
            return Evaluation(energy=sum(parts.values()), parts=parts, force=force, theta=theta_all), \
                (ds if stiffness else None)
        if stiffness:
            shape = (n3, n3)
            if split:
                K_parts = {"stretch": sp.csr_matrix((ds, indices, indptr), shape=shape),
                           "bend": sp.csr_matrix((db, indices, indptr), shape=shape)}
                K = sp.csr_matrix((ds + db, indices, indptr), shape=shape)
            else:
                K = sp.csr_matrix((ds, indices, indptr), shape=shape)
        return Evaluation(energy=sum(parts.values()), parts=parts, force=force, K=K, K_parts=K_parts,
                          theta=theta_all)

    def energy(self, x=None, *, u=None) -> float:
        return self.evaluate(x, u=u, stiffness=False).energy

    def hinge_angles(self, x=None) -> np.ndarray:
        x = self.x0 if x is None else np.asarray(x, float).reshape(-1, 3)
        if self.hinges is None or not len(self.hinges):
            return np.zeros(0)
        nd = self.hinges.nodes
        return el.dihedral(x[nd[:, 0]], x[nd[:, 1]], x[nd[:, 2]], x[nd[:, 3]], hessian=False)[0]

    def with_x0(self, x0) -> "Model":
        """Same elements, new reference coordinates (rest lengths/angles unchanged)."""
        m = Model(np.asarray(x0, float).reshape(-1, 3), self.bars, self.membranes, self.hinges, dict(self.meta),
                  self.plates, self.shells)
        m._pattern = self._pattern
        m.backend = self.backend
        if getattr(self, "_klayout", None) is not None:
            m._klayout = self._klayout
        return m


_NO_I = np.zeros(0, np.int64)
_NO_I2 = np.zeros((0, 0), np.int64)
_NO_F = np.zeros(0)


_FIELD_GETTERS = {name: operator.attrgetter(*fields) for name, fields in Model._KERNEL_FIELDS.items()}


def _same_sets(saved, fams) -> bool:
    """Whether the element sets (and the arrays the kernels read) are the saved objects."""
    if len(saved) != len(fams):
        return False
    for (s0, vals), (name, s) in zip(saved, fams):
        if s0 is not s or not all(map(operator.is_, vals, _FIELD_GETTERS[name](s))):
            return False
    return True


def _f64(a):
    return np.ascontiguousarray(a, dtype=np.float64)


def _hinge_moments(s: HingeSet, rows, th):
    law = s.law[rows]
    k = s.k[rows]
    t0 = s.theta0[rows]
    M = np.empty_like(th)
    dM = np.empty_like(th)
    W = np.empty_like(th)
    for code, name in enumerate(HingeSet.LAWS):
        sel = law == code
        if not sel.any():
            continue
        if sel.all():
            sel = slice(None)
        a, b, c = el.hinge_law(th[sel], t0[sel], k[sel], name, s.theta1[rows][sel], s.theta2[rows][sel])
        M[sel], dM[sel], W[sel] = a, b, c
    return M, dM, W


# ================================================================================ sheets
@dataclass(frozen=True)
class SectionMaterial:
    """Elastic constants of the sheet material.

    Attributes
    ----------
    E : float
        Young's modulus (MPa = N/mm²). Default: Mylar, 4900 MPa.
    nu : float
        Poisson's ratio. Default 0.38.
    """

    E: float = 4900.0
    nu: float = 0.38


def coerce_material(material) -> SectionMaterial:
    """Accept None, a :class:`SectionMaterial`, any object with ``E``/``nu`` or a dict."""
    from ..validation import check_positive

    if material is None:
        return SectionMaterial()
    if isinstance(material, dict):
        E, nu = material.get("E", 4900.0), material.get("nu", 0.38)
    else:
        E, nu = getattr(material, "E", None), getattr(material, "nu", None)
    E = check_positive(E, "material.E")
    try:
        nu = float(nu)
    except (TypeError, ValueError):
        raise SolverError(f"material.nu: expected a number, got {nu!r}") from None
    if not (-1.0 < nu < 0.5):
        raise SolverError(f"material.nu: Poisson's ratio must lie in (-1, 0.5), got {nu!r}")
    return SectionMaterial(E, nu)


def bending_modulus(E, nu, h):
    """D = E·h³ / (12 (1 − ν²)) (N·mm)."""
    return E * np.asarray(h, dtype=np.float64) ** 3 / (12.0 * (1.0 - nu * nu))


def mesh_edges(faces: np.ndarray):
    """Unique edges and their incident faces.

    Returns
    -------
    edges : (e, 2) int
        Sorted vertex pairs.
    edge_faces : list-like via (face_of_halfedge (3m,), edge_of_halfedge (3m,))
    """
    m = len(faces)
    he = np.stack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]], axis=1).reshape(-1, 2)
    key = np.sort(he, axis=1).astype(np.int64)
    n = int(key.max()) + 1 if len(key) else 1
    # one int64 key per edge sorts like the (lo, hi) rows (np.unique(axis=0) is slower)
    ukey, inv = np.unique(key[:, 0] * n + key[:, 1], return_inverse=True)
    edges = np.stack([ukey // n, ukey % n], axis=1).astype(key.dtype)
    inv = inv.reshape(-1)
    face_of = np.repeat(np.arange(m), 3)
    local = np.tile(np.arange(3), m)
    return edges, inv, face_of, local


def build_hinges_from_faces(faces, uv_or_x, edge_k_fn=None):
    """Hinges across every interior (manifold) edge of a consistently oriented mesh.

    Returns arrays (nodes (h,4), f1 (h,), f2 (h,), edge index (h,), non-manifold edge ids).
    For an edge with half-edges in faces f1 (as a→b) and f2, the hinge is (a, b, c1, c2)
    with c1 the third vertex of f1 and c2 that of f2; with that order a valley fold seen
    from the faces' normal side lowers θ below π.
    """
    faces = np.asarray(faces, dtype=np.int64)
    edges, inv, face_of, local = mesh_edges(faces)
    order = np.argsort(inv, kind="stable")
    counts = np.bincount(inv, minlength=len(edges))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    two = np.flatnonzero(counts == 2)
    h1 = order[starts[two]]
    h2 = order[starts[two] + 1]
    f1, l1 = face_of[h1], local[h1]
    f2, l2 = face_of[h2], local[h2]
    a = faces[f1, l1]
    b = faces[f1, (l1 + 1) % 3]
    c1 = faces[f1, (l1 + 2) % 3]
    c2 = faces[f2, (l2 + 2) % 3]
    nodes = np.stack([a, b, c1, c2], axis=1)
    nonman = np.flatnonzero(counts > 2)
    extra = []
    for e in nonman:  # rare (T-junctions of assemblies): a hinge per pair of faces
        hs = order[starts[e]:starts[e] + counts[e]]
        for p in range(len(hs)):
            for q in range(p + 1, len(hs)):
                fa, la = face_of[hs[p]], local[hs[p]]
                fb, lb = face_of[hs[q]], local[hs[q]]
                extra.append((faces[fa, la], faces[fa, (la + 1) % 3], faces[fa, (la + 2) % 3],
                              faces[fb, (lb + 2) % 3], fa, fb, e))
    eidx = two
    if extra:
        ex = np.array(extra, dtype=np.int64)
        nodes = np.concatenate([nodes, ex[:, :4]])
        f1 = np.concatenate([f1, ex[:, 4]])
        f2 = np.concatenate([f2, ex[:, 5]])
        eidx = np.concatenate([eidx, ex[:, 6]])
    return nodes, f1, f2, eidx, edges, nonman


def tri_areas(uv: np.ndarray) -> np.ndarray:
    d1 = uv[:, 1] - uv[:, 0]
    d2 = uv[:, 2] - uv[:, 0]
    return 0.5 * np.abs(d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0])


def hinge_stiffness(D_edge, edge_len, area1, area2):
    """Calibrated rotational stiffness of a bending hinge, k = D·|e|² / (A₁ + A₂).

    With the hinge energy ½ k (θ − θ0)², this reproduces the plate energy ½ D κ²
    exactly for cylindrical bending of any triangulation of rectangular cells along
    the cell directions (the dihedral across a cell edge of width a is κa), and is
    the discrete-shell form (Grinspun et al. 2003) elsewhere.
    """
    return D_edge * edge_len ** 2 / (area1 + area2)


#: bending models of :func:`model_from_mesh` and what each is
BENDING_MODELS = ("ebst", "plate", "hinge")
_BENDING_LABELS = {"ebst": "rotation-free shell triangle, least-squares quadratic side gradients over 8-node "
                           "side stencils (EBST family, Flores & Onate 2005)",
                   "plate": "rotation-free plate triangle (coupled hinges, Onate & Zarate 2000)",
                   "hinge": "k = D |e|^2 / (A1 + A2)"}


def planar_face_coords(x, faces) -> np.ndarray:
    """Each triangle's corners in its own plane (m, 3, 2): v0 at the origin, v1 on +u.

    The isometric rest coordinates of an embedded (curved) mesh, counter-clockwise
    about the face normal.
    """
    P = np.asarray(x, float)[np.asarray(faces, np.int64)]
    e1, e2 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]
    l1 = np.linalg.norm(e1, axis=1)
    u = e1 / l1[:, None]
    n = np.cross(e1, e2)
    v = np.cross(n / np.linalg.norm(n, axis=1)[:, None], u)
    out = np.zeros((len(P), 3, 2))
    out[:, 1, 0] = l1
    out[:, 2, 0] = np.einsum("ij,ij->i", e2, u)
    out[:, 2, 1] = np.einsum("ij,ij->i", e2, v)
    return out


def _clamped_sides(faces, clamped_edges, n_nodes):
    """(m, 3) bool: sides (v_k, v_k+1) listed in ``clamped_edges`` (either orientation)."""
    m = len(faces)
    if clamped_edges is None or len(clamped_edges) == 0:
        return np.zeros((m, 3), bool)
    ce = np.asarray(clamped_edges, np.int64).reshape(-1, 2)
    if ce.min() < 0 or ce.max() >= n_nodes:
        raise SolverError(f"clamped_edges: vertex index out of range (mesh has {n_nodes} vertices)")
    key = np.sort(ce, axis=1)
    want = key[:, 0] * n_nodes + key[:, 1]
    sides = np.sort(np.stack([faces, np.roll(faces, -1, axis=1)], 2), axis=2)
    return np.isin(sides[..., 0] * n_nodes + sides[..., 1], want)


def model_from_mesh(x, faces, face_uv, *, E=4900.0, nu=0.38, h_membrane=1.0, D_face=None,
                    D_edge_override=None, strain: str = "engineering", bending: str = "ebst",
                    hinge_law: str = "linear", crease_mask=None, crease_theta0=None,
                    crease_k=None, meta=None, stress_free: bool = False, clamped_edges=None) -> Model:
    """Triangulated-sheet model: CST-coupled bars on every edge, bending on interior edges.

    Parameters
    ----------
    x : (n, 3) float
        Reference / initial coordinates.
    faces : (m, 3) int
        Consistently oriented triangles.
    face_uv : (m, 3, 2) float or None
        Flat rest coordinates of each face's corners (the rest metric). ``None`` with
        ``stress_free=True``: each face's own planar coordinates in ``x``.
    E, nu : float
    h_membrane : float or (m,) float
        Membrane (stretching) thickness per face: Y = E·h.
    D_face : (m,) float, optional
        Bending modulus per face (default E h³/(12(1−ν²)) with h = h_membrane).
    D_edge_override : callable(edges (e,2), D_edge (e,)) -> (e,), optional
        Adjusts the per-edge D (woven ribbon lines, pins) of the ``plate`` and ``hinge``
        models; ``ebst`` takes its bending modulus per face (``D_face``) only.
    bending : {"ebst", "plate", "hinge"}
        ``ebst`` (default): the rotation-free shell triangle of :mod:`wovenscan.solver.ebst`,
        exact for constant curvature and twist on any triangulation (patch test) and
        convergent on curved shells. ``plate``: rotational springs coupled per triangle
        (:func:`~wovenscan.solver.elements.coupled_hinge_energy`, Oñate & Zárate 2000),
        exact only on structured meshes with parallel diagonals (it fails the twist patch
        test on alternating and irregular meshes). ``hinge``: one independent spring per
        edge with ``k = D|e|²/(A₁+A₂)`` (:func:`hinge_stiffness`).
    hinge_law : {"linear", "enhanced"}
        Law of independent hinges (``bending="hinge"`` and creases).
    crease_mask, crease_theta0, crease_k : per-unique-edge arrays, optional
        Edges that are fold creases (independent hinges): rest angle (rad) and
        stiffness per unit length (N·mm/rad/mm).
    stress_free : bool
        Take the embedded geometry ``x`` as the stress-free rest state: with
        ``bending="ebst"`` the rest curvature is that of ``x`` (a CAD or scanned shell);
        the membrane rest lengths are those of ``face_uv`` (or of ``x`` when it is None).
        Default False: the flat development is the rest state (woven corners).
    clamped_edges : (k, 2) int, optional
        Boundary edges (vertex pairs) whose slope is clamped (``bending="ebst"``):
        clamped edges, and symmetry edges (zero slope across the edge). Their
        displacements are set by :class:`~wovenscan.solver.solve.Supports` as usual;
        other boundary edges are free in rotation (free or simply supported).

    All rest angles of panel bending are π (flat development) except at
    non-manifold edges (three or more faces), whose hinges keep the embedded angle.
    """
    if bending not in BENDING_MODELS:
        raise SolverError(f"bending: unknown bending model {bending!r}; choose one of {', '.join(BENDING_MODELS)}")
    x = np.asarray(x, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if face_uv is None:
        if not stress_free:
            raise SolverError("face_uv: required unless stress_free=True (the rest metric of the faces)")
        face_uv = planar_face_coords(x, faces)
    uv = np.asarray(face_uv, dtype=np.float64)
    if stress_free and bending != "ebst":
        raise SolverError(f"stress_free: needs bending='ebst' (the {bending!r} model has no rest curvature)")
    m = len(faces)
    hm = np.broadcast_to(np.asarray(h_membrane, float), (m,))
    C, rest = el.cst_matrix(uv, E, nu, hm)
    membranes = MembraneSet(faces.copy(), rest, C, strain)
    if D_face is None:
        D_face = bending_modulus(E, nu, hm)
    D_face = np.broadcast_to(np.asarray(D_face, float), (m,))
    hg = _hinge_geometry(x, faces, uv, rest, D_face, D_edge_override, crease_mask, crease_theta0, crease_k,
                         hinge_law)
    plates = shells = None
    if bending == "ebst":
        cl = _clamped_sides(faces, clamped_edges, len(x))
        shells = _shell_bending(x, faces, uv, D_face, nu, hg, cl, stress_free)
        sel = hg.crease[hg.eidx] | hg.nonmanifold
    elif bending == "plate":
        plates = _plate_bending(faces, uv, nu, hg)
        sel = hg.crease[hg.eidx] | hg.nonmanifold            # independent hinges: creases, non-manifold edges
    else:
        sel = np.ones(len(hg.nodes), bool)
    hinges = HingeSet(hg.nodes[sel], hg.theta0[sel], hg.k[sel], law=np.full(int(sel.sum()), hg.law),
                      kind=hg.kind[sel]) if sel.any() or bending == "hinge" else None
    info = dict(meta or {})
    info.update({"n_nodes": len(x), "n_faces": m, "n_edges": len(hg.edges), "n_bending_edges": len(hg.nodes),
                 "n_nonmanifold_edges": int(hg.n_nonmanifold), "E": float(E), "nu": float(nu),
                 "strain": strain, "membrane": "cst", "bending": bending,
                 "hinge_calibration": _BENDING_LABELS[bending], "stress_free": bool(stress_free),
                 "mesh_size": float(np.median(hg.L_edge))})
    model = Model(x, None, membranes, hinges, info, plates, shells)
    model.hinge_edges = hg.edges[hg.eidx][sel]
    model.hinge_faces = np.stack([hg.f1, hg.f2], 1)[sel]
    return model


@dataclass
class _HingeGeometry:
    """Interior edges of a triangulated sheet as hinges, and the per-edge data every bending
    model draws on (:func:`model_from_mesh`).

    nodes : (h, 4) int -- hinge vertices (a, b, c1, c2); f1, f2 : (h,) faces on each side;
    eidx : (h,) unique edge of each hinge; nonmanifold : (h,) bool, hinges on edges with three
    or more faces; edges : (e, 2) unique edges; inv, counts : half-edge → edge map and faces
    per edge (:func:`mesh_edges`); L_edge, D_edge : (e,) rest length and bending modulus;
    crease : (e,) bool; theta0, k, kind : (h,) rest angle, stiffness and kind of each hinge;
    law : index of the hinge law; n_nonmanifold : number of non-manifold edges.
    """

    nodes: np.ndarray
    f1: np.ndarray
    f2: np.ndarray
    eidx: np.ndarray
    nonmanifold: np.ndarray
    edges: np.ndarray
    inv: np.ndarray
    counts: np.ndarray
    L_edge: np.ndarray
    D_edge: np.ndarray
    crease: np.ndarray
    theta0: np.ndarray
    k: np.ndarray
    kind: np.ndarray
    law: int
    n_nonmanifold: int


def _hinge_geometry(x, faces, uv, rest, D_face, D_edge_override, crease_mask, crease_theta0, crease_k,
                    hinge_law) -> _HingeGeometry:
    """Hinges of every interior edge with rest angles π (the flat development) except at
    non-manifold edges (the embedded angle) and creases (their own rest angle and stiffness)."""
    nodes, f1, f2, eidx, edges, nonman = build_hinges_from_faces(faces, uv)
    areas = tri_areas(uv)
    _, inv, face_of, _ = mesh_edges(faces)
    counts = np.bincount(inv, minlength=len(edges))
    L_edge = np.bincount(inv, weights=rest.reshape(-1), minlength=len(edges)) / counts
    # per-edge D: mean of the faces carrying the edge, then the sheet's overrides
    D_e_all = np.bincount(inv, weights=D_face[face_of], minlength=len(edges)) / counts
    if D_edge_override is not None:
        D_e_all = D_edge_override(edges, D_e_all)
    crease = np.zeros(len(edges), bool) if crease_mask is None else np.asarray(crease_mask, bool)
    th0_all = np.full(len(nodes), np.pi)
    kind = np.zeros(len(nodes), np.int64)
    is_nonman = np.isin(eidx, nonman)
    if is_nonman.any():
        th0_all[is_nonman] = el.dihedral(*(x[nodes[is_nonman, c]] for c in range(4)), hessian=False)[0]
    is_crease = crease[eidx]
    if is_crease.any():
        th0_all[is_crease] = np.asarray(crease_theta0, float)[eidx][is_crease]
        kind[is_crease] = HINGE_FOLD
    k = hinge_stiffness(D_e_all[eidx], L_edge[eidx], areas[f1], areas[f2])
    if is_crease.any():
        k[is_crease] = np.asarray(crease_k, float)[eidx][is_crease] * L_edge[eidx][is_crease]
    return _HingeGeometry(nodes, f1, f2, eidx, is_nonman, edges, inv, counts, L_edge, D_e_all, crease, th0_all,
                          k, kind, HingeSet.LAWS.index(hinge_law), len(nonman))


def _shell_bending(x, faces, uv, D_face, nu, hg: _HingeGeometry, clamped, stress_free) -> "ebst.ShellSet":
    """EBST triangles whose stencils extend across manifold, non-crease edges."""
    usable = (hg.counts == 2) & ~hg.crease
    nbr, nbr_local = ebst.side_neighbours(faces, hg.inv, hg.counts, usable)
    return ebst.shell_set(faces, uv, x, D_face, nu, nbr, nbr_local, clamped=clamped, stress_free=stress_free)


def _plate_bending(faces, uv, nu, hg: _HingeGeometry) -> PlateSet:
    """Coupled-hinge triangles: each face with the vertices across its manifold, non-crease sides."""
    m = len(faces)
    he_edge = hg.inv.reshape(m, 3)
    opp = np.full((m, 3), -1, np.int64)                  # opposite vertex across each half-edge
    ok = (hg.counts[he_edge] == 2) & ~hg.crease[he_edge]
    two = ~hg.nonmanifold & ~hg.crease[hg.eidx]
    # hinge (a, b, c1, c2) with f1 on the a->b side: f1 sees c2, f2 sees c1
    nodes, f1, f2 = hg.nodes, hg.f1, hg.f2
    loc1 = np.argmax(faces[f1[two]] == nodes[two, 0][:, None], axis=1)
    opp[f1[two], loc1] = nodes[two, 3]
    loc2 = np.argmax(faces[f2[two]] == nodes[two, 1][:, None], axis=1)
    opp[f2[two], loc2] = nodes[two, 2]
    ok &= opp >= 0
    nodes6 = np.concatenate([faces, np.where(ok, opp, np.roll(faces, -2, axis=1))], axis=1)
    Cp = el.plate_matrix(uv, hg.D_edge[he_edge], nu, ok)
    return PlateSet(nodes6, ok, np.full((m, 3), np.pi), Cp)
