#!/usr/bin/env python
"""The compiled kernels of the sparse factorisations and the hinge angle, against a base commit.

The same three hot kernels of two trees -- this checkout and ``--base`` (read with
``git archive`` into a cache folder) -- in alternating child processes (base, new, new,
base, ...; so that a change of the shared machine's load falls on both alike):

- ``ldl``: :class:`wovenscan.sparse._ldl.SupernodalLDL` (``snode_numeric``) on the
  reduced stiffness of the simply supported plate of ``bench_solver_fallback.py``
  (``--ldl-cells`` cells per side): CPU seconds of ``factor`` and ``substitute``;
- ``mf``: the multifrontal Cholesky (``_frontal.factor_fronts``) on the same plate at
  ``--mf-cells``: CPU seconds of ``refactor`` and ``solve``;
- ``hinge``: ``model.evaluate()`` (energy, forces, stiffness) of a hinge-bending model
  of a plate mesh with seeded out-of-plane noise (every hinge through
  ``_kernels._dihedral``).

Each child reports the median of ``--reps`` calls per phase and writes its results
(factors, solutions, forces, stiffness values) for the bit-for-bit comparison, then the
compile time of each split kernel (``snode_numeric``, ``factor_fronts``, ``_dihedral``:
CPU seconds of compiling it again, for the signature it ran with, in a fresh dispatcher
without the on-disk cache; the kernels it calls that are not inlined come from the
cache, the same in both trees). Each tree keeps its own numba cache (the base tree's
beside it in the cache folder), filled by one untimed child first.

Usage: ``python pipelines/bench_solver_kernels.py [--base 2e344b8] [--rounds 3]``.
Writes ``pipelines/results/solver_kernels.{md,csv}``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def base_tree(rev: str) -> Path:
    """The ``wovenscan`` package of commit ``rev`` in a cache folder (kept between runs)."""
    home = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "wovenscan" / f"bench-tree-{rev}"
    if not (home / "wovenscan" / "__init__.py").exists():
        home.mkdir(parents=True, exist_ok=True)
        tar = subprocess.run(["git", "archive", rev, "wovenscan"], cwd=ROOT, check=True, capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(home)], input=tar, check=True)
    return home


# ============================================================================ child
def _cpu(fn):
    t0 = time.process_time()
    out = fn()
    return time.process_time() - t0, out


def _systems(ldl_cells, mf_cells, hinge_cells):
    from pipelines.bench_solver_fallback import plate_system
    from wovenscan.solver.model import model_from_mesh
    from wovenscan.solver.testmeshes import plate_mesh

    uv, faces = plate_mesh("delaunay", hinge_cells)
    z = 0.02 * np.random.default_rng(7).standard_normal(len(uv))
    model = model_from_mesh(np.column_stack([uv, z]), faces, uv[faces], E=1.0e4, nu=0.3, h_membrane=0.01,
                            bending="hinge")
    return plate_system(ldl_cells), plate_system(mf_cells), model


def _phases(ldl_sys, mf_sys, model):
    """(name, setup, timed call, result) of each kernel's phases."""
    from wovenscan import sparse
    from wovenscan.sparse._ldl import SupernodalLDL

    K1, _, _ = ldl_sys
    b1 = np.ones(K1.shape[0])
    ldl = SupernodalLDL(K1.indptr, K1.indices, sparse.minimum_degree(K1))
    K2, x2, dn2 = mf_sys
    b2 = np.ones(K2.shape[0])
    fac = sparse.analyze(K2, x2, dof_node=dn2, backend="multifrontal", ordering="nd")
    return [("ldl_factor", lambda: ldl.factor(K1.data), lambda: (ldl.X.copy(), ldl.D.copy())),
            ("ldl_solve", lambda: ldl.substitute(b1), None),
            ("mf_factor", lambda: fac.factor(K2), lambda: (fac._impl._mf._L.copy(),)),
            ("mf_solve", lambda: fac.solve(b2), None),
            ("hinge_evaluate", lambda: model.evaluate(), None)]


def _result_arrays(name, out, keep):
    if keep is not None:
        return {f"{name}_{i}": a for i, a in enumerate(keep())}
    if name == "hinge_evaluate":
        return {"hinge_energy": np.array([out.energy]), "hinge_force": out.force, "hinge_K": out.K.data}
    return {name: out}


def child_run(args) -> dict:
    systems = _systems(args.ldl_cells, args.mf_cells, args.hinge_cells)
    res, arrays = {}, {}
    for name, call, keep in _phases(*systems):
        call()                                   # compiled (warm cache) and warmed up
        times = []
        for _ in range(args.reps):
            t, out = _cpu(call)
            times.append(t)
        res[name] = float(np.median(times))
        arrays.update(_result_arrays(name, out, keep))
    np.savez(args.out, **arrays)
    res.update(_compile_times(max(1, args.reps // 2)))
    return res


def _compile_times(reps: int) -> dict:
    """CPU seconds to compile each split kernel again (median of ``reps``), for the
    signature it was called with, without the on-disk cache."""
    from numba import njit

    from wovenscan.solver import _kernels
    from wovenscan.sparse import _frontal, _ldl

    x = np.array([[0.0, 0, 0], [1, 0, 0], [0.5, 1, 0.1], [0.5, -1, 0.2]])
    _kernels._dihedral(x, 0, 1, 2, 3, np.zeros((1, 12)), 0, np.zeros((1, 12, 12)), 0, True, np.zeros((12, 12)))
    out = {}  # (the hinge kernels' cached code holds _dihedral's: call it once for its signature)
    for name, kern in (("snode_numeric", _ldl.snode_numeric), ("factor_fronts", _frontal.factor_fronts),
                       ("dihedral", _kernels._dihedral)):
        opts = {k: v for k, v in kern.targetoptions.items() if k not in ("cache", "nopython")}
        times = []
        for _ in range(reps):
            fresh = njit(**opts)(kern.py_func)
            t, _ = _cpu(lambda: fresh.compile(kern.signatures[0]))
            times.append(t)
        out[f"{name}_compile"] = float(np.median(times))
    return out


# ============================================================================ parent
def _spawn(tree: Path, args, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=f"{tree}{os.pathsep}{ROOT}")
    env.pop("NUMBA_CACHE_DIR", None)               # each tree's own cache, beside its sources
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", "--out", str(out),
           "--ldl-cells", str(args.ldl_cells), "--mf-cells", str(args.mf_cells),
           "--hinge-cells", str(args.hinge_cells), "--reps", str(args.reps)]
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=str(tree))
    if run.returncode:
        raise RuntimeError(f"child of {tree} failed:\n{run.stderr[-3000:]}")
    res = json.loads(run.stdout.strip().splitlines()[-1])
    if Path(res.pop("package")).parent.resolve() != tree.resolve():
        raise RuntimeError(f"the child for {tree} imported wovenscan from elsewhere")
    return res


def _max_rel_diff(a: Path, b: Path) -> dict:
    A, B = np.load(a), np.load(b)
    out = {}
    for k in A.files:
        x, y = A[k].astype(np.float64), B[k].astype(np.float64)
        scale = max(float(np.abs(x).max(initial=0.0)), 1e-300)
        out[k] = float(np.abs(x - y).max(initial=0.0)) / scale
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="2e344b8", help="commit to compare against")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--reps", type=int, default=5, help="timed calls per phase and child")
    ap.add_argument("--ldl-cells", type=int, default=60)
    ap.add_argument("--mf-cells", type=int, default=120)
    ap.add_argument("--hinge-cells", type=int, default=80)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:  # PYTHONPATH: the tree under test, then this checkout (for pipelines/)
        out = child_run(args)
        import wovenscan

        print(json.dumps({**out, "package": str(Path(wovenscan.__file__).parent)}), flush=True)
        return 0
    from pipelines._tables import write_results

    trees = {"base": base_tree(args.base), "new": ROOT}
    runs = {"base": [], "new": []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for k in trees:                             # fill each tree's cache outside the timings
            _spawn(trees[k], argparse.Namespace(**{**vars(args), "reps": 1}), tmp / "warm.npz")
        for r in range(args.rounds):
            for k in (("base", "new") if r % 2 == 0 else ("new", "base")):
                runs[k].append(_spawn(trees[k], args, tmp / f"{k}.npz"))
                print(k, r, runs[k][-1], flush=True)
        diff = _max_rel_diff(tmp / "base.npz", tmp / "new.npz")
    print("max relative difference new vs base:", diff, flush=True)
    rows = []
    for name in runs["new"][0]:
        b = float(np.median([t[name] for t in runs["base"]]))
        n = float(np.median([t[name] for t in runs["new"]]))
        rows.append({"phase": name, "base_s": b, "new_s": n, "ratio": n / b,
                     "base_runs": " ".join(f"{t[name]:.4f}" for t in runs["base"]),
                     "new_runs": " ".join(f"{t[name]:.4f}" for t in runs["new"])})
    worst = max(diff.values()) if diff else 0.0
    write_results("solver_kernels", rows, [
        "# Split kernels against their base: CPU seconds", "",
        f"`python pipelines/bench_solver_kernels.py --base {args.base} --rounds {args.rounds}` (medians over "
        f"{args.rounds} alternating child processes, each the median of {args.reps} calls; `*_compile`: compiling "
        "the kernel again without the on-disk cache; plate systems of "
        f"{args.ldl_cells} (LDLᵀ) and {args.mf_cells} (multifrontal) cells per side, hinge model of "
        f"{args.hinge_cells}; 2-core machine shared by other sessions while this ran).", "",
        f"Largest relative difference of any result (factor values, solutions, forces, stiffness), new vs base: "
        f"{worst:.3g}.", ""], [
        ("phase", lambda r: r["phase"]), ("base (s)", lambda r: f"{r['base_s']:.4f}"),
        ("new (s)", lambda r: f"{r['new_s']:.4f}"), ("new / base", lambda r: f"{r['ratio']:.3f}"),
        ("base runs", lambda r: r["base_runs"]), ("new runs", lambda r: r["new_runs"])])
    return 0


if __name__ == "__main__":
    sys.exit(main())
