#!/usr/bin/env python
"""Rest shapes of woven corners with the two bending elements: cost, energy, stability.

For each corner (Bi2, Bi3, Bi5 by default) at h = 5 mm the rest shape is solved with the
coupled-hinge triangle (``section.bending = "plate"``, the corners' default) and with the
consistent shell triangle (``"ebst"``), and the table lists CPU time, Newton iterations,
the energy, whether the kept state is stable (lowest tangent eigenvalue of the search),
and the rms shape difference between the two after rigid alignment (Kabsch).

Usage: ``python pipelines/bench_corner_bending_rest.py [--corners 2 3 5] [--h 5]``.
Writes ``pipelines/results/corner_bending_rest.{md,csv}``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from pipelines._tables import write_results  # noqa: E402
from wovenscan.geometry import corner_mesh  # noqa: E402
from wovenscan.solver import rest_shape  # noqa: E402


def _aligned_rms(a, b) -> float:
    """rms distance (mm) between two vertex sets after the best rigid alignment of b onto a."""
    A, B = a - a.mean(0), b - b.mean(0)
    U, _, Vt = np.linalg.svd(B.T @ A)
    d = np.sign(np.linalg.det(U @ Vt))
    R = U @ np.diag([1.0, 1.0, d]) @ Vt
    return float(np.sqrt(np.mean(np.sum((B @ R - A) ** 2, 1))))


def row(n: int, h: float, bending: str):
    sheet = corner_mesh(n, h=h)
    t0 = time.process_time()
    r = rest_shape(sheet, section={"bending": bending})
    cpu = time.process_time() - t0
    kept = min(r.modes, key=lambda m: abs(m["energy"] - r.energy)) if r.modes else {}   # the kept mode
    return {"corner": f"Bi{n}", "bending": bending, "nodes": sheet.n_vertices, "cpu_s": cpu,
            "iterations": r.iterations, "energy_Nmm": r.energy, "converged": r.converged,
            "lowest_eigenvalue": kept.get("lowest_eigenvalue", float("nan")),
            "stable": kept.get("stable")}, np.asarray(r.sheet.vertices)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--corners", type=int, nargs="+", default=[2, 3, 5], help="corner orders n of Bi_n")
    ap.add_argument("--h", type=float, default=5.0, help="mesh size (mm)")
    args = ap.parse_args(argv)
    for bending in ("plate", "ebst"):                # compile the kernels outside the timings
        rest_shape(corner_mesh(3, h=13.0), section={"bending": bending})
    rows = []
    for n in args.corners:
        shapes = {}
        for bending in ("plate", "ebst"):
            rec, shapes[bending] = row(n, args.h, bending)
            rows.append(rec)
            print(rec, flush=True)
        rows[-1]["rms_vs_plate_mm"] = _aligned_rms(shapes["plate"], shapes["ebst"])
    write_results("corner_bending_rest", rows, [
        f"# Rest shapes of woven corners, plate vs ebst bending (h = {args.h:g} mm)", "",
        "`python pipelines/bench_corner_bending_rest.py` (CPU seconds of `rest_shape` with its default deflated "
        "search, kernels compiled beforehand; 2-core machine shared by other sessions while this ran). A negative "
        "lowest eigenvalue: the kept state is a saddle.", ""], [
        ("corner", lambda r: r["corner"]), ("bending", lambda r: r["bending"]), ("nodes", lambda r: r["nodes"]),
        ("CPU s", lambda r: f"{r['cpu_s']:.2f}"), ("iterations", lambda r: r["iterations"]),
        ("energy (N·mm)", lambda r: f"{r['energy_Nmm']:.4f}"),
        ("lowest eigenvalue (N/mm)", lambda r: f"{r['lowest_eigenvalue']:.3g}"), ("stable", lambda r: r["stable"]),
        ("rms vs plate (mm)", lambda r: "" if "rms_vs_plate_mm" not in r else f"{r['rms_vs_plate_mm']:.3f}")])
    return 0


if __name__ == "__main__":
    sys.exit(main())
