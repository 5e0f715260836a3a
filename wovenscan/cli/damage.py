"""``wovenscan damage INITIAL UNLOADED --out DIR``: P_norm from two scans.

The same computation as ``wovenscan process``'s damage stage: both scans cleaned as
``process`` cleans them, |H| of each with one
:class:`~wovenscan.curvature.settings.CurvatureSettings` (the scene's, when the scans
belong to one: ``--scene`` or a ``scene.toml`` beside INITIAL), |H|^5% over each whole
surface (|H| does not depend on the pose, so no registration is needed). With
``--matrix`` (``T_initial_from_unloaded``: JSON with a ``"matrix"`` of 4 rows, .npy or
text 4x4) or ``--register``, only the region both scans cover is compared instead
(recorded as ``"overlap": true``; the numbers then differ from ``process``'s). Writes
``damage.json``. Exit code 1 when P_norm is not meaningful (|H|^5%_initial near zero,
only with ``--on-flat flag``; the default ``raise`` makes it an error, exit 2).
"""

from __future__ import annotations

from ._curvature_common import add_material_arguments, load_surface, provenance, scene_of, settings_from_args

HELP = "damage measure P_norm between an initial and an after-unloading scan"


def add_arguments(parser) -> None:
    parser.add_argument("initial", metavar="INITIAL", help="initial scan")
    parser.add_argument("unloaded", metavar="UNLOADED", help="after-unloading scan")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_material_arguments(parser)
    parser.add_argument("--matrix", default=None, metavar="FILE",
                        help="T_initial_from_unloaded (JSON with \"matrix\", .npy or text 4x4): compare "
                             "only the region both scans cover")
    parser.add_argument("--register", action="store_true",
                        help="register UNLOADED to INITIAL and compare only the region both cover")
    parser.add_argument("--on-flat", default="raise", choices=("raise", "flag"),
                        help="near-zero |H|^5%%_initial: error (default) or flagged result")
    parser.add_argument("--dataset", default=None, help="dataset name stored in damage.json (default <scene>/damage for "
                        "scans of a scene, else INITIAL__UNLOADED)")


def _read_matrix(path):
    import json
    from pathlib import Path

    import numpy as np

    from ..errors import InputError

    p = Path(path)
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(p.read_text())
            m = data["matrix"] if isinstance(data, dict) else data
        elif p.suffix.lower() == ".npy":
            m = np.load(p)
        else:
            m = np.loadtxt(p)
        m = np.asarray(m, dtype=float)
    except FileNotFoundError:
        raise InputError(f"--matrix: {p}: file not found") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"--matrix: {p}: cannot read a 4x4 matrix ({exc})") from None
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise InputError(f"--matrix: {p}: expected a finite 4x4 matrix, got shape {m.shape}")
    return m


def _whole_surfaces(ini, unl, settings, args, min_rel):
    """P_norm from each whole surface's |H|^5%: the damage stage of ``process``."""
    import dataclasses

    from ..curvature import p_norm_from_metrics
    from ..curvature.settings import surface_curvature

    ci = surface_curvature(ini, settings)
    if settings.radius == "auto":  # one radius for both scans: the one chosen on INITIAL
        settings = dataclasses.replace(settings, radius=float(ci.result.radius_mm),
                                       radius_source="--radius auto, chosen on INITIAL")
    cu = surface_curvature(unl, settings)
    p, pstd, meaningful, flags = p_norm_from_metrics(ci.metrics, cu.metrics,
                                                     min_rel_initial=min_rel, on_flat=args.on_flat)
    return {"p_norm": p, "p_norm_std": pstd, "meaningful": meaningful, "flags": list(flags),
            "h_abs_top5_initial": ci.metrics.h_abs_top5_mean,
            "h_abs_top5_unloaded": cu.metrics.h_abs_top5_mean, "h_yield": ci.metrics.h_yield,
            "radius_mm": float(ci.result.radius_mm), "radius_source": settings.radius_source,
            "method": settings.method, "overlap": False,
            "initial": ci.record(), "unloaded": cu.record()}


def _overlap(ini, unl, settings, args, min_rel):
    from ..curvature import damage

    s = settings
    matrix = _read_matrix(args.matrix) if args.matrix else None
    res = damage(ini, unl, radius=s.radius_mm, method=s.method, matrix=matrix,
                 register=args.register, overlap=True, on_flat=args.on_flat, seed=s.seed,
                 E=s.E, thickness=s.thickness, sigma_y=s.sigma_y, woven=s.woven, h_yield=s.h_yield,
                 min_rel_initial=min_rel, degree=s.degree)
    return dict(res.to_dict(), radius_source=s.radius_source, overlap=True)


def run(args) -> int:
    from pathlib import Path

    from ..files import write_json_atomic

    out = Path(args.out)
    manifest = scene_of(args, args.initial)
    settings = settings_from_args(args, manifest)
    ini = load_surface(args.initial, args, manifest)
    unl = load_surface(args.unloaded, args, manifest)
    min_rel = (manifest.options or {}).get("pnorm_min_rel_initial") if manifest else None
    part = _overlap if (args.matrix or args.register) else _whole_surfaces
    res = part(ini, unl, settings, args, min_rel)
    default_name = (f"{Path(manifest.folder).name}/damage" if manifest is not None
                    else f"{Path(args.initial).stem}__{Path(args.unloaded).stem}")
    doc = {"dataset": args.dataset or default_name}
    doc.update(res)
    doc["units"] = {"p_norm": "1", "p_norm_std": "1", "h_abs_top5_initial": "1/mm",
                    "h_abs_top5_unloaded": "1/mm", "h_yield": "1/mm", "radius_mm": "mm"}
    doc["settings"] = settings.to_dict()
    inputs = {"initial": args.initial, "unloaded": args.unloaded}
    if args.matrix:
        inputs["matrix"] = args.matrix
    doc["provenance"] = provenance(inputs, {"register": args.register, "preprocessed": not args.raw,
                                            **settings.to_dict()})
    write_json_atomic(out / "damage.json", doc)
    print(f"P_norm = {res['p_norm']:.4g} (+- {res['p_norm_std']:.2g}); |H|^5% initial "
          f"{res['h_abs_top5_initial']:.5g}, unloaded {res['h_abs_top5_unloaded']:.5g} 1/mm; "
          f"r = {res['radius_mm']:.4g} mm ({settings.radius_source}) -> {out / 'damage.json'}")
    from ..curvature.damage import NOT_SIGNIFICANT

    for f in res["flags"]:
        print(f"note: {f[len(NOT_SIGNIFICANT):]}" if f.startswith(NOT_SIGNIFICANT) else f"flag: {f}")
    return 0 if res["meaningful"] else 1
