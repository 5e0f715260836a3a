"""Sparse direct solvers side by side on the Bi3 stiffness: ours and its peers in one process.

For each mesh (the woven Bi3 of ``bench_solver.py``'s scaling table: three corners
clamped, material stiffness of the initial embedding, unit load at the centre along the
axis) every method does ordering + factorisation + one solve of the same reduced
matrix, in ``--rounds`` rounds whose method order rotates (so that a change of the
shared machine's load falls on all of them alike):

- ``baseline`` -- the code before :mod:`wovenscan.sparse` (``--baseline-rev``, read with
  ``git show`` into a cache folder): its checked ``solver.linalg.solve`` with the node
  coordinates (the same path choice as ``ours``);
- ``ours`` -- the default checked :func:`wovenscan.sparse.solve` with the node
  coordinates (what ``linear_solve`` runs: our multifrontal Cholesky from
  ``ND_MIN_DOFS`` DOFs, SuperLU below), residual check included;
- ``cholmod-amd`` / ``cholmod-metis`` / ``cholmod-nesdis`` -- CHOLMOD supernodal
  (scikit-sparse) with each ordering;
- ``pardiso`` -- MKL PARDISO (pypardiso), symmetric positive definite;
- ``superlu-mmd`` -- SuperLU, minimum degree on Aᵀ+A (up to ``--superlu-max-nodes``).

Then (``refused`` rows) the same matrix shifted to be indefinite, which ours refuses:
the checked :func:`wovenscan.sparse.solve` with its fallback chain, against ours on the
definite matrix in the same round. And (``refactor`` rows) the Newton-loop case: one
analysis, then refactor + solve of new values, per backend.

Usage: ``python pipelines/bench_solver_peers.py [--max-nodes 1.2e5] [--rounds 3]``.
Writes ``pipelines/results/solver_peers.{md,csv}`` (medians and ratios) and
``solver_peers_runs.csv`` (every run).
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from wovenscan import sparse  # noqa: E402
from wovenscan.geometry import corner_mesh  # noqa: E402
from wovenscan.solver import make_supports, nodal_load, sheet_model  # noqa: E402

RESULTS = ROOT / "pipelines" / "results"
SIZES = ((5.0, 1261), (2.5, 2791), (1.25, 10981), (0.7, 30301), (0.35, 108871))


def baseline_module(rev: str):
    """``solver.linalg`` of commit ``rev`` as an importable package (its compiled
    kernels cached beside it, so later runs do not compile them again)."""
    import importlib

    home = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "wovenscan" / f"bench-baseline-{rev}"
    pkg = home / "wsbaseline"
    if not (pkg / "linalg.py").exists():
        pkg.mkdir(parents=True, exist_ok=True)
        for name in ("linalg.py", "_frontal.py"):
            src = subprocess.run(["git", "show", f"{rev}:wovenscan/solver/{name}"], cwd=ROOT, check=True,
                                 capture_output=True, text=True).stdout
            (pkg / name).write_text(src.replace("from ..errors import", "from wovenscan.errors import"))
        (pkg / "__init__.py").write_text("")
    sys.path.insert(0, str(home))
    return importlib.import_module("wsbaseline.linalg")


def bi3_system(h):
    sheet = corner_mesh(3, h=h)
    model = sheet_model(sheet)
    sup = make_supports(sheet.n_vertices, clamp=sheet.meta["patch_far_corners"])
    K = model.pattern.reduce(model.evaluate(geometric=False).K, sup.free).tocsr()
    d = sheet.vertices[sheet.meta["patch_far_corners"]].mean(0) - sheet.vertices[sheet.centre]
    f = nodal_load(sheet.n_vertices, [sheet.centre], d / np.linalg.norm(d))[sup.free]
    return sheet, sup, K, f


def _methods(nodes, superlu_max):
    out = ["baseline", "ours"]
    if "cholmod" in sparse.available_backends():
        out += ["cholmod-amd", "cholmod-metis", "cholmod-nesdis"]
    if "pardiso" in sparse.available_backends():
        out.append("pardiso")
    if nodes <= superlu_max:
        out.append("superlu-mmd")
    return out


def run_one(method, K, f, coords, dof_node, base):
    """(seconds for order + factor + solve, u, fill or -1)."""
    t0 = time.perf_counter()
    if method == "baseline":
        u, info = base.solve(K, f, coords=coords, dof_node=dof_node, info=True)
        fill = info.fill
    elif method == "ours":
        res = sparse.solve_checked(K, f, coords=coords, dof_node=dof_node)
        u, fill = res.x, res.info.fill
    else:
        backend, _, ordering = method.partition("-")
        kw = {"ordering": ordering} if ordering else {}
        fac = sparse.analyze(K, coords, dof_node=dof_node, backend=backend, **kw)
        fill = fac.factor(K).fill
        u = fac.solve(f)
    return time.perf_counter() - t0, u, fill


def time_round(r, methods, K, f, coords, dof_node, base, nodes, out):
    k = r % len(methods)
    for m in methods[k:] + methods[:k]:
        t, u, fill = run_one(m, K, f, coords, dof_node, base)
        res = float(np.linalg.norm(K @ u - f) / np.linalg.norm(f))
        out.append({"nodes": nodes, "dofs": K.shape[0], "case": "spd", "method": m, "round": r, "t_s": t,
                    "k0_N_per_mm": 1.0 / float(f @ u), "residual": res, "fill": fill,
                    "load_1min": os.getloadavg()[0]})
        print(out[-1], flush=True)
        del u


def refused_round(r, K, f, coords, dof_node, nodes, out):
    """Ours on K, then the checked solve of an indefinite shift of K (ours refuses it)."""
    shift = 1e-3 * float(np.abs(K.diagonal()).mean())
    Ki = (K - shift * sparse_identity(K.shape[0])).tocsr()
    for case, M in (("spd", K), ("indefinite", Ki)):
        t0 = time.perf_counter()
        res = sparse.solve_checked(M, f, coords=coords, dof_node=dof_node)
        x, info = res.x, res.info
        t = time.perf_counter() - t0
        out.append({"nodes": nodes, "dofs": K.shape[0], "case": f"refused-{case}", "method": info.method,
                    "round": r, "t_s": t, "k0_N_per_mm": 1.0 / float(f @ x), "residual": info.residual,
                    "fill": info.fill, "load_1min": os.getloadavg()[0], "tried": "; ".join(info.tried)[:120]})
        print(out[-1], flush=True)


def sparse_identity(n):
    import scipy.sparse as sp

    return sp.identity(n, format="csr")


def refactor_rounds(rounds, K, f, nodes, out):
    """Newton-loop case: analyse once, then refactor + solve of scaled values, per backend."""
    cases = [("multifrontal-ldl", "multifrontal", {"inertia": True})]
    cases += [("cholmod-amd", "cholmod", {"ordering": "amd"})] if "cholmod" in sparse.available_backends() else []
    cases += [("pardiso", "pardiso", {})] if "pardiso" in sparse.available_backends() else []
    cases += [("superlu-mmd", "superlu", {})]
    facs = {}
    for name, backend, kw in cases:
        t0 = time.perf_counter()
        facs[name] = sparse.analyze(K, backend=backend, **kw)
        facs[name].factor(K)
        facs[name]._first = time.perf_counter() - t0
    for r in range(rounds):
        for name, _, _ in cases[r % len(cases):] + cases[:r % len(cases)]:
            data = K.data * (1.0 + 0.01 * r)
            t0 = time.perf_counter()
            facs[name].refactor(data)
            u = facs[name].solve(f)
            out.append({"nodes": nodes, "dofs": K.shape[0], "case": "refactor", "method": name, "round": r,
                        "t_s": time.perf_counter() - t0, "k0_N_per_mm": (1.0 + 0.01 * r) / float(f @ u),
                        "residual": float(np.linalg.norm(K @ u * (1.0 + 0.01 * r) - f) / np.linalg.norm(f)),
                        "fill": -1, "load_1min": os.getloadavg()[0]})
    print([(o["method"], round(o["t_s"], 5)) for o in out[-len(cases) * rounds:]], flush=True)


def summarise(runs):
    """Per (nodes, case, method): median and min time, the median of the per-round ratio
    to ours (baseline: ours / baseline, the target's ratio), K_0 difference to ours."""
    rows = []
    keys = sorted({(r["nodes"], r["case"], r["method"]) for r in runs}, key=lambda k: (k[0], k[1], k[2]))
    for nodes, case, method in keys:
        mine = [r for r in runs if (r["nodes"], r["case"], r["method"]) == (nodes, case, method)]
        ref_m = {"spd": "ours", "refactor": "multifrontal-ldl"}.get(case)
        ratios, dk = [], []
        for r in mine:
            ref = [q for q in runs if q["nodes"] == nodes and q["round"] == r["round"] and (
                (q["case"] == case and q["method"] == ref_m) if ref_m else q["case"] == "refused-spd")]
            if ref:
                ratios.append(r["t_s"] / ref[0]["t_s"])
                dk.append(abs(r["k0_N_per_mm"] - ref[0]["k0_N_per_mm"]) / ref[0]["k0_N_per_mm"])
        t = np.array([r["t_s"] for r in mine])
        rows.append({"nodes": nodes, "dofs": mine[0]["dofs"], "case": case, "method": method, "runs": len(t),
                     "t_median_s": float(np.median(t)), "t_min_s": float(t.min()),
                     "ratio_to_ours_median": float(np.median(ratios)) if ratios else float("nan"),
                     "ratio_to_ours_range": f"{min(ratios):.3g}-{max(ratios):.3g}" if ratios else "",
                     "k0_rel_diff_max": float(max(dk)) if dk else float("nan"),
                     "residual_max": float(max(r["residual"] for r in mine)),
                     "fill": mine[0]["fill"], "load_1min_median": float(np.median([r["load_1min"] for r in mine]))})
    return rows


def write(rows, runs, notes):
    from bench_solver import write_table

    write_table(rows, "solver_peers", "Sparse direct solvers on the Bi3 stiffness, in one process", notes)
    keys = []
    for r in runs:
        keys += [k for k in r if k not in keys]
    with open(RESULTS / "solver_peers_runs.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows([{k: r.get(k, "") for k in keys} for r in runs])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-nodes", type=float, default=1.2e5)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--baseline-rev", default="c841162", help="commit whose solver.linalg is the baseline")
    ap.add_argument("--superlu-max-nodes", type=float, default=3.1e4)
    ap.add_argument("--refused-max-nodes", type=float, default=1.2e5)
    ap.add_argument("--refactor-max-nodes", type=float, default=3.1e4)
    ap.add_argument("--min-nodes", type=float, default=0, help="skip smaller meshes")
    ap.add_argument("--keep", action="store_true",
                    help="keep the rows of an earlier solver_peers_runs.csv for the meshes skipped")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT / "pipelines"))
    base = baseline_module(args.baseline_rev)
    load0 = os.getloadavg()
    up0 = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    runs = _earlier_runs(args.min_nodes, args.max_nodes) if args.keep else []
    sheet, sup, K, f = bi3_system(10.0)
    for m in _methods(sheet.n_vertices, np.inf):  # warm-up: kernels loaded, libraries mapped
        run_one(m, K, f, sheet.vertices, sup.free // 3, base)
    for h, approx in SIZES:
        if approx > args.max_nodes or approx < args.min_nodes:
            continue
        sheet, sup, K, f = bi3_system(h)
        coords, dof_node = sheet.vertices, sup.free // 3
        methods = _methods(sheet.n_vertices, args.superlu_max_nodes)
        for r in range(args.rounds):
            time_round(r, methods, K, f, coords, dof_node, base, sheet.n_vertices, runs)
        if sheet.n_vertices <= args.refused_max_nodes:
            for r in range(args.rounds):
                refused_round(r, K, f, coords, dof_node, sheet.n_vertices, runs)
        if sheet.n_vertices <= args.refactor_max_nodes:
            refactor_rounds(max(args.rounds, 5), K, f, sheet.n_vertices, runs)
        write(summarise(runs), runs, _notes(up0, load0, args))
    return 0


def _earlier_runs(min_nodes, max_nodes):
    """Rows of meshes outside [min_nodes, max_nodes] from the last runs table (parsed)."""
    path = RESULTS / "solver_peers_runs.csv"
    if not path.exists():
        return []
    out = []
    with open(path) as fh:
        for r in csv.DictReader(fh):
            if not min_nodes <= int(r["nodes"]) <= max_nodes:
                for k in ("nodes", "dofs", "round", "fill"):
                    r[k] = int(r[k])
                for k in ("t_s", "k0_N_per_mm", "residual", "load_1min"):
                    r[k] = float(r[k])
                out.append(r)
    return out


def _notes(up0, load0, args):
    import scipy

    return (f"Machine: {platform.machine()}, {os.cpu_count()} cores, shared with other engineers' jobs: `uptime` at "
            f"start: {up0}; load at the end {os.getloadavg()[0]:.1f} (per row: the median 1-min load of its runs). "
            f"numpy {np.__version__}, scipy {scipy.__version__}; installed backends "
            f"{', '.join(sparse.available_backends())}. {args.rounds} rounds per size in one process, the method "
            "order rotating per round. t = ordering + factorisation + one solve of the same matrix; ratio = t / "
            "t(ours) of the same round (median and range over the rounds); baseline = solver.linalg of commit "
            f"{args.baseline_rev} (before wovenscan.sparse). refused-indefinite = the checked sparse.solve of "
            "K − 1e-3·mean|diag K|·I, which our Cholesky refuses, so the chain's next factorisation answers "
            "(method), ratio against refused-spd = ours on K in the same round; refactor = refactor + solve with "
            "an analysis kept, ratio to our LDLᵀ (the Newton loops' factor). CHOLMOD is the supernodal mode "
            "(scikit-sparse on the system SuiteSparse with OpenBLAS); cholespy, the peer of earlier tables, "
            "runs CHOLMOD's simplicial mode.")


if __name__ == "__main__":
    sys.exit(main())
