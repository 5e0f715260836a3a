"""Shared options of the ``curvature`` and ``damage`` commands (helper, not a command).

Both build a :class:`~wovenscan.curvature.settings.CurvatureSettings` exactly as
``wovenscan process`` does: from the scene manifest when the scan belongs to one
(``--scene``, or a ``scene.toml`` beside the scan file), otherwise from the options
below with the same defaults (Mylar, 0.4 x the 13 mm ribbon width).
"""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from ..materials import MYLAR, MYLAR_THICKNESS


def add_material_arguments(parser) -> None:
    parser.add_argument("--scene", default=None, metavar="FOLDER",
                        help="take material, thickness, woven/continuous and radius from this "
                             "scene's scene.toml, as `wovenscan process` does (default: the "
                             "scene.toml beside the scan file, if any; --no-scene ignores it)")
    parser.add_argument("--no-scene", action="store_true",
                        help="ignore a scene.toml beside the scan file")
    parser.add_argument("--material", default=None, metavar="E,NU,SIGMA_Y",
                        help="Young's modulus (MPa), Poisson ratio, yield stress (MPa); "
                             f"default Mylar {MYLAR.E:g},{MYLAR.nu:g},{MYLAR.sigma_y:g}")
    parser.add_argument("--thickness", type=float, default=None, metavar="MM",
                        help=f"ribbon thickness t in mm (default {MYLAR_THICKNESS:g}); the yield threshold "
                             "uses h = t (woven) or h = 2t with --continuous")
    parser.add_argument("--continuous", action="store_true",
                        help="continuous shell: bending thickness h = 2t")
    parser.add_argument("--h-yield", type=float, default=None, metavar="PER_MM",
                        help="yield curvature |H|_yield in 1/mm given directly")
    parser.add_argument("--radius", default=None, metavar="MM|auto",
                        help="neighbourhood radius in mm (default 0.4 x --ribbon-width, or the "
                             "scene's curvature_radius); 'auto': least estimated error per "
                             "surface (for surfaces that are not a prototype)")
    parser.add_argument("--ribbon-width", type=float, default=None, metavar="MM",
                        help="ribbon width in mm that sets the default radius (default 13)")
    parser.add_argument("--method", default=None, choices=("quadric", "cotan"),
                        help="estimator (default quadric; cotan = one-ring Laplacian, meshes only)")
    parser.add_argument("--unit", default=None, metavar="U",
                        help="length unit of the input file(s): mm, cm, m, in (default: the file's own "
                             "or a guess)")
    parser.add_argument("--seed", type=int, default=None,
                        help="seed of the subsamples and the bootstrap (default 0, or the scene's)")
    parser.add_argument("--raw", action="store_true",
                        help="skip the scan cleaning (outliers, duplicates) that `process` applies; "
                             "the numbers then differ from process's")


def _material(args):
    from ..curvature.metrics import MYLAR

    E, sigma_y = MYLAR["E"], MYLAR["sigma_y"]
    if args.material:
        parts = [p.strip() for p in str(args.material).split(",")]
        try:
            if len(parts) != 3:
                raise ValueError
            E, _nu, sigma_y = (float(p) for p in parts)
        except ValueError:
            raise InputError(f"--material: expected E,NU,SIGMA_Y (three numbers), got {args.material!r}") from None
    return E, sigma_y


def scene_of(args, scan_path):
    """The manifest that governs ``scan_path`` (``--scene`` or a sibling scene.toml) or None."""
    from ..io import read_manifest

    if args.scene:
        return read_manifest(args.scene, check_files=False)
    sibling = Path(scan_path).parent / "scene.toml"
    if not args.no_scene and sibling.is_file():
        return read_manifest(sibling, check_files=False)
    return None


def settings_from_args(args, manifest=None):
    """:class:`CurvatureSettings` of the scene (if any), overridden by explicit options."""
    import dataclasses

    from ..curvature.metrics import MYLAR
    from ..curvature.settings import CurvatureSettings, default_radius, settings_from_manifest

    if manifest is not None:
        s = settings_from_manifest(manifest)
    else:
        r, src = default_radius() if args.ribbon_width is None else default_radius(args.ribbon_width)
        s = CurvatureSettings(radius=r, radius_source=src, thickness=MYLAR["thickness"])
    over = {}
    if args.radius is not None:
        if str(args.radius).strip().lower() == "auto":
            over.update(radius="auto", radius_source="--radius auto (least estimated error)")
        else:
            try:
                over.update(radius=float(args.radius), radius_source="--radius")
            except ValueError:
                raise InputError(f"--radius: expected a length in mm or 'auto', got {args.radius!r}") from None
    elif args.ribbon_width is not None and manifest is not None:
        r, src = default_radius(args.ribbon_width)
        over.update(radius=r, radius_source=src)
    if args.material:
        over["E"], over["sigma_y"] = _material(args)
    if args.thickness is not None:
        over["thickness"] = args.thickness
    if args.continuous:
        over["woven"] = False
    if args.h_yield is not None:
        over["h_yield"] = args.h_yield
    if args.method is not None:
        over["method"] = args.method
    if getattr(args, "degree", None) is not None:
        over["degree"] = args.degree
    if args.seed is not None:
        over["seed"] = args.seed
    return dataclasses.replace(s, **over) if over else s


def load_surface(path, args, manifest=None):
    """Read a scan (unit from --unit or the manifest entry) and clean it as ``process`` does."""
    from ..io import read_scan
    from ..pipeline.impl_scan import preprocess_scan

    unit = args.unit
    if unit is None and manifest is not None:
        here = Path(path).resolve()
        unit = next((e.unit for e in manifest.scans
                     if Path(manifest.folder, e.file).resolve() == here), None)
    scan = read_scan(path, unit=unit)
    if args.raw:
        return scan
    opts = dict(manifest.options or {}) if manifest is not None else {}
    return preprocess_scan(scan, {k: v for k, v in opts.items() if k.startswith("preprocess_")}).scan


def dataset_name(path, manifest=None) -> str:
    """``<scene>/<scan name>`` for a scan of a scene (as ``regress`` reads ``process``), else the stem."""
    if manifest is not None:
        here = Path(path).resolve()
        for e in manifest.scans:
            if Path(manifest.folder, e.file).resolve() == here:
                return f"{Path(manifest.folder).name}/{e.name}"
    return Path(path).stem


def provenance(inputs: dict, params: dict) -> dict:
    from .. import __version__
    from ..files import file_hash

    return {"package": "wovenscan", "version": __version__,
            "inputs": {k: {"path": str(v), "sha256": file_hash(v)} for k, v in inputs.items()},
            "parameters": params}
