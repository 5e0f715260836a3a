"""Benchmark of the self-morphed rest shape: systematic mode search against multi-start.

For every case (Bi2-Bi8 corners at two mesh sizes; ``--assemblies`` adds column8,
elbow and surface_I) the rest shape is solved in the same process by

- ``deflation`` (today's default, :mod:`wovenscan.solver.restmodes`): k-wave seeds,
  coarse-mesh and thickness continuation, modified Newton on positive definite shifts,
  chord steps, deflation of the modes already found;
- ``multistart`` (the previous default): the embedding plus three randomly perturbed
  starts for n > 4 (one start otherwise), each by line-search Newton;

one after the other, so that the shared machine's load hits both alike. Per method:
wall time, Newton iterations, numeric factorisations (the old path's counted by
wrapping its solver), energies of the kept mode and of the other modes found, their
wave numbers and the kept mode's stability.

Usage: ``python pipelines/bench_restshape.py [--h 5 10] [--corners 2 3 4 5 6 7 8]
[--assemblies [NAME ...]] [--quick] [--name NAME]``; ``target_s`` is the issue's target
(Bi5-Bi8 at h = 5 mm: 10 s; an assembly: 5 x its corner count x Bi3's time at the same
h in the same run, so run Bi3 with the assemblies). Writes ``pipelines/results/NAME.{md,csv}``
(default ``restshape``).
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from wovenscan.geometry import corner_mesh  # noqa: E402
from wovenscan.solver import rest_shape  # noqa: E402
from wovenscan.solver import solve as solve_mod  # noqa: E402

RESULTS = ROOT / "pipelines" / "results"
FIELDS = ("case", "h", "vertices", "bending", "method", "time_s", "cpu_s", "target_s", "target_cpu_s", "iterations", "factorizations", "energy",
          "waves", "stable", "lowest_eigenvalue", "modes", "other_modes", "max_seam_strain", "converged",
          "load_1min")
#: the issue's targets (s): Bi5-Bi8 at h = 5 mm, and an assembly within this many times its
#: corner count x Bi3's time at the same h (same run)
TARGET_SADDLE_S, TARGET_ASSEMBLY_PER_CORNER = 10.0, 5.0


class _CountSolves:
    """Counts the numeric factorisations of the line-search Newton path (one per
    ``_System.solve`` call) while active."""

    def __enter__(self):
        self.n = 0
        self._orig = solve_mod._System.solve
        counter = self

        def counted(sys_, K, b):
            counter.n += 1
            return counter._orig(sys_, K, b)

        solve_mod._System.solve = counted
        return self

    def __exit__(self, *exc):
        solve_mod._System.solve = self._orig


def _sheet(case: str, h: float):
    if case.startswith("Bi"):
        return corner_mesh(int(case[2:]), h=h)
    from wovenscan.geometry import assembly_mesh

    return assembly_mesh(case, h=h)


def _run(sheet, method: str, bending: str | None = None) -> dict:
    section = {"bending": bending} if bending else None
    with _CountSolves() as cnt:
        t0, c0 = time.perf_counter(), time.process_time()
        if method == "survey":
            r = rest_shape(sheet, method="deflation", survey=True, section=section)
        else:
            r = rest_shape(sheet, method=method, section=section)
        t, c = time.perf_counter() - t0, time.process_time() - c0
    st = r.stats or {}
    kept = next((m for m in r.modes if abs(m["energy"] - r.energy) <= 1e-12 * abs(r.energy)), None)
    others = [m for m in r.modes if m is not kept]
    fact = st.get("factorizations", cnt.n) if method != "multistart" else cnt.n
    return {"method": method, "time_s": round(t, 2), "cpu_s": round(c, 2), "iterations": int(st.get("iterations", r.iterations)),
            "factorizations": int(fact), "energy": r.energy,
            "waves": kept["waves"] if kept else "", "stable": kept.get("stable", "") if kept else "",
            "lowest_eigenvalue": kept.get("lowest_eigenvalue", "") if kept else "",
            "modes": len(r.modes),
            "max_seam_strain": kept.get("max_seam_strain", r.max_seam_strain) if kept else r.max_seam_strain,
            "other_modes": "; ".join(f"{m['energy']:.4f} (k={m['waves']}{_stab(m)})" for m in others),
            "converged": r.converged, "load_1min": round(os.getloadavg()[0], 1)}


def _stab(m) -> str:
    """", stable"/", unstable" and the lowest eigenvalue of a mode that has them."""
    if "stable" not in m:
        return ""
    return f", {'stable' if m['stable'] else 'unstable'} {m['lowest_eigenvalue']:.2g}"


def _target(case, h, sheet, method, rows, key="time_s"):
    """The issue's time target of a case (s), or "" where it has none (or no Bi3 of the
    same h and method ran before it); ``key`` "cpu_s": the assembly's target from Bi3's
    CPU time (the fairer comparison on a shared machine)."""
    if case in ("Bi5", "Bi6", "Bi7", "Bi8") and h == 5.0:
        return TARGET_SADDLE_S
    if case.startswith("Bi"):
        return ""
    bi3 = next((r for r in rows if r["case"] == "Bi3" and r["h"] == h and r["method"] == method), None)
    n = int(sheet.meta.get("n_units", 0)) if isinstance(sheet.meta, dict) else 0
    return round(TARGET_ASSEMBLY_PER_CORNER * n * bi3[key], 2) if bi3 and n else ""


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.6g}" if abs(v) < 1e4 else f"{v:.4g}"
    return str(v)


def _write(rows, header, name):
    RESULTS.mkdir(parents=True, exist_ok=True)
    with open(RESULTS / f"{name}.csv.tmp", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        w.writeheader()
        for r in rows:
            w.writerow({k: r.get(k, "") for k in FIELDS})
    os.replace(RESULTS / f"{name}.csv.tmp", RESULTS / f"{name}.csv")
    lines = [header, "", "| " + " | ".join(FIELDS) + " |", "|" + "---|" * len(FIELDS)]
    lines += ["| " + " | ".join(_fmt(r.get(k, "")) for k in FIELDS) + " |" for r in rows]
    # speed-up per case
    lines += ["", "| case | h | multistart / deflation time | energy deflation − multistart (N·mm) | "
              "modes deflation / multistart |", "|---|---|---|---|---|"]
    by = {}
    for r in rows:
        by.setdefault((r["case"], r["h"], r.get("bending", "")), {})[r["method"]] = r
    for (case, h, _), d in by.items():
        if "deflation" in d and "multistart" in d:
            a, b = d["deflation"], d["multistart"]
            lines.append(f"| {case} | {h:g} | {b['time_s'] / max(a['time_s'], 1e-9):.2f}x | "
                         f"{a['energy'] - b['energy']:+.3e} | {a['modes']} / {b['modes']} |")
    tmp = RESULTS / f"{name}.md.tmp"
    tmp.write_text("\n".join(lines) + "\n")
    os.replace(tmp, RESULTS / f"{name}.md")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--h", type=float, nargs="+", default=[5.0, 10.0], help="mesh sizes (mm)")
    ap.add_argument("--corners", type=int, nargs="+", default=[2, 3, 4, 5, 6, 7, 8])
    ap.add_argument("--assemblies", nargs="*", default=None,
                    help="add assemblies (no names: column8, elbow, surface_I)")
    ap.add_argument("--assembly-max-vertices", type=int, default=60000,
                    help="skip an assembly mesh with more vertices (default 60000)")
    ap.add_argument("--quick", action="store_true", help="Bi3 and Bi5 at h = 10 only")
    ap.add_argument("--methods", nargs="+", default=["deflation", "multistart"],
                    choices=["deflation", "survey", "multistart"],
                    help="methods to run (default deflation and multistart; survey: deflation with survey=True)")
    ap.add_argument("--bending", nargs="+", default=[""], choices=["", "plate", "ebst"],
                    help="bending elements of the woven section (default: the default section only)")
    ap.add_argument("--name", default="restshape", help="table name under pipelines/results/ (default restshape)")
    args = ap.parse_args(argv)
    assemblies = [] if args.assemblies is None else (args.assemblies or ["column8", "elbow", "surface_I"])
    cases = [f"Bi{n}" for n in args.corners] + assemblies
    hs = args.h
    if args.quick:
        cases, hs = ["Bi3", "Bi5"], [10.0]
    rest_shape(corner_mesh(3, h=10.0))  # load the compiled kernels
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip()
    load0 = os.getloadavg()[0]
    t_start = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    rows = []
    for h in hs:
        for case in cases:
            sheet = _sheet(case, h)
            if not case.startswith("Bi") and sheet.n_vertices > args.assembly_max_vertices:
                print(f"skipped {case} at h={h:g}: {sheet.n_vertices} vertices", flush=True)
                continue
            for bending, method in ((b, m) for b in args.bending for m in args.methods):
                row = {"case": case, "h": h, "vertices": sheet.n_vertices, "bending": bending or "default",
                       **_run(sheet, method, bending or None)}
                row["target_s"] = _target(case, h, sheet, method, rows)
                row["target_cpu_s"] = _target(case, h, sheet, method, rows, "cpu_s")
                rows.append(row)
                print(" ".join(f"{k}={_fmt(row.get(k, ''))}" for k in FIELDS), flush=True)
            header = (f"# Rest shape: systematic mode search (deflation) vs multi-start\n\n"
                      f"`python pipelines/bench_restshape.py {' '.join(argv or sys.argv[1:])}`, commit {commit}, "
                      f"started {t_start}, load average {load0:.1f} at start, {os.getloadavg()[0]:.1f} now "
                      f"(2-core machine shared with other sessions: compare the two methods within a case, "
                      f"they ran back to back). Energies in N·mm, times in s; `iterations`: Newton "
                      f"iterations of all starts/seeds (deflation: coarse and fine levels together); "
                      f"`factorizations`: numeric LDLᵀ factorisations (shifted retries included).")
            _write(rows, header, args.name)
    return 0


if __name__ == "__main__":
    sys.exit(main())
