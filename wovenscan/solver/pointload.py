"""Plates under a central point load: the displacement under the load against its closed form.

A point load is the hardest smooth-data test of a bending element: the deflection w ~ r² log r
near the load excites every mesh-scale mode, so a soft (spurious) mode of the element shows as
a too-large deflection that does not converge, and the observed order measures the element's
consistency on irregular meshes.

References
----------
- Simply supported square plate (side a), central load P, ν = 0.3: w = 0.01160 P a² / D
  (Timoshenko & Woinowsky-Krieger, *Theory of Plates and Shells*, 2nd ed. (1959), Table 23).
- Clamped circular plate (radius a), central load P: w = P a² / (16 π D) for every ν
  (ibid., §19, eq. 92).
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from . import ebst
from .model import model_from_mesh
from .shellcourse import CaseResult, _boundary_edges, _nearest
from .solve import linear_solve, make_supports, nodal_load
from .testmeshes import ccw_delaunay, plate_mesh

#: w D / (P a²) under the load (module docstring)
POINT_LOAD_ALPHA = {"square_simply_supported": 0.01160, "disc_clamped": 1.0 / (16.0 * np.pi)}
#: random displacement of the interior vertices of the disc mesh, in ring spacings (as the
#: ``delaunay`` family of :func:`~wovenscan.solver.testmeshes.plate_mesh`)
DISC_JITTER = 0.3


def disc_mesh(n_rings: int, *, radius: float = 1.0, seed: int = 0):
    """Perturbed Delaunay mesh of a disc: n_rings rings of ~2π i vertices at radii i·radius/n_rings, the
    interior vertices moved at random by up to ``DISC_JITTER`` of a ring spacing (seeded), the centre fixed.

    Returns uv (n, 2) (vertex 0 at the centre, the last ring exactly on the circle) and CCW faces (m, 3).
    """
    h = radius / n_rings
    pts = [np.zeros((1, 2))]
    for i in range(1, n_rings + 1):
        k = int(round(2 * np.pi * i))
        a = 2 * np.pi * (np.arange(k) + 0.5 * (i % 2)) / k
        pts.append(i * h * np.column_stack([np.cos(a), np.sin(a)]))
    uv = np.concatenate(pts)
    rng = np.random.default_rng(seed)
    inner = np.arange(1, len(uv) - len(pts[-1]))
    uv[inner] += rng.uniform(-DISC_JITTER, DISC_JITTER, (len(inner), 2)) * h
    return uv, ccw_delaunay(uv)


def _square_centred(n: int, seed: int):
    """The ``delaunay`` square mesh with the vertex nearest the centre moved onto it (re-triangulated)."""
    uv, _ = plate_mesh("delaunay", n, seed=seed)
    uv[_nearest(uv, [0.5, 0.5])] = 0.5
    return uv, ccw_delaunay(uv)


def point_load_plate(shape: str, n: int, *, bending: str = "ebst", stabilised: bool = True,
                     seed: int = 0) -> CaseResult:
    """Deflection under a central point load on a perturbed Delaunay mesh, against its closed form.

    Parameters
    ----------
    shape : {"square_simply_supported", "disc_clamped"}
        Unit square, w = 0 on the edges (rotation free), or unit disc, w = 0 and zero slope on
        the edge (``bending="ebst"`` only: the plate element has no clamped edge).
    n : int
        Cells per side (square) or rings (disc).
    bending : {"ebst", "plate"}
    stabilised : bool
        ebst with its fit-residual stabilisation (:func:`~wovenscan.solver.ebst.stabilisation_operator`)
        or without.
    """
    if shape not in POINT_LOAD_ALPHA:
        raise ValueError(f"shape: unknown {shape!r}; choose one of {', '.join(POINT_LOAD_ALPHA)}")
    if shape == "disc_clamped" and bending != "ebst":
        raise ValueError("disc_clamped: only bending='ebst' expresses a clamped edge")
    t0 = time.perf_counter()
    E, nu, h, P = 1.0e4, 0.3, 0.01, 1.0e-6
    D = E * h ** 3 / (12 * (1 - nu ** 2))
    uv, faces = _square_centred(n, seed) if shape.startswith("square") else disc_mesh(n, seed=seed)
    be = _boundary_edges(faces)
    edge = np.zeros(len(uv), bool)
    edge[be.ravel()] = True
    x = np.column_stack([uv, np.zeros(len(uv))])
    mod = model_from_mesh(x, faces, uv[faces], E=E, nu=nu, h_membrane=h, bending=bending,
                          clamped_edges=be if shape == "disc_clamped" else None)
    if bending == "ebst" and not stabilised:
        mod.shells = dataclasses.replace(mod.shells, Wh=np.zeros_like(mod.shells.Wh))
    c = _nearest(uv, [0.5, 0.5] if shape.startswith("square") else [0.0, 0.0])
    r = linear_solve(mod, make_supports(len(x), clamp=np.flatnonzero(edge)), nodal_load(len(x), [c], [0, 0, -P]),
                     prestress=False)
    w = -float(r.u.reshape(-1, 3)[c, 2])
    ref = POINT_LOAD_ALPHA[shape] * P / D
    name = bending if bending != "ebst" else ("ebst+stab" if stabilised else "ebst")
    return CaseResult(f"point_{shape}", name, len(x), w, ref, w / ref, time.perf_counter() - t0)
