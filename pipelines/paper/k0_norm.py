"""Item 3: K_0,norm = K_cont / K_woven of Bi2, Bi3, Bi5, Bi6 and the column, one set-up for all."""

from __future__ import annotations

import numpy as np

from .convergence import richardson
from .stiffness import corner_stiffness
from .table import Table


#: mesh levels per corner (mm) for K_0,norm
LEVELS_K0NORM = {"full": {2: (6.5, 3.25, 1.625), 3: (6.5, 3.25, 1.625), 5: (6.5, 3.25), 6: (6.5, 3.25)},
                 "quick": {2: (6.5, 3.25), 3: (6.5, 3.25), 5: (6.5,), 6: (6.5,)}}


def item3(T: Table, hs, details, log, bi3_runs=None, column_runs=None, quick=False):
    """K_0,norm with one set-up for every structure, the test's: each corner clamped by jaws
    at its n vertices (radius 0.1 L-bar) and pressed by a bonded frictionless rigid plate on
    its apex region (``linear_stiffness(load_model="plate")``), the column between rigid
    plates on its end faces (item col). Runs the column only with item col (``--only col,3``)."""
    ratios = {}
    lv = LEVELS_K0NORM["quick" if quick else "full"]
    for n in (2, 3, 5, 6):
        if n == 3 and bi3_runs is not None:
            rw, rc = bi3_runs[True], bi3_runs[False]
        else:
            rw = [corner_stiffness(n, h, woven=True, loads=("axial",)) for h in lv[n]]
            rc = [corner_stiffness(n, h, woven=False, loads=("axial",)) for h in lv[n]]
        for a, b in zip(rw, rc):
            log(f"  Bi{n} h={a['h']:g}: K_ax,plate woven {a['axial_plate']['k0']:.4g} cont "
                f"{b['axial_plate']['k0']:.4g} rest conv {a['rest_converged']}/{b['rest_converged']}")
        conv = all(r["rest_converged"] for r in rw + rc)
        c = richardson([r["h"] for r in rw], [b["axial_plate"]["k0"] / a["axial_plate"]["k0"]
                                              for a, b in zip(rw, rc)])
        ratios[f"Bi{n}"] = c
        T.add("3", f"Bi{n} K_0,norm = K_cont/K_woven (axial, rigid plate)", "1..8 (Fig. 2f)", c, fmt="{:.3f}",
              note="" if conv else "a rest shape did not converge at some level")
        T.notes.append(f"Bi{n} axial set-up (solver `linear_stiffness`, load_model='plate'): "
                       f"{rw[-1]['axial_plate']['bc']}")
    if column_runs is not None:
        kw = np.array([r["axial"]["k0"] for r in column_runs[True]])
        kc = np.array([r["axial"]["k0"] for r in column_runs[False]])
        ratios["column8"] = c = richardson([r["h"] for r in column_runs[True]], kc / kw)
        T.add("3", "column8 K_0,norm = K_cont/K_woven (axial, rigid plates on the end faces)", "1..8 (Fig. 2f)",
              c, fmt="{:.3f}")
    vals = np.array([c["value"] for c in ratios.values()])
    errs = np.array([c["error"] for c in ratios.values()])
    T.add("3", f"average K_0,norm of continuous ({', '.join(ratios)}), axial, rigid plates", "1.436",
          float(vals.mean()), fmt="{:.3f}")
    T.rows[-1]["disc_error"] = (f"{np.sqrt(np.sum(errs ** 2)) / len(errs):.2g}" if np.isfinite(errs).all()
                                else "n/a (single-level parts)")
    T.rows[-1]["h_mm"] = ", ".join(sorted({f"{c['h']:g}" for c in ratios.values()}))
    details["k0_norm"] = {"plate": ratios}
    return ratios


if __name__ == "__main__":  # python -m pipelines.paper.k0_norm [--quick] [--out DIR]: item 3 alone
    from .run import run_item

    run_item("3")
