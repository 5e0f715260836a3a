"""``wovenscan deviation REFERENCE SCAN --out DIR``: per-node δ/L̄ of a simulated shape.

REFERENCE is the simulated surface (a mesh: its nodes are where δ is reported), SCAN the
scanned surface, already registered into the reference frame (or pass ``--transform
transform.json`` from ``wovenscan register``: its ``matrix`` maps scan to reference).

Writes into DIR: ``deviation.json`` (``lbar`` in mm; ``max``, ``mean``, ``rms``, ``p95``,
``hausdorff``, ``coverage`` in δ/L̄; counts, coverage radius, surface model, provenance),
``deviation_nodes.ply`` / ``.vtp`` (per-node ``delta_mm``, ``delta_rel``, ``covered``)
and ``deviation_map.png`` (colour bar in δ/L̄; uncovered nodes grey).

L̄: ``--lbar``, else an ``lbar`` key in ``REFERENCE`` with a ``.json`` suffix (as written
by ``wovenscan simulate rest``), else the mean of ``patch_lengths`` in a ``scene.toml``
beside the reference.
"""

from __future__ import annotations

from ._pair import add_pair_arguments, add_swapped_ok, check_pair

#: a SCAN covering fewer of REFERENCE's nodes than this was not registered onto it: even
#: a partial scan of one patch of a Bi3 covers a third of the nodes
MIN_COVERAGE = 0.10
#: nor one whose median δ exceeds this fraction of L̄ (the paper's rest shapes match
#: their scans to well under 1 % of L̄; 10 % is a different pose, not a deviation)
MAX_MEDIAN_DELTA_REL = 0.10

HELP = "per-node deviation δ/L̄ of a simulated surface from a registered scan (+ PNG map)"


def add_arguments(parser) -> None:
    add_pair_arguments(parser, "scan registered into REFERENCE's frame (or pass --transform)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--lbar", type=float, default=None, metavar="MM",
                        help="L̄, the mean patch side length (mm)")
    parser.add_argument("--unit", default=None, help="unit of SCAN (default: from the file or guessed)")
    parser.add_argument("--reference-unit", default=None, help="unit of REFERENCE (default: from the file)")
    parser.add_argument("--transform", default=None, metavar="JSON",
                        help="transform.json whose 'matrix' maps SCAN into the reference frame")
    parser.add_argument("--coverage-radius", type=float, default=None, metavar="MM",
                        help="coverage radius (mm); default from the scan's spacing")
    parser.add_argument("--model", default="quadric", choices=("quadric", "plane"),
                        help="surface model for point-cloud scans (default quadric)")
    parser.add_argument("--no-png", action="store_true", help="skip the PNG map")
    parser.add_argument("--view", default="iso", choices=("iso", "xy", "xz", "yz"),
                        help="camera of the PNG map (default iso)")
    add_swapped_ok(parser)


def _lbar(args, reference_path):
    from pathlib import Path
    import json

    from ..errors import InputError

    if args.lbar is not None:
        return float(args.lbar), "--lbar"
    side = Path(reference_path).with_suffix(".json")
    if side.is_file():
        try:
            doc = json.loads(side.read_text())
        except (OSError, ValueError):
            doc = {}
        if isinstance(doc, dict) and isinstance(doc.get("lbar"), (int, float)):
            return float(doc["lbar"]), str(side)
    folder = Path(reference_path).resolve().parent
    if (folder / "scene.toml").is_file():
        from ..io import read_manifest

        man = read_manifest(folder, check_files=False)
        pl = man.prototype.patch_lengths
        if pl:
            return float(sum(pl) / len(pl)), str(folder / "scene.toml")
    raise InputError(f"--lbar: L̄ (mm) is needed: pass --lbar, or put an 'lbar' key in {side.name} "
                     f"beside {Path(reference_path).name}")


def read_transform(path):
    """The 4x4 ``matrix`` of a transform.json (rigid or similarity)."""
    import json
    from pathlib import Path

    import numpy as np

    from ..errors import InputError

    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except FileNotFoundError:
        raise InputError(f"{p}: transform file not found") from None
    except (OSError, ValueError) as exc:
        raise InputError(f"{p}: cannot read the transform ({exc})") from None
    if not isinstance(doc, dict) or "matrix" not in doc:
        raise InputError(f"{p}: no 'matrix' key (expected a 4x4 list of rows)")
    try:
        T = np.array(doc["matrix"], dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{p}: 'matrix' is not numeric") from None
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise InputError(f"{p}: 'matrix' must be 4x4 finite numbers, got shape {T.shape}")
    if not np.allclose(T[3], [0, 0, 0, 1]):
        raise InputError(f"{p}: 'matrix' last row must be 0 0 0 1")
    return T


def _check_registered(res, args) -> None:
    import numpy as np

    from ..errors import InputError

    d = np.asarray(res.delta_rel, dtype=np.float64)
    med = float(np.median(d[np.isfinite(d)])) if np.isfinite(d).any() else float("inf")
    if res.coverage >= MIN_COVERAGE and med <= MAX_MEDIAN_DELTA_REL:
        return
    what = ("after --transform: is it the transform of this pair (`wovenscan register REFERENCE "
            "SCAN`), and are the units right?" if args.transform else
            "was it registered? Run `wovenscan register REFERENCE SCAN --out DIR` and pass "
            "--transform DIR/transform.json (or DIR's registered scan)")
    raise InputError(f"deviation: SCAN {args.scan} does not lie on REFERENCE {args.reference} "
                     f"(median δ/L̄ {med:.3g}, {100 * res.coverage:.1f}% of the nodes covered within "
                     f"{res.coverage_radius:.3g} mm); {what}")


def run(args) -> int:
    from pathlib import Path

    from .. import __version__
    from ..deviation import compute_deviation, write_deviation_outputs
    from ..files import file_hash
    from ..io import read_scan

    out = Path(args.out)
    ref = read_scan(args.reference, unit=args.reference_unit)
    scan = read_scan(args.scan, unit=args.unit)
    check_pair(ref, scan, args, "deviation")
    lbar, lbar_src = _lbar(args, args.reference)
    T = None
    if args.transform:
        T = read_transform(args.transform)
        scan = scan.transformed(T)
    res = compute_deviation(ref.points, scan, lbar=lbar, coverage_radius=args.coverage_radius,
                            reference_faces=ref.faces, surface_model=args.model)
    _check_registered(res, args)
    inputs = {"reference": args.reference, "scan": args.scan}
    if args.transform:
        inputs["transform"] = args.transform
    extra = {
        "lbar_source": lbar_src,
        "reference": {"file": str(args.reference), "n_nodes": ref.n_points, "n_faces": ref.n_faces,
                      "unit": ref.unit},
        "scan": {"file": str(args.scan), "n_points": scan.n_points, "is_mesh": scan.is_mesh,
                 "unit": scan.unit, "unit_guessed": scan.unit_guessed},
        "transform": None if T is None else T.tolist(),
        "files": {"nodes_ply": "deviation_nodes.ply", "nodes_vtp": "deviation_nodes.vtp",
                  "png": None if args.no_png else "deviation_map.png"},
        "provenance": {"package": "wovenscan", "version": __version__,
                       "inputs": {k: {"path": str(v), "sha256": file_hash(v)} for k, v in inputs.items()},
                       "parameters": {"lbar": lbar, "coverage_radius": args.coverage_radius,
                                      "model": args.model, "unit": args.unit,
                                      "reference_unit": args.reference_unit}},
    }
    write_deviation_outputs(res, ref.points, ref.faces, out, stem="deviation", summary_extra=extra,
                            picture=not args.no_png, title=Path(args.scan).stem, view=args.view)
    print(f"max δ/L̄ = {res.max:.4g}, mean = {res.mean:.4g}, RMS = {res.rms:.4g}, p95 = {res.p95:.4g}, "
          f"Hausdorff/L̄ = {res.hausdorff:.4g}, coverage = {100 * res.coverage:.1f}% "
          f"(L̄ = {lbar:.4g} mm, {res.surface_model}) -> {out / 'deviation.json'}")
    return 0
