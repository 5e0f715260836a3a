"""Cold and warm start of ``wovenscan process`` on the demo scene.

    .venv/bin/python pipelines/bench_coldstart.py [--scene data/samples/bi3_woven] [--repeat N]

Each row is a fresh Python process running ``wovenscan process`` on a copy of the scene
(its own stage cache), timed from outside (wall clock, and the child's CPU time):

- ``cold``: an empty numba kernel cache (``NUMBA_CACHE_DIR`` a new folder) and an
  empty stage cache: the first run after install, kernels compiled;
- ``warm --force``: the same kernel cache, now filled; every stage recomputed;
- ``no-op``: nothing changed: every stage reused.

Prints and saves ``pipelines/results/coldstart.md`` / ``coldstart.csv`` with the
machine's load average before and after each run (the time of a shared machine varies
with it; the CPU time less so).
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _run(folder: Path, env: dict, *extra) -> tuple[float, float, str]:
    cmd = [sys.executable, "-m", "wovenscan", "process", str(folder), "--no-progress", *extra]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, r.stderr


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scene", default=str(REPO / "data" / "samples" / "bi3_woven"))
    ap.add_argument("--repeat", type=int, default=1, help="cold/warm/no-op rounds (default 1)")
    a = ap.parse_args(argv)
    rows = []
    load = os.getloadavg()[0]
    started = time.strftime("%Y-%m-%d %H:%M")
    for k in range(a.repeat):
        with tempfile.TemporaryDirectory(prefix="wovenscan-coldstart-") as tmp:
            tmp = Path(tmp)
            folder = tmp / Path(a.scene).name
            shutil.copytree(a.scene, folder, ignore=shutil.ignore_patterns("results", ".wovenscan-cache"))
            env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp / "numba-cache"),
                       PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
            for label, extra in (("cold (empty kernel and stage caches)", ()),
                                 ("warm --force (kernels cached, every stage recomputed)", ("--force",)),
                                 ("no-op (every stage reused)", ())):
                load0 = os.getloadavg()[0]
                wall, cpu, err = _run(folder, env, *extra)
                noted = "compiling" in err
                rows.append({"round": k + 1, "run": label, "wall_s": round(wall, 2),
                             "cpu_s": round(cpu, 2), "compile_notice": noted,
                             "load_before": round(load0, 1), "load_after": round(os.getloadavg()[0], 1)})
                print(f"{label:55s} wall {wall:7.2f} s  CPU {cpu:7.2f} s  notice: {noted}  "
                      f"load {load0:.1f} -> {os.getloadavg()[0]:.1f}", flush=True)
    out = REPO / "pipelines" / "results"
    with open(out / "coldstart.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [f"# Cold and warm start of `wovenscan process {Path(a.scene).name}`", "",
             f"`{' '.join(['python', 'pipelines/bench_coldstart.py'] + (argv or sys.argv[1:]))}`; "
             f"{started}, {os.cpu_count()} cores, load average at start "
             f"{load:.1f}. Wall clock of a fresh process each, and its CPU time.", "",
             "| round | run | wall (s) | CPU (s) | compile notice printed | load average before → after |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {r['round']} | {r['run']} | {r['wall_s']:.2f} | {r['cpu_s']:.2f} | "
              f"{'yes' if r['compile_notice'] else 'no'} | {r['load_before']} → {r['load_after']} |"
              for r in rows]
    (out / "coldstart.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
