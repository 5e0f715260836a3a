#!/usr/bin/env python
"""Rest shapes of woven corners with three bending elements: cost, energy, stability, bump stiffness.

For each corner (Bi2, Bi3, Bi5 by default) at h = 5 mm the rest shape is solved with the
coupled-hinge triangle (``section.bending = "plate"``), with the consistent shell triangle
(``"ebst"``, its fit-residual stabilisation on: :func:`~wovenscan.solver.ebst.stabilisation_operator`)
and, for comparison, with the shell triangle without the stabilisation (``ebst-unstabilised``). The
table lists CPU time, Newton iterations, the energy, whether the kept state is stable (lowest
eigenvalue of the tangent under the 3-2-1 supports, which remove the rigid motions, from the
search), the rms shape difference to the plate rest shape after rigid alignment (Kabsch), and the
one-node bump stiffness: ``vᵀ K_bend v`` (material bending stiffness, N/mm) for v the unit vertex
normal displacement of a single vertex, at the plate rest shape (the same geometry for all three),
over the vertices at least three rings from the boundary (median and minimum).

Usage: ``python pipelines/bench_corner_bending_rest.py [--corners 2 3 5] [--h 5]``.
Writes ``pipelines/results/corner_bending_rest.{md,csv}``.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from pipelines._tables import write_results  # noqa: E402
from wovenscan.geometry import corner_mesh  # noqa: E402
from wovenscan.primitives import vertex_normals  # noqa: E402
from wovenscan.solver import ebst, rest_shape  # noqa: E402
from wovenscan.solver.sheetmodel import sheet_model  # noqa: E402

#: (label, section.bending, stabilised)
VARIANTS = (("plate", "plate", True), ("ebst", "ebst", True), ("ebst-unstabilised", "ebst", False))


@contextlib.contextmanager
def _stabilisation(on: bool):
    """The shell triangle with or without its stabilisation (Wh = 0) for the models built inside."""
    keep = ebst.stabilisation_operator
    if not on:
        ebst.stabilisation_operator = lambda P, valid, has_opp: np.zeros((len(P), 3, ebst.N_STENCIL))
    try:
        yield
    finally:
        ebst.stabilisation_operator = keep


def _aligned_rms(a, b) -> float:
    """rms distance (mm) between two vertex sets after the best rigid alignment of b onto a."""
    A, B = a - a.mean(0), b - b.mean(0)
    U, _, Vt = np.linalg.svd(B.T @ A)
    d = np.sign(np.linalg.det(U @ Vt))
    R = U @ np.diag([1.0, 1.0, d]) @ Vt
    return float(np.sqrt(np.mean(np.sum((B @ R - A) ** 2, 1))))


def _inner_vertices(faces, n, rings=3):
    """Vertices at least ``rings`` edges from the boundary."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), 1)
    u, c = np.unique(e, axis=0, return_counts=True)
    near = np.zeros(n, bool)
    near[u[c == 1].ravel()] = True
    for _ in range(rings - 1):
        near[faces[near[faces].any(1)].ravel()] = True
    return np.flatnonzero(~near)


def bump_stiffness(sheet, x, bending: str):
    """One-node bump stiffnesses (N/mm) vᵀ K_bend v at positions x over the inner vertices."""
    faces = np.asarray(sheet.faces)
    Kb = sheet_model(sheet, section={"bending": bending}).evaluate(x, split=True, geometric=False).K_parts["bend"]
    inner = _inner_vertices(faces, len(x))
    N = vertex_normals(x, faces)[inner]
    rows = (3 * inner[:, None] + np.arange(3)).ravel()
    V = np.zeros((3 * len(x), len(inner)))
    V[rows, np.repeat(np.arange(len(inner)), 3)] = N.ravel()
    return np.einsum("ij,ij->j", V, Kb.tocsr() @ V)


def row(sheet, n: int, bending: str):
    t0 = time.process_time()
    r = rest_shape(sheet, section={"bending": bending})
    cpu = time.process_time() - t0
    kept = min(r.modes, key=lambda m: abs(m["energy"] - r.energy)) if r.modes else {}   # the kept mode
    return {"corner": f"Bi{n}", "nodes": sheet.n_vertices, "cpu_s": cpu, "iterations": r.iterations,
            "energy_Nmm": r.energy, "converged": r.converged,
            "lowest_eigenvalue": kept.get("lowest_eigenvalue", float("nan")), "stable": kept.get("stable")}, \
        np.asarray(r.sheet.vertices)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corners", type=int, nargs="+", default=[2, 3, 5], help="corner orders n of Bi_n")
    ap.add_argument("--h", type=float, default=5.0, help="mesh size (mm)")
    args = ap.parse_args(argv)
    for bending in ("plate", "ebst"):                # compile the kernels outside the timings
        rest_shape(corner_mesh(3, h=13.0), section={"bending": bending})
    rows = []
    for n in args.corners:
        sheet = corner_mesh(n, h=args.h)
        shapes = {}
        for label, bending, stab in VARIANTS:
            with _stabilisation(stab):
                rec, shapes[label] = row(sheet, n, bending)
                k = bump_stiffness(sheet, shapes["plate"], bending)
            rec.update({"bending": label, "bump_median_N_per_mm": float(np.median(k)),
                        "bump_min_N_per_mm": float(k.min()), "rms_vs_plate_mm": _aligned_rms(shapes["plate"],
                                                                                               shapes[label])})
            rows.append(rec)
            print(rec, flush=True)
    write_results("corner_bending_rest", rows, [
        f"# Rest shapes of woven corners, plate vs ebst bending (h = {args.h:g} mm)", "",
        "`python pipelines/bench_corner_bending_rest.py` (CPU seconds of `rest_shape` with its default deflated "
        "search, kernels compiled beforehand; 2-core machine shared by other sessions while this ran). A negative "
        "lowest eigenvalue: the kept state is a saddle. Bump stiffness: vᵀ K_bend v for a unit normal displacement "
        "of one vertex, at the plate rest shape, over the vertices three rings or more from the boundary.", ""], [
        ("corner", lambda r: r["corner"]), ("bending", lambda r: r["bending"]), ("nodes", lambda r: r["nodes"]),
        ("CPU s", lambda r: f"{r['cpu_s']:.2f}"), ("iterations", lambda r: r["iterations"]),
        ("energy (N·mm)", lambda r: f"{r['energy_Nmm']:.4f}"),
        ("lowest eigenvalue (N/mm)", lambda r: f"{r['lowest_eigenvalue']:.3g}"), ("stable", lambda r: r["stable"]),
        ("rms vs plate (mm)", lambda r: "" if r["bending"] == "plate" else f"{r['rms_vs_plate_mm']:.3f}"),
        ("bump median / min (N/mm)", lambda r: f"{r['bump_median_N_per_mm']:.2f} / {r['bump_min_N_per_mm']:.2f}")])
    return 0


if __name__ == "__main__":
    sys.exit(main())
