"""``wovenscan corner bi3 --out DIR``: mesh a Bi_n corner and write it with a summary."""

from __future__ import annotations

HELP = "mesh a Bi2..Bi8 corner (ribbon-aligned, exact rest metric); write mesh files + summary.json"


def add_sheet_arguments(parser) -> None:
    """``--woven`` / ``--continuous`` and ``--h``: shared by the corner and assembly commands."""
    g = parser.add_mutually_exclusive_group()
    g.add_argument("--woven", dest="woven", action="store_true", default=True,
                   help="woven ribbons (default)")
    g.add_argument("--continuous", dest="woven", action="store_false",
                   help="the continuous counterpart (shell thickness 2t)")
    parser.add_argument("--h", type=float, default=5.0, help="target edge length, mm (default 5)")


def add_output_arguments(parser, seed_help: str) -> None:
    """``--extra-pins``, ``--seed`` and ``--formats``: shared by the corner and assembly commands."""
    parser.add_argument("--extra-pins", default="0", help="extra pins per patch (integer or 'all')")
    parser.add_argument("--seed", type=int, default=0, help=seed_help)
    parser.add_argument("--formats", default="vtp,ply",
                        help="comma-separated mesh formats to write (vtp, vtk, ply, obj)")


def add_arguments(parser) -> None:
    parser.add_argument("topology", help="bi2 .. bi8 (or the number of patches, 2..8)")
    parser.add_argument("--out", required=True, help="output folder")
    add_sheet_arguments(parser)
    parser.add_argument("--patch-lengths", default=None,
                        help="patch sides 'L11,L12;L21,L22;...' in mm ('-' = unknown, filled "
                             "from the compatibility system)")
    parser.add_argument("--ribbon-count", type=int, default=None, help="ribbons per group")
    parser.add_argument("--ribbon-width", type=float, default=None, help="ribbon width, mm")
    parser.add_argument("--ribbon-gap", type=float, default=None, help="gap between ribbons, mm")
    parser.add_argument("--thickness", type=float, default=None, help="ribbon thickness t, mm")
    parser.add_argument("--element", choices=("tri", "n5b8"), default="tri",
                        help="sheet element: tri (bars, membranes, hinges on triangles; default) or n5b8 (MERLIN2 quad panels)")
    parser.add_argument("--embedding", default="auto",
                        help="initial shape: auto, cone, flat, saddle, folded")
    parser.add_argument("--saddle-k", type=int, default=None, help="waves of the saddle start")
    parser.add_argument("--amplitude", type=float, default=None,
                        help="saddle symmetry-breaking amplitude (relative)")
    add_output_arguments(parser, "seed of the saddle start's symmetry breaking (default 0)")


def parse_topology(text: str) -> int:
    from ..errors import InputError

    t = str(text).strip().lower()
    if t.startswith("bi"):
        t = t[2:]
    try:
        return int(t)
    except ValueError:
        raise InputError(f"topology: expected bi2 .. bi8, got {text!r}") from None


def parse_lengths(text, n):
    from ..errors import InputError

    if text is None:
        return None
    rows = [r for r in str(text).split(";") if r.strip()]
    out = []
    for r in rows:
        vals = []
        for x in r.split(","):
            x = x.strip()
            if x in ("-", "", "?", "nan"):
                vals.append(None)
                continue
            try:
                vals.append(float(x))
            except ValueError:
                raise InputError(f"--patch-lengths: {x!r} is not a number") from None
        out.append(vals)
    if len(out) == 1 and len(out[0]) == 1 and out[0][0] is not None:
        return out[0][0]
    return out


def ribbons_from_args(args):
    vals = {k: getattr(args, a) for k, a in (("count", "ribbon_count"), ("width", "ribbon_width"),
                                             ("gap", "ribbon_gap"), ("thickness", "thickness"))}
    vals = {k: v for k, v in vals.items() if v is not None}
    return vals or None


def write_outputs(sheet, out, stem, formats, summary, params) -> list:
    from pathlib import Path

    from .. import __version__
    from ..files import write_json_atomic
    from ..geometry.export import export_sheet

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for fmt in [f.strip().lower() for f in formats.split(",") if f.strip()]:
        written.append(str(export_sheet(sheet, out / f"{stem}.{fmt}")))
    summary = dict(summary)
    summary["files"] = [Path(w).name for w in written]
    summary["provenance"] = {"package": "wovenscan", "version": __version__, "parameters": params}
    write_json_atomic(out / "summary.json", summary)
    return written + [str(out / "summary.json")]


def run(args) -> int:
    import time

    from ..geometry import Corner, corner_mesh
    from ..geometry.summary import sheet_summary

    n = parse_topology(args.topology)
    extra = args.extra_pins if args.extra_pins == "all" else int(args.extra_pins)
    rib = ribbons_from_args(args)
    t0 = time.perf_counter()
    corner = Corner.build(n, patch_lengths=parse_lengths(args.patch_lengths, n),
                          ribbons=None if rib is None else _group(rib), woven=args.woven)
    sheet = corner_mesh(corner, h=args.h, woven=args.woven, embedding=args.embedding,
                        saddle_k=args.saddle_k, amplitude=args.amplitude, seed=args.seed,
                        extra_pins=extra, element=args.element)
    dt = time.perf_counter() - t0
    summary = sheet_summary(sheet)
    summary["mesh_seconds"] = dt
    params = {k: v for k, v in vars(args).items() if not k.startswith("_")}
    stem = f"bi{n}_{'woven' if args.woven else 'continuous'}"
    files = write_outputs(sheet, args.out, stem, args.formats, summary, params)
    print(f"Bi{n} ({'woven' if args.woven else 'continuous'}): {sheet.n_vertices} nodes, "
          f"{sheet.n_faces} elements, L_bar = {sheet.lbar:.6g} mm, centre angle "
          f"{summary['centre_angle_sum_deg']:.12g} deg; wrote {', '.join(files)}")
    return 0


def _group(rib: dict):
    from ..geometry import RibbonGroup

    if "width" not in rib:
        rib = dict(rib)
    return RibbonGroup(**rib)
