"""``wovenscan regress BASELINE RESULTS``: compare metrics to a stored baseline.

Prints a table of drifts; exit 0 when every metric is within its tolerance, 1 when any
drifted or is missing, 2 for a malformed or missing file. ``--write-baseline PATH``
writes a new baseline from RESULTS (keeping BASELINE's tolerances where it has them).
"""

from __future__ import annotations

HELP = "compare curvature/damage metrics against a baseline (exit 1 on drift)"


def add_arguments(parser) -> None:
    parser.add_argument("baseline", metavar="BASELINE", help="baseline JSON file")
    parser.add_argument("results", metavar="RESULTS",
                        help="results JSON (same layout, or a curvature.json/damage.json) or a folder")
    parser.add_argument("--subset", action="store_true",
                        help="compare only the baseline datasets present in RESULTS")
    parser.add_argument("--json", default=None, metavar="PATH", help="also write the report as JSON")
    parser.add_argument("--write-baseline", default=None, metavar="PATH",
                        help="write a baseline from RESULTS with BASELINE's tolerances")


def run(args) -> int:
    from ..curvature import regress
    from ..files import write_json_atomic

    rep = regress.compare(args.baseline, args.results, subset=args.subset)
    print(rep.table())
    if args.json:
        write_json_atomic(args.json, rep.to_dict())
    if args.write_baseline:
        base = regress.load_baseline(args.baseline)
        res = regress.load_results(args.results)
        keep = {ds: {m: v for m, v in mets.items() if m in base.get(ds, mets)} for ds, mets in res.items()}
        rtol = {m: s.rtol for specs in base.values() for m, s in specs.items()}
        atol = {m: s.atol for specs in base.values() for m, s in specs.items()}
        regress.write_baseline(args.write_baseline, regress.make_baseline(keep, rtol=rtol, atol=atol))
    return 0 if rep.passed else 1
