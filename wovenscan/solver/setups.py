"""Test set-ups as physical regions: bonded rigid plates, line supports and line loads.

DESIGN.md ("Supports and loads are physical regions"): a reported stiffness never rests on
a single node. This module builds the linear set-ups of an assembly test from regions of
the mesh and solves them with :func:`~wovenscan.solver.solve.linear_solve`.

Bonded frictionless rigid plate
    The plate's nodes share one displacement along the plate normal and are free across
    it (kinematic coupling, the linear limit of a frictionless plate that stays in
    contact). It is imposed exactly, by elimination: every gripped node's normal DOF is
    prescribed to the plate's displacement; the plate force is the resultant of their
    reactions along the normal. Plate normals are coordinate axes (rotate the model
    otherwise, as :func:`~wovenscan.solver.corner_analysis.linear_stiffness` does).

Line support and line load (three-point bending)
    A line support is a frictionless roller: the nodes on a line have zero displacement
    along the support normal and are free otherwise. A line load of resultant P is
    spread over the nodes of a line by tributary length (half of each incident segment),
    the consistent lumping of a uniform load on piecewise-linear elements.

Rigid-body modes left free
    Frictionless supports leave some rigid-body motions free (the in-plane translations
    and the spin of a column between two plates). :func:`restrain_rigid_modes` finds them
    (the rigid modes with no component on the constrained DOFs) and fixes as many DOFs
    as there are such modes, chosen by column-pivoted QR. The restraint is statically
    determinate: for a self-equilibrated load its reactions vanish (tested), so it adds
    no stiffness.

Truths the tests check: a prismatic strip between two plates has K = E t W / L exactly
(uniform uniaxial stress, lateral contraction free); a strip in three-point bending tends
to 48 E I / L³ (Timoshenko & Gere, *Mechanics of Materials*, simply supported beam with
a central load) with ν = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..errors import SolverError
from ..tolerances import TOL
from .model import Model
from .solve import LinearResult, linear_solve, make_supports


@dataclass
class SetupStiffness:
    """Linear stiffness of a test set-up.

    Attributes
    ----------
    k0 : float
        K_0 (N/mm): plate force over plate displacement (plates), or the load resultant
        over the load-weighted mean displacement along the load (line load).
    force : float
        Plate force or load resultant (N).
    displacement : float
        Plate displacement or work-conjugate displacement of the line load (mm).
    e_stretch, e_bend : float
        Shares of the material energy of the increment (DESIGN.md "Energy split").
    energy_prestress : float
        Initial-stress energy of the increment (N·mm), reported on its own.
    imbalance : float
        ‖resultant of the support reactions and the applied load‖ / force: the force
        balance of the solved set-up (round-off when the solve converged).
    rigid_reaction : float
        Largest reaction (N) at the DOFs fixed only to remove free rigid-body modes,
        relative to ``force``; zero up to round-off when they carry nothing.
    boundary_conditions : str
        The set-up in words.
    linear : LinearResult
        The solve itself (displacements, reactions, energies).
    regions : dict
        Node arrays of each region (plates, supports, load line, rigid restraint).
    """

    k0: float
    force: float
    displacement: float
    e_stretch: float
    e_bend: float
    energy_prestress: float
    imbalance: float
    rigid_reaction: float
    boundary_conditions: str
    linear: LinearResult
    regions: dict = field(default_factory=dict)


# ============================================================================ regions
def _axis(axis, what: str) -> int:
    if axis not in (0, 1, 2):
        raise SolverError(f"{what}: axis must be 0, 1 or 2 (x, y, z), got {axis!r}")
    return int(axis)


def _region_tol(x: np.ndarray, tol: float | None) -> float:
    diag = float(np.linalg.norm(np.ptp(x, axis=0))) if len(x) else 1.0
    return TOL.region_rtol * max(diag, 1.0) if tol is None else float(tol)


def plane_nodes(x, axis: int, value: float, *, tol: float | None = None) -> np.ndarray:
    """Nodes on the plane ``x[:, axis] == value``.

    Parameters
    ----------
    x : (n, 3) float
        Node positions (the geometry the regions are defined on, e.g. the start box).
    axis : {0, 1, 2}
    value : float
        Plane position (mm).
    tol : float, optional
        Distance (mm) that counts as on the plane; default ``TOL.region_rtol`` × the
        bounding-box diagonal.

    Returns
    -------
    (k,) int64
    """
    x = np.asarray(x, float).reshape(-1, 3)
    a = _axis(axis, "plane_nodes")
    return np.flatnonzero(np.abs(x[:, a] - value) <= _region_tol(x, tol))


def line_nodes(x, point, direction, *, tol: float | None = None) -> np.ndarray:
    """Nodes on the straight line through ``point`` along ``direction``.

    Parameters
    ----------
    x : (n, 3) float
    point, direction : (3,) float
    tol : float, optional
        Distance (mm) from the line that counts as on it (default as :func:`plane_nodes`).

    Returns
    -------
    (k,) int64, sorted along ``direction``
    """
    x = np.asarray(x, float).reshape(-1, 3)
    d = np.asarray(direction, float)
    if d.shape != (3,) or not np.linalg.norm(d) > 0:
        raise SolverError(f"line_nodes: direction must be a non-zero 3-vector, got {direction!r}")
    d = d / np.linalg.norm(d)
    r = x - np.asarray(point, float)
    s = r @ d
    off = np.linalg.norm(r - np.outer(s, d), axis=1)
    nodes = np.flatnonzero(off <= _region_tol(x, tol))
    return nodes[np.argsort(s[nodes], kind="stable")]


def line_load(x, nodes, direction, force) -> np.ndarray:
    """Nodal loads (3n,) of a uniform line load of resultant ``force`` on a line of nodes.

    Parameters
    ----------
    x : (n, 3) float
    nodes : (k,) int
        Nodes of the line, k >= 2 (a single node is a point load, not a line).
    direction : (3,) float
        Direction of the line (the nodes are ordered along it).
    force : (3,) float
        Resultant (N).

    Each node gets the resultant times its tributary length (half of each incident
    segment) over the line's length: exact resultant and first moment of a uniform load
    on piecewise-linear elements.
    """
    x = np.asarray(x, float).reshape(-1, 3)
    nodes = np.asarray(nodes, np.int64).reshape(-1)
    if len(nodes) < 2:
        raise SolverError(f"line_load: a line load needs at least two nodes, got {len(nodes)}")
    d = np.asarray(direction, float)
    order = np.argsort(x[nodes] @ d, kind="stable")
    nodes = nodes[order]
    seg = np.linalg.norm(np.diff(x[nodes], axis=0), axis=1)
    length = float(seg.sum())
    if not length > 0:
        raise SolverError("line_load: the line's nodes coincide (zero length)")
    w = np.zeros(len(nodes))
    w[:-1] += 0.5 * seg
    w[1:] += 0.5 * seg
    f = np.zeros((len(x), 3))
    np.add.at(f, nodes, np.outer(w / length, np.asarray(force, float)))
    return f.reshape(-1)


# ===================================================================== disc regions
#: sub-triangles per radius of the quadrature that integrates the shape functions over a
#: disc's part of a face it cuts: the error lives in a strip one sub-triangle wide along
#: the rim, so the loaded area is exact to a fraction of 2 pi r^2 / DISC_QUADRATURE_PER_RADIUS
#: (tested against pi r^2 on a flat sheet to 1e-3, for discs smaller and larger than a face)
DISC_QUADRATURE_PER_RADIUS = 64


def _disc_distances(x, faces, centre):
    """Distance (mm) from ``centre`` to each face (closest point on the triangle)."""
    from trimesh.triangles import closest_point

    tri = x[faces]
    c = np.broadcast_to(np.asarray(centre, float), (len(faces), 3))
    return np.linalg.norm(closest_point(tri, c) - c, axis=1)


def disc_faces(x, faces, centre, radius: float) -> np.ndarray:
    """Faces that the disc (ball) of ``radius`` about ``centre`` cuts with positive area.

    Parameters
    ----------
    x : (n, 3) float
    faces : (m, 3) int
    centre : (3,) float
        Centre of the region (mm), e.g. a clamped or loaded vertex.
    radius : float
        Radius (mm), 3-D distance, > 0.

    Returns
    -------
    (k,) int64
        Indices of the faces whose closest point to ``centre`` is nearer than ``radius``
        (by more than ``TOL.region_rtol`` times the bounding-box diagonal).
    """
    x = np.asarray(x, float).reshape(-1, 3)
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    if not np.isfinite(radius) or radius <= 0:
        raise SolverError(f"disc radius: must be a finite length > 0 (mm), got {radius!r}")
    # a face that touches the rim within round-off shares a point or an edge with the
    # disc, no area: it is not cut
    return np.flatnonzero(_disc_distances(x, faces, centre) < radius - _region_tol(x, None))


def disc_grip(x, faces, centre, radius: float) -> np.ndarray:
    """Nodes a clamp holding the disc of ``radius`` about ``centre`` fixes.

    With piecewise-linear interpolation a displacement that vanishes on a part of a face
    of positive area vanishes at all three of its nodes, so "the disc is held" is, on the
    mesh, exactly "every node of every face the disc cuts is fixed" (:func:`disc_faces`).
    That also holds each cut face's plane, the slope of the rotation-free bending elements.
    The gripped region is the disc at any mesh size -- never a single node -- and the
    union of the cut faces, which shrinks onto the disc as h -> 0.

    Returns
    -------
    (k,) int64, sorted
    """
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    return np.unique(faces[disc_faces(x, faces, centre, radius)])


def _cut_face_weights(tri, centre, radius: float) -> np.ndarray:
    """Integrals (3,) of a face's barycentric coordinates over its part within ``radius``.

    Recursive 4-way subdivision: sub-triangles wholly inside the ball count exactly
    (area times the centroid value of the linear function), those it misses are dropped,
    and those the rim cuts are split until smaller than ``radius / DISC_QUADRATURE_PER_RADIUS``,
    then counted by the midpoint rule. The work is proportional to the rim's length in
    sub-triangles, whatever the face's size against the disc's.
    """
    from trimesh.triangles import closest_point

    tri = np.asarray(tri, float)
    area = 0.5 * np.linalg.norm(np.cross(tri[1] - tri[0], tri[2] - tri[0]))
    B = np.eye(3)[None]  # sub-triangles as barycentric coordinates of their corners
    w = np.zeros(3)
    smallest = radius / DISC_QUADRATURE_PER_RADIUS
    level = 0
    while len(B):
        P = B @ tri
        a = area / 4.0 ** level
        inside = (np.linalg.norm(P - centre, axis=2) <= radius).all(axis=1)
        w += a * B[inside].mean(axis=1).sum(axis=0)
        B, P = B[~inside], P[~inside]
        c = np.broadcast_to(centre, (len(P), 3))
        B = B[np.linalg.norm(closest_point(P, c) - c, axis=1) < radius]
        if not len(B):
            break
        size = np.linalg.norm(tri[1] - tri[0]) + np.linalg.norm(tri[2] - tri[0]) + np.linalg.norm(tri[2] - tri[1])
        if size / 2.0 ** level <= 3 * smallest:
            mid = B.mean(axis=1)
            hit = np.linalg.norm(mid @ tri - centre, axis=1) <= radius
            w += a * mid[hit].sum(axis=0)
            break
        m01, m12, m20 = (B[:, 0] + B[:, 1]) / 2, (B[:, 1] + B[:, 2]) / 2, (B[:, 2] + B[:, 0]) / 2
        B = np.concatenate([np.stack(t, axis=1) for t in ((B[:, 0], m01, m20), (m01, B[:, 1], m12),
                                                         (m20, m12, B[:, 2]), (m01, m12, m20))])
        level += 1
    return w


def disc_load_weights(x, faces, centre, radius: float):
    """Consistent nodal weights of a uniform traction on the disc of ``radius`` about ``centre``.

    The weight of node i is the integral of its linear shape function over the part of
    the surface within ``radius`` (3-D distance) of ``centre``: the work-consistent load of
    a uniform pressure on that region, at any mesh size (a disc smaller than a face loads
    that face's nodes by where it lies, not one node). Faces wholly inside give one third
    of their area to each node (exact); faces the rim cuts are integrated by recursive
    subdivision down to ``DISC_QUADRATURE_PER_RADIUS`` sub-triangles per radius.

    Returns
    -------
    nodes : (k,) int64
    weights : (k,) float
        Tributary areas (mm²); their sum is the loaded area.
    """
    x = np.asarray(x, float).reshape(-1, 3)
    faces = np.asarray(faces, np.int64).reshape(-1, 3)
    centre = np.asarray(centre, float)
    cut = disc_faces(x, faces, centre, radius)
    if not len(cut):
        raise SolverError(f"disc load: no face within {radius:g} mm of the load point")
    tri = x[faces[cut]]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    inside = (np.linalg.norm(tri - centre, axis=2) <= radius).all(axis=1)
    w = np.zeros((len(cut), 3))
    w[inside] = area[inside, None] / 3.0
    for k in np.flatnonzero(~inside):
        w[k] = _cut_face_weights(tri[k], centre, radius)
    nodes, inv = np.unique(faces[cut], return_inverse=True)
    weights = np.bincount(inv.reshape(-1), weights=w.reshape(-1), minlength=len(nodes))
    keep = weights > 0
    return nodes[keep], weights[keep]


# ==================================================================== rigid-body modes
def _rigid_modes(x: np.ndarray) -> np.ndarray:
    """(3n, 6) infinitesimal rigid motions: three translations, three rotations about the
    centroid (lengths scaled by the size so the columns are comparable)."""
    c = x.mean(0)
    size = max(float(np.linalg.norm(np.ptp(x, axis=0))), 1e-300)
    r = (x - c) / size
    n = len(x)
    M = np.zeros((n, 3, 6))
    for k in range(3):
        M[:, k, k] = 1.0
        e = np.zeros(3)
        e[k] = 1.0
        M[:, :, 3 + k] = np.cross(e, r)
    return M.reshape(3 * n, 6)


def restrain_rigid_modes(x, fixed) -> list:
    """DOFs to fix so that no rigid-body motion is left free by the supports ``fixed``.

    Parameters
    ----------
    x : (n, 3) float
        Node positions.
    fixed : (n, 3) bool
        DOFs already constrained (clamped or prescribed).

    Returns
    -------
    list of (node, dof)
        As many DOFs as free rigid modes (0 to 6), chosen by column-pivoted QR on those
        modes' free-DOF components: the restraint is statically determinate.

    A rigid mode counts as free when the singular value of its constrained-DOF
    components is below ``TOL.rigid_mode_rtol`` (relative to 1, the size of a unit
    translation on one DOF).
    """
    x = np.asarray(x, float).reshape(-1, 3)
    fixed = np.asarray(fixed, bool).reshape(-1)
    if fixed.size != x.size:
        raise SolverError(f"restrain_rigid_modes: fixed must be ({len(x)}, 3), got {fixed.size} entries")
    M = _rigid_modes(x)
    if fixed.any():
        _, s, vt = np.linalg.svd(M[fixed], full_matrices=True)
        rank = int(np.sum(s > TOL.rigid_mode_rtol))
        N = vt[rank:].T
    else:
        N = np.eye(6)
    if N.shape[1] == 0:
        return []
    free = np.flatnonzero(~fixed)
    A = M[free] @ N
    _, _, piv = scipy.linalg.qr(A.T, pivoting=True, mode="economic")
    dofs = free[piv[:N.shape[1]]]
    return [(int(d // 3), int(d % 3)) for d in dofs]


# ========================================================================== set-ups
def plate_compression(model: Model, *, top, bottom, axis: int = 2, clamp=(), delta: float = 1.0,
                      prestress: bool = True) -> SetupStiffness:
    """Compression between two bonded frictionless rigid plates normal to ``axis``.

    Parameters
    ----------
    model : Model
        Linearised about ``model.x0``.
    top, bottom : (k,) int
        Nodes gripped by the moving plate (displaced by −``delta`` along ``axis``) and by
        the fixed plate. Each needs at least two nodes (a region, not a point).
    axis : {0, 1, 2}
        Plate normal; the top plate moves towards −axis.
    clamp : (c,) int
        Nodes clamped (x, y, z fixed) in addition, e.g. clamp jaws on the fixed plate.
    delta : float
        Plate displacement (mm); K_0 does not depend on it (linear).
    prestress : bool
        Include the initial-stress terms of the reference state.

    Returns
    -------
    SetupStiffness
        ``k0`` = plate force / ``delta``.
    """
    a = _axis(axis, "plate_compression")
    n = model.n_nodes
    top, bottom, clamp = (np.unique(np.asarray(v, np.int64).reshape(-1)) for v in (top, bottom, clamp))
    for name, v in (("top", top), ("bottom", bottom)):
        if len(v) < 2:
            raise SolverError(f"plate_compression: the {name} plate grips {len(v)} node(s); a plate is a region "
                              "(at least two nodes)")
    if np.intersect1d(top, bottom).size or np.intersect1d(top, clamp).size:
        raise SolverError("plate_compression: the top plate shares nodes with the bottom plate or the clamps")
    if not np.isfinite(delta) or delta == 0:
        raise SolverError(f"plate_compression: delta must be finite and non-zero, got {delta!r}")
    presc = [(int(v), a, -float(delta)) for v in top] + [(int(v), a, 0.0) for v in bottom if v not in clamp]
    sup = make_supports(n, clamp=clamp, prescribed=presc)
    extra = restrain_rigid_modes(model.x0, sup.fixed)
    sup = make_supports(n, clamp=clamp, prescribed=presc, fix=extra)
    lin = linear_solve(model, sup, np.zeros(3 * n), prestress=prestress)
    R = lin.reactions.reshape(-1, 3)
    force = -float(R[top, a].sum())
    if not force > 0:
        raise SolverError(f"plate_compression: non-positive plate force {force:g} N for a {delta:g} mm stroke "
                          "(unstable reference state or mechanism)")
    bc = (f"bonded frictionless rigid plates normal to {'xyz'[a]}: the {len(top)} top nodes share one "
          f"displacement −δ, the {len(bottom)} bottom nodes 0, both free across the normal"
          + (f"; {len(clamp)} nodes clamped" if len(clamp) else "")
          + f"; {len(extra)} DOFs fix the free rigid modes; K = plate force / δ")
    return _result(lin, sup, np.zeros(3 * n), force, float(delta), bc, extra,
                   {"top": top, "bottom": bottom, "clamp": clamp})


def three_point_bending(model: Model, *, supports, load_nodes, normal: int, line_direction, P: float = 1.0,
                        prestress: bool = True) -> SetupStiffness:
    """Three-point bending by line supports (frictionless rollers) and a line load.

    Parameters
    ----------
    model : Model
    supports : sequence of (k_i,) int
        Nodes of each support line (usually two); each has zero displacement along
        ``normal`` and is free otherwise.
    load_nodes : (k,) int
        Nodes of the load line (k >= 2).
    normal : {0, 1, 2}
        Support normal; the load acts along −normal.
    line_direction : (3,) float
        Direction of the load line (for the tributary lengths).
    P : float
        Load resultant (N).
    prestress : bool

    Returns
    -------
    SetupStiffness
        ``k0`` = P² / (fᵀu): P over the load-weighted mean displacement along −normal.
    """
    a = _axis(normal, "three_point_bending")
    n = model.n_nodes
    lines = [np.unique(np.asarray(s, np.int64).reshape(-1)) for s in supports]
    if len(lines) < 2 or any(len(s) < 2 for s in lines):
        raise SolverError("three_point_bending: needs at least two support lines of at least two nodes each "
                          f"(got sizes {[len(s) for s in lines]})")
    load_nodes = np.asarray(load_nodes, np.int64).reshape(-1)
    if np.isin(load_nodes, np.concatenate(lines)).any():
        raise SolverError("three_point_bending: the load line touches a support line")
    e = np.zeros(3)
    e[a] = -float(P)
    f = line_load(model.x0, load_nodes, line_direction, e)
    fix = [(int(v), a) for s in lines for v in s]
    sup = make_supports(n, fix=fix)
    extra = restrain_rigid_modes(model.x0, sup.fixed)
    sup = make_supports(n, fix=fix + extra)
    lin = linear_solve(model, sup, f, prestress=prestress)
    work = float(f @ lin.u)
    if not work > 0:
        raise SolverError(f"three_point_bending: non-positive work {work:g} N mm of the load "
                          "(unstable reference state or mechanism)")
    bc = (f"line supports (frictionless rollers, u_{'xyz'[a]} = 0) on {len(lines)} lines of "
          f"{', '.join(str(len(s)) for s in lines)} nodes; a {P:g} N line load along −{'xyz'[a]} on "
          f"{len(load_nodes)} nodes (lumped by tributary length); {len(extra)} DOFs fix the free rigid modes; "
          "K = P² / (fᵀu)")
    return _result(lin, sup, f, float(P), work / float(P), bc, extra,
                   {"supports": lines, "load": load_nodes})


def _result(lin: LinearResult, sup, f, force, disp, bc, extra, regions) -> SetupStiffness:
    # support reactions (fixed DOFs only) against the applied load: the free DOFs' residual
    # is left out, so the balance also checks the solve
    R = np.where(sup.fixed, lin.reactions.reshape(-1, 3), 0.0)
    imbalance = float(np.linalg.norm(R.sum(0) + f.reshape(-1, 3).sum(0))) / force
    rig = max((abs(R[v, d]) for v, d in extra), default=0.0) / force
    regions = dict(regions, rigid_restraint=np.array([v for v, _ in extra], np.int64))
    return SetupStiffness(k0=force / disp, force=force, displacement=disp, e_stretch=lin.e_stretch,
                          e_bend=lin.e_bend, energy_prestress=lin.energy_prestress, imbalance=imbalance,
                          rigid_reaction=float(rig), boundary_conditions=bc, linear=lin, regions=regions)
