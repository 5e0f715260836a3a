"""``wovenscan damage INITIAL UNLOADED --out DIR``: P_norm from two scans.

Both scans are estimated with the same method and radius (chosen on INITIAL unless
``--radius``); UNLOADED is moved into INITIAL's frame by ``--matrix`` (a JSON file with
a ``"matrix"`` of 4 rows, or a text/.npy 4x4) or registered with ``--register``. Writes
``damage.json``. Exit code 1 when P_norm is not meaningful (|H|^5%_initial near zero,
only with ``--on-flat flag``; the default ``raise`` makes it an error, exit 2).
"""

from __future__ import annotations

from ._curvature_common import add_material_arguments, material_kwargs, provenance

HELP = "damage measure P_norm between an initial and an after-unloading scan"


def add_arguments(parser) -> None:
    parser.add_argument("initial", metavar="INITIAL", help="initial scan")
    parser.add_argument("unloaded", metavar="UNLOADED", help="after-unloading scan")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    add_material_arguments(parser)
    parser.add_argument("--matrix", default=None, metavar="FILE",
                        help="T_initial_from_unloaded: JSON with \"matrix\", .npy or text 4x4")
    parser.add_argument("--register", action="store_true",
                        help="register UNLOADED to INITIAL (wovenscan.registration)")
    parser.add_argument("--no-overlap", action="store_true",
                        help="use every node, not only the region both scans cover")
    parser.add_argument("--on-flat", default="raise", choices=("raise", "flag"),
                        help="near-zero |H|^5%%_initial: error (default) or flagged result")
    parser.add_argument("--dataset", default=None, help="dataset name stored in damage.json")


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


def run(args) -> int:
    from pathlib import Path

    from ..curvature import damage
    from ..files import write_json_atomic
    from ..io import read_scan

    out = Path(args.out)
    ini = read_scan(args.initial, unit=args.unit)
    unl = read_scan(args.unloaded, unit=args.unit)
    matrix = _read_matrix(args.matrix) if args.matrix else None
    mk = material_kwargs(args)
    res = damage(ini, unl, radius=args.radius, method=args.method, matrix=matrix,
                 register=args.register, overlap=not args.no_overlap, on_flat=args.on_flat,
                 seed=args.seed, **mk)
    doc = {"dataset": args.dataset or f"{Path(args.initial).stem}__{Path(args.unloaded).stem}"}
    doc.update(res.to_dict())
    inputs = {"initial": args.initial, "unloaded": args.unloaded}
    if args.matrix:
        inputs["matrix"] = args.matrix
    doc["provenance"] = provenance(inputs, {"method": args.method, "radius": args.radius,
                                            "seed": args.seed, "register": args.register, **mk})
    write_json_atomic(out / "damage.json", doc)
    print(f"P_norm = {res.p_norm:.4g} (+- {res.p_norm_std:.2g}); |H|^5% initial "
          f"{res.h_abs_top5_initial:.5g}, unloaded {res.h_abs_top5_unloaded:.5g} 1/mm; "
          f"r = {res.radius_mm:.4g} mm -> {out / 'damage.json'}")
    for f in res.flags:
        print(f"flag: {f}")
    return 0 if res.meaningful else 1
