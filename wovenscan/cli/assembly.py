"""``wovenscan assembly NAME --out DIR``: build and mesh a named assembly."""

from __future__ import annotations

from ..catalog import MANIFEST_ASSEMBLIES
from .corner import add_output_arguments, add_sheet_arguments

HELP = (f"build and mesh an assembly ({', '.join(MANIFEST_ASSEMBLIES)}) "
        "or count metasurface designs ('designs')")


def add_arguments(parser) -> None:
    parser.add_argument("name", help="assembly name, 'metasurface' (with --pattern) or 'designs'")
    parser.add_argument("--out", required=True, help="output folder")
    add_sheet_arguments(parser)
    parser.add_argument("--side", type=float, default=None, help="patch side, mm (default 65)")
    parser.add_argument("--height", type=float, default=None, help="wall / half height, mm")
    parser.add_argument("--upper-side", type=float, default=None, help="column8: upper patch side")
    parser.add_argument("--pattern", default=None,
                        help="metasurface: rows of 0/1 separated by ';' (e.g. '010;000')")
    parser.add_argument("--element", choices=("tri", "n5b8"), default="tri",
                        help="sheet element: tri (bars, membranes, hinges on triangles; default) or n5b8 (MERLIN2 quad panels)")
    add_output_arguments(parser, "seed of the units' saddle-start symmetry breaking (default 0)")
    parser.add_argument("--grid", default="4x4", help="designs: grid of designable squares")


def run(args) -> int:
    import time
    from pathlib import Path

    import numpy as np

    from ..errors import InputError
    from ..files import write_json_atomic
    from ..geometry import build_assembly
    from ..geometry.summary import sheet_summary
    from .corner import write_outputs

    if args.name == "designs":
        from ..geometry.designs import design_counts

        try:
            N, M = (int(x) for x in args.grid.lower().split("x"))
        except ValueError:
            raise InputError(f"--grid: expected NxM, got {args.grid!r}") from None
        rows = design_counts(N, M)
        out = Path(args.out)
        write_json_atomic(out / "designs.json", {"grid": [N, M], "readings": rows,
                                                 "paper_count": 99})
        for r in rows:
            print(f"{r['shapes']:10s} min_size {r['min_size']} symmetry {r['symmetry']:4s}: {r['count']}")
        return 0
    kw = {}
    for k in ("side", "height", "upper_side"):
        v = getattr(args, k)
        if v is not None:
            kw[k] = v
    if args.pattern is not None:
        try:
            kw["pattern"] = np.array([[int(c) for c in row.strip()] for row in args.pattern.split(";")
                                      if row.strip()])
        except ValueError:
            raise InputError(f"--pattern: expected rows of 0/1 separated by ';', got "
                             f"{args.pattern!r}") from None
    extra = args.extra_pins if args.extra_pins == "all" else int(args.extra_pins)
    t0 = time.perf_counter()
    asm = build_assembly(args.name, **kw)
    sheet = asm.mesh(h=args.h, woven=args.woven, extra_pins=extra, seed=args.seed,
                     element=args.element)
    dt = time.perf_counter() - t0
    summary = sheet_summary(sheet)
    summary["mesh_seconds"] = dt
    summary["assembly"] = asm.summary()
    params = {k: v for k, v in vars(args).items() if not k.startswith("_")}
    stem = f"{asm.name}_{'woven' if args.woven else 'continuous'}"
    files = write_outputs(sheet, args.out, stem, args.formats, summary, params)
    print(f"{asm.name}: {len(asm.units)} units, {len(asm.joints)} joints, {sheet.n_vertices} nodes, "
          f"{sheet.n_faces} elements, L_bar = {sheet.lbar:.6g} mm; wrote {', '.join(files)}")
    return 0
