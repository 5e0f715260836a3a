"""Benchmark: mean-curvature estimators, ours vs peers, speed and error side by side.

    .venv/bin/python pipelines/bench_curvature.py [--quick] [--n N] [--noise REL]

Surfaces (wovenscan.curvature.surfaces, seeded, irregular meshes): sphere R = 50,
open cylinder patch R = 50, torus 60/20, saddle a = 50; noise sigma = REL x the
curvature radius (default 0.1%). Every method runs on the same vertices in the same
process. Error = |H_est - H_true| / scale (scale = |H| for sphere and cylinder,
1 / (tube radius) for the torus, 1 / a for the saddle) over the nodes where the method
returns a finite value, after aligning each method's global sign convention
(sign of sum H_est * H_true). "top5" = mean of the top 5% |H_est| / the same of |H_true|.

Peers (optional imports; a missing one is listed as unavailable):
- trimesh ``discrete_mean_curvature_measure(mesh, points, r) / (pi r^2)`` at our
  radius, evaluated on a seeded subsample of 1000 nodes; its time is extrapolated to
  all nodes (marked ``*``);
- pyvista ``PolyData.curvature("mean")`` (VTK, one-ring);
- libigl ``principal_curvature`` (quadric on a k-ring, default radius 5), H = (k1+k2)/2;
- pymeshlab ``compute_scalar_by_discrete_curvature_per_vertex`` (Meyer one-ring) and
  ``compute_curvature_principal_directions_per_vertex`` "Scale Dependent Quadric
  Fitting" at scale 4h (cost grows fast with scale: at our radius it takes minutes);
- CloudCompare ``-CURV MEAN`` (quadric on a sphere neighbourhood; CLI, off-screen) at
  r = 8h and at our radius: used when a ``CloudCompare`` executable is on PATH (Debian:
  ``apt-get install cloudcompare``), otherwise listed as unavailable.

Writes ``pipelines/results/curvature_bench.md``, ``.csv`` and ``curvature_pareto.png``
(CPU time per 1e5 vertices vs median error). The machine's load average is recorded:
timings on a shared machine are noisy; compare rows of one run only.
"""

from __future__ import annotations

import argparse
import csv
import os
import shutil
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("PYVISTA_OFF_SCREEN", "true")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from wovenscan.curvature import estimate_curvature, surfaces  # noqa: E402

OUT = ROOT / "pipelines" / "results"


def errors(H, surf):
    H = np.asarray(H, dtype=float)
    fin = np.isfinite(H)
    if not fin.any():
        return dict(median=np.nan, p95=np.nan, top5=np.nan, valid=0.0)
    s = np.sign(np.nansum(H[fin] * surf.H[fin])) or 1.0
    e = np.abs(s * H[fin] - surf.H[fin]) / surf.scale
    k = max(1, int(np.ceil(0.05 * fin.sum())))
    est = np.mean(np.sort(np.abs(H[fin]))[-k:])
    tru = np.mean(np.sort(np.abs(surf.H[fin]))[-k:])
    return dict(median=float(np.median(e)), p95=float(np.percentile(e, 95)), top5=float(est / tru),
                valid=float(fin.mean()))


def timed(fn):
    """Run ``fn``; return its value and (wall s, CPU s of this process, all threads)."""
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, (time.perf_counter() - t, time.process_time() - c)


def run_ours(surf, **kw):
    res, dt = timed(lambda: estimate_curvature((surf.points, surf.faces), **kw))
    return res.H, dt, res


def peers(surf, radius, spacing, rng):
    v, f = surf.points, surf.faces
    out = {}
    try:
        import pyvista as pv

        mesh = pv.PolyData(v, np.hstack([np.full((len(f), 1), 3), f]).ravel())
        H, dt = timed(lambda: np.asarray(mesh.curvature("mean")))
        out["pyvista curvature('mean')"] = (H, dt, "")
    except ImportError:
        out["pyvista curvature('mean')"] = None
    try:
        import igl

        r, dt = timed(lambda: igl.principal_curvature(v, f))
        out["libigl principal_curvature"] = ((r[2] + r[3]) / 2.0, dt, "")
    except ImportError:
        out["libigl principal_curvature"] = None
    try:
        import pymeshlab

        def pml_discrete():
            ms = pymeshlab.MeshSet()
            ms.add_mesh(pymeshlab.Mesh(v, f))
            ms.compute_scalar_by_discrete_curvature_per_vertex(curvaturetype="Mean Curvature")
            return ms.current_mesh().vertex_scalar_array()

        H, dt = timed(pml_discrete)
        out["pymeshlab discrete (Meyer)"] = (H, dt, "")

        def pml_sdq(scale):
            ms = pymeshlab.MeshSet()
            ms.add_mesh(pymeshlab.Mesh(v, f))
            ms.compute_curvature_principal_directions_per_vertex(
                method="Scale Dependent Quadric Fitting", curvcolormethod="Mean Curvature",
                scale=pymeshlab.PureValue(float(scale)))
            return ms.current_mesh().vertex_scalar_array()

        s4 = 4.0 * spacing
        H, dt = timed(lambda: pml_sdq(s4))
        out[f"pymeshlab scale-dep. quadric (4h={s4:.2g}mm)"] = (H, dt, "")
    except ImportError:
        out["pymeshlab discrete (Meyer)"] = None
    try:
        import trimesh

        tm = trimesh.Trimesh(v, f, process=False)
        sub = np.sort(rng.choice(len(v), size=min(300, len(v)), replace=False))
        Hs, dt = timed(lambda: trimesh.curvature.discrete_mean_curvature_measure(tm, v[sub], radius)
                       / (np.pi * radius**2))
        H = np.full(len(v), np.nan)
        H[sub] = Hs
        out[f"trimesh discrete_mean_curvature_measure (r={radius:.3g}mm)"] = (
            H, (dt[0] * len(v) / len(sub), dt[1] * len(v) / len(sub)), "*")
    except ImportError:
        out["trimesh discrete_mean_curvature_measure"] = None
    cc = shutil.which("CloudCompare") or shutil.which("cloudcompare")
    for lab, rad in ((f"8h={8 * spacing:.2g}mm", 8.0 * spacing), (f"r={radius:.3g}mm", radius)):
        key = f"CloudCompare -CURV MEAN ({lab})"
        out[key] = cloudcompare_mean(cc, v, rad) if cc else None
    return out


def cloudcompare_mean(exe, points, radius):
    """CloudCompare CLI ``-CURV MEAN radius`` on ``points``: (H, (wall s, child CPU s), note).

    Runs off-screen (``QT_QPA_PLATFORM=offscreen``) on an ASCII cloud in a temporary
    folder; the time is the subprocess's wall time and its CPU time (user + system, from
    ``resource.getrusage(RUSAGE_CHILDREN)``), file writing and reading included. The
    output keeps the input order (checked against the float32 coordinates it writes).
    Returns ``None`` when the run fails.
    """
    import resource
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "in.asc", Path(tmp) / "out.asc"
        np.savetxt(src, points, fmt="%.9f")
        env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
        cmd = [exe, "-SILENT", "-AUTO_SAVE", "OFF", "-C_EXPORT_FMT", "ASC", "-O", str(src),
               "-CURV", "MEAN", f"{radius:.9g}", "-SAVE_CLOUDS", "FILE", str(dst)]
        r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=3600)
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        if proc.returncode != 0 or not dst.is_file():
            print(f"CloudCompare failed (rc {proc.returncode}): {proc.stdout[-300:]} {proc.stderr[-300:]}")
            return None
        data = np.loadtxt(dst)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    if data.shape != (len(points), 4) or np.max(np.abs(data[:, :3] - points)) > 1e-4 * (1 + np.abs(points).max()):
        print("CloudCompare output does not match the input points one to one")
        return None
    return data[:, 3], (wall, cpu), ""


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2e4 vertices, sphere and torus only")
    ap.add_argument("--n", type=int, default=None, help="vertices per surface (default 1e5)")
    ap.add_argument("--noise", type=float, default=1e-3, help="noise / curvature radius (default 0.001)")
    a = ap.parse_args(argv)
    n = a.n or (20_000 if a.quick else 100_000)
    names = ["sphere", "torus"] if a.quick else ["sphere", "cylinder", "torus", "saddle"]
    rng = np.random.default_rng(0)
    rows = []
    load0 = os.getloadavg()[0]
    # load the compiled kernels once (numba cache, ~0.3 s per process; their compilation
    # on a fresh checkout) before any timing: every variant once on the first surface
    warm = surfaces.make_surface(names[0], n, noise_rel=a.noise, seed=7)
    for kw in ({}, {"max_neighbours": 200}, {"degree": 3}, {"method": "cotan"}):
        run_ours(warm, **kw)
    for name in names:
        surf = surfaces.make_surface(name, n, noise_rel=a.noise, seed=7)
        H, dt, res = run_ours(surf)
        ours = {"ours quadric (auto r)": (H, dt, ""),}
        Hf, dtf, _ = run_ours(surf, max_neighbours=200)
        ours["ours quadric (auto r, <=200 nbrs)"] = (Hf, dtf, "")
        Hj, dtj, _ = run_ours(surf, degree=3)
        ours["ours cubic jet (auto r, degree=3)"] = (Hj, dtj, "")
        Hc, dtc, _ = run_ours(surf, method="cotan")
        ours["ours cotan (Meyer one-ring)"] = (Hc, dtc, "")
        allm = dict(ours)
        allm.update(peers(surf, res.radius_mm, res.spacing_mm, rng))
        for meth, val in allm.items():
            if val is None:
                rows.append(dict(surface=name, method=meth, n=n, wall_s=np.nan, cpu_s=np.nan,
                                 cpu_per_1e5=np.nan, median=np.nan, p95=np.nan, top5=np.nan, valid=np.nan,
                                 note="unavailable"))
                continue
            Hm, (tw, tc), note = val
            e = errors(Hm, surf)
            rows.append(dict(surface=name, method=meth, n=n, wall_s=tw, cpu_s=tc, cpu_per_1e5=tc * 1e5 / n,
                             note=note, **e))
            print(f"{name:8s} {meth:58s} wall={tw:8.2f}s cpu={tc:8.2f}s{note:1s} med={e['median']:9.4f} "
                  f"p95={e['p95']:9.4f} "
                  f"top5={e['top5']:7.3f} valid={e['valid']:.3f}", flush=True)
        print(f"{name:8s} ours: r = {res.radius_mm:.3g} mm, h = {res.spacing_mm:.3g} mm, "
              f"sigma = {res.noise_mm:.3g} mm (true {surf.noise:.3g})", flush=True)
    load1 = os.getloadavg()[0]
    OUT.mkdir(parents=True, exist_ok=True)
    with open(OUT / "curvature_bench.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [f"# Curvature estimators: speed and error (n = {n} vertices, noise = {a.noise:g} x radius)",
             "",
             f"Command: `.venv/bin/python pipelines/bench_curvature.py{' --quick' if a.quick else ''}"
             f"{f' --n {a.n}' if a.n else ''}`. Load average {load0:.1f} -> {load1:.1f} on "
             f"{os.cpu_count()} cores (shared machine: times are noisy; compare within this table).",
             "Error = |H - H_true| / scale over nodes with a value (global sign aligned); top5 = "
             "|H|^5% estimated / true. `*` = time extrapolated from a 300-node subsample. "
             "CPU = process CPU time over all threads (less sensitive to the machine's load than wall time); "
             "for CloudCompare the CPU time of its subprocess, ASCII file writing and reading included. "
             "Ours: every variant is run once untimed on the first surface before timing (loads the numba kernels from their cache, or compiles them on a fresh checkout).",
             "",
             "| surface | method | wall [s] | CPU [s] | CPU s per 1e5 vertices | median err | p95 err | top5 ratio | valid |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        if r["note"] == "unavailable":
            lines.append(f"| {r['surface']} | {r['method']} | n/a | n/a | n/a | n/a | n/a | n/a | not installed |")
            continue
        lines.append(f"| {r['surface']} | {r['method']} | {r['wall_s']:.2f}{r['note']} | {r['cpu_s']:.2f}{r['note']} | "
                     f"{r['cpu_per_1e5']:.2f} | {r['median']:.4f} | {r['p95']:.4f} | {r['top5']:.3f} | {r['valid']:.3f} |")
    (OUT / "curvature_bench.md").write_text("\n".join(lines) + "\n")
    pareto(rows, OUT / "curvature_pareto.png", n, a.noise)
    print(f"wrote {OUT / 'curvature_bench.md'}, .csv, curvature_pareto.png")
    return 0


def pareto(rows, path, n, noise):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5), dpi=130)
    def family(m):  # one colour per method, whatever its per-surface parameters
        return m.split(" (")[0] if not m.startswith("ours") else m

    meths = sorted({family(r["method"]) for r in rows if r["note"] != "unavailable"})
    cmap = plt.get_cmap("tab10")
    markers = {"sphere": "o", "cylinder": "s", "torus": "^", "saddle": "D"}
    for i, m in enumerate(meths):
        pts = [(r["cpu_per_1e5"], r["median"], r["surface"]) for r in rows if family(r["method"]) == m
               and np.isfinite(r["median"])]
        for t, e, s in pts:
            ax.scatter(t, max(e, 1e-5), color=cmap(i % 10), marker=markers.get(s, "o"),
                       edgecolor="k" if m.startswith("ours") else "none", s=50 if m.startswith("ours") else 30)
        ax.scatter([], [], color=cmap(i % 10), label=m)
    # Pareto front over all (method, surface) points: lowest error at each time
    pts = sorted((r["cpu_per_1e5"], r["median"]) for r in rows if np.isfinite(r["median"]))
    front, best = [], np.inf
    for t, e in pts:
        if e < best:
            front.append((t, max(e, 1e-5)))
            best = e
    if front:
        ax.step(*zip(*front), where="post", color="gray", lw=1, ls="--", label="Pareto front")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("CPU time per 1e5 vertices [s]")
    ax.set_ylabel("median relative error of H")
    ax.set_title(f"Mean curvature, n = {n}, noise = {noise:g} x radius (markers: o sphere, s cylinder, "
                 f"^ torus, D saddle)", fontsize=8)
    ax.legend(fontsize=6, loc="upper right")
    ax.grid(True, which="both", lw=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
