"""Scan I/O benchmark: our readers against trimesh and open3d on the same files.

For each file: best-of-N read time and the largest coordinate difference from our result
(peers' arrays converted to mm the same way), plus the face count each reader returns.
Files: the real Stanford scans (ascii PLY) and binary PLY / STL / OBJ copies of the zipper
bunny written by wovenscan into a temporary folder (never into the repository).

    .venv/bin/python pipelines/bench_io.py [--quick]

Writes pipelines/results/bench_io.md and .csv.
"""

from __future__ import annotations

import argparse
import csv
import os
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from wovenscan.io import read_scan, write_scan  # noqa: E402

DATA = Path(os.environ.get("WOVENSCAN_SHARED_DATA", REPO.parent / "shared" / "data")) / "stanford-bunny"


def _best(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def _ours(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = read_scan(path, unit="m" if "stanford" in str(path) else "mm")
    return s.points, s.n_faces


def _trimesh(path, scale):
    import trimesh

    m = trimesh.load(path, process=False)
    faces = len(m.faces) if hasattr(m, "faces") else 0
    return np.asarray(m.vertices, np.float64) * scale, faces


def _open3d(path, scale, mesh):
    import open3d as o3d

    if mesh:
        m = o3d.io.read_triangle_mesh(str(path))
        return np.asarray(m.vertices, np.float64) * scale, len(m.triangles)
    c = o3d.io.read_point_cloud(str(path))
    return np.asarray(c.points, np.float64) * scale, 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    args = ap.parse_args(argv)
    if not DATA.is_dir():
        print(f"skipped: {DATA} is absent (the Stanford bunny scans are needed)")
        return 0
    repeat = 2 if args.quick else 5
    tmp = Path(tempfile.mkdtemp(prefix="bench_io_"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        zipper = read_scan(DATA / "reconstruction" / "bun_zipper.ply", unit="m")
    files = [(DATA / "scans" / "bun000.ply", 1000.0, False, "ascii PLY point cloud (real scan)"),
             (DATA / "reconstruction" / "bun_zipper.ply", 1000.0, True, "ascii PLY mesh (real)")]
    for name, opts, desc in [("zipper_bin.ply", {}, "binary PLY float64 mesh"),
                             ("zipper_f32.ply", {"precision": "float"}, "binary PLY float32 mesh"),
                             ("zipper.stl", {}, "binary STL mesh"),
                             ("zipper.obj", {}, "OBJ mesh")]:
        files.append((write_scan(zipper, tmp / name, **opts), 1.0, True, desc))
    rows = []
    for path, scale, mesh, desc in files:
        t_ours, (p_ours, f_ours) = _best(lambda: _ours(path), repeat)
        for peer, fn in (("wovenscan", None), ("trimesh", lambda: _trimesh(path, scale)),
                         ("open3d", lambda: _open3d(path, scale, mesh))):
            if fn is None:
                t, pts, nf = t_ours, p_ours, f_ours
            else:
                try:
                    t, (pts, nf) = _best(fn, repeat)
                except Exception as exc:  # noqa: BLE001 - a peer failing is a result
                    rows.append([path.name, desc, peer, "", "", "", f"failed: {type(exc).__name__}"])
                    continue
            if pts.shape == p_ours.shape and path.suffix != ".stl":
                err = float(np.abs(pts - p_ours).max())
            elif path.suffix == ".stl":  # STL vertex order differs: compare sorted coordinates
                err = float(np.abs(np.sort(pts, 0) - np.sort(p_ours, 0)).max()) if len(pts) == len(p_ours) else np.nan
            else:
                err = np.nan
            rows.append([path.name, desc, peer, f"{t * 1000:.1f}", str(len(pts)), str(nf),
                         f"{err:.3g}" if np.isfinite(err) else f"n/a ({len(pts)} pts)"])
    out = REPO / "pipelines" / "results"
    out.mkdir(parents=True, exist_ok=True)
    head = ["file", "kind", "reader", "read ms (best of %d)" % repeat, "points", "faces",
            "max |Δ| vs wovenscan (mm)"]
    with open(out / "bench_io.csv", "w", newline="") as fh:
        csv.writer(fh).writerows([head] + rows)
    md = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    md += ["| " + " | ".join(r) + " |" for r in rows]
    text = "\n".join(md) + "\n"
    (out / "bench_io.md").write_text("# Scan I/O: read time and agreement\n\n"
                                     "`.venv/bin/python pipelines/bench_io.py" + (" --quick" if args.quick else "")
                                     + "`\n\n" + text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
