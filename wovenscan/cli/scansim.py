"""``wovenscan scansim SURFACE --out DIR``: a simulated structured-light scan with truth.

Writes into DIR: ``scan.ply`` (the scan, in ``--unit``; no unit comment unless mm, like
a scanner's file), ``truth.json`` (``matrix`` = T_scan_from_true in mm, noise, unit,
counts per label, hole centres, camera positions, the configuration), ``truth.npz``
(per-point label, face index, noise-free points, sigma, view) and ``true_surface.ply``.
"""

from __future__ import annotations

HELP = "simulate a structured-light scan of a surface (views, noise, holes, fixtures, pose) + truth"


def add_arguments(parser) -> None:
    parser.add_argument("surface", metavar="SURFACE", help="true surface (triangle mesh file)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--surface-unit", default=None, help="unit of SURFACE (default: from the file)")
    parser.add_argument("--views", type=int, default=4, help="number of views (default 4)")
    parser.add_argument("--elevation", type=float, default=35.0, help="view elevation, degrees (default 35)")
    parser.add_argument("--points", type=int, default=30000, help="target number of points (default 30000)")
    parser.add_argument("--noise", type=float, default=0.05, metavar="MM",
                        help="noise sigma along the ray at the camera distance (default 0.05 mm)")
    parser.add_argument("--dropout", type=float, default=0.0, help="random dropout probability")
    parser.add_argument("--holes", type=int, default=0, help="number of blob holes")
    parser.add_argument("--hole-radius", type=float, default=None, metavar="MM", help="hole radius (mm)")
    parser.add_argument("--outliers", type=float, default=0.0, help="outlier fraction (e.g. 0.05)")
    parser.add_argument("--table", action="store_true", help="add a table plane under the object")
    parser.add_argument("--plates", action="store_true", help="add compression plates")
    parser.add_argument("--pose", default="random", choices=("random", "identity"), help="scan pose")
    parser.add_argument("--translation", type=float, default=100.0, metavar="MM",
                        help="random translation range (± mm, default 100)")
    parser.add_argument("--offset", type=float, nargs=3, default=(0.0, 0.0, 0.0), metavar=("X", "Y", "Z"),
                        help="extra translation (mm), e.g. 1e6 0 0")
    parser.add_argument("--unit", default="mm", help="unit of the written scan (mm or m, ...)")
    parser.add_argument("--mesh", action="store_true",
                        help="triangulate each view's range image (a mesh scan)")
    parser.add_argument("--seed", type=int, default=0, help="random seed")


def run(args) -> int:
    from pathlib import Path

    from ..errors import InputError
    from ..io import read_scan
    from ..scanner import LABEL_NAMES, ScannerConfig, simulate_scan, write_simulated_scan

    surf = read_scan(args.surface, unit=args.surface_unit)
    if not surf.is_mesh:
        raise InputError(f"{args.surface}: SURFACE must be a triangle mesh (it has no faces)")
    cfg = ScannerConfig(n_views=args.views, elevation_deg=args.elevation, n_points=args.points,
                        noise=args.noise, dropout=args.dropout, holes=args.holes,
                        hole_radius=args.hole_radius, outliers=args.outliers, table=args.table,
                        plates=args.plates, pose=args.pose, translation=args.translation,
                        offset=tuple(args.offset), unit=args.unit, mesh=args.mesh, seed=args.seed)
    sim = simulate_scan(surf.points, surf.faces, cfg)
    files = write_simulated_scan(sim, Path(args.out))
    counts = ", ".join(f"{int((sim.truth.label == i).sum())} {nm}" for i, nm in enumerate(LABEL_NAMES))
    tri = f", {sim.scan.n_faces} triangles" if sim.scan.is_mesh else ""
    print(f"{sim.scan.n_points} points ({counts}){tri}, unit {sim.truth.unit} -> {files['scan']} "
          f"+ {files['truth'].name}")
    return 0
