"""``wovenscan batch ROOT...``: process many scan folders in parallel (local or Dask)."""

from __future__ import annotations

HELP = "process many scan folders in parallel (local processes or a Dask cluster)"


def add_arguments(parser) -> None:
    parser.add_argument("roots", nargs="+", metavar="ROOT",
                        help="scan folders, or folders containing scan folders")
    parser.add_argument("-j", "--workers", type=int, default=2,
                        help="local worker processes (default 2; 0 = in this process)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="send the tasks to this Dask scheduler (e.g. tcp://host:8786)")
    parser.add_argument("--order", choices=("longest-first", "given"), default="longest-first",
                        help="hand folders out by decreasing estimated cost (default) or in "
                             "the order found")
    parser.add_argument("--force", action="store_true", help="recompute every stage")
    parser.add_argument("--cache", default=None, metavar="DIR",
                        help="one stage cache for all folders (default $WOVENSCAN_CACHE_DIR, "
                             "else each FOLDER/.wovenscan-cache)")
    parser.add_argument("--no-pictures", action="store_true", help="skip the PNG maps")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    import sys

    from ..pipeline.executor import batch

    res = batch(args.roots, workers=args.workers, scheduler=args.scheduler, force=args.force,
                pictures=not args.no_pictures, progress=not args.no_progress, order=args.order,
                cache_dir=args.cache)
    for o in res.ok:
        v = o.value
        state = f"ran {len(v['computed'])} stage(s)" if v["computed"] else "up to date"
        print(f"ok      {o.item}: {state}; report: {v['report']}")
    for o in res.failed:
        print(f"FAILED  {o.item}: {o.error}", file=sys.stderr)
    print(f"{len(res.ok)} of {len(res.outcomes)} folder(s) processed in {res.seconds:.1f} s"
          + (f"; {len(res.failed)} failed" if res.failed else ""))
    return 1 if res.failed else 0
