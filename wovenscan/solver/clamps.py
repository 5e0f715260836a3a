"""Clamp jaws: supports that grip a finite region of the sheet.

A test machine's clamp grips a patch of finite size, never a point (DESIGN.md
"Supports and loads are physical regions"). A :class:`Jaw` is the set of nodes inside
such a patch -- every node within a radius (3-D distance) of a vertex, or a listed
region -- and all three DOFs of every gripped node are fixed.

For the rotation-free bending elements (the ``shells`` and ``plates`` families and the
independent hinges) the slope of the surface is not a DOF: it follows from the positions
of neighbouring nodes. A jaw that holds a whole triangle fixes that triangle's plane,
so every element whose stencil reaches into the jaw sees a clamped slope there; a
single fixed node leaves the surface free to rotate about it (a point support, whose
membrane stiffness does not converge under refinement). A jaw is therefore required
to contain at least one whole face when the faces are given.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import SolverError
from .solve import Supports, make_supports


@dataclass
class Jaw:
    """One clamp jaw.

    Attributes
    ----------
    name : str
    nodes : (k,) int
        Gripped nodes (sorted).
    centre : (3,) float
        Centre of the gripped region (the vertex the jaw is placed at, or the region's
        centroid) (mm).
    radius : float
        Grip radius (mm); NaN for a listed region.
    """

    name: str
    nodes: np.ndarray
    centre: np.ndarray
    radius: float = float("nan")


@dataclass
class ClampSet:
    """The jaws of a set-up.

    Attributes
    ----------
    jaws : list of Jaw
    """

    jaws: list = field(default_factory=list)

    @property
    def nodes(self) -> np.ndarray:
        """(k,) int: every gripped node, sorted, once."""
        if not self.jaws:
            return np.zeros(0, np.int64)
        return np.unique(np.concatenate([j.nodes for j in self.jaws]))

    def supports(self, n_nodes: int, *, fix=(), springs=(), prescribed=()) -> Supports:
        """:class:`~wovenscan.solver.solve.Supports` with all DOFs of the gripped nodes fixed
        (plus any extra single-DOF supports, see :func:`~wovenscan.solver.solve.make_supports`)."""
        return make_supports(n_nodes, clamp=self.nodes, fix=fix, springs=springs, prescribed=prescribed)

    def describe(self) -> str:
        parts = []
        for j in self.jaws:
            r = "" if not np.isfinite(j.radius) else f" within {j.radius:g} mm"
            parts.append(f"{j.name}: {len(j.nodes)} nodes{r}")
        return "clamp jaws (x, y, z fixed) " + "; ".join(parts)


def _check_grip(nodes: np.ndarray, faces, name: str) -> None:
    if len(nodes) == 0:
        raise SolverError(f"clamp jaw {name!r}: grips no node; enlarge the radius or the region")
    if faces is None:
        return
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    inside = np.isin(f, nodes).all(axis=1)
    if not inside.any():
        raise SolverError(f"clamp jaw {name!r}: grips {len(nodes)} node(s) but no whole face; a clamp must "
                          "hold a finite patch (a single node is a point support whose stiffness does not "
                          "converge): enlarge the radius or the region")


def jaws_at(x, vertices, radius: float, *, faces=None, names=None) -> ClampSet:
    """Jaws gripping every node within ``radius`` (3-D distance) of each vertex.

    Parameters
    ----------
    x : (n, 3) float
        Node positions (mm) at which the jaws close.
    vertices : (j,) int
        One vertex per jaw.
    radius : float
        Grip radius (mm), > 0.
    faces : (m, 3) int, optional
        With faces, each jaw must hold at least one whole face.
    names : list of str, optional
    """
    x = np.asarray(x, float).reshape(-1, 3)
    vertices = np.asarray(vertices, np.int64).reshape(-1)
    if len(vertices) and (vertices.min() < 0 or vertices.max() >= len(x)):
        raise SolverError(f"clamp vertices: index out of range (model has {len(x)} nodes)")
    try:
        r = float(radius)
    except (TypeError, ValueError):
        raise SolverError(f"clamp radius: expected a length in mm, got {radius!r}") from None
    if not np.isfinite(r) or r <= 0:
        raise SolverError(f"clamp radius: must be a finite length > 0 (mm), got {radius!r}")
    names = [f"jaw{i}" for i in range(len(vertices))] if names is None else list(names)
    jaws = []
    for v, name in zip(vertices, names):
        nodes = np.flatnonzero(np.linalg.norm(x - x[v], axis=1) <= r)
        _check_grip(nodes, faces, name)
        jaws.append(Jaw(name, nodes, x[v].copy(), r))
    return ClampSet(jaws)


def jaws_from_regions(regions: dict, *, x, faces=None) -> ClampSet:
    """Jaws gripping listed regions (``{name: node ids}``)."""
    x = np.asarray(x, float).reshape(-1, 3)
    jaws = []
    for name, ids in regions.items():
        nodes = np.unique(np.asarray(ids, np.int64).reshape(-1))
        if len(nodes) and (nodes.min() < 0 or nodes.max() >= len(x)):
            raise SolverError(f"clamp region {name!r}: node index out of range (model has {len(x)} nodes)")
        _check_grip(nodes, faces, name)
        jaws.append(Jaw(str(name), nodes, x[nodes].mean(0)))
    return ClampSet(jaws)


def corner_jaws(sheet, x=None, radius: float | None = None) -> ClampSet:
    """Jaws at the outer patch corners of a corner sheet (the "three vertices" of a Bi3).

    ``radius`` defaults to ``LOAD_RADIUS_LBAR`` · L̄ (6.5 mm on the paper's 65 mm patches),
    the clamp size of :func:`~wovenscan.solver.corner_analysis.linear_stiffness`.
    """
    from .corner_analysis import LOAD_RADIUS_LBAR, _outer_corners

    x = sheet.vertices if x is None else np.asarray(x, float)
    far = _outer_corners(sheet)
    if radius is None:
        lbar = float(sheet.lbar) if np.isfinite(sheet.lbar) else float(np.linalg.norm(np.ptp(x, axis=0)))
        radius = LOAD_RADIUS_LBAR * lbar
    return jaws_at(x, far, radius, faces=sheet.faces, names=[f"corner{int(v)}" for v in far])
