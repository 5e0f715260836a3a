"""``wovenscan info FILE``: counts, bounding box, unit, topology of a scan file."""

from __future__ import annotations

HELP = "show what a scan file holds: counts, bounding box (mm), unit, watertightness, defects"


def add_arguments(parser) -> None:
    parser.add_argument("file", help="scan file (any registered format: ply, stl, obj, off, pcd, "
                                     "xyz, pts, csv, txt, npz, vtp, png/tif depth)")
    parser.add_argument("--unit", default=None, help="the file's length unit (mm, cm, m, in); "
                                                     "guessed from the bounding box if absent")
    parser.add_argument("--format", dest="fmt", default=None, help="format name (default: from the extension)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")


def _fmt_vec(v) -> str:
    return "(" + ", ".join(f"{x:.6g}" for x in v) + ")"


def format_info(info) -> str:
    """Human-readable text of a :class:`~wovenscan.io.scaninfo.ScanInfo`."""
    guess = " (guessed from the bounding box)" if info.unit_guessed else ""
    lines = [
        f"file:       {info.file}",
        f"kind:       {info.kind}",
        f"points:     {info.n_points}",
    ]
    if info.kind == "mesh":
        lines.append(f"faces:      {info.n_faces}")
    lines += [
        f"unit:       {info.unit}{guess}; values below in mm",
        f"bbox min:   {_fmt_vec(info.bounds_min)} mm",
        f"bbox max:   {_fmt_vec(info.bounds_max)} mm",
        f"extent:     {_fmt_vec(info.extent)} mm (diagonal {info.diagonal:.6g} mm)",
        f"normals:    {'yes' if info.has_normals else 'no'}",
        f"colours:    {'yes' if info.has_colors else 'no'}",
        f"scalars:    {', '.join(info.scalars) if info.scalars else 'none'}",
        f"duplicate vertices: {info.duplicate_vertices} (within {info.duplicate_tolerance:.3g} mm)",
    ]
    t = info.topology
    if t is not None:
        lines += [
            f"degenerate faces:   {info.degenerate_faces}",
            f"unreferenced vertices: {info.unreferenced_vertices}",
            f"watertight: {'yes' if t.watertight else 'no'} ({t.boundary_edges} boundary edges, "
            f"{t.nonmanifold_edges} non-manifold edges of {t.n_edges})",
            f"oriented:   {'consistently' if t.consistently_oriented else 'inconsistently'}",
            f"components: {t.components}; Euler characteristic {t.euler_characteristic}",
            f"area:       {info.area:.6g} mm^2",
        ]
    lines.append(f"sha256:     {info.content_hash}")
    lines += [f"warning:    {w}" for w in info.warnings]
    return "\n".join(lines)


def run(args) -> int:
    import sys
    import time
    import warnings

    from ..files import to_json
    from ..io import FORMATS, read_scan
    from ..io.scaninfo import scan_info

    t0 = time.perf_counter()
    with warnings.catch_warnings():  # the scan's warnings are part of the report below
        warnings.simplefilter("ignore")
        scan = read_scan(args.file, unit=args.unit, fmt=args.fmt)
    t_read = time.perf_counter() - t0
    info = scan_info(scan)
    if args.json:
        d = info.as_dict()
        d["format"] = FORMATS.for_path(scan.source, args.fmt).name
        d["read_seconds"] = t_read
        sys.stdout.write(to_json(d))
    else:
        print(format_info(info))
    return 0
