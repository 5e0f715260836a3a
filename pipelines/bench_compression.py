"""Benchmark: the compression test's load-unload path on a woven Bi3 against mesh size.

    PYTHONPATH=. python pipelines/bench_compression.py [--h 10 5 2.5] [--to 10] [--steps 10]

For each mesh size: the rest shape (self-morphing, timed apart), then the plate path
0 → Δ → 0 with contact (:func:`wovenscan.solver.compression.compression_path`, elastic).
Prints and saves (``pipelines/results/compression.{csv,md}``) nodes, accepted steps,
cuts, jumps, Newton iterations, path time, time per iteration, peak force and k0_fit
(the same fit as measured records, over Δ ≤ 10 mm).
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from pathlib import Path

import numpy as np

from wovenscan.geometry import corner_mesh
from wovenscan.forcedisp.analysis import analyse_force_displacement
from wovenscan.solver.compression import compression_path, corner_compression_setup
from wovenscan.solver.corner import rest_shape

OUT = Path(__file__).parent / "results"
FIELDS = ["h_mm", "nodes", "clamp_radius_mm", "rest_s", "steps", "cuts", "jumps", "newton_iterations",
          "path_s", "ms_per_iteration", "peak_force_N", "k0_fit_N_per_mm", "work_minus_stored_Nmm", "reason"]


def one(h: float, to: float, steps: int) -> dict:
    sheet = corner_mesh(3, h=h, woven=True)
    t0 = time.perf_counter()
    rest = rest_shape(sheet)
    t_rest = time.perf_counter() - t0
    clamp = max(6.5, 1.3 * h)  # the paper-scale jaw (0.1 L̄), widened to hold whole faces on coarse meshes
    setup = corner_compression_setup(sheet, rest=rest, clamp_radius=clamp)
    r = compression_path(setup, to, steps=steps, unload=True)
    its = int(r.iterations.sum())
    k0 = float("nan")
    if len(r.displacement_mm) >= 3:
        k0 = analyse_force_displacement(r.displacement_mm, r.force_N, linear_range=10.0).k0
    return {"h_mm": h, "nodes": setup.model.n_nodes, "clamp_radius_mm": clamp, "rest_s": round(t_rest, 2),
            "steps": len(r.displacement_mm) - 1, "cuts": r.cuts, "jumps": r.jumps, "newton_iterations": its,
            "path_s": round(r.time_s, 2), "ms_per_iteration": round(1000 * r.time_s / max(its, 1), 1),
            "peak_force_N": round(float(r.force_N.max()), 3), "k0_fit_N_per_mm": round(float(k0), 2),
            "work_minus_stored_Nmm": round(float(r.work_Nmm[-1] - r.energy_Nmm[-1]), 3),
            "reason": r.reason if r.converged else f"stopped at {r.last_converged_mm:g} mm: {r.reason}"}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--h", type=float, nargs="+", default=[10.0, 5.0, 2.5])
    ap.add_argument("--to", type=float, default=10.0)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--out", default=str(OUT))
    ap.add_argument("--append", action="store_true", help="keep the rows already in compression.csv")
    a = ap.parse_args(argv)
    out = Path(a.out)
    rows = []
    if a.append and (out / "compression.csv").exists():
        with open(out / "compression.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
    for h in a.h:
        row = one(h, a.to, a.steps)
        rows.append(row)
        print(" ".join(f"{k}={row[k]}" for k in FIELDS), flush=True)
        _write(out, rows, a)


def _write(out: Path, rows: list, a) -> None:
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "compression.csv.tmp"
    with open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, FIELDS)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, out / "compression.csv")
    lines = [f"# Compression path benchmark (woven Bi3, 0 → {a.to:g} → 0 mm, {a.steps} steps per branch)", "",
             f"Machine: {os.cpu_count()} cores, shared with other engineers' jobs during the run (timings noisy).",
             "", "| " + " | ".join(FIELDS) + " |", "|" + "---|" * len(FIELDS)]
    lines += ["| " + " | ".join(str(r[k]) for k in FIELDS) + " |" for r in rows]
    if len(rows) >= 2:
        n = np.array([float(r["nodes"]) for r in rows])
        t = np.array([float(r["path_s"]) for r in rows])
        p = np.polyfit(np.log(n), np.log(t), 1)[0]
        lines += ["", f"Path time grows as nodes^{p:.2f} over this range."]
    tmp = out / "compression.md.tmp"
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, out / "compression.md")


if __name__ == "__main__":
    main()
