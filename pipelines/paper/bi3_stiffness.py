"""Item 2: Bi3 woven vs continuous linear stiffness and energy split."""

from __future__ import annotations

import numpy as np

from .convergence import richardson
from .stiffness import corner_stiffness
from .table import Table


def item2(T: Table, hs, details, log):
    """Bi3 woven vs continuous linear stiffness."""
    runs = {True: [], False: []}
    for h in hs:
        for woven in (True, False):
            r = corner_stiffness(3, h, woven=woven)
            runs[woven].append(r)
            log(f"  Bi3 {'woven' if woven else 'cont.'} h={h:g}: K_ax={r['axial']['k0']:.4g} "
                f"(Es {r['axial']['e_stretch']:.3f}) K_bend={r['bending']['k0']:.4g} "
                f"(Es {r['bending']['e_stretch']:.3f}) rest conv={r['rest_converged']} ({r['time_s']:.1f} s)")
    hh = [r["h"] for r in runs[True]]
    for load, pr, pes in (("axial", "≈ 1.5", "82%"), ("axial_disc", "≈ 1.5", "82%"), ("axial_jaws", "≈ 1.5", "82%"),
                          ("axial_plate", "≈ 1.5", "82%"),
                          ("bending", "≈ 3.5", "43%")):
        kw = [r[load]["k0"] for r in runs[True]]
        kc = [r[load]["k0"] for r in runs[False]]
        T.add("2", f"Bi3 {load} K_0 woven", "—", richardson(hh, kw), unit="N/mm")
        T.add("2", f"Bi3 {load} K_0 continuous", "—", richardson(hh, kc), unit="N/mm")
        T.add("2", f"Bi3 {load} K_cont/K_woven", pr, richardson(hh, np.array(kc) / np.array(kw)), fmt="{:.3f}")
        T.add("2", f"Bi3 {load} E_stretch (woven)", pes,
              richardson(hh, [100 * r[load]["e_stretch"] for r in runs[True]]), unit="%", fmt="{:.1f}")
        T.add("2", f"Bi3 {load} E_stretch (continuous)", "—",
              richardson(hh, [100 * r[load]["e_stretch"] for r in runs[False]]), unit="%", fmt="{:.1f}")
        T.notes.append(f"Bi3 {load} boundary conditions (solver `linear_stiffness`, finest mesh): "
                       f"{runs[True][-1][load]['bc']}")
    details["bi3_stiffness"] = {"woven": runs[True], "continuous": runs[False]}
    return runs


if __name__ == "__main__":  # python -m pipelines.paper.bi3_stiffness [--quick] [--out DIR]: item 2 alone
    from .run import run_item

    run_item("2")
