"""``wovenscan register REFERENCE SCAN --out DIR``: rigid registration of a scan onto a reference.

The pair is given reference first, as for ``wovenscan deviation`` (:mod:`._pair`); a
point-cloud REFERENCE with a mesh SCAN is refused as a likely swapped pair.

Writes into DIR: ``transform.json`` (``matrix`` = 4x4 ``T_ref_from_scan`` as 4 rows,
``rmse``, ``fitness``, ``overlap``, ``converged``, ``hypotheses``, ``scale``, degenerate
directions, symmetries and symmetric-equivalent matrices, the preprocessing report,
units and provenance) and ``registered.<fmt>`` (the cleaned scan mapped into the
reference frame). A registration below its quality threshold writes nothing and exits 2.
"""

from __future__ import annotations

from ._pair import add_pair_arguments, add_swapped_ok, check_pair

HELP = "register a scan onto a reference (mesh or cloud): transform.json + the registered scan"


def add_arguments(parser) -> None:
    add_pair_arguments(parser, "scan file to move onto REFERENCE (point cloud or mesh)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--scale", action="store_true",
                        help="estimate and apply a similarity scale (a scan in the wrong unit)")
    parser.add_argument("--unit", default=None, help="unit of SCAN (mm, cm, m, in; default: from the file "
                        "or guessed)")
    parser.add_argument("--ref-unit", default=None, help="unit of REFERENCE (default: from the file or guessed)")
    parser.add_argument("--voxel", type=float, default=None, metavar="MM",
                        help="fine working resolution (default: reference diagonal / 150)")
    parser.add_argument("--fit-distance", type=float, default=None, metavar="MM",
                        help="correspondence distance for fitness/RMSE (default 2.5 x voxel)")
    parser.add_argument("--lbar", type=float, default=None, metavar="MM",
                        help="L-bar, scales the RMSE threshold (default: reference diagonal)")
    parser.add_argument("--no-preprocess", action="store_true",
                        help="skip outlier and plane (table) removal")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--format", default="ply", choices=("ply", "vtp", "npz"),
                        help="format of the registered scan (default ply)")
    add_swapped_ok(parser)


def run(args) -> int:
    from pathlib import Path

    from .. import __version__
    from ..files import write_json_atomic
    from ..io import read_scan, write_scan
    from ..registration import PreprocessConfig, RegistrationConfig, preprocess, register

    out = Path(args.out)
    scan = read_scan(args.scan, unit=args.unit)
    ref = read_scan(args.reference, unit=args.ref_unit)
    check_pair(ref, scan, args, "register")
    cfg = RegistrationConfig(voxel=args.voxel if args.voxel else "auto",
                             fit_distance=args.fit_distance if args.fit_distance else "auto",
                             lbar=args.lbar, estimate_scale=bool(args.scale), seed=args.seed)
    report = []
    work = scan
    if not args.no_preprocess:
        pre = preprocess(scan, PreprocessConfig(normals=False, seed=args.seed),
                         reference=None if args.scale else ref)
        work = pre.scan
        report = [s.as_dict() for s in pre.report]
    res = register(work, ref, cfg)
    out.mkdir(parents=True, exist_ok=True)
    reg_path = write_scan(work.transformed(res.matrix), out / f"registered.{args.format}")
    doc = res.as_dict()
    doc.update({
        "scan": str(args.scan), "reference": str(args.reference),
        "scan_unit": scan.unit, "reference_unit": ref.unit,
        "preprocess": report,
        "files": {"registered": reg_path.name},
        "provenance": {"package": "wovenscan", "version": __version__,
                       "inputs": {"scan": scan.content_hash, "reference": ref.content_hash},
                       "parameters": {"voxel": args.voxel, "fit_distance": args.fit_distance,
                                      "lbar": args.lbar, "scale": bool(args.scale),
                                      "preprocess": not args.no_preprocess, "seed": args.seed}},
    })
    write_json_atomic(out / "transform.json", doc)
    rel = f" ({res.rmse / args.lbar:.3g} L̄)" if args.lbar else ""
    print(f"registered {args.scan} onto {args.reference}: RMSE {res.rmse:.4g} mm{rel}, fitness "
          f"{res.fitness:.3f}, overlap {100 * getattr(res, 'overlap', float('nan')):.1f}%, "
          f"{'converged' if res.converged else 'NOT converged'} after {res.iterations} iterations "
          f"-> {out / 'transform.json'}, {reg_path}")
    for w in res.warnings:
        print(f"warning: {w}")
    return 0
