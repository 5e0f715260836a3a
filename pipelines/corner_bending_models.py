"""Woven and continuous Bi3 on the two bending elements and two diagonal patterns, under refinement.

A consistent bending element gives the same physics whatever the triangulation: for each
mesh size h, the rest shape (self-morphed, systematic search) and the linear K_0 and
E_stretch of the axial and bending load cases (pressure discs and clamp jaws of 0.1 L̄,
:func:`wovenscan.solver.linear_stiffness`) are computed with the shell triangle
(``ebst``, :mod:`wovenscan.solver.ebst`) and with the coupled-hinge plate triangle
(``plate``), on meshes whose cell diagonals are all parallel (``uniform``) or alternate
(``alternate``). The spread between the two patterns at one h is a lower bound of the
discretisation error; a consistent element's spread falls with h.

Usage: ``python pipelines/corner_bending_models.py [--h 5,2.5] [--bending ebst,plate] [--patch MM]
[--radius MM] [--out STEM]``. Writes ``pipelines/results/STEM.{csv,md}``
(default ``corner_bending_models``).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

RESULTS = ROOT / "pipelines" / "results"
FIELDS = ("woven", "bending", "h", "diagonal", "nodes", "rest_energy", "K_axial", "Es_axial", "K_bending",
          "Es_bending", "seconds")


def row(woven: bool, bending: str, h: float, diagonal: str, patch: float | None = None,
        radius: float | None = None) -> dict:
    """One rest shape and the two linear load cases of a Bi3 (``patch``: side length in mm, with
    two 13 mm ribbons per group; ``radius``: load disc and jaw radius, default 0.1 L̄)."""
    from wovenscan.geometry.mesh import corner_mesh
    from wovenscan.solver.corner_analysis import linear_stiffness, rest_shape

    t0 = time.perf_counter()
    section = {"bending": bending}
    geo = {} if patch is None else {"patch_lengths": patch, "ribbons": {"count": 2, "width": 13.0}}
    sheet = corner_mesh(3, h=h, woven=woven, diagonal=diagonal, **geo)
    rest = rest_shape(sheet, woven=woven, section=section)
    out = {"woven": woven, "bending": bending, "h": h, "diagonal": diagonal, "nodes": len(sheet.vertices),
           "rest_energy": float(rest.energy)}
    for load in ("axial", "bending"):
        r = linear_stiffness(sheet, load=load, woven=woven, rest=rest, section=section, load_radius=radius,
                             support_radius=radius)
        out[f"K_{load}"], out[f"Es_{load}"] = float(r.k0), float(r.e_stretch)
    out["seconds"] = time.perf_counter() - t0
    return out


def spread(rows, key):
    """Relative spread (max − min) / mean of ``key`` over the diagonal patterns of each group."""
    groups = {}
    for r in rows:
        groups.setdefault((r["woven"], r["bending"], r["h"]), []).append(r[key])
    return {g: (max(v) - min(v)) / (sum(v) / len(v)) for g, v in groups.items() if len(v) > 1}


def write(rows, argv, stem):
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / f"{stem}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    lines = ["# Bi3 on two bending elements and two diagonal patterns", "",
             f"`python pipelines/corner_bending_models.py {' '.join(argv)}` (Bi3, 65 mm patches unless --patch, "
             "Mylar 0.1905 mm ribbons, banded woven section, continuous 0.3556 mm; rest shape by the systematic "
             "search; linear K_0 about it with pressure discs and clamp jaws (0.1 L̄ unless --radius); "
             "E_stretch = share of the material "
             "energy). Spread = (max − min)/mean over the two diagonal patterns. 2-core machine, shared while "
             "this ran: seconds are indicative.", "",
             "| system | bending | h (mm) | diagonal | nodes | rest energy (N·mm) | K_0 axial (N/mm) | E_stretch axial "
             "| K_0 bending (N/mm) | E_stretch bending | s |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {'woven' if r['woven'] else 'continuous'} | {r['bending']} | {r['h']:g} | {r['diagonal']} | "
                     f"{r['nodes']} | {r['rest_energy']:.3f} | {r['K_axial']:.1f} | {r['Es_axial']:.3f} | "
                     f"{r['K_bending']:.4f} | {r['Es_bending']:.3f} | {r['seconds']:.0f} |")
    lines += ["", "| system | bending | h (mm) | spread rest energy | spread K_0 axial | spread K_0 bending "
              "| spread E_stretch bending |", "|---|---|---|---|---|---|---|"]
    sp = {k: spread(rows, k) for k in ("rest_energy", "K_axial", "K_bending", "Es_bending")}
    for g in sp["rest_energy"]:
        lines.append(f"| {'woven' if g[0] else 'continuous'} | {g[1]} | {g[2]:g} | "
                     + " | ".join(f"{100 * sp[k][g]:.1f} %" for k in sp) + " |")
    (RESULTS / f"{stem}.md").write_text("\n".join(lines) + "\n")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--h", default="5,2.5", help="mesh sizes (mm), comma-separated")
    ap.add_argument("--bending", default="ebst,plate", help="bending elements, comma-separated")
    ap.add_argument("--patch", type=float, default=None,
                    help="patch side (mm) of a smaller Bi3 with two 13 mm ribbons per group (default: the paper's)")
    ap.add_argument("--radius", type=float, default=None, help="load disc and clamp jaw radius (mm), default 0.1 L̄")
    ap.add_argument("--out", default="corner_bending_models", help="results file stem")
    args = ap.parse_args(argv)
    rows = []
    for h in (float(v) for v in args.h.split(",")):
        for woven in (True, False):
            for bending in args.bending.split(","):
                for diagonal in ("uniform", "alternate"):
                    rows.append(row(woven, bending, h, diagonal, args.patch, args.radius))
                    r = rows[-1]
                    print(f"{'woven' if woven else 'continuous'} {bending} h={h:g} {diagonal}: "
                          f"E_rest {r['rest_energy']:.3f}, K axial {r['K_axial']:.1f} ({r['Es_axial']:.3f}), "
                          f"K bending {r['K_bending']:.4f} ({r['Es_bending']:.3f}), {r['seconds']:.0f} s", flush=True)
                    write(rows, argv, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
