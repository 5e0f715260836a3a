"""Corners: self-morphing rest shapes and linear stiffness K_0.

Rest shape (self-morphing)
    The rest metric of a :class:`~wovenscan.geometry.sheet.SheetMesh` is the flat
    development of each patch (``face_uv``; stress-free bars, hinges at π so ribbons
    continue straight across seams), and the seams are closed by construction (the
    patches share their seam vertices). The rest shape is the equilibrium reached from
    the geometry module's initial embedding, minimising the stored energy under minimal
    3-2-1 supports (one vertex fixed, one with two DOFs fixed, one with one DOF fixed),
    which remove the rigid-body motions without stressing the sheet. For saddle-like
    corners (n > 4) several starts are tried (the embedding plus randomly perturbed
    copies, out of plane, seeded) to break symmetry; the lowest-energy converged state
    is kept and the others are reported.

Linear stiffness
    Linear analysis with the tangent stiffness at the rest shape (prestress included)
    under a unit load P = 1 N, K_0 = P / δ with δ the load point's displacement along
    the load. Supports: the n outer patch corners (the far corners of the patches,
    the "three vertices" of a Bi3) clamped (x, y, z fixed).

    - ``axial``: the load acts at the centre vertex along the corner's axis, the unit
      vector from the centre to the centroid of the clamped corners (compression);
      for a flat Bi4 (centroid at the centre) the mean surface normal at the centre.
    - ``bending``: the load acts at the vertex of patch P1 closest to the centroid of
      its development ("the middle of a patch"), along the surface normal there.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import SolverError
from ..geometry.sheet import SheetMesh
from ..tolerances import TOL
from ..validation import check_choice
from .model import coerce_material, mesh_edges
from .sheetmodel import sheet_model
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
        Newton iterations of the kept start.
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
        Every start tried: ``start``, ``energy``, ``converged``, ``iterations``,
        ``residual``, ``max_edge_strain``.
    lbar : float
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


@dataclass
class StiffnessResult:
    """Linear stiffness of a corner.

    Attributes
    ----------
    k0 : float
        K_0 = P/δ (N/mm).
    e_stretch, e_bend : float
        Energy fractions (stretching = bars/membranes, bending = hinges).
    boundary_conditions : str
    load : str
    load_node : int
    direction : (3,) float
    displacement : float
        δ (mm) under P.
    P : float
    woven : bool
    rest : RestShapeResult or None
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


def _vertex_normals(x, faces):
    cr = np.cross(x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]])
    nrm = np.zeros_like(x)
    for c in range(3):
        np.add.at(nrm, faces[:, c], cr)
    ln = np.linalg.norm(nrm, axis=1, keepdims=True)
    return nrm / np.where(ln > 0, ln, 1.0)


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


def rest_shape(sheet: SheetMesh, *, n_starts: int | None = None, seed: int = 0, material=None,
               woven: bool | None = None, amplitude: float = 0.05, max_iter: int = 1000,
               tol=TOL) -> RestShapeResult:
    """Self-morphed rest shape of a sheet (see the module docstring).

    Parameters
    ----------
    sheet : SheetMesh
        Mesh with its initial embedding and flat rest metric.
    n_starts : int, optional
        Number of starts; default 1 for n ≤ 4 and 4 for the saddle-like n > 4.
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
        hundred from the geometry's embedding; Bi7 at h = 15 mm converged in 581).
    """
    if not isinstance(sheet, SheetMesh):
        raise SolverError(f"sheet: expected a SheetMesh, got {type(sheet).__name__}")
    t0 = time.perf_counter()
    n_topo = int(sheet.meta.get("n", 0)) if isinstance(sheet.meta, dict) else 0
    if n_starts is None:
        n_starts = 4 if n_topo > 4 else 1
    n_starts = int(n_starts)
    if n_starts < 1:
        raise SolverError(f"n_starts: must be >= 1, got {n_starts}")
    model = sheet_model(sheet, material=material, woven=woven)
    x0 = sheet.vertices
    lbar = float(sheet.lbar) if np.isfinite(sheet.lbar) else float(np.linalg.norm(np.ptp(x0, axis=0)))
    clamp, fix, text = supports_321(x0, sheet.centre)
    sup = make_supports(len(x0), clamp=clamp, fix=fix)
    rng = np.random.default_rng(seed)
    nrm = _vertex_normals(x0, sheet.faces)
    candidates, best = [], None
    for s in range(n_starts):
        u0 = np.zeros(model.n_dof)
        if s > 0:
            # smooth random out-of-plane field: a few Gaussian bumps of size ~ L̄/2
            centres = x0[rng.choice(len(x0), size=4, replace=False)]
            amp = rng.normal(size=4)
            d2 = ((x0[:, None, :] - centres[None]) ** 2).sum(-1)
            field_ = (amp[None] * np.exp(-d2 / (0.5 * lbar) ** 2)).sum(1)
            field_ *= amplitude * lbar / max(np.abs(field_).max(), 1e-300)
            u0 = (nrm * field_[:, None]).reshape(-1)
            u0[sup.fixed_dofs] = 0.0
        res = minimize_energy(model, sup, u0=u0, tol=tol, max_iter=max_iter)
        strain, seam = _edge_strains(sheet, res.x)
        cand = {"start": s, "energy": res.energy, "converged": res.converged, "iterations": res.iterations,
                "residual": res.residual_history[-1] if res.residual_history else float("nan"),
                "max_edge_strain": float(strain.max()), "reason": res.reason}
        candidates.append(cand)
        if res.converged and (best is None or res.energy < best[0].energy - 1e-12 * abs(best[0].energy)):
            best = (res, strain, seam, s)
    if best is None:  # nothing converged: report the lowest-energy attempt, flagged
        s = int(np.argmin([c["energy"] for c in candidates]))
        res = minimize_energy(model, sup, u0=None, tol=tol, max_iter=max_iter)
        strain, seam = _edge_strains(sheet, res.x)
        best = (res, strain, seam, s)
    res, strain, seam, s = best
    return RestShapeResult(sheet=sheet.with_vertices(res.x), energy=res.energy, energy_parts=res.energy_parts,
                           iterations=res.iterations,
                           residual=float(res.residual_history[-1]) if res.residual_history else float("nan"),
                           max_seam_gap=0.0, max_seam_strain=float(strain[seam].max()) if seam.any() else 0.0,
                           max_edge_strain=float(strain.max()), converged=res.converged,
                           reason=res.reason + (f" (start {s} of {n_starts})" if n_starts > 1 else ""),
                           supports=text, candidates=candidates, lbar=lbar,
                           time_s=time.perf_counter() - t0)


def linear_stiffness(sheet: SheetMesh, *, load: str = "axial", material=None, woven: bool | None = None,
                     rest: RestShapeResult | None | bool = True, P: float = 1.0,
                     prestress: bool = True) -> StiffnessResult:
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
        Load magnitude (N); K_0 does not depend on it (linear analysis).
    prestress : bool
        Include the initial-stress terms of the rest state in the tangent (default).
    """
    check_choice(load, ("axial", "bending"), "load")
    coerce_material(material)
    times = {}
    t0 = time.perf_counter()
    if rest is True:
        rest = rest_shape(sheet, material=material, woven=woven)
        if not rest.converged:
            raise SolverError(f"linear_stiffness: the rest shape did not converge ({rest.reason})")
        x = rest.sheet.vertices
    elif isinstance(rest, RestShapeResult):
        x = rest.sheet.vertices
    else:
        rest, x = None, sheet.vertices
    times["rest_shape"] = time.perf_counter() - t0
    model = sheet_model(sheet, material=material, woven=woven, x=x)
    corners = _outer_corners(sheet)
    if len(corners) < 2:
        raise SolverError("sheet: fewer than two outer corners found; cannot support the corner")
    sup = make_supports(len(x), clamp=corners)
    nrm = _vertex_normals(x, sheet.faces)
    if load == "axial":
        if sheet.centre < 0:
            raise SolverError("sheet: no centre vertex; the axial load needs one")
        node = int(sheet.centre)
        d = x[corners].mean(0) - x[node]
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
    d = d / np.linalg.norm(d)
    f = nodal_load(len(x), [node], P * d)
    t1 = time.perf_counter()
    lin = linear_solve(model, sup, f, prestress=prestress)
    times["linear_solve"] = time.perf_counter() - t1
    times.update(lin.times)
    delta = float(lin.u.reshape(-1, 3)[node] @ d)
    if not delta > 0:
        raise SolverError(f"linear_stiffness: non-positive displacement {delta:g} mm along the load "
                          "(unstable rest state or mechanism)")
    bc = (f"clamped (x, y, z fixed) at the {len(corners)} outer patch corners {corners.tolist()}; "
          f"{P:g} N at node {node} ({where}) along ({d[0]:.4f}, {d[1]:.4f}, {d[2]:.4f})")
    return StiffnessResult(k0=P / delta, e_stretch=lin.e_stretch, e_bend=lin.e_bend, boundary_conditions=bc,
                           load=load, load_node=node, direction=d, displacement=delta, P=P,
                           woven=bool(model.meta.get("woven")), rest=rest, times=times)
