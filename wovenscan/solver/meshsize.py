"""Is a mesh size sane for the prototype? Refused, warned, or accepted with an estimate.

A solve on a mesh far too coarse gives numbers far from converged without a sign of it,
and one far too fine runs for minutes into a MemoryError. :func:`check_mesh_size`
decides before the real mesh is built: coarser than a patch side is refused, coarser
than L̄ / :data:`COARSE_DIVISIONS` is a warning; finer meshes get a node count
bounded from a probe mesh (nodes <= N_probe (h_probe / h)^2); where that bound fits in
memory the mesh itself is built and counted and a memory estimate from the measured
scaling of the linear solve, refused beyond the memory available.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Callable

from ..errors import InputError

#: peak memory (MiB) of a linear solve vs mesh nodes, fitted to
#: pipelines/results/solver_scaling.md (Bi3, wovenscan-nd: 30,301 nodes 978 MiB,
#: 51,091 nodes 1,561 MiB, 108,871 nodes 3,136 MiB peak RSS)
MIB_BASE, MIB_PER_NODE = 200.0, 0.027
#: the probe mesh is built at max(h, H_PROBE) (mm); N(h) <= N(probe) (probe / h)^2 bounds
#: the node count from above (ribbon-aligned meshes grow slower than 1/h^2 while their
#: fixed lines dominate: 1.3-1.5x the real count at h = 1 and 0.5 mm for Bi2, Bi3, Bi5)
H_PROBE = 2.0
#: coarser than L̄ / this, K_0 is far from converged (solver_scaling.md, Bi3 disc load:
#: K_0 = 260 N/mm at h = 10 mm, 474 at 5, 508 at 0.35)
COARSE_DIVISIONS = 8
#: estimates above this (MiB) come with a warning
WARN_MIB = 1024.0


@dataclass
class MeshSizeCheck:
    """Outcome of :func:`check_mesh_size`.

    Attributes
    ----------
    h : float
        The mesh size checked (mm).
    lbar : float
        L̄ of the prototype (mm).
    nodes : float
        Estimated node count at ``h``.
    memory_mib : float
        Estimated peak memory of one linear solve (MiB).
    available_mib : float
        Memory available now (MiB; inf where unknown).
    warnings : list of str
    """

    h: float
    lbar: float
    nodes: float
    memory_mib: float
    available_mib: float
    warnings: list = field(default_factory=list)


def available_mib() -> float:
    """Memory available to a new allocation now (MiB; ``inf`` where it cannot be read)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE") / 2.0 ** 20
    except (ValueError, OSError, AttributeError):
        return float("inf")


def check_mesh_size(h: float, build: Callable, *, name: str = "h",
                    available: float | None = None) -> MeshSizeCheck:
    """Check mesh size ``h`` for a prototype whose mesh ``build(h)`` makes (a SheetMesh).

    A probe mesh at ``max(h, H_PROBE)`` bounds the node count; only where that bound fits
    in the memory available is the mesh at ``h`` built (to count its nodes exactly).

    Parameters
    ----------
    h : float
        Target mesh size (mm).
    build : callable
        ``build(h) -> SheetMesh`` (with ``n_vertices`` and ``lbar``).
    name : str
        The parameter's name in messages (``"--h"``, ``"[analyses] h"``).
    available : float, optional
        Memory available (MiB); default :func:`available_mib`.

    Returns
    -------
    MeshSizeCheck
        With the warnings to show (coarse mesh, large solve).

    Raises
    ------
    InputError
        ``h`` not a positive number, larger than a patch side, or a solve estimated to
        need more memory than is available.
    """
    if isinstance(h, bool) or not isinstance(h, (int, float)) or not (h > 0 and math.isfinite(h)):
        raise InputError(f"{name}: expected a positive mesh size in mm, got {h!r}")
    h = float(h)
    hp = max(h, H_PROBE)
    probe = build(hp)
    lbar = float(probe.lbar)
    if h > lbar:
        raise InputError(f"{name} {h:g}: larger than a patch side (L_bar = {lbar:g} mm); use "
                         f"h <= {lbar / COARSE_DIVISIONS:g} mm")
    warns = []
    if h > lbar / COARSE_DIVISIONS:
        warns.append(f"{name} {h:g} mm is coarse (L_bar / h = {lbar / h:.1f} < "
                     f"{COARSE_DIVISIONS}): K_0 and the rest shape are far from converged")
    have = available_mib() if available is None else float(available)
    nodes = probe.n_vertices * (hp / h) ** 2
    if h < hp and MIB_BASE + MIB_PER_NODE * nodes <= have:
        nodes = float(build(h).n_vertices)  # fits by the bound: count it exactly
    need = MIB_BASE + MIB_PER_NODE * nodes
    if need > have:
        raise InputError(f"{name} {h:g}: about {nodes:,.0f} nodes, needing about {need:,.0f} MiB; "
                         f"{have:,.0f} MiB available: use a larger {name}")
    if need > WARN_MIB:
        warns.append(f"{name} {h:g}: about {nodes:,.0f} nodes, about {need:,.0f} MiB for the solve")
    return MeshSizeCheck(h=h, lbar=lbar, nodes=nodes, memory_mib=need, available_mib=have,
                         warnings=warns)
