"""Batch throughput: 1 and 2 local worker processes vs a Dask LocalCluster (2 workers).

    .venv/bin/python pipelines/bench_batch.py [--quick] [--copies N] [--analyses A ...]

Copies the bundled sample folders (``data/samples/*``) into a temporary root, then
processes all of them with ``wovenscan.pipeline.batch`` (``force=True``: every stage
recomputed, PNG maps off) under each executor. Prints and saves
(``pipelines/results/batch.md`` / ``batch.csv``) the wall time, throughput, speed-up
over one worker, and the largest difference of any metric from the one-worker run
(the "error" column: every executor must give the same numbers).
"""

from __future__ import annotations

import argparse
import csv
import os
import re
import shutil
import sys
import tempfile
import time
from pathlib import Path

# one thread per worker process in every configuration (incl. the Dask workers, which
# inherit the environment): "1 worker" is then one core, and the speed-up measures the
# executor's process parallelism, not BLAS/OpenMP threads inside a stage
for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS",
           "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from wovenscan.pipeline.executor import LocalPool, batch, estimate_folder, warm_imports  # noqa: E402


def flat_numbers(obj, prefix=""):
    """{path: float} of every number in a nested metrics document."""
    out = {}
    if isinstance(obj, dict):
        for k, v in obj.items():
            out.update(flat_numbers(v, f"{prefix}/{k}"))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            out.update(flat_numbers(v, f"{prefix}[{i}]"))
    elif isinstance(obj, bool):
        pass
    elif isinstance(obj, (int, float)):
        out[prefix] = float(obj)
    return out


def max_difference(ref, other) -> float:
    return worst_difference(ref, other)[0]


_COUNTERS = ("iterations", "seconds", "elapsed", "time", "_s")


def max_relative_difference(ref, other) -> tuple:
    """(largest relative difference, metric path) of the physical metrics (counters and
    timings excluded)."""
    worst, where = 0.0, ""
    for a, b in zip(ref.outcomes, other.outcomes):
        if not (a.ok and b.ok):
            continue
        fa, fb = flat_numbers(a.value["metrics"]["metrics"]), flat_numbers(b.value["metrics"]["metrics"])
        for k in fa.keys() & fb.keys():
            if any(k.endswith(c) or f"/{c}" in k for c in _COUNTERS):
                continue
            x, y = fa[k], fb[k]
            if x != x and y != y:
                continue
            r = abs(x - y) / max(abs(x), abs(y), 1e-12)
            if r > worst:
                worst, where = r, f"{Path(a.item).name}{k}"
    return worst, where


def worst_difference(ref, other) -> tuple:
    """(largest absolute difference, metric path) between two batches' metrics."""
    worst, where = 0.0, ""
    for a, b in zip(ref.outcomes, other.outcomes):
        if a.ok != b.ok:
            return float("inf"), f"{a.item}: ok differs"
        if not a.ok:
            continue
        fa, fb = flat_numbers(a.value["metrics"]["metrics"]), flat_numbers(b.value["metrics"]["metrics"])
        if fa.keys() != fb.keys():
            return float("inf"), f"{a.item}: metric keys differ"
        for k in fa:
            x, y = fa[k], fb[k]
            if x != x and y != y:  # both NaN
                continue
            if abs(x - y) > worst:
                worst, where = abs(x - y), f"{Path(a.item).name}{k}"
    return worst, where


def cpu_task(seed: int) -> float:
    """Control task: ~1 s of single-threaded numpy work (no I/O, no imports)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    a = rng.random((200, 200))
    acc = 0.0
    for _ in range(400):
        acc += float(np.linalg.eigvalsh(a + a.T)[-1])
    return acc


def control_rows(n_tasks: int) -> list[dict]:
    """The executor on a pure CPU-bound task: the scaling the machine allows right now."""
    from wovenscan.pipeline.executor import run_tasks

    rows, ref, ref_vals = [], None, None
    for label, kw in (("control (CPU task), 1 worker", {"workers": 1}),
                      ("control (CPU task), 2 workers", {"workers": 2})):
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        out = run_tasks(cpu_task, list(range(n_tasks)), **kw)
        dt = time.perf_counter() - t0
        vals = [o.value for o in out]
        if ref is None:
            ref, ref_vals = dt, vals
        rows.append({"executor": label, "folders": n_tasks, "failed": sum(not o.ok for o in out),
                     "seconds": round(dt, 2), "folders_per_s": round(n_tasks / dt, 3),
                     "speedup_vs_1": round(ref / dt, 2),
                     "task_s_sum": round(sum(o.seconds for o in out), 1),
                     "loadavg_1min_at_start": round(load, 2),
                     "max_metric_diff_vs_1": max(abs(a - b) for a, b in zip(vals, ref_vals)),
                     "worst_metric": "", "max_rel_diff_physical_vs_1": 0.0, "worst_physical": ""})
        print(f"  {label}: {dt:.1f} s")
    return rows


def make_root(root: Path, samples: list[Path], copies: int, analyses) -> list[Path]:
    out = []
    for c in range(copies):
        for s in samples:
            dst = root / f"{s.name}_{c}"
            shutil.copytree(s, dst, ignore=shutil.ignore_patterns("results", ".wovenscan-cache",
                                                                  ".results*"))
            if analyses:
                toml = dst / "scene.toml"
                text = re.sub(r"^wanted = .*$", "wanted = " + str(list(analyses)).replace("'", '"'),
                              toml.read_text(), flags=re.M)
                toml.write_text(text)
            out.append(dst)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="curvature, damage and force-displacement analyses only (no solver)")
    ap.add_argument("--copies", type=int, default=2)
    ap.add_argument("--analyses", nargs="*", default=None)
    ap.add_argument("--samples", default=str(REPO / "data" / "samples"))
    ap.add_argument("--out", default=str(REPO / "pipelines" / "results"))
    ap.add_argument("--given-order", action="store_true",
                    help="also time 2 cold workers with the folders in the order found")
    ap.add_argument("--control-tasks", type=int, default=8,
                    help="CPU-bound control tasks run through the same executor (0: none)")
    args = ap.parse_args(argv)
    samples = sorted(p for p in Path(args.samples).iterdir() if (p / "scene.toml").is_file())
    if not samples:
        print(f"no sample folders under {args.samples}; run pipelines/make_samples.py")
        return 2
    copies = args.copies
    analyses = args.analyses
    if args.quick and analyses is None:
        analyses = ["curvature", "damage", "force_displacement"]
    rows = []
    load_start = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="bench_batch_") as tmp:
        tmp = Path(tmp)
        folders = make_root(tmp / "root", samples, copies, analyses)
        n = len(folders)
        print(f"{n} scan folders ({', '.join(s.name for s in samples)} x {copies}); "
              f"analyses: {analyses or 'as in scene.toml'}; cores: {os.cpu_count()}")
        results = {}
        loads = {}
        refs = {}
        est = [estimate_folder(f, force=True, pictures=False) for f in folders]
        modules = tuple(sorted({m for e in est for m in e.modules}))
        print("  estimated costs (s): " + ", ".join(f"{f.name} {e.cost:.1f}"
                                                    for f, e in zip(folders, est)))

        def timed(label, ref, **kw):
            loads[label] = os.getloadavg()[0]
            t0 = time.perf_counter()
            results[label] = batch(folders, force=True, pictures=False, **kw)
            results[label].seconds = time.perf_counter() - t0
            refs[label] = ref
            print(f"  {label}: {results[label].seconds:.1f} s")

        # cold: the worker processes start (and import) inside the timed call
        timed("local, 1 worker, cold", "local, 1 worker, cold", workers=1)
        timed("local, 2 workers, cold", "local, 1 worker, cold", workers=2)
        if args.given_order:
            timed("local, 2 workers, cold, given order", "local, 1 worker, cold", workers=2,
                  order="given")
        # warm: workers started and their imports done before the clock starts (as for a
        # running Dask cluster), then the same batch
        for w in (1, 2):
            with LocalPool(w, modules=modules) as pool:
                pool.warm()
                timed(f"local, {w} worker{'s' if w > 1 else ''}, warm", "local, 1 worker, warm",
                      pool=pool)
        try:
            from dask.distributed import Client, LocalCluster

            with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              dashboard_address=None) as cluster:
                with Client(cluster.scheduler_address) as c:
                    c.run(warm_imports, modules)  # warm workers, like the local warm pool
                timed("Dask LocalCluster, 2 workers, warm", "local, 1 worker, warm",
                      scheduler=cluster.scheduler_address)
        except ImportError:
            print("  dask.distributed not installed: LocalCluster path skipped")
        ref = results["local, 1 worker, cold"]
        for label, res in results.items():
            rows.append({"executor": label, "folders": n, "failed": len(res.failed),
                         "seconds": round(res.seconds, 2),
                         "folders_per_s": round(n / res.seconds, 3),
                         "speedup_vs_1": round(results[refs[label]].seconds / res.seconds, 2),
                         "task_s_sum": round(sum(o.seconds for o in res.outcomes), 1),
                         "loadavg_1min_at_start": round(loads[label], 2),
                         "max_metric_diff_vs_1": max_difference(ref, res),
                         "worst_metric": worst_difference(ref, res)[1],
                         "max_rel_diff_physical_vs_1": float(f"{max_relative_difference(ref, res)[0]:.3g}"),
                         "worst_physical": max_relative_difference(ref, res)[1]})
        if args.control_tasks:
            rows += control_rows(args.control_tasks)
        for label, res in results.items():
            for o in res.failed:
                print(f"  FAILED ({label}) {o.item}: {o.error}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    head = list(rows[0])
    md = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    md += ["| " + " | ".join(str(r[k]) for k in head) + " |" for r in rows]
    note = (f"\n{n} folders, analyses {analyses or 'as in scene.toml'}, force=True, no PNG maps; "
            f"machine: {os.cpu_count()} cores (shared). Target: >= 1.8x on 2 workers.\n"
            f"Folders are handed out longest first (estimated cost); one BLAS/OpenMP/numba "
            f"thread per worker. cold: the workers start and import inside the timed call; "
            f"warm: started and imports done before the clock starts (a Dask cluster's start "
            f"is never timed); speedup_vs_1 compares with the 1-worker run of the same kind "
            f"(the Dask row with the warm 1-worker run).\n"
            f"task_s_sum: total wall time of the tasks on their workers (grows when the cores "
            f"are contended); loadavg_1min_at_start: the machine's load before each run "
            f"(a load above the core count means other processes compete for the cores, "
            f"and the speed-up measured is then a lower bound).\n"
            f"max_metric_diff_vs_1: largest absolute difference of any number in the "
            f"metrics from the one-worker run (iteration counts included: Open3D's "
            f"multi-threaded FPFH+RANSAC is not bit-reproducible even when seeded); "
            f"max_rel_diff_physical_vs_1: the largest relative difference of the other "
            f"metrics (counters and timings excluded).\n")
    load_end = os.getloadavg()
    head_line = (f"Load average (1, 5, 15 min) at start {tuple(round(x, 2) for x in load_start)}, "
                 f"at end {tuple(round(x, 2) for x in load_end)}; {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}.\n\n")
    text = "# Batch throughput (pipelines/bench_batch.py)\n\n" + head_line + "\n".join(md) + "\n" + note
    (out / "batch.md").write_text(text)
    with open(out / "batch.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=head)
        w.writeheader()
        w.writerows(rows)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
