"""Corners: self-morphing rest shapes and linear stiffness K_0.

Rest shape (self-morphing)
    The rest metric of a :class:`~wovenscan.geometry.sheet.SheetMesh` is the flat
    development of each patch (``face_uv``; stress-free bars, hinges at π so ribbons
    continue straight across seams), and the seams are closed by construction (the
    patches share their seam vertices). The rest shape is the equilibrium reached from
    the geometry module's initial embedding, minimising the stored energy under minimal
    3-2-1 supports (one vertex fixed, one with two DOFs fixed, one with one DOF fixed),
    which remove the rigid-body motions without stressing the sheet. By default
    (``method="deflation"``) the equilibria are found by the systematic search of
    :mod:`wovenscan.solver.restmodes`: k-wave seeds for saddle-like corners (n > 4),
    coarse-mesh and thickness continuation, modified Newton, deflation of the modes
    already found; the lowest-energy stable mode is kept and every mode is reported.
    ``method="multistart"`` keeps the previous search: the embedding plus randomly
    perturbed copies (out of plane, seeded), each by line-search Newton.

Linear stiffness
    Linear analysis with the tangent stiffness at the rest shape (prestress included)
    under a load of resultant P = 1 N, K_0 = P / δ with δ the work-conjugate
    displacement along the load. Supports: the n outer patch corners (the far corners
    of the patches, the "three vertices" of a Bi3) clamped (x, y, z fixed) -- for the
    axial load together with every vertex within ``support_radius`` of them.

    - ``axial``: the load acts around the centre vertex along the corner's axis, the
      unit vector from the centre to the centroid of the outer corners (compression);
      for a flat Bi4 (centroid at the centre) the mean surface normal at the centre.
      By default it is a uniform contact pressure on the disc of radius
      ``load_radius`` = 0.1 L̄ about the centre (a compression plate on the apex, as
      consistent nodal loads), and the clamps hold 0.1 L̄ around each corner (at
      least the faces their disc cuts), so that K_0 converges under refinement
      (point loads and point supports on a membrane do not); see
      :func:`linear_stiffness` for the rigid-plate and point-load options.
    - ``bending``: the load acts at the vertex of patch P1 closest to the centroid of
      its development ("the middle of a patch"), along the surface normal there, by
      default as the same uniform pressure within ``load_radius`` (an indenter), with
      the same clamps.

    The energy split is DESIGN.md's: shares of ½uᵀK_mat u with K_mat the material
    stiffness (stretching + bending) at the rest state; the initial-stress energy of the
    increment is reported on its own (``StiffnessResult.energy_prestress``). ``model``
    picks the refined triangle model or the paper's ribbon-scale N5B8 model
    (:mod:`wovenscan.solver.ribbonscale`); ``section`` the woven section and the
    continuous counterpart's thickness (the paper's 0.3556 mm by default).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import SolverError
from ..primitives import rotation_to_z as _rotation_to_z, vertex_normals as _vertex_normals
from ..geometry.sheet import SheetMesh
from ..tolerances import TOL
from ..validation import check_choice
from .model import coerce_material, mesh_edges
from .sheetmodel import sheet_model
from .setups import disc_grip, disc_load_weights
from .solve import linear_solve, make_supports, minimize_energy, nodal_load


@dataclass
class RestShapeResult:
    """Self-morphed rest shape.

    Attributes
    ----------
    sheet : SheetMesh
        The input sheet with the solved vertices.
    energy : float
        Stored energy of the rest shape (N·mm).
    energy_parts : dict
    iterations : int
        Newton iterations of the kept start ("multistart"), of the whole search
        ("deflation").
    residual : float
        Final residual norm on the free DOFs (N).
    max_seam_gap : float
        Largest distance between the two sides of a seam (mm). Seam vertices are
        shared, so this is 0; kept for comparison with gap-closing solvers.
    max_seam_strain : float
        Largest |l − L|/L over seam edges (rest length from the developments).
    max_edge_strain : float
        Largest |l − L|/L over all edges.
    converged : bool
    reason : str
    supports : str
        The 3-2-1 supports used.
    candidates : list of dict
        Every start tried: ``start`` (index), ``label`` ("embedding", "perturbed",
        "saddle k=3" ...), ``energy``, ``converged``, ``iterations``, ``residual``,
        ``max_edge_strain``, ``reason``, ``waves`` (dominant number of waves of the
        height around the centre of the state reached, 0 where not measured).
    lbar : float
    modes : list of dict
        Distinct converged states, lowest energy first: ``energy``, ``waves``,
        ``starts`` (labels of the starts that reached it). Two states are the same
        when their energies agree to ``1e-6`` relative and their wave numbers agree.
        "deflation" adds ``stable``, ``negative_pivots`` and ``lowest_eigenvalue``
        (N/mm) of the tangent, ``residual``, ``max_seam_gap``, ``max_seam_strain``,
        ``max_edge_strain``, ``iterations``, ``seeds`` and ``energy_parts``
        (:class:`wovenscan.solver.restmodes.ModeSearch`).
    energy_margin : float
        (E_next − E_best) / E_best over the next distinct converged state (NaN when
        only one was found).
    wave_margin : float
        The same over the lowest converged state with a different wave number.
    method : str
        "deflation" or "multistart".
    stats : dict
        Work counters: ``iterations`` (Newton iterations of every solve), and for
        "deflation" ``factorizations`` (numeric LDLᵀ, shifted retries included),
        ``evaluations``, ``symbolic``, ``rejected``, ``chord_solves``, ``max_shift``
        and ``coarse_vertices`` (0: no coarse level).
    """

    sheet: SheetMesh
    energy: float
    energy_parts: dict
    iterations: int
    residual: float
    max_seam_gap: float
    max_seam_strain: float
    max_edge_strain: float
    converged: bool
    reason: str
    supports: str
    candidates: list = field(default_factory=list)
    lbar: float = float("nan")
    time_s: float = 0.0
    modes: list = field(default_factory=list)
    energy_margin: float = float("nan")
    wave_margin: float = float("nan")
    method: str = "multistart"
    stats: dict = field(default_factory=dict)


@dataclass
class StiffnessResult:
    """Linear stiffness of a corner.

    Attributes
    ----------
    k0 : float
        K_0 (N/mm): the load's resultant over the work-conjugate displacement along the
        load direction (see :func:`linear_stiffness`).
    e_stretch, e_bend : float
        Shares of the material energy ½uᵀK_mat u of the linear increment (DESIGN.md
        "Energy split": stretching = bars/membranes, bending = hinges/plates, material
        stiffness only); both in [0, 1], summing to 1.
    boundary_conditions : str
        Supports and load, in words (the load model and radius included).
    load : str
        "axial" or "bending".
    load_node : int
        The vertex the load is centred on.
    direction : (3,) float
        Unit load direction.
    displacement : float
        δ (mm) under P: the load point's displacement ("point"), the load-weighted mean
        displacement of the loaded nodes ("disc") or the plate's displacement ("plate"),
        all along ``direction``.
    P : float
        Load resultant (N).
    woven : bool
    rest : RestShapeResult or None
    load_model : str
        "plate", "disc" or "point".
    load_radius : float
        Radius (mm) of the loaded region around ``load_node`` (0 for "point").
    load_nodes : (k,) int
        The loaded vertices.
    support_radius : float
        Radius (mm) of the clamped patch around each outer corner (0: the corner alone).
    energy_stretch, energy_bend : float
        ½uᵀK_stretch u and ½uᵀK_bend u (N·mm), material stiffness.
    energy_prestress : float
        ½uᵀK_σ u (N·mm): the initial-stress part of the tangent (0 with
        ``prestress=False``), reported on its own and never folded into a share.
    model : str
        "tri" (the refined triangle model of :func:`~wovenscan.solver.sheetmodel.sheet_model`)
        or "n5b8-ribbon" (:mod:`wovenscan.solver.ribbonscale`).
    section : dict
        The section the model used (``model.meta``: section kind, band width, pin radius,
        continuous thickness and its rule, ...).
    """

    k0: float
    e_stretch: float
    e_bend: float
    boundary_conditions: str
    load: str
    load_node: int
    direction: np.ndarray
    displacement: float
    P: float
    woven: bool
    rest: RestShapeResult | None = None
    times: dict = field(default_factory=dict)
    load_model: str = "point"
    load_radius: float = 0.0
    load_nodes: np.ndarray | None = None
    support_radius: float = 0.0
    energy_stretch: float = float("nan")
    energy_bend: float = float("nan")
    energy_prestress: float = 0.0
    model: str = "tri"
    section: dict = field(default_factory=dict)


def _outer_corners(sheet: SheetMesh) -> np.ndarray:
    far = sheet.meta.get("patch_far_corners") if isinstance(sheet.meta, dict) else None
    if far is not None and len(far):
        return np.asarray(far, dtype=np.int64)
    # fall back: per patch, the vertex farthest (in the development) from the centre
    if sheet.centre < 0:
        raise SolverError("sheet: no centre vertex and no 'patch_far_corners' in meta; "
                          "cannot place the corner supports")
    out = []
    for p in np.unique(sheet.face_patch):
        fs = np.flatnonzero(sheet.face_patch == p)
        f, uv = sheet.faces[fs], sheet.face_uv[fs]
        hit = f == sheet.centre
        if not hit.any():
            continue
        c_uv = uv[hit][0]
        d = np.linalg.norm(uv - c_uv, axis=2)
        i = np.unravel_index(np.argmax(d), d.shape)
        out.append(int(f[i]))
    return np.array(out, dtype=np.int64)


def supports_321(x: np.ndarray, anchor: int | None = None):
    """Minimal 3-2-1 supports: (node a: xyz), (node b: 2 DOFs), (node c: 1 DOF).

    a is ``anchor`` (default: vertex 0); b the vertex farthest from a (the two DOFs
    other than the dominant component of b − a); c the vertex farthest from line ab
    (the DOF along the dominant component of the normal of plane abc).
    """
    a = 0 if anchor is None or anchor < 0 else int(anchor)
    d = np.linalg.norm(x - x[a], axis=1)
    b = int(np.argmax(d))
    ab = x[b] - x[a]
    ab /= np.linalg.norm(ab)
    r = x - x[a]
    off = np.linalg.norm(r - np.outer(r @ ab, ab), axis=1)
    c = int(np.argmax(off))
    nrm = np.cross(ab, x[c] - x[a])
    db = int(np.argmax(np.abs(ab)))
    dc = int(np.argmax(np.abs(nrm)))
    fix = [(b, q) for q in range(3) if q != db] + [(c, dc)]
    return [a], fix, f"3-2-1: node {a} xyz, node {b} {''.join('xyz'[q] for q in range(3) if q != db)}, node {c} {'xyz'[dc]}"


def _edge_strains(sheet: SheetMesh, x):
    edges, inv, face_of, local = mesh_edges(sheet.faces)
    uv = sheet.face_uv
    d = np.stack([uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 1], uv[:, 0] - uv[:, 2]], axis=1)
    L_he = np.linalg.norm(d, axis=2).reshape(-1)
    L = np.bincount(inv, weights=L_he, minlength=len(edges)) / np.bincount(inv, minlength=len(edges))
    l = np.linalg.norm(x[edges[:, 0]] - x[edges[:, 1]], axis=1)
    strain = np.abs(l - L) / L
    # seam edges: faces of two different patches
    fp = sheet.face_patch[face_of]
    pmin = np.full(len(edges), np.iinfo(np.int64).max)
    pmax = np.full(len(edges), np.iinfo(np.int64).min)
    np.minimum.at(pmin, inv, fp)
    np.maximum.at(pmax, inv, fp)
    seam = pmin != pmax
    return strain, seam


def _wave_number(sheet: SheetMesh, x, kmax: int = 5) -> int:
    """Dominant number of waves of the height around the centre (along the centre's
    vertex normal) for vertices at development radius 0.4..0.8 L̄; 0 where the sheet has
    no centre or no development radii (``meta["vertex_r"]``)."""
    meta = sheet.meta if isinstance(sheet.meta, dict) else {}
    r_dev = meta.get("vertex_r")
    if sheet.centre < 0 or r_dev is None or len(r_dev) != len(x) or not np.isfinite(sheet.lbar):
        return 0
    r_dev = np.asarray(r_dev, float)
    sel = (r_dev > 0.4 * sheet.lbar) & (r_dev < 0.8 * sheet.lbar)
    if sel.sum() < 2 * kmax + 1:
        return 0
    a = _vertex_normals(x, sheet.faces)[sheet.centre]
    t = np.eye(3)[int(np.argmin(np.abs(a)))]
    e1 = np.cross(a, t)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    rr = x[sel] - x[sheet.centre]
    z = rr @ a
    z = z - z.mean()
    phi = np.arctan2(rr @ e2, rr @ e1)
    amps = [abs(np.mean(z * np.exp(-1j * k * phi))) for k in range(1, kmax + 1)]
    return int(np.argmax(amps)) + 1


def _wave_starts(sheet: SheetMesh, waves, seed: int) -> list:
    """k-wave saddle re-embeddings of a corner mesh: [(label, (n, 3) array or the
    reason it cannot be built)]; the sheet's own wave number is skipped."""
    from ..errors import GeometryError, InputError
    from ..geometry.embed import cone_curve, embed_polar

    meta = sheet.meta if isinstance(sheet.meta, dict) else {}
    n = int(meta.get("n", 0))
    r, th = meta.get("vertex_r"), meta.get("vertex_theta")
    if n <= 4 or r is None or th is None or len(r) != sheet.n_vertices:
        raise SolverError(f"waves: k-wave saddle starts need a saddle-like corner mesh (n > 4) from "
                          f"corner_mesh with its development polar coordinates; got n = {n}")
    emb = meta.get("embedding") or {}
    own = int(emb["k"]) if emb.get("kind") == "saddle" and emb.get("k") is not None else None
    out = []
    for k in waves:
        k = int(k)
        if k == own:
            continue
        try:
            curve = cone_curve(n, embedding="saddle", saddle_k=k, seed=seed)
        except (GeometryError, InputError) as exc:
            out.append((f"saddle k={k}", str(exc)))
            continue
        out.append((f"saddle k={k}", embed_polar(np.asarray(r, float), np.asarray(th, float), curve)))
    return out


def _distinct_modes(candidates, rtol: float = 1e-6) -> list:
    """Group converged candidates into distinct states (energy within ``rtol`` and the
    same wave number = the same state); lowest energy first."""
    modes = []
    for c in sorted((c for c in candidates if c["converged"]), key=lambda c: c["energy"]):
        for m in modes:
            if m["waves"] == c["waves"] and abs(m["energy"] - c["energy"]) <= rtol * max(abs(m["energy"]), 1e-300):
                m["starts"].append(c["label"])
                break
        else:
            modes.append({"energy": float(c["energy"]), "waves": int(c["waves"]), "starts": [c["label"]]})
    return modes


def _stability_of(modes, candidates, results):
    """Add ``stable``, ``negative_pivots`` and ``lowest_eigenvalue`` to each distinct
    multi-start state (:func:`~wovenscan.solver.restmodes.stability` of its first start's
    system), so that its states compare with the systematic search's modes."""
    from .restmodes import stability
    from .solve import _System

    index = {c["label"]: i for i, c in enumerate(candidates)}
    for m in modes:
        res, _, _, _, model, sup = results[index[m["starts"][0]]]
        neg, lam = stability(_System(model, sup, None), res.u)
        m.update(stable=neg == 0, negative_pivots=neg, lowest_eigenvalue=lam)


def rest_shape(sheet: SheetMesh, *, n_starts: int | None = None, seed: int = 0, material=None,
               woven: bool | None = None, amplitude: float = 0.05, max_iter: int = 1000,
               tol=TOL, waves=None, section=None, method: str = "auto", restarts: int | None = None,
               coarse="auto", start: SheetMesh | None = None, survey: bool = False) -> RestShapeResult:
    """Self-morphed rest shape of a sheet (see the module docstring).

    Parameters
    ----------
    sheet : SheetMesh
        Mesh with its initial embedding and flat rest metric.
    method : {"auto", "deflation", "multistart"}
        "deflation": the systematic mode search of :mod:`wovenscan.solver.restmodes`
        (k-wave seeds, mesh-level and thickness continuation, modified Newton,
        deflation); every mode found is in ``modes`` with its stability. "multistart":
        the embedding plus randomly perturbed starts (``n_starts``) and the ``waves``
        starts, each solved by :func:`~wovenscan.solver.solve.minimize_energy`'s
        line-search Newton from the sheet's embedding. "auto": "multistart" where
        ``n_starts`` is given, else "deflation".
    restarts : int, optional
        "deflation": deflated re-solves of each seed after it gave a mode (default 0:
        on the woven Bi5 at h = 5 mm the one re-solve tried ran 150 iterations without
        a new root).
    coarse : "auto", SheetMesh or None
        "deflation": the coarse mesh of the mesh-level continuation ("auto": the same
        corner at 4 h where that has at most half the vertices; None: none).
    start : SheetMesh, optional
        "deflation": a solved state of the same sheet on a coarser mesh; its shape,
        carried onto this mesh, is the one seed (mesh-level continuation: the coarse
        mode is kept; :func:`~wovenscan.solver.restmodes.search_modes`).
    survey : bool
        "deflation": search for more modes (more wave numbers, deflated re-solves, no
        seed dropped; :func:`~wovenscan.solver.restmodes.search_modes`); the rest shape
        is still the lowest stable mode found.
    n_starts : int, optional
        "multistart": number of starts from the embedding (the first unperturbed, the
        others with random out-of-plane bumps); default 1 for n ≤ 4 and 4 for the
        saddle-like n > 4.
    seed : int
        Seed of the symmetry-breaking perturbations.
    material : optional
        E (MPa), ν; default Mylar.
    woven : bool, optional
        Override ``sheet.woven``.
    amplitude : float
        Perturbation amplitude of extra starts, relative to L̄.
    max_iter : int
        Newton iterations per start (the strongly saddle-shaped Bi7/Bi8 need several
        hundred from the geometry's embedding; Bi7 at h = 15 mm converged in 581; the
        3- and 4-wave starts of Bi5 at h = 6.5 mm in 265-310). A start that stops
        reports why in its candidate's ``reason``.
    waves : iterable of int, optional
        Extra starts for saddle-like corner meshes (n > 4): the corner re-embedded as a
        k-wave saddle for each k (exactly isometric as a smooth surface, like the
        geometry's own start; k that cannot carry the sector are listed as skipped
        candidates). The result's ``modes``, ``energy_margin`` and ``wave_margin``
        compare the distinct converged states.
    section : WovenSection, dict or None
        Section model (see :func:`~wovenscan.solver.sheetmodel.sheet_model`).
    """
    if not isinstance(sheet, SheetMesh):
        raise SolverError(f"sheet: expected a SheetMesh, got {type(sheet).__name__}")
    check_choice(method, ("auto", "deflation", "multistart"), "method")
    if method == "auto":
        method = "multistart" if n_starts is not None else "deflation"
    if method == "deflation":
        return _rest_deflation(sheet, seed=seed, material=material, woven=woven, max_iter=max_iter, tol=tol,
                               waves=waves, restarts=restarts, coarse=coarse, section=section, start=start,
                               survey=survey)
    if start is not None:
        raise SolverError('start: a prolonged start is solved by method="deflation" (give no n_starts)')
    return _rest_multistart(sheet, n_starts=n_starts, seed=seed, material=material, woven=woven,
                            amplitude=amplitude, max_iter=max_iter, tol=tol, waves=waves, section=section)


def _rest_deflation(sheet: SheetMesh, *, seed, material, woven, max_iter, tol, waves, restarts,
                    coarse, section=None, start=None, survey=False) -> RestShapeResult:
    """rest_shape(method="deflation"): the lowest stable mode of the systematic search."""
    from .restmodes import search_modes

    t0 = time.perf_counter()
    n_topo = int(sheet.meta.get("n", 0)) if isinstance(sheet.meta, dict) else 0
    if restarts is None:
        restarts = 0
    if int(restarts) < 0:
        raise SolverError(f"restarts: must be >= 0, got {restarts}")
    found = search_modes(sheet, material=material, woven=woven, seed=seed, waves=waves, restarts=int(restarts),
                         tol=tol, max_iter=max_iter, coarse=coarse, section=section, start=start,
                         survey=bool(survey))
    modes = found.modes
    lbar = float(sheet.lbar) if np.isfinite(sheet.lbar) else float(np.linalg.norm(np.ptp(sheet.vertices, axis=0)))
    _, _, text = supports_321(sheet.vertices, sheet.centre)
    st = dataclasses.asdict(found.stats)
    st["coarse_vertices"] = found.coarse_vertices
    if not modes:
        bad = "; ".join(f"{c['label']}: {c['reason']}" for c in found.candidates)
        return RestShapeResult(sheet=sheet, energy=float("nan"), energy_parts={}, iterations=found.stats.iterations,
                               residual=float("nan"), max_seam_gap=0.0, max_seam_strain=float("nan"),
                               max_edge_strain=float("nan"), converged=False, reason=f"no mode converged ({bad})",
                               supports=text, candidates=found.candidates, lbar=lbar,
                               time_s=time.perf_counter() - t0, method="deflation", stats=st)
    stable = [m for m in modes if m["stable"]]
    best = (stable or modes)[0]
    public = [{k: v for k, v in m.items() if k != "x"} | {"starts": list(m["seeds"])} for m in modes]
    margin = (modes[1]["energy"] - modes[0]["energy"]) / modes[0]["energy"] if len(modes) > 1 else float("nan")
    other = [m for m in modes[1:] if m["waves"] != modes[0]["waves"]]
    wmargin = (other[0]["energy"] - modes[0]["energy"]) / modes[0]["energy"] if other else float("nan")
    return RestShapeResult(sheet=sheet.with_vertices(best["x"]), energy=best["energy"],
                           energy_parts=best["energy_parts"], iterations=found.stats.iterations,
                           residual=best["residual"], max_seam_gap=best["max_seam_gap"],
                           max_seam_strain=best["max_seam_strain"], max_edge_strain=best["max_edge_strain"],
                           converged=True,
                           reason=f"converged ({len(modes)} mode(s); kept: {best['seeds'][0]}"
                                  f"{'' if best['stable'] else ', no stable mode found'})",
                           supports=text, candidates=found.candidates, lbar=lbar,
                           time_s=time.perf_counter() - t0, modes=public, energy_margin=float(margin),
                           wave_margin=float(wmargin), method="deflation", stats=st)


def _rest_multistart(sheet: SheetMesh, *, n_starts, seed, material, woven, amplitude, max_iter, tol,
                     waves, section=None) -> RestShapeResult:
    """rest_shape(method="multistart"): random and k-wave starts, line-search Newton."""
    t0 = time.perf_counter()
    n_topo = int(sheet.meta.get("n", 0)) if isinstance(sheet.meta, dict) else 0
    if n_starts is None:
        n_starts = 4 if n_topo > 4 else 1
    n_starts = int(n_starts)
    if n_starts < 1:
        raise SolverError(f"n_starts: must be >= 1, got {n_starts}")
    extra = _wave_starts(sheet, waves, seed) if waves is not None else []
    model = sheet_model(sheet, material=material, woven=woven, section=section)
    x0 = sheet.vertices
    lbar = float(sheet.lbar) if np.isfinite(sheet.lbar) else float(np.linalg.norm(np.ptp(x0, axis=0)))
    clamp, fix, text = supports_321(x0, sheet.centre)
    sup = make_supports(len(x0), clamp=clamp, fix=fix)
    rng = np.random.default_rng(seed)
    nrm = _vertex_normals(x0, sheet.faces)
    starts = [("embedding" if s == 0 else f"perturbed {s}", None) for s in range(n_starts)] + extra
    candidates, results, best = [], [], None
    for s, (label, X) in enumerate(starts):
        if isinstance(X, str):  # a k-wave start that cannot be built
            candidates.append({"start": s, "label": label, "energy": float("nan"), "converged": False,
                               "iterations": 0, "residual": float("nan"), "max_edge_strain": float("nan"),
                               "reason": f"skipped: {X}", "waves": 0})
            results.append(None)
            continue
        m_s, sup_s, u0 = model, sup, np.zeros(model.n_dof)
        if X is not None:  # a re-embedded start: its own reference and 3-2-1 supports
            m_s = sheet_model(sheet, material=material, woven=woven, x=X, section=section)
            c_s, f_s, _ = supports_321(X, sheet.centre)
            sup_s = make_supports(len(X), clamp=c_s, fix=f_s)
        elif s > 0:
            # smooth random out-of-plane field: a few Gaussian bumps of size ~ L̄/2
            centres = x0[rng.choice(len(x0), size=4, replace=False)]
            amp = rng.normal(size=4)
            d2 = ((x0[:, None, :] - centres[None]) ** 2).sum(-1)
            field_ = (amp[None] * np.exp(-d2 / (0.5 * lbar) ** 2)).sum(1)
            field_ *= amplitude * lbar / max(np.abs(field_).max(), 1e-300)
            u0 = (nrm * field_[:, None]).reshape(-1)
            u0[sup.fixed_dofs] = 0.0
        res = minimize_energy(m_s, sup_s, u0=u0, tol=tol, max_iter=max_iter)
        strain, seam = _edge_strains(sheet, res.x)
        cand = {"start": s, "label": label, "energy": res.energy, "converged": res.converged,
                "iterations": res.iterations,
                "residual": res.residual_history[-1] if res.residual_history else float("nan"),
                "max_edge_strain": float(strain.max()), "reason": res.reason,
                "waves": _wave_number(sheet, res.x) if n_topo > 4 else 0}
        candidates.append(cand)
        results.append((res, strain, seam, s, m_s, sup_s))
        if res.converged and (best is None or res.energy < best[0].energy - 1e-12 * abs(best[0].energy)):
            best = results[-1]
    if best is None:  # nothing converged: report the lowest-energy attempt, flagged
        tried = [r for r in results if r is not None]
        best = min(tried, key=lambda r: r[0].energy)
    res, strain, seam, s = best[:4]
    modes = _distinct_modes(candidates)
    _stability_of(modes, candidates, results)
    margin = (modes[1]["energy"] - modes[0]["energy"]) / modes[0]["energy"] if len(modes) > 1 else float("nan")
    other = [m for m in modes[1:] if modes and m["waves"] != modes[0]["waves"]]
    wmargin = (other[0]["energy"] - modes[0]["energy"]) / modes[0]["energy"] if other else float("nan")
    n_tot = len(starts)
    return RestShapeResult(sheet=sheet.with_vertices(res.x), energy=res.energy, energy_parts=res.energy_parts,
                           iterations=res.iterations,
                           residual=float(res.residual_history[-1]) if res.residual_history else float("nan"),
                           max_seam_gap=0.0, max_seam_strain=float(strain[seam].max()) if seam.any() else 0.0,
                           max_edge_strain=float(strain.max()), converged=res.converged,
                           reason=res.reason + (f" (start {s} of {n_tot}: {starts[s][0]})" if n_tot > 1 else ""),
                           supports=text, candidates=candidates, lbar=lbar,
                           time_s=time.perf_counter() - t0, modes=modes, energy_margin=float(margin),
                           wave_margin=float(wmargin), method="multistart",
                           stats={"iterations": int(sum(c["iterations"] for c in candidates))})


#: default radius of the loaded region of the axial load, relative to L̄ (6.5 mm for the
#: paper's 65 mm patches: half a 13 mm ribbon width)
LOAD_RADIUS_LBAR = 0.1


def linear_stiffness(sheet: SheetMesh, *, load: str = "axial", material=None, woven: bool | None = None,
                     rest: RestShapeResult | None | bool = True, P: float = 1.0,
                     prestress: bool = True, load_model: str | None = None,
                     load_radius: float | None = None, support_radius: float | None = None,
                     model: str = "tri", section=None) -> StiffnessResult:
    """Linear stiffness K_0 of a corner under the paper's load cases (module docstring).

    Parameters
    ----------
    sheet : SheetMesh
    load : {"axial", "bending"}
    material : optional
    woven : bool, optional
        Override ``sheet.woven`` (``False`` gives the continuous counterpart, 2t).
    rest : RestShapeResult, True or False
        The rest shape to linearise about: a result, True (solve it here with the same
        woven setting) or False (use ``sheet.vertices`` as they are).
    P : float
        Load resultant (N); K_0 does not depend on it (linear analysis).
    prestress : bool
        Include the initial-stress terms of the rest state in the tangent (default).
    load_model : {"disc", "plate", "point"}, optional
        How the load is applied around the load vertex (the centre for "axial", the
        middle of patch P1 for "bending"). Default "disc" for both -- a compression
        plate pressing on the apex, or an indenter pressing on the patch, modelled as a
        uniform contact pressure over the patch of radius ``load_radius`` around it: a
        reported stiffness never rests on a single node (DESIGN.md, supports and loads).

        - ``"disc"``: a uniform traction of resultant P along the load direction on the
          part of the surface within ``load_radius`` (3-D distance) of the load vertex,
          as consistent nodal loads (each node's shape function integrated over the
          disc, :func:`~wovenscan.solver.setups.disc_load_weights`), so the loaded
          region is the disc at any mesh size, also one smaller than a face;
          K_0 = P / δ̄ with δ̄ the load-weighted mean displacement along the
          direction (P² / fᵀu).
        - ``"plate"``: a rigid, frictionless plate (kinematic coupling) bonded to the
          disc: the nodes of every face the disc cuts -- the nodes the "disc" load
          loads; a linear field constant on part of a face is constant on all of it
          (:func:`~wovenscan.solver.setups.disc_grip`) -- get one displacement δ along
          the direction and are free across it;
          K_0 = F/δ with F the resultant of their reactions along the direction.
          Solved by elimination (a prescribed displacement in a frame rotated so that
          the direction is z), never a penalty. The rigid edge concentrates the contact
          force, so K_0 creeps up under refinement where "disc" converges.
        - ``"point"``: P at the load vertex alone; K_0 = P/δ. A membrane point load is
          singular: K_0 keeps falling as the mesh is refined
          (``tests/test_solver_corner.py``).

    load_radius : float, optional
        Radius (mm) of the loaded patch; default ``LOAD_RADIUS_LBAR`` · L̄ (6.5 mm on the
        paper's 65 mm patches). Ignored for "point".
    support_radius : float, optional
        Radius (mm) of the clamped patch around each outer patch corner: every vertex
        within it of a corner is clamped (x, y, z fixed), as in a clamp's jaws; a jaw
        smaller than the mesh (no whole face inside) holds the faces its disc cuts
        (:func:`~wovenscan.solver.setups.disc_grip`), so it is never a single node. 0
        clamps the corner vertices alone -- point supports, singular for a membrane
        like a point load. Default ``LOAD_RADIUS_LBAR`` · L̄ for both load cases.
    model : {"tri", "n5b8-ribbon"}
        The refined triangle model (:func:`~wovenscan.solver.sheetmodel.sheet_model`,
        any mesh) or the paper's ribbon-scale N5B8 model
        (:mod:`wovenscan.solver.ribbonscale`; ``sheet`` from
        :func:`~wovenscan.solver.ribbonscale.ribbon_scale_sheet`).
    section : WovenSection, dict or None
        Section model and continuous thickness (:class:`~wovenscan.solver.sheetmodel.WovenSection`;
        default: banded regions, the paper's 0.3556 mm continuous sheet).

    The energy split (``e_stretch``, ``e_bend``) is that of the material stiffness;
    with ``prestress`` the initial-stress energy of the increment is ``energy_prestress``.
    """
    check_choice(load, ("axial", "bending"), "load")
    check_choice(model, ("tri", "n5b8-ribbon"), "model")
    build, solve_rest = _model_builders(sheet, model, material, woven, section)
    if load_model is None:
        load_model = "disc"
    check_choice(load_model, ("plate", "disc", "point"), "load_model")
    coerce_material(material)
    times = {}
    t0 = time.perf_counter()
    rest, x = _rest_positions(sheet, rest, solve_rest)
    times["rest_shape"] = time.perf_counter() - t0
    far, corners, s_radius, lbar = _clamp_region(sheet, x, support_radius)
    node, d, where = _load_vertex(sheet, x, load)
    if load_model == "point":
        radius, nodes = 0.0, np.array([node], np.int64)
    else:
        radius = LOAD_RADIUS_LBAR * lbar if load_radius is None else float(load_radius)
        if not np.isfinite(radius) or radius < 0:
            raise SolverError(f"load_radius: must be a finite length >= 0 (mm), got {load_radius!r}")
        if radius > 0:
            nodes, w_disc = disc_load_weights(x, sheet.faces, x[node], radius)
            if load_model == "plate":
                nodes = disc_grip(x, sheet.faces, x[node], radius)
        else:
            nodes, w_disc = np.array([node], np.int64), np.ones(1)
        if np.isin(nodes, corners).any():
            raise SolverError(f"load_radius: {radius:g} mm reaches a clamped corner; use a smaller radius")
    t1 = time.perf_counter()
    if load_model == "plate":
        k0, delta, lin, mdl = _plate_stiffness(build, x, corners, nodes, d, P, prestress)
        how = (f"a rigid frictionless plate (kinematic coupling: equal displacement along the load) on the "
               f"{len(nodes)} nodes of the faces within {radius:g} mm of node {node} ({where}), resultant {P:g} N")
    else:
        w = np.ones(1) if load_model == "point" else w_disc
        k0, delta, lin, mdl = _traction_stiffness(build, x, corners, nodes, w, d, P, prestress)
        how = (f"{P:g} N at node {node} ({where})" if load_model == "point" else
               f"{P:g} N as a uniform traction on the surface within {radius:g} mm of node {node} ({where}), "
               f"as consistent nodal loads on {len(nodes)} vertices")
    times["linear_solve"] = time.perf_counter() - t1
    times.update(lin.times)
    sup_txt = (f"the {len(far)} outer patch corners {far.tolist()}" if s_radius == 0 else
               f"the {len(corners)} vertices held within {s_radius:g} mm of the {len(far)} outer patch corners "
               f"{far.tolist()}")
    bc = (f"clamped (x, y, z fixed) at {sup_txt}; "
          f"load model '{load_model}': {how} along ({d[0]:.4f}, {d[1]:.4f}, {d[2]:.4f})")
    return StiffnessResult(k0=k0, e_stretch=lin.e_stretch, e_bend=lin.e_bend, boundary_conditions=bc,
                           load=load, load_node=node, direction=d, displacement=delta, P=P,
                           woven=bool(mdl.meta.get("woven")), rest=rest, times=times,
                           load_model=load_model, load_radius=radius, load_nodes=nodes,
                           support_radius=s_radius, energy_stretch=lin.energy_stretch, energy_bend=lin.energy_bend,
                           energy_prestress=lin.energy_prestress, model=model,
                           section={k: v for k, v in mdl.meta.items() if k in _SECTION_KEYS})


def _rest_positions(sheet, rest, solve_rest):
    """The rest state to linearise about: (result or None, (n, 3) positions)."""
    if rest is True:
        rest = solve_rest()
        if not rest.converged:
            raise SolverError(f"linear_stiffness: the rest shape did not converge ({rest.reason})")
        return rest, rest.sheet.vertices
    if isinstance(rest, RestShapeResult):
        return rest, rest.sheet.vertices
    return None, sheet.vertices


def _clamp_region(sheet, x, support_radius):
    """Clamp jaws: the outer patch corners and the nodes within ``support_radius`` of each
    (default ``LOAD_RADIUS_LBAR`` · L̄; :func:`_jaw_nodes`). Returns (corners, clamped vertices, radius, L̄)."""
    far = _outer_corners(sheet)
    if len(far) < 2:
        raise SolverError("sheet: fewer than two outer corners found; cannot support the corner")
    lbar = float(sheet.lbar) if np.isfinite(sheet.lbar) else float(np.linalg.norm(np.ptp(x, axis=0)))
    s_radius = LOAD_RADIUS_LBAR * lbar if support_radius is None else float(support_radius)
    if not np.isfinite(s_radius) or s_radius < 0:
        raise SolverError(f"support_radius: must be a finite length >= 0 (mm), got {support_radius!r}")
    corners = far
    if s_radius > 0:
        corners = np.unique(np.concatenate([_jaw_nodes(x, sheet.faces, v, s_radius) for v in far]))
    return far, corners, s_radius, lbar


def _jaw_nodes(x, faces, vertex, radius):
    """Nodes a jaw (or a bonded plate) of ``radius`` at ``vertex`` holds: every node within
    the radius (3-D distance); where those hold no whole face -- a jaw smaller than the
    mesh -- every node of the faces its disc cuts
    (:func:`~wovenscan.solver.setups.disc_grip`), so it is never a single node, a point
    support whose stiffness vanishes under refinement."""
    nodes = np.flatnonzero(np.linalg.norm(x - x[vertex], axis=1) <= radius)
    if np.isin(faces, nodes).all(axis=1).any():
        return nodes
    return disc_grip(x, faces, x[vertex], radius)



def _load_vertex(sheet, x, load):
    """Load vertex, unit direction and a description: the centre along the axis to the
    outer corners' mean ("axial"), or the middle of patch P1 along its normal ("bending")."""
    nrm = _vertex_normals(x, sheet.faces)
    if load == "axial":
        if sheet.centre < 0:
            raise SolverError("sheet: no centre vertex; the axial load needs one")
        node = int(sheet.centre)
        d = x[_outer_corners(sheet)].mean(0) - x[node]
        if np.linalg.norm(d) < 1e-6 * max(float(sheet.lbar), 1.0):
            d = nrm[node]
        where = "centre vertex"
    else:
        fs = np.flatnonzero(sheet.face_patch == 0)
        if not len(fs):
            fs = np.arange(sheet.n_faces)
        cen_uv = sheet.face_uv[fs].reshape(-1, 2).mean(0)
        verts = sheet.faces[fs].reshape(-1)
        duv = np.linalg.norm(sheet.face_uv[fs].reshape(-1, 2) - cen_uv, axis=1)
        node = int(verts[np.argmin(duv)])
        d = nrm[node]
        where = "middle of patch P1"
    return node, d / np.linalg.norm(d), where


def _plate_stiffness(build, x, corners, nodes, d, P, prestress):
    """K_0 = F/δ of a rigid frictionless plate pressing ``nodes`` along ``d`` (elimination in
    a frame where ``d`` is z). Returns (k0, displacement under P, LinearResult, model)."""
    R = _rotation_to_z(d)
    mdl = build(x @ R.T)
    delta0 = 1.0  # mm (linear: any value)
    sup = make_supports(len(x), clamp=corners, prescribed=[(int(v), 2, delta0) for v in nodes])
    lin = linear_solve(mdl, sup, np.zeros(3 * len(x)), prestress=prestress)
    F = float(lin.reactions.reshape(-1, 3)[nodes, 2].sum())
    if not F > 0:
        raise SolverError(f"linear_stiffness: non-positive plate force {F:g} N for a {delta0:g} mm "
                          "displacement (unstable rest state or mechanism)")
    k0 = F / delta0
    return k0, P / k0, lin, mdl


def _traction_stiffness(build, x, corners, nodes, w, d, P, prestress):
    """K_0 = P/δ̄ of a traction of resultant P along ``d`` on ``nodes`` (weights ``w``), δ̄
    the load-weighted mean displacement along ``d``. Returns (k0, δ̄, LinearResult, model)."""
    mdl = build(x)
    sup = make_supports(len(x), clamp=corners)
    f = nodal_load(len(x), nodes, (P * w / w.sum())[:, None] * d[None, :])
    lin = linear_solve(mdl, sup, f, prestress=prestress)
    delta = float(f @ lin.u) / P
    if not delta > 0:
        raise SolverError(f"linear_stiffness: non-positive displacement {delta:g} mm along the load "
                          "(unstable rest state or mechanism)")
    return P / delta, delta, lin, mdl


_SECTION_KEYS = ("section", "band_width", "pin_radius", "n_pins", "section_areas", "continuous_thickness",
                 "continuous_thickness_rule", "t_membrane", "thicknesses", "section_rule", "model", "bending")


def _model_builders(sheet, model, material, woven, section):
    """(x -> Model, () -> RestShapeResult) for the named model."""
    if model == "n5b8-ribbon":
        from .ribbonscale import n5b8_ribbon_model, n5b8_ribbon_rest

        base = n5b8_ribbon_model(sheet, material=material, woven=woven, section=section)
        return base.with_x0, lambda: n5b8_ribbon_rest(sheet, base)
    return (lambda x: sheet_model(sheet, material=material, woven=woven, x=x, section=section),
            lambda: rest_shape(sheet, material=material, woven=woven, section=section))
