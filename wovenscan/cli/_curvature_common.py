"""Shared options of the ``curvature`` and ``damage`` commands (helper, not a command)."""

from __future__ import annotations

from ..errors import InputError


def add_material_arguments(parser) -> None:
    parser.add_argument("--material", default=None, metavar="E,NU,SIGMA_Y",
                        help="Young's modulus (MPa), Poisson ratio, yield stress (MPa); "
                             "default Mylar 4900,0.38,98")
    parser.add_argument("--thickness", type=float, default=None, metavar="MM",
                        help="ribbon thickness t in mm (default 0.1905); the yield threshold "
                             "uses h = t (woven) or h = 2t with --continuous")
    parser.add_argument("--continuous", action="store_true",
                        help="continuous shell: bending thickness h = 2t")
    parser.add_argument("--h-yield", type=float, default=None, metavar="PER_MM",
                        help="yield curvature |H|_yield in 1/mm given directly")
    parser.add_argument("--radius", type=float, default=None, metavar="MM",
                        help="neighbourhood radius in mm (default: automatic, least estimated error)")
    parser.add_argument("--method", default="quadric", choices=("quadric", "cotan"),
                        help="estimator (default quadric; cotan = one-ring Laplacian, meshes only)")
    parser.add_argument("--unit", default=None, metavar="U",
                        help="length unit of the input file(s): mm, cm, m, in (default: the file's own "
                             "or a guess)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the subsamples (default 0)")


def material_kwargs(args) -> dict:
    """E, sigma_y, thickness, woven, h_yield from parsed arguments."""
    from ..curvature.metrics import MYLAR

    E, sigma_y = MYLAR["E"], MYLAR["sigma_y"]
    if args.material:
        parts = [p.strip() for p in str(args.material).split(",")]
        if len(parts) != 3:
            raise InputError(f"--material: expected E,NU,SIGMA_Y (three numbers), got {args.material!r}")
        try:
            E, _nu, sigma_y = (float(p) for p in parts)
        except ValueError:
            raise InputError(f"--material: expected E,NU,SIGMA_Y (three numbers), got {args.material!r}") from None
    t = MYLAR["thickness"] if args.thickness is None else args.thickness
    return {"E": E, "sigma_y": sigma_y, "thickness": t, "woven": not args.continuous,
            "h_yield": args.h_yield}


def provenance(inputs: dict, params: dict) -> dict:
    from .. import __version__
    from ..files import file_hash

    return {"package": "wovenscan", "version": __version__,
            "inputs": {k: {"path": str(v), "sha256": file_hash(v)} for k, v in inputs.items()},
            "parameters": params}
