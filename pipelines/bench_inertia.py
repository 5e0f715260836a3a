"""Factorisations that report the inertia: our supernodal LDLᵀ against CHOLMOD's simplicial LDLᵀ.

    .venv/bin/python pipelines/bench_inertia.py [--h 6.5 3.25 1.625 1.25] [--repeat 7]

The Newton loops (rest shapes, load paths) analyse one sparsity pattern and refactor it
at every step, and need the pivot signs (:mod:`wovenscan.sparse._ldl`). Ours is
compiled by numba on the first call after install; CHOLMOD (scikit-sparse) is compiled
C. Per mesh size of the woven Bi3 (``bench_solver_peers.bi3_system``: the reduced
stiffness) each backend analyses once, then refactors + solves ``--repeat`` scaled
copies (median CPU and wall seconds per refactor + solve), and both count the negative
pivots of one indefinite shift of the matrix (they must agree). A fresh interpreter
with an empty ``NUMBA_CACHE_DIR`` measures the one-time compile of ours. The
break-even column is that compile divided by the time ours saves per factorisation:
the number of factorisations of that size after which ours has paid for its compile.

Writes ``pipelines/results/inertia_backends.{md,csv}``.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "pipelines"))

from bench_solver_peers import bi3_system  # noqa: E402
from wovenscan import sparse  # noqa: E402

RESULTS = ROOT / "pipelines" / "results"
BACKENDS = (("ours (supernodal LDLᵀ, numba)", "multifrontal"), ("CHOLMOD simplicial LDLᵀ", "cholmod"))

_COMPILE = """
import time, numpy as np, scipy.sparse as sp
from wovenscan import sparse
n = 40
K = sp.diags([-np.ones(n - 1), 4 * np.ones(n), -np.ones(n - 1)], [-1, 0, 1], format="csc")
c = time.process_time(); w = time.perf_counter()
f = sparse.analyze(K, backend="multifrontal", inertia=True); f.factor(K); f.solve(np.ones(n))
print(time.process_time() - c, time.perf_counter() - w)
"""


def compile_seconds() -> tuple[float, float]:
    """(CPU, wall) seconds of ours' first analysis + factor + solve on an empty kernel cache."""
    with tempfile.TemporaryDirectory(prefix="wovenscan-inertia-") as tmp:
        env = dict(os.environ, NUMBA_CACHE_DIR=tmp, PYTHONPATH=str(ROOT))
        out = subprocess.run([sys.executable, "-c", _COMPILE], env=env, check=True, capture_output=True,
                             text=True).stdout.split()
    return float(out[0]), float(out[1])


def time_backend(backend: str, K: sp.csc_matrix, f: np.ndarray, repeat: int) -> dict:
    fac = sparse.analyze(K, backend=backend, inertia=True)
    cpu, wall = [], []
    for r in range(repeat):
        data = K.data * (1.0 + 1e-3 * r)
        c, w = time.process_time(), time.perf_counter()
        fac.refactor(data)
        x = fac.solve(f)
        cpu.append(time.process_time() - c)
        wall.append(time.perf_counter() - w)
    res = float(np.linalg.norm((K * (1.0 + 1e-3 * (repeat - 1))) @ x - f) / np.linalg.norm(f))
    shift = 1e-3 * float(np.abs(K.diagonal()).mean())
    Ki = sp.csc_matrix(K - shift * sp.identity(K.shape[0], format="csc"))
    fi = sparse.analyze(Ki, backend=backend, inertia=True)
    neg = fi.factor(Ki).negative_pivots
    return {"cpu_s": float(np.median(cpu)), "wall_s": float(np.median(wall)), "residual": res,
            "negative_pivots_shifted": neg, "method": fac.info.method}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--h", type=float, nargs="+", default=[6.5, 3.25, 1.625, 1.25])
    ap.add_argument("--repeat", type=int, default=7)
    a = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    started = time.strftime("%Y-%m-%d %H:%M")
    comp_cpu, comp_wall = compile_seconds()
    print(f"compile of ours on an empty cache: {comp_cpu:.2f} s CPU, {comp_wall:.2f} s wall", flush=True)
    rows = []
    for h in a.h:
        sheet, _, K, f = bi3_system(h)
        K = sp.csc_matrix(K)
        K.sort_indices()
        for label, backend in BACKENDS:
            time_backend(backend, K, f, 1)  # warm-up (ours: kernels loaded)
            r = time_backend(backend, K, f, a.repeat)
            rows.append({"h_mm": h, "nodes": sheet.n_vertices, "dofs": K.shape[0], "backend": label, **r,
                         "load_1min": round(os.getloadavg()[0], 1)})
            print(rows[-1], flush=True)
    by = {(r["dofs"], r["backend"]): r for r in rows}
    for r in rows:
        ours = by[(r["dofs"], BACKENDS[0][0])]
        r["ratio_cpu_to_ours"] = r["cpu_s"] / ours["cpu_s"]
        saved = r["cpu_s"] - ours["cpu_s"]
        r["break_even_factorisations"] = (comp_cpu / saved if saved > 0 else float("inf")) \
            if r["backend"] != BACKENDS[0][0] else float("nan")
    RESULTS.mkdir(exist_ok=True)
    with open(RESULTS / "inertia_backends.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = ["# Refactor + solve with the inertia: our supernodal LDLᵀ vs CHOLMOD's simplicial LDLᵀ", "",
             f"`python pipelines/bench_inertia.py {' '.join(argv or sys.argv[1:])}`; {started}, "
             f"{os.cpu_count()} cores shared with other jobs, load average {load0:.1f} at the start, "
             f"{os.getloadavg()[0]:.1f} at the end. Woven Bi3 reduced stiffness; median of {a.repeat} "
             f"refactor + solve of scaled values after one analysis. Compile of ours on an empty "
             f"`NUMBA_CACHE_DIR` (first analysis + factor + solve, fresh interpreter): "
             f"**{comp_cpu:.2f} s CPU** ({comp_wall:.2f} s wall), once per install.", "",
             "| h (mm) | nodes | DOFs | backend | CPU s / factor+solve | wall s | CPU ratio to ours | "
             "break-even factorisations | negative pivots (shifted K) | residual |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        be = r["break_even_factorisations"]
        lines.append(f"| {r['h_mm']:g} | {r['nodes']} | {r['dofs']} | {r['backend']} | {r['cpu_s']:.4f} | "
                     f"{r['wall_s']:.4f} | {r['ratio_cpu_to_ours']:.2f} | "
                     f"{'' if np.isnan(be) else ('never' if np.isinf(be) else f'{be:.0f}')} | "
                     f"{r['negative_pivots_shifted']} | {r['residual']:.1e} |")
    (RESULTS / "inertia_backends.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
