"""The (REFERENCE, SCAN) pair of ``register`` and ``deviation`` (helper, not a command).

Both commands take the reference first, as ``damage INITIAL UNLOADED`` and ``regress
BASELINE RESULTS`` take the fixed side first. A reference is the simulated (or CAD)
surface, a mesh; a scan is usually a point cloud. A point-cloud REFERENCE with a
mesh SCAN is therefore almost always a swapped pair, and is refused with a message
saying so (``--swapped-ok`` accepts it).
"""

from __future__ import annotations

from ..errors import InputError


def add_pair_arguments(parser, scan_help: str) -> None:
    parser.add_argument("reference", metavar="REFERENCE",
                        help="reference surface: the simulated rest shape or a CAD mesh (first)")
    parser.add_argument("scan", metavar="SCAN", help=scan_help)


def add_swapped_ok(parser) -> None:
    parser.add_argument("--swapped-ok", action="store_true",
                        help="accept a point-cloud REFERENCE with a mesh SCAN (refused by default as "
                             "a likely swapped pair)")


def check_pair(ref, scan, args, command: str) -> None:
    """Refuse a likely swapped pair: REFERENCE a point cloud, SCAN a mesh."""
    if getattr(args, "swapped_ok", False) or ref.is_mesh or not scan.is_mesh:
        return
    raise InputError(f"{command}: REFERENCE {args.reference} is a point cloud and SCAN {args.scan} "
                     f"a mesh: are they swapped? The order is `wovenscan {command} REFERENCE SCAN` "
                     f"(reference first); --swapped-ok if this is what you mean")
