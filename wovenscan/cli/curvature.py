"""``wovenscan curvature SURFACE --out DIR``: |H| map, yield area, |H|^5% of one surface.

The same computation as ``wovenscan process`` (:mod:`wovenscan.curvature.settings`):
the scan is cleaned as ``process`` cleans it and, when it belongs to a scene (``--scene``
or a ``scene.toml`` beside it), the scene's material and radius are used, so the
|H|^5% printed here equals the one in that scene's ``metrics.json``.

Writes into DIR: ``curvature.json`` (metrics, the settings and radius used,
provenance), ``curvature.ply`` (per-node fields of
:data:`~wovenscan.curvature.settings.NODE_FIELDS`) and ``curvature.png`` (|H| map,
nodes above yield in red).
"""

from __future__ import annotations

from ._curvature_common import (add_material_arguments, dataset_name, load_surface, provenance,
                                scene_of, settings_from_args)

HELP = "mean-curvature map, area above yield and top-5-percent mean |H| of a scanned surface"


def add_arguments(parser) -> None:
    parser.add_argument("surface", metavar="SURFACE", help="scan file (mesh or point cloud)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_material_arguments(parser)
    parser.add_argument("--dataset", default=None, help="dataset name stored in curvature.json "
                        "(for `wovenscan regress`; default <scene>/<scan> for a scan of a scene, "
                        "else the input file's stem)")
    parser.add_argument("--no-png", action="store_true", help="skip the PNG map")
    parser.add_argument("--format", default="ply", choices=("ply", "vtp"),
                        help="per-node output format (default ply)")
    parser.add_argument("--degree", type=int, default=None, choices=(2, 3),
                        help="height-fit degree of the quadric method: 2 (default; one-sided fits "
                             "at open rims are refitted as cubic jets) or 3 (cubic jets everywhere: "
                             "less bias where the curvature varies, more variance)")


def run(args) -> int:
    from pathlib import Path

    from ..curvature import render_curvature_map
    from ..curvature.settings import NODE_FIELDS, surface_curvature
    from ..files import write_json_atomic
    from ..io import Scan, write_scan

    out = Path(args.out)
    manifest = scene_of(args, args.surface)
    settings = settings_from_args(args, manifest)
    scan = load_surface(args.surface, args, manifest)
    sc = surface_curvature(scan, settings)
    res, met = sc.result, sc.metrics
    out.mkdir(parents=True, exist_ok=True)
    node = Scan(points=res.points, faces=res.faces, normals=res.normals, scalars=sc.node_scalars())
    node_path = write_scan(node, out / f"curvature.{args.format}")
    png = None
    if not args.no_png:
        png = render_curvature_map(res, out / "curvature.png", h_yield=met.h_yield,
                                   title=f"|H| of {Path(args.surface).name} "
                                         f"({res.method}, r = {res.radius_mm:.3g} mm)")
    doc = {"dataset": args.dataset or dataset_name(args.surface, manifest)}
    doc.update(sc.record())
    doc.update({"estimator": res.summary(), "scene": str(manifest.path) if manifest else None,
                "preprocessed": not args.raw,
                "files": {"nodes": node_path.name, "png": png.name if png else None},
                "node_units": dict(NODE_FIELDS), "warnings": list(res.warnings),
                "provenance": provenance({"surface": args.surface},
                                         {"unit": scan.unit, **settings.to_dict()})})
    write_json_atomic(out / "curvature.json", doc)
    print(f"|H|^5% = {met.h_abs_top5_mean:.5g} 1/mm (+- {met.h_abs_top5_std:.2g}), "
          f"median |H| = {met.h_abs_median:.4g} 1/mm, |H|_yield = {met.h_yield:.4g} 1/mm, "
          f"area above yield = {100 * met.area_fraction_above_yield:.2f}%, "
          f"r = {res.radius_mm:.4g} mm ({settings.radius_source}), noise = {res.noise_mm:.3g} mm "
          f"-> {out / 'curvature.json'}")
    return 0
