"""Generate the bundled sample scan folders under ``data/samples/`` (seeded, reproducible).

    .venv/bin/python pipelines/make_samples.py [--out data/samples] [--points 20000]

Each folder holds a ``scene.toml``, three scans of one prototype (initial, loaded at
Δ = 10 mm, after unloading) as binary PLY (float32, ~2e4 points each), their ground
truth (``truth/<scan>.json``: the true surface's source, the pose T_scan_from_true, the
noise σ, and for the unloaded state the damage that was imposed) and a test machine's
force–displacement CSV.

The shapes are simulated: the rest shape from the bundled solver
(:func:`wovenscan.solver.rest_shape` on :func:`wovenscan.geometry.corner_mesh`) where the
solver is available, else the geometry module's isometric embedding; the scans come from
the scanner simulator (:func:`wovenscan.scanner.simulate_scan`) where available, else
from seeded area-uniform sampling with Gaussian noise and a random rigid pose. The
loaded state is the rest shape under a prescribed smooth axial compression (not a
mechanics solve); the unloaded woven corner recovers its rest shape, the continuous one
keeps a plastic crease (a Gaussian ridge of known amplitude, width and length).

The force–displacement record (:func:`fd_curve`) starts from the sample's own simulated
model: its initial slope is the linear K_0 of the simulated rest shape
(:func:`wovenscan.solver.linear_stiffness` with its default axial load model: uniform
contact pressure on a disc of 0.1 L̄ about the centre, the n outer corner patches
clamped; mesh h = 5 mm), so the report's simulated/measured K_0 ratio compares
the pipeline's model (at its adaptive h) with the model the record came from. Beyond
the linear range (Δ > 10 mm) the curve is a documented phenomenological model, not a
simulation: softening, densification, a hysteresis loop on unloading and the permanent
set (woven recovers fully; continuous buckles at 20 mm and keeps a 20 mm set, as in the
paper's Fig. 2c), plus seeded Gaussian force noise of σ = 0.3 % of the peak force. The
truth file (``truth/force_displacement.json``) records K_0, σ, the set and the model.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from wovenscan.files import to_json, write_text_atomic  # noqa: E402
from wovenscan.io import Scan, write_scan  # noqa: E402
from wovenscan.primitives import vertex_normals  # noqa: E402
from wovenscan.pipeline.codehash import stage_code_hash  # noqa: E402

#: (folder, n, woven, seed)
SAMPLES = [("bi3_woven", 3, True, 3), ("bi3_continuous", 3, False, 31),
           ("bi2_woven", 2, True, 2), ("bi5_woven", 5, True, 5)]
DELTA = 10.0  # mm, loaded state
#: hash of the solver source the shapes and K_0 come from (the samples change with it)
SOLVER_CODE = stage_code_hash("wovenscan.solver.corner_analysis:rest_shape")
H_MESH = 5.0  # mm, solver mesh of the ground-truth shape


def rest_shape(n: int, woven: bool, seed: int):
    """(vertices, faces, lbar, source, k0 or None) of the simulated rest shape."""
    from wovenscan.geometry import corner_mesh

    sheet = corner_mesh(n, h=H_MESH, woven=woven, seed=seed)
    try:
        from wovenscan import solver

        if not hasattr(solver, "rest_shape"):
            raise ImportError("wovenscan.solver.rest_shape not available yet")
        res = solver.rest_shape(sheet, seed=seed)
        k0 = None
        try:
            k0 = float(solver.linear_stiffness(res.sheet, load="axial", rest=res).k0)
        except Exception as exc:  # noqa: BLE001 - K_0 is optional for the samples
            print(f"  (no simulated K_0: {type(exc).__name__}: {exc})")
        return res.sheet.vertices, res.sheet.faces, float(res.sheet.lbar), "solver.rest_shape", k0
    except ImportError:
        return sheet.vertices, sheet.faces, float(sheet.lbar), "geometry.corner_mesh embedding", None


def compress(vertices: np.ndarray, delta: float) -> np.ndarray:
    """Prescribed smooth axial compression by ``delta`` along the axis of the corner.

    The axis is the principal direction of least variance; heights are scaled so the
    extent along it shrinks by ``delta``, and points bulge outwards radially by a
    parabolic profile (zero at the top and bottom) to mimic buckling.
    """
    c = vertices.mean(0)
    X = vertices - c
    _, _, Vt = np.linalg.svd(X, full_matrices=False)
    axis = Vt[2]
    z = X @ axis
    lo, hi = z.min(), z.max()
    H = hi - lo
    s = (H - delta) / H
    t = (z - lo) / H
    radial = X - np.outer(z, axis)
    bulge = 1.0 + 0.15 * (delta / H) * 4 * t * (1 - t)
    return c + radial * bulge[:, None] + np.outer(lo + (z - lo) * s, axis)


def subdivide(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Midpoint subdivision (each triangle into four); the surface is unchanged."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    e = np.sort(e, axis=1)
    uniq, inv = np.unique(e, axis=0, return_inverse=True)
    mid = 0.5 * (vertices[uniq[:, 0]] + vertices[uniq[:, 1]])
    m = len(faces)
    idx = len(vertices) + inv.reshape(3, m).T  # midpoints of edges 01, 12, 20
    a, b, c = faces.T
    ab, bc, ca = idx.T
    new = np.concatenate([np.column_stack([a, ab, ca]), np.column_stack([ab, b, bc]),
                          np.column_stack([ca, bc, c]), np.column_stack([ab, bc, ca])])
    return np.vstack([vertices, mid]), new


def crease(vertices: np.ndarray, faces: np.ndarray, *, amplitude: float, width: float,
           length: float, seed: int) -> tuple:
    """The shape with a plastic crease: a Gaussian ridge along a line on one patch.

    The ridge (displacement ``amplitude * exp(-(d/width)^2)`` along the normal, ``d`` the
    distance to the line, tapered beyond ``length/2`` along it) mimics the permanent
    buckle a continuous corner keeps after overload. The mesh is subdivided once first
    so the ridge is resolved.
    """
    V, F = subdivide(vertices, faces)
    rng = np.random.default_rng(seed)
    c = V.mean(0)
    r = np.linalg.norm(V - c, axis=1)
    centre = int(rng.choice(np.flatnonzero((r > np.percentile(r, 40)) & (r < np.percentile(r, 60)))))
    N = vertex_normals(V, F)
    radial = V[centre] - c
    u = np.cross(N[centre], radial)
    u /= np.linalg.norm(u)
    X = V - V[centre]
    along = X @ u
    across = np.linalg.norm(X - np.outer(along, u), axis=1)
    w = np.exp(-(across / width) ** 2) * np.exp(-(np.abs(along) / (0.5 * length)) ** 6)
    return V + amplitude * w[:, None] * N, F, centre


def random_pose(rng) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = rng.uniform(-50, 50, 3)
    return T


def scan_of(vertices, faces, *, n_points: int, noise: float, seed: int) -> tuple[Scan, dict]:
    """A simulated scan of the surface and its ground truth."""
    try:
        from wovenscan.scanner import ScannerConfig, simulate_scan  # type: ignore  # noqa: F401

        cfg = ScannerConfig(n_points=n_points, noise=noise, seed=seed)
        sim = simulate_scan(vertices, faces, cfg)
        truth = {"simulator": "wovenscan.scanner.simulate_scan",
                 "T_scan_from_true": np.asarray(sim.truth.matrix).tolist(),
                 "noise_sigma_mm": float(sim.truth.noise_sigma),
                 "noise_model": str(sim.truth.noise_model),
                 "scanner": {"n_views": cfg.n_views, "elevation_deg": cfg.elevation_deg,
                             "n_points": n_points, "seed": seed}}
        return Scan(points=sim.scan.points), truth
    except ImportError:
        pass
    rng = np.random.default_rng(seed)
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    tri = rng.choice(len(faces), size=n_points, p=area / area.sum())
    u, v = rng.random(n_points), rng.random(n_points)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    pts = a[tri] + u[:, None] * (b[tri] - a[tri]) + v[:, None] * (c[tri] - a[tri])
    n = np.cross(b - a, c - a)[tri]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    pts = pts + rng.normal(0.0, noise, n_points)[:, None] * n
    T = random_pose(rng)
    pts = pts @ T[:3, :3].T + T[:3, 3]
    truth = {"simulator": "area-uniform sampling + normal noise + rigid pose (make_samples.py)",
             "T_scan_from_true": T.tolist(), "noise_sigma_mm": noise}
    return Scan(points=pts), truth


#: force noise of the synthetic test record, relative to its peak force
FD_NOISE_REL = 0.003
#: the linear range of the record (mm): F = K_0 Δ exactly up to here (before noise)
FD_LINEAR = 10.0


def fd_curve(k0: float, woven: bool, seed: int, *, cycles: int) -> tuple[np.ndarray, dict]:
    """Synthetic test record (Fig. 2c-like) with initial slope ``k0`` (N/mm).

    Loading: ``F = k0 Δ`` up to ``FD_LINEAR``; then softer (woven: slope 0.35 k0;
    continuous: 0.6 k0, buckling at 20 mm with a falling branch of slope -0.4 k0);
    densification ``c k0 (Δ - 30)²`` after 30 mm (c = 0.08 woven, 0.12 continuous), to
    Δ = 40 mm. Unloading: woven ``F_up(Δ) (0.55 + 0.45 (Δ/40)²)`` (a hysteresis loop,
    back to zero force at Δ = 0: no set); continuous a linear spring-back from the peak
    to zero force at Δ = 20 mm (the permanent set), then zero force. Repeated cycles:
    woven identical; continuous at 0.98 of the force. Noise: Gaussian, σ =
    ``FD_NOISE_REL`` × peak force, seeded.

    Returns
    -------
    record : (m, 3) float64
        Columns time (s), displacement (mm), force (N).
    truth : dict
        ``noise_sigma_N``, ``peak_force_N`` (noise-free), ``permanent_set_mm``,
        ``linear_range_mm``, ``unloading_slope_at_set`` (N/mm: slope of the unloading
        branch where it reaches zero force).
    """
    rng = np.random.default_rng(seed)
    up = np.linspace(0.0, 40.0, 401)
    L = FD_LINEAR
    if woven:  # linear to 10 mm, then softer but monotonic, densification after 30 mm
        f_up = np.where(up <= L, k0 * up, k0 * L + 0.35 * k0 * (up - L))
        f_up = f_up + np.where(up > 30, 0.08 * k0 * (up - 30) ** 2, 0.0)
        down = up[::-1]
        f_down = np.interp(down, up, f_up) * (0.55 + 0.45 * (down / 40.0) ** 2)
        set_mm, slope_set = 0.0, 0.55 * k0
    else:  # linear, global buckling at 20 mm (force drops), densification, 20 mm set
        f_up = np.where(up <= L, k0 * up, k0 * L + 0.6 * k0 * (up - L))
        f_up = np.where(up > 20, k0 * 16 - 0.4 * k0 * (up - 20), f_up)
        f_up = f_up + np.where(up > 30, 0.12 * k0 * (up - 30) ** 2, 0.0)
        down = up[::-1]
        f_down = np.clip(f_up[-1] * (down - 20.0) / 20.0, 0.0, None)  # elastic springback
        set_mm, slope_set = 20.0, f_up[-1] / 20.0
    one_d = np.concatenate([up, down[1:]])
    one_f = np.concatenate([f_up, f_down[1:]])
    d = np.concatenate([one_d] + [one_d[1:]] * (cycles - 1))
    f = np.concatenate([one_f] + [one_f[1:] * (0.98 if not woven else 1.0)] * (cycles - 1))
    sigma = FD_NOISE_REL * float(f.max())
    f = f + rng.normal(0.0, sigma, f.shape)
    t = np.arange(len(d)) * 0.1
    return np.column_stack([t, d, f]), {"noise_sigma_N": sigma, "peak_force_N": float(one_f.max()),
                                        "permanent_set_mm": set_mm, "linear_range_mm": L,
                                        "unloading_slope_at_set": float(slope_set)}


SCENE = """# bundled sample scene, generated by pipelines/make_samples.py (seed {seed})
name = "{name}"
description = "{desc}"

[prototype]
corner = "Bi{n}"
woven = {woven}

[[scans]]
name = "initial"
file = "initial.ply"
state = "initial"
unit = "mm"

[[scans]]
name = "loaded"
file = "loaded_10mm.ply"
state = "loaded"
displacement = 10.0
unit = "mm"

[[scans]]
name = "unloaded"
file = "unloaded.ply"
state = "unloaded"
unit = "mm"

[force_displacement]
file = "force_displacement.csv"
displacement_column = "Displacement (mm)"
force_column = "Force (N)"
displacement_unit = "mm"
force_unit = "N"

[analyses]
wanted = {wanted}
{extra}"""

#: per-sample [analyses] options (none: every sample uses the adaptive solver mesh; the
#: Bi5's finer level starts from the coarse level's shape, so it stays within a minute)
EXTRA_OPTIONS: dict = {}


def make_sample(out: Path, name: str, n: int, woven: bool, seed: int, *, n_points: int,
                wanted: list) -> dict:
    folder = out / name
    if folder.exists():
        shutil.rmtree(folder)
    (folder / "truth").mkdir(parents=True)
    V, F, lbar, source, k0 = rest_shape(n, woven, seed)
    # quantise to 1e-6 mm: the solver's last-bit round-off (threaded sparse LU) must not
    # change which rays the scanner simulator keeps, so the files are byte-reproducible
    V = np.round(V, 6)
    k0 = float(f"{k0:.9g}") if k0 else k0
    noise = 0.05
    shapes = {"initial": V, "loaded": compress(V, DELTA), "unloaded": V.copy()}
    imposed = {"damage": "none (woven corner recovers its rest shape)"}
    meshes = {k: (v, F) for k, v in shapes.items()}
    if not woven:
        Vc, Fc, centre = crease(V, F, amplitude=2.0, width=3.0, length=50.0, seed=seed)
        meshes["unloaded"] = (Vc, Fc)
        imposed = {"damage": "plastic crease: Gaussian ridge along a line on one patch",
                   "amplitude_mm": 2.0, "width_mm": 3.0, "length_mm": 50.0,
                   "centre": Vc[centre].tolist()}
    files = {"initial": "initial.ply", "loaded": "loaded_10mm.ply", "unloaded": "unloaded.ply"}
    for i, (state, (verts, faces)) in enumerate(meshes.items()):
        scan, truth = scan_of(verts, faces, n_points=n_points, noise=noise, seed=seed * 10 + i)
        write_scan(scan, folder / files[state], precision="float")
        truth.update({"state": state, "shape_source": source, "lbar_mm": lbar,
                      "n_points": scan.n_points, "mesh_h_mm": H_MESH,
                      "solver_code_sha256": SOLVER_CODE})
        if state == "loaded":
            truth["displacement_mm"] = DELTA
            truth["deformation"] = "prescribed smooth axial compression (make_samples.compress)"
        if state == "unloaded":
            truth.update(imposed)
        write_text_atomic(folder / "truth" / f"{state}.json", to_json(truth))
    np.savez_compressed(folder / "truth" / "rest_shape.npz", vertices=V.astype(np.float32),
                        faces=F.astype(np.int32))
    # the record's initial slope is the sample's own simulated K_0 (see the docstring)
    if not k0:
        raise SystemExit(f"{name}: no simulated K_0 (solver unavailable); cannot make the "
                         f"force-displacement record")
    cycles = 2 if woven else 1
    rec, fd_truth = fd_curve(k0, woven, seed, cycles=cycles)
    lines = ["Time (s),Displacement (mm),Force (N)"] + [f"{a:.1f},{b:.4f},{c:.4f}" for a, b, c in rec]
    write_text_atomic(folder / "force_displacement.csv", "\n".join(lines) + "\n")
    write_text_atomic(folder / "truth" / "force_displacement.json", to_json(
        {"k0_N_per_mm": k0,
         "k0_source": f"simulated: solver.linear_stiffness(load='axial', default load_model 'disc') of the rest shape "
                      f"(corner_mesh h={H_MESH:g} mm, seed {seed})",
         "noise_sigma_N": float(f"{fd_truth['noise_sigma_N']:.9g}"),
         "noise_model": f"Gaussian force noise, sigma = {FD_NOISE_REL:g} x peak force, "
                        f"seed {seed}",
         "peak_force_N": float(f"{fd_truth['peak_force_N']:.9g}"),
         "linear_range_mm": FD_LINEAR,
         "permanent_set_mm": fd_truth["permanent_set_mm"], "cycles": cycles,
         "unloading_slope_at_set_N_per_mm": float(f"{fd_truth['unloading_slope_at_set']:.9g}"),
         "solver_code_sha256": SOLVER_CODE,
         "model": "make_samples.fd_curve: F = K_0 * displacement up to the linear range, "
                  "then a phenomenological softening/buckling, densification, hysteresis "
                  "and permanent-set model (not simulated)"}))
    desc = (f"Bi{n} {'woven' if woven else 'continuous'} corner: simulated shape ({source}), "
            f"simulated scans, synthetic force-displacement record")
    write_text_atomic(folder / "scene.toml", SCENE.format(
        seed=seed, name=name, desc=desc, n=n, woven="true" if woven else "false",
        wanted=json.dumps(wanted), extra=EXTRA_OPTIONS.get(name, "")))
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    return {"name": name, "source": source, "bytes": size, "k0": k0}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "data" / "samples"))
    ap.add_argument("--points", type=int, default=20000)
    ap.add_argument("--only", nargs="*", default=None, help="sample names to (re)generate")
    ap.add_argument("--analyses", nargs="*", default=None,
                    help="analyses written into scene.toml (default: every analysis)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wanted = args.analyses or ["validation", "curvature", "damage", "stiffness",
                               "force_displacement"]
    total = 0
    for name, n, woven, seed in SAMPLES:
        if args.only and name not in args.only:
            continue
        info = make_sample(out, name, n, woven, seed, n_points=args.points, wanted=wanted)
        total += info["bytes"]
        print(f"{name:16s} {info['bytes'] / 1e6:6.2f} MB  shape: {info['source']}")
    print(f"total {total / 1e6:.2f} MB in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
