"""The paper reproduction's driver: item selection, guarded runs, the table and details written."""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from .bi3_stiffness import item2
from .boundary_variant import item_bc
from .column import item2_column
from .common import ITEM_ORDER, ROOT
from .compression import item7
from .convergence import plot_convergence
from .k0_norm import item3
from .metasurfaces import item6, plot_metasurfaces
from .rest_shapes import item1, plot_rest_shapes
from .sensitivity import item4
from .table import Table
from .woven_arm import item5


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return o.tolist() if o.size < 64 else f"<array {o.shape}>"
    if isinstance(o, (np.floating, np.integer, np.bool_)):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


def merge_runs(dirs, out: Path) -> Table:
    """Combine the tables of several runs (each its own ``--out`` folder, e.g. run in
    parallel with different ``--only``) into ``out``: rows, convergence levels, notes,
    modes and details in the order given; each run's mode line says which rows it made."""
    T = Table()
    modes, details = [], {}
    for d in map(Path, dirs):
        with open(d / "paper_table.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        T.rows += rows
        with open(d / "paper_convergence.csv", newline="") as fh:
            T.levels += [{"item": r["item"], "quantity": r["quantity"], "h": float(r["h"]),
                          "value": float(r["value"])} for r in csv.DictReader(fh)]
        txt = (d / "paper_table.md").read_text()
        items = sorted({r["item"] for r in rows}, key=lambda i: ITEM_ORDER.get(i, 99))
        modes += [line[:-1] + f" (items {', '.join(items)})." for line in txt.splitlines()
                  if line.startswith("Mode: ")]
        for line in txt.split("## Notes", 1)[1].splitlines():
            note = " ".join(line[2:].split())
            if line.startswith("- ") and note not in T.notes:
                T.notes.append(note)
        if (d / "paper_details.json").exists():
            details.update(json.loads((d / "paper_details.json").read_text()))
        for png in d.glob("paper_*.png"):
            (out / png.name).write_bytes(png.read_bytes())
    T.rows.sort(key=lambda r: ITEM_ORDER.get(r["item"], 99))
    if "metasurfaces" in details:
        plot_metasurfaces(details["metasurfaces"], out / "paper_metasurfaces.png")
    if T.levels:
        plot_convergence(T.levels, out / "paper_convergence.png",
                         [k for k in ("K_cont/K_woven", "E_stretch (woven)", "K_0 woven") if
                          any(k in r["quantity"] for r in T.levels)])
    import os
    import subprocess

    try:
        head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        head = "?"
    T.notes.append(f"Merged {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())} at commit {head} from "
                   f"{len(dirs)} run folder(s); load average at the merge "
                   f"{', '.join(f'{v:.1f}' for v in os.getloadavg())} (runs on a shared 2-core machine).")
    T.write(out, "# Paper reproduction: simulated quantities vs the paper (Tu & Filipov)",
            "pipelines/reproduce_paper.py --merge-from <the run folders above>",
            [m.replace("Mode: ", "Run: ", 1) for m in modes])
    (out / "paper_details.json").write_text(json.dumps(details, indent=1, default=str))
    return T


def run_item(key: str) -> None:
    """``python -m pipelines.paper.NAME [--quick] [--out DIR]``: that script's item alone
    (``--only key``), then exit with main's status."""
    raise SystemExit(main(["--only", key, *sys.argv[1:]]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Reproduce the paper's simulated results with mesh convergence.")
    ap.add_argument("--quick", action="store_true", help="two mesh levels, fewer cases (< ~3 min)")
    ap.add_argument("--out", default=str(ROOT / "pipelines" / "results"))
    ap.add_argument("--only", default="", help="comma-separated items to run (1,2,col,bc,3,4,5,6,7); the rows of the "
                    "other items already in --out/paper_table.csv are kept")
    ap.add_argument("--merge-from", default="", help="comma-separated --out folders of earlier runs: combine "
                    "their tables into --out (no computation)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.merge_from:
        merge_runs(args.merge_from.split(","), out).print()
        return 0
    quick = args.quick
    hs = (6.5, 3.25) if quick else (6.5, 3.25, 1.625)
    items = set(args.only.split(",")) if args.only else {"1", "2", "col", "bc", "3", "4", "5", "6", "7"}
    if quick and not args.only:  # the assemblies and the nonlinear item run only on request (--only)
        for it in ("col", "5", "6", "7"):
            items.discard(it)
    t_start = time.perf_counter()

    def log(msg):
        print(f"[{time.perf_counter() - t_start:7.1f} s] {msg}", flush=True)

    T = Table()
    details, figs = {"mesh_levels": hs, "mode": "quick" if quick else "full"}, {}
    bi3 = col = None

    def guarded(name, fn, *a):
        log(f"item {name} ...")
        t0 = time.perf_counter()
        try:
            r = fn(*a)
            details.setdefault("times_s", {})[name] = time.perf_counter() - t0
            log(f"item {name} done in {time.perf_counter() - t0:.1f} s")
            return r
        except Exception as exc:  # noqa: BLE001 - report and go on with the other items
            details.setdefault("failures", {})[name] = traceback.format_exc()
            T.add(name, f"item {name}", "", f"FAILED: {type(exc).__name__}: {exc}")
            log(f"item {name} FAILED: {exc}")
            return None

    if "1" in items:
        guarded("1", item1, T, hs, details, figs, log, quick)
    if "2" in items:
        bi3 = guarded("2", item2, T, hs, details, log)
    if "col" in items:
        # the woven column's rest shape needs hundreds of Newton iterations: one level
        # (h = 6.5 mm) with --quick, two (6.5, 3.25 mm) otherwise
        col = guarded("col", item2_column, T, hs[:1] if quick else hs[:2], details, log)
    if "bc" in items:
        guarded("bc", item_bc, T, hs, details, log, quick)
    if "3" in items:
        guarded("3", item3, T, hs, details, log, bi3, col, quick)
    for key, fn in (("4", item4), ("5", item5), ("6", item6), ("7", item7)):
        if key in items:
            guarded(key, fn, T, hs, details, log, quick)
    total = time.perf_counter() - t_start
    T.notes[:0] = NOTES
    T.notes.append(f"Run time {total:.0f} s ({'--quick' if quick else 'full'}), mesh levels h = "
                   f"{', '.join(f'{h:g}' for h in hs)} mm.")
    if "rest" in figs:
        plot_rest_shapes(figs["rest"], out / "paper_rest_shapes.png")
    if "metasurfaces" in details:
        plot_metasurfaces(_jsonable(details["metasurfaces"]), out / "paper_metasurfaces.png")
    if T.levels and not args.only:
        plot_convergence(T.levels, out / "paper_convergence.png",
                         [k for k in ("K_cont/K_woven", "E_stretch (woven)", "K_0 woven") if
                          any(k in r["quantity"] for r in T.levels)])
    cmd = "pipelines/reproduce_paper.py" + (" --quick" if quick else "") + (f" --only {args.only}" if args.only else "")
    prev_modes = T.merge_previous(out, items, NOTES) if args.only else []
    T.write(out, "# Paper reproduction: simulated quantities vs the paper (Tu & Filipov)", cmd, prev_modes)
    dj = out / "paper_details.json"
    merged = {}
    if args.only and dj.exists():
        try:
            merged = json.loads(dj.read_text())
        except ValueError:
            merged = {}
    new = _jsonable(details)
    for key in ("times_s", "failures"):  # per item: this run's entries replace the earlier ones
        per_item = {k: v for k, v in merged.get(key, {}).items() if k not in items}
        per_item.update(new.get(key, {}))
        if key == "failures":  # an earlier failure of an item that has results now is history
            done = {r["item"] for r in T.rows if r["wovenscan"] != "not computed"}
            per_item = {k: v for k, v in per_item.items() if k not in done or k in new.get(key, {})}
        new[key] = per_item
    merged.update(new)
    dj.write_text(json.dumps(merged, indent=1, default=str))
    if T.levels and args.only:
        plot_convergence(T.levels, out / "paper_convergence.png",
                         [k for k in ("K_cont/K_woven", "E_stretch (woven)", "K_0 woven") if
                          any(k in r["quantity"] for r in T.levels)])
    T.print()
    log(f"wrote {out / 'paper_table.md'} ({total:.0f} s)")
    return 0


NOTES = [
    "Geometry: paper prototypes (5 ribbons of 13 x 0.1905 mm per group, 65 mm patch sides, dense weave); "
    "material Mylar E = 4900 MPa, nu = 0.38; continuous counterpart 2t = 0.381 mm (DESIGN.md), woven "
    "sections: membrane 2t, bending D/4 on overlaps and D/8 on single layers and ribbon lines.",
    "Discretisation error: Richardson estimate |Q(h) - Q(h/2)| / (2^p - 1) at the finest level, p observed "
    "from three levels where monotone, else p = 1 (conservative); 'non-monotone' uses the larger of the "
    "last two differences.",
    "Rest shapes: self-morphing by energy minimisation from the geometry's isometric start (solver "
    "`rest_shape`, 3-2-1 supports); for n > 4, on the coarsest level, `rest_shape(waves=(2, 3, 4))` also "
    "starts from the corner re-embedded as k = 2, 3, 4-wave saddles (where they can carry the sector), each "
    "run to convergence (up to 1000 Newton iterations, the stop reason recorded); the lowest-energy converged "
    "state is kept, the distinct converged states (energy within 1e-6 relative and same wave number = same "
    "state) are listed, and the margins over the next distinct state and over the lowest state with another "
    "wave number are reported; finer levels use the default start only.",
    "Gaussian curvature 'away from the centre' is the curvature of a least-squares quadric fitted to the "
    "vertices within L̄/2 of the centre (centre excluded): the sheet is developable (K = 0 pointwise away "
    "from the centre in the exact isometric limit), so the sign of the *global* curvature is what the "
    "paper's cone/saddle wording refers to; the sector angle (3D angle sum at the centre) gives the "
    "concentrated defect 360 - n 90 directly.",
]

