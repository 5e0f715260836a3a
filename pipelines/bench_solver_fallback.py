#!/usr/bin/env python
"""Where our Cholesky refuses a matrix: the cost of the path the checked solve takes.

For the simply supported plate (membrane + plate bending, clamped edges) on Delaunay
meshes of n x n cells, K is SPD and K − σI (σ between its two lowest eigenvalues) is
indefinite with one negative eigenvalue, as a tangent past a limit point. The table
gives the CPU seconds (analyse + factor + solve, kernels compiled beforehand) of:
our nested-dissection Cholesky on K; the checked solve (:func:`wovenscan.sparse.solve`)
on K and on K − σI, with the backend it kept (the failed Cholesky included); and each installed peer's indefinite path
on K − σI (PARDISO's Bunch--Kaufman, our LDLᵀ without pivoting, SuperLU). Ratios are
to our Cholesky on K.

Usage: ``python pipelines/bench_solver_fallback.py [--sizes 50 100 141 200 316]``.
Writes ``pipelines/results/solver_fallback.{md,csv}``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spl

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from pipelines._tables import write_results  # noqa: E402
from wovenscan import sparse  # noqa: E402
from wovenscan.solver.model import model_from_mesh  # noqa: E402
from wovenscan.solver.testmeshes import plate_mesh  # noqa: E402


#: SuperLU is timed up to this many rows (its fill grows fastest; at 3e5 rows it takes minutes)
SUPERLU_MAX_DOFS = 150_000


def plate_system(n: int):
    """Reduced SS-plate stiffness (clamped edge nodes), its node coordinates and DOF nodes."""
    uv, faces = plate_mesh("delaunay", n)
    x = np.column_stack([uv, np.zeros(len(uv))])
    edge = (uv[:, 0] <= 0) | (uv[:, 0] >= 1) | (uv[:, 1] <= 0) | (uv[:, 1] >= 1)
    K = model_from_mesh(x, faces, uv[faces], E=1.0e4, nu=0.3, h_membrane=0.01, bending="plate").evaluate().K
    free = np.ones(3 * len(x), bool)
    free[3 * np.flatnonzero(edge)[:, None] + np.arange(3)] = False
    idx = np.flatnonzero(free)
    return K.tocsr()[idx][:, idx].tocsc(), x, idx // 3


def _cpu(fn):
    t0 = time.process_time()
    out = fn()
    return time.process_time() - t0, out


def _direct(K, b, x, dn, **kw):
    fac = sparse.analyze(K, x, dof_node=dn, **kw)
    fac.factor(K)
    return fac.solve(b)


def row(n: int) -> dict:
    K, x, dn = plate_system(n)
    lam = np.sort(spl.eigsh(K, k=2, sigma=0, which="LM", return_eigenvectors=False))
    Ki = (K - 0.5 * (lam[0] + lam[1]) * sp.identity(K.shape[0])).tocsc()
    b = np.ones(K.shape[0])
    r = {"cells": n, "nodes": len(x), "dofs": K.shape[0]}
    r["ours_spd_s"], _ = _cpu(lambda: _direct(K, b, x, dn, backend="multifrontal", ordering="nd"))
    r["checked_spd_s"], res = _cpu(lambda: sparse.solve_checked(K, b, coords=x, dof_node=dn))
    r["checked_spd_kept"] = res.info.method
    r["checked_indef_s"], res = _cpu(lambda: sparse.solve_checked(Ki, b, coords=x, dof_node=dn))
    r["checked_indef_kept"] = res.info.method
    if "pardiso" in sparse.available_backends():
        r["pardiso_indef_s"], _ = _cpu(lambda: _direct(Ki, b, x, dn, backend="pardiso", indefinite=True))
    r["ldl_indef_s"], _ = _cpu(lambda: _direct(Ki, b, x, dn, backend="multifrontal", inertia=True))
    if K.shape[0] <= SUPERLU_MAX_DOFS:
        r["superlu_indef_s"], _ = _cpu(lambda: _direct(Ki, b, x, dn, backend="superlu", ordering="mmd"))
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[50, 100, 141, 200, 316], help="cells per side")
    args = ap.parse_args(argv)
    row(12)                                              # compile the kernels outside the timings
    rows = []
    for n in args.sizes:
        rows.append(row(n))
        print(rows[-1], flush=True)
    def ratio(key):
        return lambda r: "" if key not in r else f"{r[key] / r['ours_spd_s']:.2f}"

    def sec(key):
        return lambda r: "" if key not in r else f"{r[key]:.2f}"

    write_results("solver_fallback", rows, [
        "# Where our Cholesky refuses: the path the checked solve takes", "",
        "`python pipelines/bench_solver_fallback.py` (SS plate on Delaunay meshes; CPU seconds of analyse + factor + "
        "solve; K − σI has one negative eigenvalue; ratios to our Cholesky on K; 2-core machine shared by other "
        "sessions while this ran).", ""], [
        ("nodes", lambda r: r["nodes"]), ("DOFs", lambda r: r["dofs"]), ("ours, K", sec("ours_spd_s")),
        ("checked, K (kept)", lambda r: f"{r['checked_spd_s']:.2f} ({r['checked_spd_kept']})"),
        ("checked, K − σI (kept)", lambda r: f"{r['checked_indef_s']:.2f} ({r['checked_indef_kept']})"),
        ("ratio", ratio("checked_indef_s")), ("PARDISO, K − σI", sec("pardiso_indef_s")),
        ("ratio", ratio("pardiso_indef_s")), ("our LDLᵀ, K − σI", sec("ldl_indef_s")),
        ("ratio", ratio("ldl_indef_s")), ("SuperLU, K − σI", sec("superlu_indef_s")),
        ("ratio", ratio("superlu_indef_s"))])
    return 0


if __name__ == "__main__":
    sys.exit(main())
