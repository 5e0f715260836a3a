"""``wovenscan curvature SURFACE --out DIR``: |H| map, yield area, |H|^5% of one surface.

Writes into DIR: ``curvature.json`` (metrics, parameters, provenance),
``curvature.ply`` (per-node ``H``, ``h_abs``, ``k1``, ``k2``, ``area``, ``boundary``,
``H_std``, ``above_yield``) and ``curvature.png`` (|H| map, nodes above yield in red).
"""

from __future__ import annotations

from ._curvature_common import add_material_arguments, material_kwargs, provenance

HELP = "mean-curvature map, area above yield and top-5-percent mean |H| of a scanned surface"


def add_arguments(parser) -> None:
    parser.add_argument("surface", metavar="SURFACE", help="scan file (mesh or point cloud)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_material_arguments(parser)
    parser.add_argument("--dataset", default=None, help="dataset name stored in curvature.json "
                        "(for `wovenscan regress`; default the input file's stem)")
    parser.add_argument("--no-png", action="store_true", help="skip the PNG map")
    parser.add_argument("--format", default="ply", choices=("ply", "vtp"),
                        help="per-node output format (default ply)")
    parser.add_argument("--degree", type=int, default=2, choices=(2, 3),
                        help="height-fit degree of the quadric method: 2 (default; one-sided fits "
                             "at open rims are refitted as cubic jets) or 3 (cubic jets everywhere: "
                             "less bias where the curvature varies, more variance)")


def run(args) -> int:
    from pathlib import Path

    import numpy as np

    from ..curvature import curvature_metrics, estimate_curvature, render_curvature_map
    from ..files import write_json_atomic
    from ..io import Scan, read_scan, write_scan

    out = Path(args.out)
    scan = read_scan(args.surface, unit=args.unit)
    mk = material_kwargs(args)
    res = estimate_curvature(scan, method=args.method, radius=args.radius, seed=args.seed, degree=args.degree)
    met = curvature_metrics(res, exclude_boundary=(args.method == "cotan"), seed=args.seed, **mk)
    out.mkdir(parents=True, exist_ok=True)
    above = (res.h_abs > met.h_yield).astype(float)
    node = Scan(points=res.points, faces=res.faces, normals=res.normals,
                scalars={"H": res.H, "h_abs": res.h_abs, "k1": res.k1, "k2": res.k2, "area": res.area,
                         "boundary": res.boundary.astype(float), "H_std": res.H_std,
                         "above_yield": above})
    node_path = write_scan(node, out / f"curvature.{args.format}")
    png = None
    if not args.no_png:
        png = render_curvature_map(res, out / "curvature.png", h_yield=met.h_yield,
                                   title=f"|H| ({res.method}, r = {res.radius_mm:.3g} mm)")
    doc = {"dataset": args.dataset or Path(args.surface).stem}
    doc.update({k: v for k, v in met.to_dict().items() if k != "parameters"})
    doc.update({"radius_mm": res.radius_mm, "noise_mm": res.noise_mm, "spacing_mm": res.spacing_mm,
                "method": res.method, "n_boundary": int(res.boundary.sum()),
                "estimator": res.summary(), "metric_parameters": met.parameters,
                "files": {"nodes": node_path.name, "png": png.name if png else None},
                "units": {"h_abs_*": "1/mm", "h_yield": "1/mm", "radius_mm": "mm", "noise_mm": "mm",
                          "spacing_mm": "mm", "area_above_yield": "mm^2"},
                "warnings": list(res.warnings),
                "provenance": provenance({"surface": args.surface},
                                         {"method": args.method, "radius": args.radius, "seed": args.seed,
                                          "unit": scan.unit, **mk})})
    write_json_atomic(out / "curvature.json", doc)
    print(f"|H|^5% = {met.h_abs_top5_mean:.5g} 1/mm (+- {met.h_abs_top5_std:.2g}), "
          f"median |H| = {met.h_abs_median:.4g} 1/mm, |H|_yield = {met.h_yield:.4g} 1/mm, "
          f"area above yield = {100 * met.area_fraction_above_yield:.2f}%, "
          f"r = {res.radius_mm:.4g} mm, noise = {res.noise_mm:.3g} mm -> {out / 'curvature.json'}")
    del np
    return 0
