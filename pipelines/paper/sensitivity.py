"""Item 4: sensitivities of woven Bi3 (ribbon density, local pins, material moduli)."""

from __future__ import annotations

from wovenscan.geometry.ribbons import DEFAULT_PIN_RADIUS

from .common import MATERIALS
from .convergence import richardson
from .stiffness import corner_stiffness
from .table import Table


def item4(T: Table, hs, details, log, quick=False):
    """Sensitivities of woven Bi3: ribbon density, local pins, material moduli."""
    lv = (6.5,) if quick else (6.5, 3.25)  # quick: one level (no error estimate)
    out = {}
    # --- ribbon density: 5 x 13 mm (paper) vs 10 x 6.5 mm ribbons on the same 65 mm patches
    dens = {}
    # the pins' bonded discs scale with the ribbons (the 3 mm default would reach the bands of 6.5 mm ribbons)
    for label, rib, levels, sec in (("5 x 13 mm", None, lv, None),
                                    ("10 x 6.5 mm", {"count": 10, "width": 6.5}, (3.25,) if quick else (3.25, 1.625),
                                     {"pin_radius": DEFAULT_PIN_RADIUS * 6.5 / 13.0})):
        runs = [corner_stiffness(3, h, woven=True, ribbons=rib, section=sec) for h in levels]
        dens[label] = runs
        for load in ("axial_disc", "bending"):
            T.add("4", f"Bi3 woven {load} K_0, ribbons {label}", "narrower → slightly lower",
                  richardson([r["h"] for r in runs], [r[load]["k0"] for r in runs]), unit="N/mm")
        log(f"  density {label}: " + ", ".join(f"h={r['h']:g} K_ax={r['axial']['k0']:.4g} "
                                               f"K_b={r['bending']['k0']:.4g}" for r in runs))
    out["density"] = dens
    # --- local pins: extra pins per patch at internal crossings
    cont = [corner_stiffness(3, h, woven=False) for h in lv]
    pins = {}
    for k in (0, 2, 6, "all"):
        runs = [corner_stiffness(3, h, woven=True, extra_pins=k) for h in lv]
        pins[str(k)] = runs
        for load in ("axial_disc", "bending"):
            T.add("4", f"Bi3 {load} K_cont/K_woven, extra pins per patch = {k} "
                       f"({runs[-1]['pins']} pin nodes)", "more pins → toward 1",
                  richardson(lv, [c[load]["k0"] / r[load]["k0"] for c, r in zip(cont, runs)]), fmt="{:.3f}")
        log(f"  pins {k}: " + ", ".join(f"h={r['h']:g} K_ax={r['axial']['k0']:.4g} K_b={r['bending']['k0']:.4g}"
                                        for r in runs))
    out["pins"] = pins
    # --- materials
    mats = {}
    for name, (E, nu) in MATERIALS.items():
        mat = {"E": E, "nu": nu}
        rw = [corner_stiffness(3, h, woven=True, material=mat) for h in lv]
        rc = [corner_stiffness(3, h, woven=False, material=mat) for h in lv]
        mats[name] = {"woven": rw, "continuous": rc}
        for load in ("axial_disc", "bending"):
            T.add("4", f"Bi3 {load} K_0 woven / E, {name} (E = {E:g} MPa, ν = {nu})", "—",
                  richardson(lv, [1e3 * r[load]["k0"] / E for r in rw]), unit="N/mm per GPa")
            T.add("4", f"Bi3 {load} K_cont/K_woven, {name}", "same trend for all (Fig. 2f)",
                  richardson(lv, [c[load]["k0"] / r[load]["k0"] for c, r in zip(rc, rw)]), fmt="{:.3f}")
    out["materials"] = mats
    T.notes.append("Materials: a linear model's K_0 is proportional to E (the rest shape does not depend on E), "
                   "so K_0/E and the ratio K_cont/K_woven change only through ν; the paper's material study is about "
                   "plastic damage (P_norm) and measured stiffness, which a linear elastic model cannot show. "
                   "Moduli (not given in the paper): Mylar 4.9 GPa/0.38 (DESIGN.md), wood 10 GPa/0.30, "
                   "stainless steel 193 GPa/0.29 (typical handbook values), same 0.1905 mm thickness for all.")
    T.notes.append("Pins: `corner_mesh(extra_pins=k)` adds k pins per patch at internal ribbon crossings; the "
                   "solver gives every hinge touching a pin the continuous D (bonded layers). Ribbon density: "
                   "10 ribbons of 6.5 mm per group on the same 65 mm patches (more ribbon lines with D/8).")
    details["sensitivity"] = out
    return out


if __name__ == "__main__":  # python -m pipelines.paper.sensitivity [--quick] [--out DIR]: item 4 alone
    from .run import run_item

    run_item("4")
