"""Benchmark of the bar-and-hinge solver.

1. Linear stiffness solve of a woven Bi3 (axial load, three corners clamped) on meshes
   from ~10³ to ~10⁵ nodes, each run in a fresh process (peak RSS): ours (nested-
   dissection multifrontal Cholesky) and, alternately on the same reduced matrix, the
   previous SuperLU minimum-degree path, CHOLMOD via cholespy (when installed) and
   scipy's spsolve; time per stage, factor size and K_0 agreement
   (``--max-nodes 1.1e5`` adds the 10⁵-node case, ``--scaling-only``). cholespy runs
   CHOLMOD's *simplicial* mode; the supernodal CHOLMOD and PARDISO peers are in
   ``--peers`` (:mod:`bench_solver_peers`, all methods in one process).
2. (optional, ``--merlin PATH``) MERLIN2 v1.1 as a peer on its GMiura example
   (GMiura_FreeformOri.obj, N5B8 auto calibration, displacement control, 200 steps)
   under GNU Octave, against wovenscan's MERLIN2-compatible N5B8 model on the same
   OBJ: force--displacement path (max relative difference per step) and time per
   Newton iteration. MERLIN2's code is read from PATH (a checkout), never copied.

Usage: ``python pipelines/bench_solver.py [--quick] [--peers] [--merlin PATH/TO/MERLIN2_v1.1 [--merlin-only]]``
Writes ``pipelines/results/solver_scaling.{md,csv}`` (and ``solver_merlin.{md,csv}``).
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse.linalg as spla

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from wovenscan.geometry import corner_mesh  # noqa: E402
from wovenscan.solver import linear_stiffness, make_supports, nodal_load, sheet_model  # noqa: E402
from wovenscan.solver.solve import _factor_solve  # noqa: E402

RESULTS = ROOT / "pipelines" / "results"


SCALING_METHODS = ("wovenscan-nd", "superlu-mmd", "cholmod-cholespy", "spsolve-colamd")
#: largest meshes for the slowest peers (measured at load ~11: spsolve 7 s at 10,981 nodes;
#: CHOLMOD through cholespy 158 s at 30,301 nodes, 34x ours)
SLOW_PEER_MAX_NODES = {"spsolve-colamd": 1.2e4, "cholmod-cholespy": 3.1e4}


def _blas_probe() -> float:
    """GFLOP/s of one-thread dgemm (1000², best of 3): how fast this shared host runs now."""
    from scipy.linalg import blas

    from wovenscan import sparse as linalg

    a = np.asfortranarray(np.random.default_rng(0).random((1000, 1000)))
    best = np.inf
    with linalg.blas_threads(1):
        for _ in range(3):
            t0 = time.perf_counter()
            blas.dgemm(1.0, a, a)
            best = min(best, time.perf_counter() - t0)
    return 2e9 / best / 1e9


def _scaling_worker(h, method):
    """One (mesh size, solver) measurement in a fresh process; returns a dict.

    "wovenscan-nd" also times the whole ``linear_stiffness`` call (default axial load:
    disc contact pressure within 0.1 L̄, clamped corner patches). Every method solves
    the same reduced stiffness (point load at the centre along the axis) and reports
    K_0 = 1/(fᵀu), the relative residual and the process's peak RSS.
    """
    import resource

    from wovenscan import sparse as linalg

    # warm-up (numba kernels loaded from their cache) outside the timings
    warm = corner_mesh(3, h=20.0)
    linear_stiffness(warm, load="axial", rest=False, prestress=False)
    wm = sheet_model(warm)
    wsup = make_supports(warm.n_vertices, clamp=warm.meta["patch_far_corners"])
    wK = wm.pattern.reduce(wm.evaluate(geometric=False).K, wsup.free)
    linalg.factorize(wK, coords=warm.vertices, dof_node=wsup.free // 3, ordering="nd").solve(np.ones(wK.shape[0]))
    t0 = time.perf_counter()
    sheet = corner_mesh(3, h=h)
    t_mesh = time.perf_counter() - t0
    row = {"h_mm": h, "nodes": sheet.n_vertices, "method": method, "blas_gflops_1thread": _blas_probe()}
    if method == "wovenscan-nd":
        t0 = time.perf_counter()
        st = linear_stiffness(sheet, load="axial", rest=False, prestress=False)
        row.update({"t_linear_stiffness_s": time.perf_counter() - t0, "k0_disc_N_per_mm": st.k0,
                    "t_assemble_s": st.times["evaluate_assemble"], "t_reduce_s": st.times["reduce"],
                    "t_order_s": st.times.get("factor_order", float("nan")),
                    "t_factor_solve_in_ls_s": st.times["factor_solve"]})
    t0 = time.perf_counter()
    model = sheet_model(sheet)
    sup = make_supports(sheet.n_vertices, clamp=sheet.meta["patch_far_corners"])
    ev = model.evaluate(geometric=False)
    Kff = model.pattern.reduce(ev.K, sup.free)
    t_build = time.perf_counter() - t0
    d = sheet.vertices[sheet.meta["patch_far_corners"]].mean(0) - sheet.vertices[sheet.centre]
    f = nodal_load(sheet.n_vertices, [sheet.centre], d / np.linalg.norm(d))[sup.free]
    t0 = time.perf_counter()
    fill = -1
    if method == "wovenscan-nd":
        fac = linalg.factorize(Kff, coords=sheet.vertices, dof_node=sup.free // 3, ordering="nd")
        u = fac.solve(f)
        fill = fac.fill
        row["t_order_only_s"], row["t_factor_only_s"] = fac.times["order"], fac.times["factor"]
    elif method == "superlu-mmd":
        fac = linalg.factorize(Kff, ordering="mmd")
        u = fac.solve(f)
        fill = fac.fill
    elif method == "cholmod-cholespy":
        from cholespy import CholeskySolverD, MatrixType

        K = Kff.tocsr()
        K.sort_indices()
        ch = CholeskySolverD(K.shape[0], K.indptr.astype(np.int32), K.indices.astype(np.int32),
                             np.ascontiguousarray(K.data), MatrixType.CSR)
        u = np.zeros_like(f)
        ch.solve(f, u)
    else:
        u = spla.spsolve(Kff.tocsc(), f)
    t_solve = time.perf_counter() - t0
    if method == "wovenscan-nd":  # the same solve again in this process
        del fac
        t1 = time.perf_counter()
        linalg.factorize(Kff, coords=sheet.vertices, dof_node=sup.free // 3, ordering="nd").solve(f)
        row["t_solve_repeat_s"] = time.perf_counter() - t1
    row.update({"dofs_free": len(sup.free), "nnz_per_row": Kff.nnz / Kff.shape[0], "t_mesh_s": t_mesh,
                "t_model_assemble_s": t_build, "t_solve_s": t_solve, "factor_nnz": fill,
                "k0_point_N_per_mm": 1.0 / float(f @ u),
                "residual": float(np.linalg.norm(Kff @ u - f) / np.linalg.norm(f)),
                "peak_rss_MiB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024})
    return row


def scaling(hs, methods=SCALING_METHODS, peer_max_nodes=1.2e5, timeout=1800):
    """Bi3 linear solve from ~10³ to ~10⁵ nodes: ours and the peers alternately, each in a
    fresh process (peak RSS per run), on the same reduced stiffness; K_0 agreement."""
    import json
    import os
    import subprocess

    approx_nodes = {10.0: 331, 5.0: 1261, 2.5: 2791, 1.25: 10981, 0.7: 30301, 0.5: 51091, 0.35: 108871}
    rows = []
    for h in hs:
        ref = None
        for method in methods:
            limit = min(peer_max_nodes, SLOW_PEER_MAX_NODES.get(method, np.inf))
            if method != "wovenscan-nd" and approx_nodes.get(h, 0) > limit:
                continue
            if method == "cholmod-cholespy":
                try:
                    import cholespy  # noqa: F401
                except ImportError:
                    continue
            cmd = [sys.executable, __file__, "--scaling-worker", f"{h}", method]
            try:
                p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=dict(os.environ))
            except subprocess.TimeoutExpired:
                print(f"h={h} {method}: timed out after {timeout} s", flush=True)
                continue
            if p.returncode != 0:
                print(f"h={h} {method}: failed: {p.stderr.strip().splitlines()[-1:]}", flush=True)
                continue
            row = json.loads(p.stdout.strip().splitlines()[-1])
            row["load_1min"] = os.getloadavg()[0]
            if method == "wovenscan-nd":
                ref = row
            if ref is not None:
                row["k0_rel_diff_vs_ours"] = abs(row["k0_point_N_per_mm"] - ref["k0_point_N_per_mm"]) / ref[
                    "k0_point_N_per_mm"]
                row["solve_time_vs_ours"] = row["t_solve_s"] / ref["t_solve_s"]
            rows.append(row)
            print(" ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()),
                  flush=True)
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    return [{k: r.get(k, float("nan")) for k in keys} for r in rows]


OCTAVE_DRIVER = r"""
addpath('{merlin}');
[Node, Panel] = ReadOBJ('{obj}');
Supp = [8,1,1,1; 2,0,1,1; 59,1,0,1];
Load = [59, 0, -30, 0];
AnalyInputOpt = struct('ModelType','N5B8','MaterCalib','auto','ModElastic',1e3,'Poisson',0.3, ...
  'Thickness',0.25,'LScaleFactor',2,'LoadType','Displacement','DispStep',{steps});
[truss, angles, AnalyInputOpt] = PrepareData(Node,Panel,Supp,Load,AnalyInputOpt);
truss.U0 = zeros(3*size(truss.Node,1),1);
c0 = cputime; t0 = tic; [Uhis,Fhis] = PathAnalysis(truss,angles,AnalyInputOpt); el = toc(t0); ec = cputime - c0;
M = [Uhis(59*3-1,:)', Fhis];
save('-ascii', '{out}/merlin_path.txt', 'M');
fid = fopen('{out}/merlin_time.txt','w'); fprintf(fid, '%.6f %d %.6f\n', el, size(truss.Node,1), ec); fclose(fid);
"""


def run_merlin(merlin_dir, obj, steps, work):
    """Run MERLIN2's PathAnalysis on GMiura under octave (CRLF stripped in a temp copy).

    Returns the path, the wall-clock and CPU time of ``PathAnalysis`` alone (octave's
    ``tic/toc`` and ``cputime``; start-up and ``PrepareData`` excluded) and the Newton
    iterations (MERLIN2 prints one ``iter =`` line per iteration).
    """
    import shutil
    import subprocess

    src = Path(merlin_dir)
    code = work / "merlin"
    code.mkdir(exist_ok=True)
    for f in src.glob("*.m"):
        (code / f.name).write_bytes(f.read_bytes().replace(b"\r\n", b"\n"))
    objc = work / "gmiura.obj"
    objc.write_bytes(Path(obj).read_bytes().replace(b"\r\n", b"\n"))
    drv = work / "drive.m"
    drv.write_text(OCTAVE_DRIVER.format(merlin=code, obj=objc, steps=steps, out=work))
    if shutil.which("octave") is None:
        raise SystemExit("octave not found (apt-get install -y octave)")
    t0 = time.perf_counter()
    p = subprocess.run(["octave", "--no-gui", "--quiet", str(drv)], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"octave failed ({p.returncode}): {p.stderr[-2000:]}")
    iters = p.stdout.count("iter =")
    M = np.loadtxt(work / "merlin_path.txt")
    el, nn, ec = np.loadtxt(work / "merlin_time.txt")
    return {"disp": M[:, 0], "force": M[:, 1], "time": float(el), "cpu": float(ec), "iterations": iters,
            "nodes": int(nn), "wall": wall}


def run_ours(obj, steps, backend="numba"):
    """wovenscan's MERLIN2-compatible N5B8 model of the same OBJ, displacement control.

    Returns the path, the build time, the solve's wall-clock and CPU time and the Newton
    iterations. The first call in a process also pays the loading (or, on a fresh
    machine, the compilation) of the numba kernels; :func:`merlin_compare` times that
    separately with a warm-up run.
    """
    from wovenscan.solver import displacement_control
    from wovenscan.solver.inputs import merlin_n5b8, read_obj_panels

    V, P = read_obj_panels(obj)
    t0 = time.perf_counter()
    m = merlin_n5b8(V, P, E=1e3, nu=0.3, t=0.25, ls=2.0)
    m.backend = backend
    sup = make_supports(m.n_nodes, clamp=[7], fix=[(1, 1), (1, 2), (58, 0), (58, 2)],
                        prescribed=[(58, 1, -30.0)])
    from wovenscan.solver import solve as solve_mod

    ldl_max = solve_mod.LDL_MAX_DOF
    if backend == "numpy":
        solve_mod.LDL_MAX_DOF = 0  # the previous path: numpy kernels and the sparse LU solver
    try:
        t1 = time.perf_counter()
        c1 = time.process_time()
        r = displacement_control(m, sup, n_steps=steps)
        t2 = time.perf_counter()
        c2 = time.process_time()
    finally:
        solve_mod.LDL_MAX_DOF = ldl_max
    if not r.converged:
        raise SystemExit(f"wovenscan GMiura run did not converge: {r.reason}")
    return {"disp": r.path["displacement"][1:], "force": -r.path["force"][1:], "time": t2 - t1, "cpu": c2 - c1,
            "build": t1 - t0, "iterations": r.iterations, "steps": r.steps, "nodes": m.n_nodes}


def merlin_compare(merlin_dir, obj, steps=200, repeats=2):
    """GMiura in both codes, timed alternately (ours, MERLIN2, ours, MERLIN2, ...) in one run.

    Per code the fastest of ``repeats`` runs is reported (wall-clock and CPU time per
    Newton iteration, both of the path analysis alone); the numpy reference backend of
    wovenscan with the sparse LU solver (the previous implementation's path) is timed in
    the same rounds. The first-call
    time (numba kernels loaded from the cache, or compiled on a fresh machine) is
    measured once, before the rounds, and reported separately.
    """
    import os
    import tempfile

    obj = obj or str(Path(merlin_dir) / "GMiura_FreeformOri.obj")
    load0 = os.getloadavg()
    # first call in this process: numba kernels loaded from the on-disk cache (or compiled)
    from wovenscan.solver.inputs import merlin_n5b8, read_obj_panels

    t0 = time.perf_counter()
    V, P = read_obj_panels(obj)
    mw = merlin_n5b8(V, P, E=1e3, nu=0.3, t=0.25, ls=2.0)
    mw.evaluate()
    run_ours(obj, 2)
    t_first = time.perf_counter() - t0
    runs = {"numba": [], "numpy": [], "merlin": []}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(max(int(repeats), 1)):
            runs["numba"].append(run_ours(obj, steps, "numba"))
            runs["numpy"].append(run_ours(obj, steps, "numpy"))
            if merlin_dir:
                runs["merlin"].append(run_merlin(merlin_dir, obj, steps, Path(tmp)))
            print(f"round {rep + 1}: " + ", ".join(
                f"{k} {1e3 * v[-1]['time'] / v[-1]['iterations']:.3f} ms/it" for k, v in runs.items() if v),
                flush=True)
    load1 = os.getloadavg()

    def best(rs):
        return min(rs, key=lambda r: r["time"] / r["iterations"]), min(r["cpu"] / r["iterations"] for r in rs)

    rows = []
    labels = {"numba": "wovenscan (N5B8 compatible, numba kernels + LDL)",
              "numpy": "wovenscan (N5B8 compatible, numpy reference + SuperLU: previous path)",
              "merlin": "MERLIN2 v1.1 (octave)"}
    for key in ("numba", "numpy", "merlin"):
        if not runs[key]:
            continue
        r, cpu_it = best(runs[key])
        rows.append({"code": labels[key], "nodes": r["nodes"], "steps": r.get("steps", len(r["disp"])),
                     "newton_iterations": r["iterations"], "time_s": r["time"],
                     "ms_per_iteration": 1e3 * r["time"] / r["iterations"], "cpu_ms_per_iteration": 1e3 * cpu_it,
                     "first_call_s": t_first if key == "numba" else float("nan"),
                     "max_rel_force_diff_vs_merlin": float("nan"), "final_force": float(r["force"][-1])})
    ours = best(runs["numba"])[0]
    if runs["merlin"]:
        mr = best(runs["merlin"])[0]
        # compare at MERLIN's converged displacements inside our range
        d = mr["disp"]
        inside = (d <= ours["disp"].max() + 1e-12) & (d >= ours["disp"].min() - 1e-12)
        scale = np.maximum(np.abs(mr["force"][inside]), 1e-3 * np.abs(mr["force"]).max())
        for row, key in zip(rows, [k for k in ("numba", "numpy", "merlin") if runs[k]]):
            rr = best(runs[key])[0]
            fi = np.interp(-d[inside], -rr["disp"], rr["force"])
            row["max_rel_force_diff_vs_merlin"] = float((np.abs(fi - mr["force"][inside]) / scale).max())
        m_row = rows[-1]
        for row in rows:
            row["speedup_per_iteration"] = m_row["ms_per_iteration"] / row["ms_per_iteration"]
            row["cpu_speedup_per_iteration"] = m_row["cpu_ms_per_iteration"] / row["cpu_ms_per_iteration"]
        fi = np.interp(-d[inside], -ours["disp"], ours["force"])
        np.savetxt(RESULTS / "solver_merlin_path.csv",
                   np.column_stack([d[inside], mr["force"][inside], fi]), delimiter=",",
                   header="displacement_mm,force_merlin,force_wovenscan", comments="")
    for row in rows:
        print(row, flush=True)
    write_table(rows, "solver_merlin", "GMiura (MERLIN2 example): wovenscan N5B8-compatible vs MERLIN2",
                f"Displacement control, {steps} steps, node 59 to -30 in y. All codes timed alternately in the "
                f"same run ({max(int(repeats), 1)} rounds, fastest shown) on the same machine (2 cores shared "
                f"with other jobs: load average {load0[0]:.1f} at the start, {load1[0]:.1f} at the end). Times "
                "are of the path analysis alone (MERLIN2: PathAnalysis under tic/toc and cputime; wovenscan: "
                "displacement_control); first_call_s is the one-off loading of the cached numba kernels (or "
                "their compilation on a fresh machine) in this process, not counted per iteration.")


def rest_shape_speed(cases=((3, 5.0), (3, 2.5), (5, 6.5)), repeats=2):
    """Self-morphed rest shapes with the numba kernels + reusable LDLᵀ against the numpy
    reference + sparse LU path (the previous implementation), timed alternately."""
    import os

    from wovenscan.solver import rest_shape
    from wovenscan.solver import solve as solve_mod
    from wovenscan.solver.model import Model

    rest_shape(corner_mesh(3, h=10.0))  # load the cached kernels
    load0 = os.getloadavg()
    rows = []
    for n, h in cases:
        sheet = corner_mesh(n, h=h)
        res = {}
        for rep in range(repeats if n <= 4 else 1):
            for key in ("numba", "numpy"):
                ldl_max, backend = solve_mod.LDL_MAX_DOF, Model.backend
                if key == "numpy":
                    solve_mod.LDL_MAX_DOF, Model.backend = 0, "numpy"
                try:
                    t0, c0 = time.perf_counter(), time.process_time()
                    r = rest_shape(sheet)
                    t, c = time.perf_counter() - t0, time.process_time() - c0
                finally:
                    solve_mod.LDL_MAX_DOF, Model.backend = ldl_max, backend
                best = res.get(key)
                if best is None or t < best[0]:
                    res[key] = (t, min(c, best[1]) if best else c, r)
                else:
                    res[key] = (best[0], min(c, best[1]), best[2])
        for key, label in (("numba", "numba kernels + LDL"), ("numpy", "numpy reference + SuperLU (previous path)")):
            t, c, r = res[key]
            rows.append({"corner": f"Bi{n}", "h_mm": h, "nodes": sheet.n_vertices, "path": label,
                         "converged": bool(r.converged), "iterations": int(getattr(r, "iterations", -1)),
                         "energy_Nmm": float(r.energy), "time_s": t, "cpu_s": c,
                         "speedup_wall": res["numpy"][0] / t, "speedup_cpu": res["numpy"][1] / c})
            print(rows[-1], flush=True)
    load1 = os.getloadavg()
    write_table(rows, "solver_merlin_restshape", "Self-morphed rest shapes: compiled kernels + LDL vs the numpy path",
                f"rest_shape(corner_mesh(n, h)) woven, default starts (1 for Bi3, 4 for Bi5); both paths timed "
                f"alternately in one run (fastest of {repeats} for Bi3, 1 for Bi5), load average {load0[0]:.1f} at the "
                f"start and {load1[0]:.1f} at the end on 2 shared cores. Same iterations and energies expected.")
    return rows


def science(h=5.0):
    """Bi3 K_cont/K_woven and E_stretch beside the paper's values (printed, never tuned)."""
    from wovenscan.solver import rest_shape

    sheet = corner_mesh(3, h=h)
    rest = {wv: rest_shape(sheet, woven=wv) for wv in (True, False)}
    paper = {"axial": (1.5, 0.82), "bending": (3.5, 0.43)}
    rows = []
    for load, model in (("axial", "point"), ("axial", "disc"), ("bending", "point"), ("bending", "disc")):
        # point: one loaded node and the three corner nodes clamped alone (the earlier set-up,
        # for comparison); disc: linear_stiffness's defaults (pressure disc and clamp jaws of 0.1 L̄)
        kw_ = {"load_model": model, "support_radius": 0.0 if model == "point" else None}
        kw = linear_stiffness(sheet, load=load, woven=True, rest=rest[True], **kw_)
        kc = linear_stiffness(sheet, load=load, woven=False, rest=rest[False], **kw_)
        rows.append({"load": load, "load_model": model, "h_mm": h, "nodes": sheet.n_vertices, "K0_woven_N_per_mm": kw.k0,
                     "K0_cont_N_per_mm": kc.k0, "K_cont_over_K_woven": kc.k0 / kw.k0,
                     "paper_ratio": paper[load][0], "E_stretch_woven": kw.e_stretch,
                     "paper_E_stretch": paper[load][1], "E_stretch_cont": kc.e_stretch})
        print(rows[-1], flush=True)
    write_table(rows, "solver_science", "Bi3 linear stiffness: woven vs continuous, beside the paper",
                "Rest shapes self-morphed (3-2-1 supports), then linear analysis with the tangent at the "
                "rest state (woven: banded section with physical extent; continuous: the solver's default "
                "sheet, 0.3556 mm for these ribbons; E_stretch: share of the material stiffness). "
                "load_model point: the three outer corner nodes clamped alone, 1 N on one node, at the "
                "centre along the axis (axial) or at the middle of patch P1 along its normal (bending) -- "
                "single nodes, for comparison with earlier tables only; disc (linear_stiffness's default "
                "for both cases): uniform contact pressure on a disc of 0.1 L̄ about that node, the corners "
                "clamped by jaws of 0.1 L̄. Paper values are printed for comparison only; nothing is tuned "
                "to them.")
    return rows


def write_table(rows, stem, title, notes=""):
    RESULTS.mkdir(parents=True, exist_ok=True)
    keys = list(rows[0].keys())
    with open(RESULTS / f"{stem}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)  # noqa: E731
    lines = [f"# {title}", "", notes, "", "| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    lines += ["| " + " | ".join(fmt(r[k]) for k in keys) + " |" for r in rows]
    (RESULTS / f"{stem}.md").write_text("\n".join(lines) + "\n")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small meshes only")
    ap.add_argument("--merlin", help="path to a MERLIN2_v1.1 checkout folder (runs it under octave)")
    ap.add_argument("--gmiura", help="GMiura_FreeformOri.obj (default: inside --merlin)")
    ap.add_argument("--max-nodes", type=float, default=4e4,
                    help="largest mesh of the scaling run (1.1e5 adds the 10^5-node case)")
    ap.add_argument("--merlin-only", action="store_true",
                    help="only the MERLIN2 comparison and the rest-shape speed table (skip scaling and science)")
    ap.add_argument("--merlin-repeats", type=int, default=2,
                    help="rounds of the alternating MERLIN2 / wovenscan timing (fastest reported)")
    ap.add_argument("--methods", help=f"scaling: comma-separated subset of {','.join(SCALING_METHODS)}")
    ap.add_argument("--peer-max-nodes", type=float, default=1.2e5,
                    help="scaling: largest mesh on which the peer solvers run (they are slow at 10^5)")
    ap.add_argument("--scaling-only", action="store_true", help="only the scaling table")
    ap.add_argument("--science-only", action="store_true", help="only the woven/continuous table")
    ap.add_argument("--peers", nargs=argparse.REMAINDER,
                    help="only the in-process peer table (bench_solver_peers.py; the arguments after it are its own)")
    ap.add_argument("--scaling-worker", nargs=2, metavar=("H", "METHOD"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.scaling_worker:
        import json

        print(json.dumps(_scaling_worker(float(args.scaling_worker[0]), args.scaling_worker[1])))
        return 0
    if args.science_only:
        science(10.0 if args.quick else 5.0)
        return 0
    if args.peers is not None:
        sys.path.insert(0, str(ROOT / "pipelines"))
        import bench_solver_peers

        return bench_solver_peers.main(args.peers)
    if args.merlin_only:
        merlin_compare(args.merlin, args.gmiura, steps=200 if not args.quick else 40, repeats=args.merlin_repeats)
        rest_shape_speed(((3, 10.0),) if args.quick else ((3, 5.0), (3, 2.5), (5, 6.5)))
        return 0
    hs = [10.0, 5.0, 2.5] if args.quick else [h for h, n in ((10.0, 331), (5.0, 1261), (2.5, 2791), (1.25, 10981),
                                                            (0.7, 3.0e4), (0.5, 5.1e4), (0.35, 1.09e5))
                                               if n <= args.max_nodes]
    methods = tuple(args.methods.split(",")) if args.methods else SCALING_METHODS
    load0 = os.getloadavg()
    rows = scaling(hs, methods, peer_max_nodes=args.peer_max_nodes)
    import platform

    notes = (f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores (shared machine unless the load says otherwise); load average (1, 5, 15 min) at start {load0[0]:.1f}, {load0[1]:.1f}, {load0[2]:.1f} and at "
             f"end {os.getloadavg()[0]:.1f} (per row: load_1min); numpy {np.__version__}. Woven Bi3, material "
             "stiffness of the initial embedding (rest=False, prestress=False), three corners clamped, unit load "
             "at the centre along the axis. Each row is one run in a fresh process, methods alternating per size: "
             "wovenscan-nd = nested-dissection multifrontal Cholesky (wovenscan.sparse: 12 cut directions per bisection; compiled fronts, in-place LAPACK/BLAS; subtrees and fronts on one worker thread per CPU, one BLAS thread each, the root chain on all of them); "
             "superlu-mmd = the previous path (SuperLU, minimum degree on A^T+A, symmetric mode); "
             "cholmod-cholespy = CHOLMOD through the cholespy wheel, which runs CHOLMOD's simplicial mode (the supernodal CHOLMOD and PARDISO are in solver_peers.md); spsolve-colamd = "
             "scipy's default. t_solve_s = ordering + factorisation + one solve on the same reduced matrix; "
             "t_order_only_s / t_factor_only_s = its ordering and factorisation; t_solve_repeat_s = the same solve again in the same process (not faster on this VM: it backs memory lazily and takes freed memory back, so the repeat touches fresh memory too); blas_gflops_1thread = one-thread dgemm speed of the host at the start of the row; "
             "t_linear_stiffness_s (ours) = the whole linear_stiffness call with its default disc load; "
             "factor_nnz = nonzeros of L (ours) or L+U (SuperLU); peak_rss_MiB = the process's peak resident "
             "memory (mesh, model, matrix and factor together).")
    write_table(rows, "solver_scaling", "Linear stiffness solve of a Bi3: time and memory vs mesh size", notes)
    if args.scaling_only:
        return 0
    science(10.0 if args.quick else 5.0)
    if args.merlin or args.gmiura:
        merlin_compare(args.merlin, args.gmiura, steps=200 if not args.quick else 40, repeats=args.merlin_repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
