"""Generate the bundled sample scan folders under ``data/samples/`` (seeded, reproducible).

    .venv/bin/python pipelines/make_samples.py [--out data/samples] [--points 20000]

Each folder holds a ``scene.toml``, three scans of one prototype (initial, loaded at
Δ = 10 mm, after unloading) as binary PLY (float32, ~2e4 points each), their ground
truth (``truth/<scan>.json``: the true surface's source, the pose T_scan_from_true, the
noise σ, and for the unloaded state the damage that was imposed) and a test machine's
force–displacement CSV.

Everything is simulated, and every scene says so (its description, ``truth/`` beside the
scans; the report flags synthetic data). The shapes come from the bundled solver's
simulation of the lab test (issue 15; with ``--test-table`` each scene carries the manifest's ``[test]``
table, so the pipeline reruns the same path and validates the loaded scan against it): the rest shape
(:func:`wovenscan.solver.rest_shape` on :func:`wovenscan.geometry.corner_mesh`, h = 5 mm),
then the load-unload path of :func:`wovenscan.solver.compression.compression_path` -- clamp
jaws at the corner's vertices, rigid plates with unilateral contact, displacement control of
the top plate 0 -> ``TO_MM`` -> 0, elastic-plastic bending (:mod:`wovenscan.solver.plasticity`,
yield at κ_y = 2σ_y/(E h)). The scans are the scanner simulator's
(:func:`wovenscan.scanner.simulate_scan`) of the initial (rest) shape, of the simulated
shape at Δ = ``DELTA`` on the loading branch, and of the simulated shape after unloading
(its damage is what the plastic law left, nothing imposed by hand).

The force–displacement record (:func:`fd_record`) is the simulated path (plate force
against plate displacement) resampled at a test machine's 0.1 mm spacing, plus seeded
Gaussian force noise of σ = ``FD_NOISE_REL`` × the peak force. Its truth file
(``truth/force_displacement.json``) records the noise-free record's K_0 (least-squares
slope over Δ ≤ 10 mm), σ, the permanent set (where the noise-free unloading force first
reaches zero) and how the record was made.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from wovenscan.files import to_json, write_text_atomic  # noqa: E402
from wovenscan.io import Scan, write_scan  # noqa: E402
from wovenscan.io.manifest import Material, Ribbons  # noqa: E402
from wovenscan.pipeline.codehash import stage_code_hash  # noqa: E402

#: (folder, n, woven, seed)
SAMPLES = [("bi3_woven", 3, True, 3), ("bi3_continuous", 3, False, 31),
           ("bi2_woven", 2, True, 2), ("bi5_woven", 5, True, 5)]
DELTA = 10.0  # mm, loaded state
#: mm, the path's largest plate displacement (the paper's corners buckle near 20 mm)
TO_MM = 30.0
#: displacement increments of the loading half of the path
STEPS = 30
#: the solver function the shapes and the record come from; its code hash goes into every
#: truth file (the samples change with it)
SOLVER_FUNCTION = "wovenscan.solver.compression:compression_path"
H_MESH = 5.0  # mm, solver mesh of the ground-truth shape
#: the manifest's defaults (Mylar, 0.1905 mm ribbons): what the sample scenes declare
MATERIAL = {"E": Material().E, "sigma_y": Material().sigma_y, "thickness": Ribbons().thickness}


@dataclass
class SimulatedTest:
    """One sample's simulated lab test: the three shapes, the path's record and its provenance."""

    faces: np.ndarray
    shapes: dict          # state -> (n, 3) positions (the set-up's frame: axis +z)
    lbar: float
    displacement: np.ndarray
    force: np.ndarray
    permanent_set: float
    dissipated: float
    p_norm: float
    provenance: dict


def simulate_test(n: int, woven: bool, seed: int) -> SimulatedTest:
    """Rest shape, then the load-unload path of the paper's set-up (module docstring)."""
    from wovenscan.geometry import corner_mesh
    from wovenscan.solver import rest_shape
    from wovenscan.solver.compression import compression_path, corner_compression_setup, simulated_p_norm
    from wovenscan.solver.plasticity import PlasticBending, yield_curvature

    sheet = corner_mesh(n, h=H_MESH, woven=woven, seed=seed)
    rest = rest_shape(sheet, seed=seed)
    if not rest.converged:
        raise SystemExit(f"Bi{n}: the rest shape did not converge ({rest.reason})")
    setup = corner_compression_setup(sheet, woven=woven, rest=rest)
    t = MATERIAL["thickness"] if woven else 2 * MATERIAL["thickness"]
    kappa_y = yield_curvature(MATERIAL["E"], MATERIAL["sigma_y"], t)
    path = compression_path(setup, TO_MM, unload=True, steps=STEPS,
                            plastic=PlasticBending.for_model(setup.model, kappa_y), shapes_at=(DELTA,))
    if not path.converged:
        raise SystemExit(f"Bi{n}: the simulated path stopped at {path.last_converged_mm:g} mm ({path.reason})")
    x0 = np.asarray(setup.model.x0, float)
    shapes = {"initial": x0, "loaded": np.asarray(path.shapes[(DELTA, "loading")], float),
              "unloaded": np.asarray(path.x_final, float)}
    dmg = simulated_p_norm(sheet.faces, x0, shapes["unloaded"], woven=woven, E=MATERIAL["E"],
                           sigma_y=MATERIAL["sigma_y"], thickness=MATERIAL["thickness"])
    prov = {"rest_shape": f"solver.rest_shape (corner_mesh h={H_MESH:g} mm, seed {seed})",
            "path": f"solver.compression.compression_path: jaws at the vertices (0.1 L_bar), two rigid plates, "
                    f"0 -> {TO_MM:g} -> 0 mm in {STEPS} steps per branch, plastic bending kappa_y = "
                    f"2 sigma_y / (E h) = {float(np.max(kappa_y)):.4g} /mm",
            "clamps": setup.meta.get("clamps", ""), "steps_accepted": int(len(path.displacement_mm)),
            "time_s": float(path.time_s)}
    return SimulatedTest(faces=np.asarray(sheet.faces), shapes=shapes, lbar=float(sheet.lbar),
                         displacement=np.asarray(path.displacement_mm, float), force=np.asarray(path.force_N, float),
                         permanent_set=float(path.permanent_set_mm), dissipated=float(path.dissipated_Nmm[-1]),
                         p_norm=float(dmg["p_norm"]), provenance=prov)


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


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    fn = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    vn = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(vn, faces[:, k], fn)
    return vn / np.linalg.norm(vn, axis=1, keepdims=True).clip(1e-300)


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


def fd_record(displacement, force, seed: int) -> tuple[np.ndarray, dict]:
    """The simulated path as a test machine's record: resampled at 0.1 mm, seeded noise.

    Parameters
    ----------
    displacement, force : (s,) float
        The path's plate displacement (mm; 0 -> max -> 0) and force (N).
    seed : int

    Returns
    -------
    record : (m, 3) float64
        Columns time (s), displacement (mm), force (N).
    truth : dict
        ``k0`` (N/mm, least-squares slope of the noise-free record over Δ ≤ ``FD_LINEAR``),
        ``noise_sigma_N``, ``peak_force_N``, ``permanent_set_mm`` (first Δ on unloading
        where the noise-free force reaches zero), ``unloading_slope_at_set`` (N/mm).
    """
    d = np.asarray(displacement, float)
    f = np.asarray(force, float)
    top = int(np.argmax(d))
    up = np.arange(0.0, d[top] + 1e-9, 0.1)
    f_up = np.interp(up, d[:top + 1], f[:top + 1])
    dd, fd = d[top:][::-1], f[top:][::-1]  # the unloading branch, increasing Δ for interp
    down = up[::-1][1:]
    f_down = np.interp(down, dd, fd)
    rec_d = np.concatenate([up, down])
    rec_f = np.concatenate([f_up, f_down])
    lin = up <= FD_LINEAR + 1e-9
    k0 = float(np.polyfit(up[lin], f_up[lin], 1)[0])
    zero = np.flatnonzero(f_down <= 0.0)
    if zero.size:
        j = int(zero[0])
        set_mm = float(down[j]) if j == 0 else float(np.interp(0.0, [f_down[j], f_down[j - 1]],
                                                                 [down[j], down[j - 1]]))
        slope = float((f_down[max(j - 1, 0)] - f_down[j]) / 0.1) if j > 0 else k0
    else:
        set_mm, slope = 0.0, k0
    rng = np.random.default_rng(seed)
    sigma = FD_NOISE_REL * float(rec_f.max())
    noisy = rec_f + rng.normal(0.0, sigma, rec_f.shape)
    t = np.arange(len(rec_d)) * 0.1
    return np.column_stack([t, rec_d, noisy]), {"k0": k0, "noise_sigma_N": sigma, "peak_force_N": float(rec_f.max()),
                                                 "permanent_set_mm": set_mm, "unloading_slope_at_set": max(slope, 1e-9)}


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

{test}[analyses]
wanted = {wanted}
{extra}"""

#: per-sample [analyses] options (none: every sample uses the adaptive solver mesh; the
#: Bi5's finer level starts from the coarse level's shape, so it stays within a minute)
EXTRA_OPTIONS: dict = {}


#: the scene's [test] table with --test-table: the pipeline then reruns the path the
#: samples come from (minutes per scene), so it is opt-in
TEST_TABLE = """[test]                    # the simulated test the samples come from
max_displacement = {to}
steps = {steps}

"""


def make_sample(out: Path, name: str, n: int, woven: bool, seed: int, *, n_points: int,
                wanted: list, test_table: bool = False) -> dict:
    folder = out / name
    if folder.exists():
        shutil.rmtree(folder)
    (folder / "truth").mkdir(parents=True)
    sim = simulate_test(n, woven, seed)
    code = stage_code_hash(SOLVER_FUNCTION)
    # quantise to 1e-6 mm: the solver's last-bit round-off (threaded sparse LU) must not
    # change which rays the scanner simulator keeps, so the files are byte-reproducible
    shapes = {k: np.round(v, 6) for k, v in sim.shapes.items()}
    files = {"initial": "initial.ply", "loaded": "loaded_10mm.ply", "unloaded": "unloaded.ply"}
    for i, (state, verts) in enumerate(shapes.items()):
        scan, truth = scan_of(verts, sim.faces, n_points=n_points, noise=0.05, seed=seed * 10 + i)
        write_scan(scan, folder / files[state], precision="float")
        truth.update({"state": state, "shape_source": sim.provenance["rest_shape"], "lbar_mm": sim.lbar,
                      "n_points": scan.n_points, "mesh_h_mm": H_MESH, "solver_code_sha256": code,
                      "synthetic": True})
        if state != "initial":
            truth["deformation"] = sim.provenance["path"]
        if state == "loaded":
            truth["displacement_mm"] = DELTA
        if state == "unloaded":
            truth.update({"damage": "what the simulated plastic bending left after unloading (not imposed)",
                          "permanent_set_mm": sim.permanent_set, "dissipated_Nmm": sim.dissipated,
                          "p_norm_simulated": sim.p_norm})
        write_text_atomic(folder / "truth" / f"{state}.json", to_json(truth))
    np.savez_compressed(folder / "truth" / "rest_shape.npz", vertices=shapes["initial"].astype(np.float32),
                        faces=sim.faces.astype(np.int32))
    rec, fd_truth = fd_record(sim.displacement, sim.force, seed)
    lines = ["Time (s),Displacement (mm),Force (N)"] + [f"{a:.1f},{b:.4f},{c:.4f}" for a, b, c in rec]
    write_text_atomic(folder / "force_displacement.csv", "\n".join(lines) + "\n")
    write_text_atomic(folder / "truth" / "force_displacement.json", to_json(
        {"k0_N_per_mm": float(f"{fd_truth['k0']:.9g}"),
         "k0_source": f"simulated path, least-squares slope over displacement <= {FD_LINEAR:g} mm of the "
                      "noise-free record",
         "noise_sigma_N": float(f"{fd_truth['noise_sigma_N']:.9g}"),
         "noise_model": f"Gaussian force noise, sigma = {FD_NOISE_REL:g} x peak force, seed {seed}",
         "peak_force_N": float(f"{fd_truth['peak_force_N']:.9g}"), "linear_range_mm": FD_LINEAR,
         "permanent_set_mm": float(f"{fd_truth['permanent_set_mm']:.9g}"), "cycles": 1,
         "unloading_slope_at_set_N_per_mm": float(f"{fd_truth['unloading_slope_at_set']:.9g}"),
         "solver_code_sha256": code, "synthetic": True,
         "model": sim.provenance["path"] + "; resampled at 0.1 mm, plus the noise above",
         "provenance": sim.provenance}))
    desc = (f"SYNTHETIC Bi{n} {'woven' if woven else 'continuous'} corner: scans simulated (scanner simulator) "
            f"from the solver's rest shape and its simulated load-unload path (jaws, rigid plates, plastic "
            f"bending; loaded at {DELTA:g} mm, after unloading); force-displacement = that path plus seeded "
            f"test-machine noise. Made by pipelines/make_samples.py")
    write_text_atomic(folder / "scene.toml", SCENE.format(
        seed=seed, name=name, desc=desc, n=n, woven="true" if woven else "false",
        test=TEST_TABLE.format(to=TO_MM, steps=STEPS) if test_table else "",
        wanted=json.dumps(wanted), extra=EXTRA_OPTIONS.get(name, "")))
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())
    return {"name": name, "source": sim.provenance["path"], "bytes": size, "k0": fd_truth["k0"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(REPO / "data" / "samples"))
    ap.add_argument("--points", type=int, default=20000)
    ap.add_argument("--only", nargs="*", default=None, help="sample names to (re)generate")
    ap.add_argument("--analyses", nargs="*", default=None,
                    help="analyses written into scene.toml (default: every analysis)")
    ap.add_argument("--test-table", action="store_true",
                    help="write the [test] table into each scene.toml (process then reruns the simulated path)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    wanted = args.analyses or ["validation", "curvature", "damage", "stiffness",
                               "force_displacement"]
    total = 0
    for name, n, woven, seed in SAMPLES:
        if args.only and name not in args.only:
            continue
        info = make_sample(out, name, n, woven, seed, n_points=args.points, wanted=wanted,
                           test_table=args.test_table)
        total += info["bytes"]
        print(f"{name:16s} {info['bytes'] / 1e6:6.2f} MB  shape: {info['source']}")
    print(f"total {total / 1e6:.2f} MB in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
