#!/usr/bin/env python
"""The shell triangle with and without its fit-residual stabilisation, against closed forms.

Point loads (:mod:`wovenscan.solver.pointload`, perturbed Delaunay meshes): the deflection under a
central load on the simply supported square (Timoshenko: 0.0116 P a²/D) for the plate element, ebst
without and with the stabilisation, and on the clamped disc (P a²/16πD) for ebst without and with;
the observed order between successive meshes. With ``--course``, the shell obstacle course
(:mod:`wovenscan.solver.shellcourse`, every case and mesh family) for ebst without and with it.

Usage: ``python pipelines/bench_shell_stabilisation.py [--sizes 8,16,32,64] [--course 18,35,70]``.
Writes ``pipelines/results/shell_stabilisation.{md,csv}`` (and ``shell_stabilisation_course.*``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
from pipelines._tables import write_results  # noqa: E402
from pipelines.bench_corner_bending_rest import _stabilisation  # noqa: E402
from wovenscan.solver.pointload import point_load_plate  # noqa: E402
from wovenscan.solver.shellcourse import CASES, run_case  # noqa: E402
from wovenscan.solver.testmeshes import MESH_FAMILIES  # noqa: E402

POINT_VARIANTS = {"square_simply_supported": (("plate", True), ("ebst", False), ("ebst", True)),
                  "disc_clamped": (("ebst", False), ("ebst", True))}


def _orders(ratios, sizes):
    e = np.abs(np.asarray(ratios) - 1.0)
    return [float("nan")] + [float(np.log(e[i - 1] / e[i]) / np.log(sizes[i] / sizes[i - 1]))
                             for i in range(1, len(e))]


def point_loads(sizes):
    rows = []
    for shape, variants in POINT_VARIANTS.items():
        for bending, stab in variants:
            res = []
            for n in sizes:
                t0 = time.process_time()
                r = point_load_plate(shape, n, bending=bending, stabilised=stab)
                res.append((r, time.process_time() - t0))
            for (r, cpu), n, p in zip(res, sizes, _orders([r.ratio for r, _ in res], sizes)):
                rows.append({"shape": shape, "element": r.family, "n": n, "nodes": r.n_nodes, "ratio": r.ratio,
                             "order": p, "cpu_s": cpu})
                print(rows[-1], flush=True)
    return rows


def course(sizes):
    rows = []
    for case in CASES:
        for fam in MESH_FAMILIES:
            for stab in (False, True):
                with _stabilisation(stab):
                    rat = [run_case(case, fam, n).ratio for n in sizes]
                rows.append({"case": case, "mesh": fam, "element": "ebst+stab" if stab else "ebst",
                             **{f"n{n}": v for n, v in zip(sizes, rat)}, "order": _orders(rat, sizes)[-1]})
                print(rows[-1], flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="8,16,32,64", help="cells per side / rings of the point-load meshes")
    ap.add_argument("--course", default="", help="obstacle-course sizes (cells per side), e.g. 18,35,70")
    args = ap.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",")]
    head = ["2-core machine shared with other sessions while this ran (CPU seconds indicative)."]
    write_results("shell_stabilisation", point_loads(sizes), [
        "# Point loads on perturbed Delaunay meshes: deflection under the load / closed form", "",
        f"`python pipelines/bench_shell_stabilisation.py --sizes {args.sizes}`; square: simply supported, "
        "0.0116 P a²/D (Timoshenko & Woinowsky-Krieger, Table 23); disc: clamped, P a²/16πD. ebst+stab: the "
        "fit-residual stabilisation on; order: observed order of the error from the previous mesh. " + head[0], ""], [
        ("plate", lambda r: r["shape"]), ("element", lambda r: r["element"]), ("n", lambda r: r["n"]),
        ("nodes", lambda r: r["nodes"]), ("w / closed form", lambda r: f"{r['ratio']:.5f}"),
        ("order", lambda r: "" if np.isnan(r["order"]) else f"{r['order']:.2f}"),
        ("CPU s", lambda r: f"{r['cpu_s']:.2f}")])
    if args.course:
        cs = [int(s) for s in args.course.split(",")]
        write_results("shell_stabilisation_course", course(cs), [
            "# Shell obstacle course: ebst without and with the stabilisation (computed / reference)", "",
            f"`python pipelines/bench_shell_stabilisation.py --course {args.course}` (references and meshes as in "
            "`shells.md`; order: observed order of the error between the two finest meshes). " + head[0], ""], [
            ("case", lambda r: r["case"]), ("mesh", lambda r: r["mesh"]), ("element", lambda r: r["element"])]
            + [(f"n={n}", lambda r, n=n: f"{r[f'n{n}']:.4f}") for n in cs]
            + [("order", lambda r: f"{r['order']:.2f}")])
    return 0


if __name__ == "__main__":
    sys.exit(main())
