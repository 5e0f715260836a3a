"""Benchmark: point-to-mesh distance, speed against error, ours vs peers in one run.

    .venv/bin/python pipelines/bench_distance.py [--quick] [--queries N] [--workers W]

Mesh: a woven-like height field (z = A sin(2πx/λ) sin(2πy/λ)) on a 200 × 200 mm square,
2e5 triangles (``--quick``: 2e4). Queries: 1e6 points (``--quick``: 1e5) in two sets,
``near`` (surface samples + normal noise of 1 mm, like a scan against a simulated shape)
and ``box`` (uniform in the bounding box grown by 20 mm). Truth: float64 brute force over
*all* triangles (a different algorithm from ours: plane projection + barycentric inside
test, else the nearest edge) on a random subsample of the queries.

Methods: ours (``wovenscan.deviation.MeshDistance``, exact float64; default compiled
numba 4-wide BVH, the binary BVH it replaced (``bvh_width=2``, same bits), and the
numpy/cKDTree backend on a subsample), Open3D
RaycastingScene ``compute_distance`` (float32), pymeshlab's distance from another mesh,
CloudCompare's CLI ``-C2M_DIST`` (when on PATH; its own reported compute time, the
subprocess time with file I/O in the note), trimesh ``proximity.closest_point``
(subsample: slow), nearest mesh vertex (KD-tree; the approximation the deviation code
must never use), and, when installed, point-cloud-utils and libigl. Times exclude
building the index and the first (JIT cache-loading) call, both reported separately.
Ours (both trees, 1 thread and all threads) and Open3D are timed alternately ``--reps``
times (best wall time of each reported, and the process CPU time of that best run), so
that all see the same (shared-machine) load; the load average is recorded at the start
and the end.
Writes ``pipelines/results/distance.md`` and
``distance.csv``.
"""

from __future__ import annotations

import argparse
import csv
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _distance_reference import segment_d2  # noqa: E402  (the tests' brute-force edge distance)


def height_field(n_side: int, size: float = 200.0, amp: float = 4.0, lam: float = 26.0):
    x, y = np.meshgrid(np.linspace(0, size, n_side), np.linspace(0, size, n_side), indexing="ij")
    z = amp * np.sin(2 * np.pi * x / lam) * np.sin(2 * np.pi * y / lam)
    V = np.stack([x.ravel(), y.ravel(), z.ravel()], 1)
    idx = np.arange(n_side * n_side).reshape(n_side, n_side)
    q = np.stack([idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()], 1)
    F = np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    return V, F


def queries(V, F, n, rng, kind):
    if kind == "near":
        a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
        area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
        t = rng.choice(len(F), n, p=area / area.sum())
        w = rng.dirichlet([1, 1, 1], n)
        p = w[:, :1] * a[t] + w[:, 1:2] * b[t] + w[:, 2:] * c[t]
        return p + rng.normal(size=(n, 3)) * 1.0
    lo, hi = V.min(0) - 20, V.max(0) + 20
    return rng.uniform(lo, hi, (n, 3))


def brute_force(P, V, F, block=8):
    """All-pairs float64 truth by plane projection + inside test, else nearest edge."""
    a, b, c = V[F[:, 0]][None], V[F[:, 1]][None], V[F[:, 2]][None]
    e1, e2 = b - a, c - a
    n = np.cross(e1, e2)
    n2 = np.einsum("...i,...i->...", n, n)
    out = np.empty(len(P))
    for s in range(0, len(P), block):
        p = P[s:s + block, None, :]
        r = p - a
        with np.errstate(invalid="ignore", divide="ignore"):
            u = np.einsum("...i,...i->...", np.cross(r, e2), n) / n2
            v = np.einsum("...i,...i->...", np.cross(e1, r), n) / n2
            h2 = np.einsum("...i,...i->...", r, n) ** 2 / n2
        inside = (n2 > 0) & (u >= 0) & (v >= 0) & (u + v <= 1)
        ed = np.minimum(np.minimum(segment_d2(p, a, b), segment_d2(p, b, c)), segment_d2(p, c, a))
        out[s:s + block] = np.sqrt(np.where(inside, np.minimum(h2, ed), ed).min(1))
    return out


def cloudcompare_c2m(exe, P, V, F):
    """CloudCompare CLI ``-C2M_DIST`` (off-screen): (|distance|, its own compute seconds,
    subprocess wall seconds incl. binary PLY reading and writing), or None."""
    import re
    import subprocess
    import tempfile

    from wovenscan.io import Scan, read_scan, write_scan

    with tempfile.TemporaryDirectory() as tmp:
        cloud, mesh, out = Path(tmp) / "cloud.ply", Path(tmp) / "mesh.ply", Path(tmp) / "out.ply"
        write_scan(Scan(points=P), cloud)
        write_scan(Scan(points=V, faces=F), mesh)
        cmd = [exe, "-SILENT", "-AUTO_SAVE", "OFF", "-C_EXPORT_FMT", "PLY", "-PLY_EXPORT_FMT", "BINARY_LE",
               "-O", str(cloud), "-O", str(mesh), "-C2M_DIST", "-SAVE_CLOUDS", "FILE", str(out)]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, env=dict(os.environ, QT_QPA_PLATFORM="offscreen"), capture_output=True,
                              text=True, timeout=3600)
        wall = time.perf_counter() - t0
        if proc.returncode != 0 or not out.is_file():
            print(f"CloudCompare failed (rc {proc.returncode}): {proc.stdout[-300:]}")
            return None
        sc = read_scan(out, unit="mm").scalars
    inner = sum(float(x) for x in re.findall(r"\[(?:computeApproxDistances|ComputeDistances)\] Time: ([0-9.]+) s",
                                            proc.stdout))
    return np.abs(np.asarray(sc[next(k for k in sc if "C2M" in k)], np.float64)), inner or wall, wall


def timed(fn, *a):
    t = time.perf_counter()
    r = fn(*a)
    return r, time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2e4 triangles, 1e5 queries")
    ap.add_argument("--queries", type=int, default=None)
    ap.add_argument("--truth", type=int, default=None, help="brute-force subsample size")
    ap.add_argument("--trimesh", type=int, default=None, help="trimesh subsample size")
    ap.add_argument("--workers", type=int, default=-1, help="threads for ours (-1 all)")
    ap.add_argument("--reps", type=int, default=3,
                    help="alternating timings of ours and Open3D (best of each is reported)")
    ap.add_argument("--numpy-queries", type=int, default=None,
                    help="subsample size for our numpy backend (0: skip)")
    args = ap.parse_args(argv)
    n_side = 101 if args.quick else 317
    nq = args.queries or (100_000 if args.quick else 1_000_000)
    n_truth = args.truth or 200
    n_tm = args.trimesh or (2000 if args.quick else 5000)
    rng = np.random.default_rng(0)
    V, F = height_field(n_side)
    print(f"mesh: {len(V)} vertices, {len(F)} triangles; {nq} queries per set; "
          f"truth on {n_truth}; trimesh on {n_tm}; {os.cpu_count()} cores")

    from scipy.spatial import cKDTree

    from wovenscan.deviation import MeshDistance

    rows = []
    build = {}
    load_start = os.getloadavg()
    idx, build["ours"] = timed(MeshDistance, V, F)
    idx2, build["ours binary"] = timed(lambda: MeshDistance(V, F, bvh_width=2))
    idx2.query(V[:1000] + 0.1, workers=args.workers)
    # first call: loads (or, on a fresh checkout, compiles) the numba kernels
    _, build["ours first call"] = timed(lambda: idx.query(V[:1000] + 0.1, workers=args.workers))
    idx_np, build["ours numpy backend"] = timed(lambda: MeshDistance(V, F, backend="numpy"))
    n_np = nq // 5 if args.numpy_queries is None else args.numpy_queries
    import open3d as o3d

    def o3d_build():
        sc = o3d.t.geometry.RaycastingScene()
        sc.add_triangles(o3d.core.Tensor(V.astype(np.float32)), o3d.core.Tensor(F.astype(np.uint32)))
        sc.compute_distance(o3d.core.Tensor(np.zeros((1, 3), np.float32)))   # builds the BVH
        return sc
    scene, build["open3d"] = timed(o3d_build)
    vtree, build["nearest-vertex"] = timed(cKDTree, V)
    peers = {}
    try:
        import point_cloud_utils as pcu  # optional peer
        peers["point-cloud-utils"] = lambda P: pcu.closest_points_on_mesh(
            P.astype(np.float64), V, F.astype(np.int32))[0]
    except ImportError:
        print("point-cloud-utils not installed: skipped")
    try:
        import igl  # optional peer
        peers["libigl"] = lambda P: np.sqrt(igl.point_mesh_squared_distance(P, V, F.astype(np.int64))[0])
    except ImportError:
        print("libigl not installed: skipped")
    try:
        import pymeshlab  # optional peer

        def _pymeshlab(P):
            ms = pymeshlab.MeshSet()
            ms.add_mesh(pymeshlab.Mesh(vertex_matrix=P.astype(np.float64)))
            ms.add_mesh(pymeshlab.Mesh(vertex_matrix=V, face_matrix=F.astype(np.int32)))
            ms.compute_scalar_by_distance_from_another_mesh_per_vertex(measuremesh=0, refmesh=1, signeddist=False)
            return np.abs(ms.mesh(0).vertex_scalar_array())

        peers["pymeshlab distance_from_another_mesh"] = _pymeshlab
    except ImportError:
        print("pymeshlab not installed: skipped")
    import shutil

    cc_exe = shutil.which("CloudCompare") or shutil.which("cloudcompare")
    if cc_exe is None:
        print("CloudCompare not on PATH: skipped")
    import trimesh
    tm = trimesh.Trimesh(V, F, process=False)

    for kind in ("near", "box"):
        P = queries(V, F, nq, rng, kind)
        sub = rng.choice(nq, n_truth, replace=False)
        truth, t_truth = timed(brute_force, P[sub], V, F)
        print(f"[{kind}] brute-force truth on {n_truth} queries: {t_truth:.1f} s")

        def record(name, dist_sub, seconds, n, note="", cpu=float("nan")):
            err = np.abs(np.asarray(dist_sub, np.float64) - truth)
            rows.append({"queries": kind, "method": name, "n": n, "seconds": seconds,
                         "cpu_seconds": cpu,
                         "queries_per_s": n / seconds, "max_err_mm": float(err.max()),
                         "median_err_mm": float(np.median(err)), "note": note})
            print(f"  {name:28s} {n / seconds:12,.0f} q/s   max err {err.max():.3e} mm   "
                  f"median {np.median(err):.3e} mm  {note}")

        # ours and Open3D timed alternately, best of --reps each: on a shared machine
        # the load changes within a run, and interleaving exposes both to the same load
        qs = o3d.core.Tensor(P.astype(np.float32))
        ws = sorted({1, args.workers}, key=lambda w: (w != -1, w))
        variants = [(f"ours (workers={w})", idx, w, "4-wide") for w in ws] + \
                   [(f"ours binary BVH (workers={w})", idx2, w, "binary") for w in ws]
        best = {v[0]: (np.inf, np.nan) for v in variants}
        best_o3d = (np.inf, np.nan)
        out = {}
        for _ in range(args.reps):
            for name, index, w, _tree in variants:
                c0 = time.process_time()
                out[name], t = timed(lambda: index.query(P, workers=w))
                if t < best[name][0]:
                    best[name] = (t, time.process_time() - c0)
            c0 = time.process_time()
            d_o3d, t = timed(lambda: scene.compute_distance(qs).numpy())
            if t < best_o3d[0]:
                best_o3d = (t, time.process_time() - c0)
        for name, index, w, tree in variants:
            r = out[name]
            record(name, r.distance[sub], best[name][0], nq,
                   f"exact float64, numba {tree} BVH; {r.pairs_tested / nq:.2f} pair tests/query; "
                   f"best of {args.reps}", cpu=best[name][1])
        record("open3d RaycastingScene", d_o3d[sub], best_o3d[0], nq,
               f"float32, all threads; best of {args.reps}", cpu=best_o3d[1])
        if n_np:
            # the numpy backend on a subsample that contains the truth subsample
            nsub = np.concatenate([sub, np.setdiff1d(np.arange(min(nq, n_np)), sub)])[:max(n_np, n_truth)]
            r, t = timed(lambda: idx_np.query(P[nsub], workers=args.workers))
            record(f"ours numpy backend (workers={args.workers})", r.distance[:n_truth], t, len(nsub),
                   f"exact float64, cKDTree; subsample of {len(nsub)}")
        d, t = timed(lambda: vtree.query(P, k=1, workers=-1)[0])
        record("nearest vertex (KD-tree)", d[sub], t, nq, "approximation, never use")
        for name, fn in peers.items():
            d, t = timed(fn, P)
            record(name, d[sub], t, nq, "" if "pymeshlab" in name else "float64")
        if cc_exe:
            cc = cloudcompare_c2m(cc_exe, P, V, F)
            if cc is not None:
                record("CloudCompare -C2M_DIST", cc[0][sub], cc[1], nq,
                       f"float32, its own compute time (octree + distances); the CLI run with binary "
                       f"PLY I/O took {cc[2]:.2f} s")
        # trimesh on a subsample that contains the truth subsample
        tsub = np.concatenate([sub, rng.choice(nq, max(0, n_tm - n_truth), replace=False)])
        (_, d, _), t = timed(trimesh.proximity.closest_point, tm, P[tsub])
        record("trimesh proximity", d[:n_truth], t * 1.0, len(tsub), f"subsample of {len(tsub)}")

    RESULTS.mkdir(parents=True, exist_ok=True)
    stem = "distance_quick" if args.quick else "distance"
    with open(RESULTS / f"{stem}.csv", "w", newline="") as fh:
        wr = csv.DictWriter(fh, fieldnames=list(rows[0]))
        wr.writeheader()
        wr.writerows(rows)
    o3d_rate = {r["queries"]: r["queries_per_s"] for r in rows if r["method"].startswith("open3d")}
    lines = [f"# Point-to-mesh distance: speed and error ({'quick' if args.quick else 'full'} run)", "",
             f"Command: `.venv/bin/python pipelines/bench_distance.py {' '.join(sys.argv[1:] if argv is None else argv)}`  ",
             f"Machine: {platform.machine()}, {os.cpu_count()} cores (shared with other jobs), "
             f"{platform.python_version()}, load average (1/5/15 min) at the start "
             f"{'/'.join(f'{x:.1f}' for x in load_start)}, at the end "
             f"{'/'.join(f'{x:.1f}' for x in os.getloadavg())}  ",
             "Ours and Open3D timed alternately in this run; 'cpu s' is the process CPU time "
             "of the best run (all threads).  ",
             f"Mesh: height field, {len(V)} vertices, {len(F)} triangles. Queries per set: {nq}. "
             f"Errors against a float64 brute force over all triangles on {n_truth} random queries.  ",
             "Index build (s): " + ", ".join(f"{k} {v:.2f}" for k, v in build.items()), "",
             "| queries | method | n | queries/s | × Open3D | cpu s | max error (mm) | median error (mm) | note |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(f"| {r['queries']} | {r['method']} | {r['n']} | {r['queries_per_s']:,.0f} | "
                     f"{r['queries_per_s'] / o3d_rate[r['queries']]:.2f} | "
                     f"{'' if np.isnan(r['cpu_seconds']) else format(r['cpu_seconds'], '.2f')} | "
                     f"{r['max_err_mm']:.2e} | "
                     f"{r['median_err_mm']:.2e} | {r['note']} |")
    (RESULTS / f"{stem}.md").write_text("\n".join(lines) + "\n")
    print(f"-> {RESULTS / (stem + '.md')}")


if __name__ == "__main__":
    main()
