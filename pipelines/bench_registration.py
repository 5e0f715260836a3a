"""Registration benchmark: speed and success of global + fine registration, with peers.

Data: the Stanford bunny range scans bun000 + bun045 mapped into the world frame with
their bun.conf poses, subsampled to 5e4 points (real scanner noise, ~55 % of the
surface), registered onto the zipper reconstruction from N random poses (rotations
uniform up to 180 deg, shifts up to 200 mm). Success = rotation error < 0.5 deg and
largest point displacement error < 1 mm (the issue's real-data accuracy target).

Methods (same perturbed scans, same machine, same run):
- ``wovenscan.register``: FPFH+RANSAC x3 + PCA hypotheses, open3d coarse ICP, float64
  Gauss-Newton refinement (prepared reference reused; its one-off preparation time
  is reported separately);
- ``open3d ICP``: point-to-plane ICP alone (Tukey) from the perturbed start, centred;
- ``open3d RANSAC``: one FPFH+RANSAC draw alone (no refinement);
- ``open3d RANSAC+ICP``: the open3d tutorial pipeline (one draw, then point-to-plane ICP);
- ``small_gicp GICP``: small_gicp's GICP alone from the perturbed start (if installed).

Run: ``.venv/bin/python pipelines/bench_registration.py [--quick] [--n N]``.
Writes ``pipelines/results/registration.md`` and ``registration.csv``.
"""

from __future__ import annotations

import argparse
import csv
import platform
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from wovenscan.errors import RegistrationError  # noqa: E402
from wovenscan.io import Scan, read_scan  # noqa: E402
from wovenscan.registration import RegistrationConfig, prepare_reference, register  # noqa: E402
from wovenscan.registration._common import apply, o3d_cloud, rotation_angle, voxel_down  # noqa: E402

sys.path.insert(0, str(REPO / "tests"))
from _registration_helpers import bunny_truth  # noqa: E402  (the tests' ground-truth reader)

BUNNY = REPO.parent / "shared" / "data" / "stanford-bunny"
OK_DEG, OK_MM = 0.5, 1.0


def random_pose(rng):
    from scipy.spatial.transform import Rotation

    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(axis * np.radians(rng.uniform(0, 180))).as_matrix()
    T[:3, 3] = rng.uniform(-200, 200, 3)
    return T


def errors(M, T_true, pts):
    ang = float(np.degrees(rotation_angle(M[:3, :3] @ T_true[:3, :3].T)))
    disp = float(np.max(np.linalg.norm(apply(M, pts) - apply(T_true, pts), axis=1)))
    return ang, disp


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 poses instead of 100")
    ap.add_argument("--n", type=int, default=None, help="number of random poses")
    ap.add_argument("--points", type=int, default=50_000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(REPO / "pipelines" / "results"))
    args = ap.parse_args(argv)
    n = args.n or (10 if args.quick else 100)
    if not BUNNY.is_dir():
        print(f"skip: {BUNNY} is absent")
        return 0
    import open3d as o3d

    reg = o3d.pipelines.registration
    try:
        import small_gicp
    except ImportError:
        small_gicp = None
    import os

    load0 = os.getloadavg()[0]
    rng = np.random.default_rng(args.seed)
    ref_scan = read_scan(BUNNY / "reconstruction" / "bun_zipper.ply", unit="m")
    world = np.vstack([apply(bunny_truth(BUNNY, nm), read_scan(BUNNY / "scans" / nm, unit="m").points)
                       for nm in ("bun000.ply", "bun045.ply")])
    world = world[rng.permutation(len(world))[: args.points]]

    t = time.perf_counter()
    cfg = RegistrationConfig()
    prep = prepare_reference(ref_scan, cfg)
    t_prep = time.perf_counter() - t
    voxel, cvox = prep.voxel, prep.coarse_voxel
    # peers get the same centred reference cloud with exact normals (fair: float64, centred)
    ref_c = prep.fine
    tgt_fine = o3d_cloud(ref_c, prep.fine_normals)
    tgt_coarse = o3d_cloud(prep.coarse, prep.coarse_normals)
    tgt_fpfh = prep.coarse_fpfh
    if small_gicp is not None:
        sg_target, sg_tree = small_gicp.preprocess_points(ref_c, downsampling_resolution=voxel)

    rows = {k: [] for k in ("wovenscan.register", "open3d ICP (pt-to-plane)", "open3d FPFH+RANSAC",
                            "open3d RANSAC+ICP", "small_gicp GICP")}
    if small_gicp is None:
        rows.pop("small_gicp GICP")
    for i in range(n):
        P = random_pose(rng)
        scan = apply(P, world)
        T_true = np.linalg.inv(P)  # scan -> world (reference frame)
        # ours
        t = time.perf_counter()
        try:
            res = register(Scan(points=scan), prep, cfg)
            M = res.matrix
        except RegistrationError:
            M = np.full((4, 4), np.nan)
        dt = time.perf_counter() - t
        e = errors(M, T_true, world) if np.isfinite(M).all() else (np.inf, np.inf)
        rows["wovenscan.register"].append((dt, *e))
        # peers work in the reference's centred frame; the scan is centred on its own centroid
        c_s = scan.mean(0)
        Cs = np.eye(4)
        Cs[:3, 3] = -c_s
        Cr = np.eye(4)
        Cr[:3, 3] = prep.centre
        # open3d ICP alone from the perturbed start (identity in the centred frames)
        t = time.perf_counter()
        src, _ = voxel_down(scan - c_s, None, voxel)
        src_pc = o3d_cloud(src)
        T = np.eye(4)
        for dist in (3 * cvox, 3 * voxel):
            est = reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=dist))
            T = np.asarray(reg.registration_icp(src_pc, tgt_fine, dist, T, est,
                                                reg.ICPConvergenceCriteria(1e-7, 1e-7, 30)).transformation)
        dt = time.perf_counter() - t
        rows["open3d ICP (pt-to-plane)"].append((dt, *errors(Cr @ T @ Cs, T_true, world)))
        # open3d FPFH + RANSAC alone (one draw), then + ICP
        t = time.perf_counter()
        sc, _ = voxel_down(scan - c_s, None, cvox)
        spc = o3d_cloud(sc)
        spc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * cvox, max_nn=30))
        sf = reg.compute_fpfh_feature(spc, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * cvox, max_nn=100))
        o3d.utility.random.seed(i)
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            rr = reg.registration_ransac_based_on_feature_matching(
                spc, tgt_coarse, sf, tgt_fpfh, True, 1.5 * cvox, reg.TransformationEstimationPointToPoint(False), 3,
                [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * cvox)],
                reg.RANSACConvergenceCriteria(100000, 0.999))
        T = np.asarray(rr.transformation)
        dt_r = time.perf_counter() - t
        rows["open3d FPFH+RANSAC"].append((dt_r, *errors(Cr @ T @ Cs, T_true, world)))
        t = time.perf_counter()
        for dist in (1.5 * cvox, 3 * voxel):
            est = reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=dist))
            T = np.asarray(reg.registration_icp(src_pc, tgt_fine, dist, T, est,
                                                reg.ICPConvergenceCriteria(1e-7, 1e-7, 30)).transformation)
        dt_i = time.perf_counter() - t
        rows["open3d RANSAC+ICP"].append((dt_r + dt_i, *errors(Cr @ T @ Cs, T_true, world)))
        if small_gicp is not None:
            t = time.perf_counter()
            r = small_gicp.align(sg_target, small_gicp.preprocess_points(scan - c_s, downsampling_resolution=voxel)[0],
                                 sg_tree, init_T_target_source=np.eye(4), registration_type="GICP",
                                 max_correspondence_distance=3 * cvox)
            dt = time.perf_counter() - t
            rows["small_gicp GICP"].append((dt, *errors(Cr @ np.asarray(r.T_target_source) @ Cs, T_true, world)))
        if (i + 1) % 10 == 0:
            ok = np.mean([(a < OK_DEG and d < OK_MM) for _, a, d in rows["wovenscan.register"]])
            print(f"  {i + 1}/{n} poses, ours success so far {ok:.0%}", flush=True)

    table = []
    for name, r in rows.items():
        a = np.array(r, dtype=float)
        ok = (a[:, 1] < OK_DEG) & (a[:, 2] < OK_MM)
        succ = a[ok] if ok.any() else a[:0]
        table.append({
            "method": name, "poses": len(a), "success_pct": 100.0 * ok.mean(),
            "time_median_s": float(np.median(a[:, 0])), "time_p90_s": float(np.percentile(a[:, 0], 90)),
            "rot_err_median_deg": float(np.median(a[:, 1])),
            "disp_err_median_mm": float(np.median(a[:, 2])),
            "rot_err_success_max_deg": float(succ[:, 1].max()) if len(succ) else float("nan"),
            "disp_err_success_max_mm": float(succ[:, 2].max()) if len(succ) else float("nan"),
        })
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    hdr = ["method", "poses", "success %", "time median (s)", "time p90 (s)", "rot err median (deg)",
           "disp err median (mm)", "rot err max, successes (deg)", "disp err max, successes (mm)"]
    keys = ["method", "poses", "success_pct", "time_median_s", "time_p90_s", "rot_err_median_deg",
            "disp_err_median_mm", "rot_err_success_max_deg", "disp_err_success_max_mm"]

    def fmt(v):
        return f"{v:.3g}" if isinstance(v, float) else str(v)

    lines = [
        "# Registration benchmark",
        "",
        f"`{' '.join(['pipelines/bench_registration.py', *(argv if argv is not None else sys.argv[1:])])}` — "
        f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}, {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} CPUs (shared; 1-min load average {load0:.1f} at start, "
        f"{os.getloadavg()[0]:.1f} at end), open3d {o3d.__version__}"
        + (f", small_gicp {getattr(small_gicp, '__version__', 'installed')}" if small_gicp else ", small_gicp absent"),
        "",
        f"Scan: bun000+bun045 in the world frame, {len(world)} points (real Cyberware noise), from {n} random "
        f"poses (rotation uniform 0-180 deg about a random axis, shift up to 200 mm); reference: bun_zipper "
        f"mesh ({ref_scan.n_points} vertices). Success = rotation error < {OK_DEG} deg and max point "
        f"displacement error < {OK_MM} mm. Reference preparation (once, reused): {t_prep:.2f} s. "
        f"Fine voxel {voxel:.3g} mm, coarse voxel {cvox:.3g} mm for every method.",
        "",
        "| " + " | ".join(hdr) + " |",
        "|" + "---|" * len(hdr),
    ]
    for row in table:
        lines.append("| " + " | ".join(fmt(row[k]) for k in keys) + " |")
    lines += ["", "Local methods (ICP, GICP) start from the perturbed pose after centring both clouds, so "
              "their success rate measures the basin of convergence, not a global search."]
    (out / "registration.md").write_text("\n".join(lines) + "\n")
    with open(out / "registration.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(table)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
