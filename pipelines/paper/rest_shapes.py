"""Item 1: self-morphed rest shapes of Bi2..Bi8 (sector angle, global curvature sign, energy,
saddle modes)."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from wovenscan.geometry import corner_mesh
from wovenscan.solver import rest_shape

from .convergence import richardson
from .shapes import centre_angle_sum, corner_axis, height_width, local_frame, quadric_gaussian_curvature, wave_number
from .table import Table


# ================================================================== item 1: rest shapes
def rest_item(n: int, h: float, *, modes: bool) -> dict:
    """Rest shape of woven Bi_n at mesh size h (and, for n > 4, a mode search: the
    solver's multi-start with k = 2, 3, 4-wave saddle starts, each to convergence)."""
    t0 = time.perf_counter()
    sheet = corner_mesh(n, h=h)
    r = rest_shape(sheet, n_starts=1, waves=(2, 3, 4) if (n > 4 and modes) else None)
    out = {"n": n, "h": h, "n_vertices": sheet.n_vertices, "lbar": float(sheet.lbar)}
    mode_rows = [{"start": c["label"], "energy": float(c["energy"]), "converged": bool(c["converged"]),
                  "waves": int(c["waves"]), "iterations": int(c["iterations"]), "reason": c["reason"]}
                 for c in r.candidates]
    x = r.sheet.vertices
    ax = corner_axis(r.sheet, x)
    hgt, wid = height_width(x, ax)
    K = quadric_gaussian_curvature(x, sheet.centre, ax, 0.5 * sheet.lbar)
    kept = r.modes[0] if r.modes else {"waves": wave_number(r.sheet, x, ax)[0] if n > 4 else 0,
                                       "starts": [mode_rows[0]["start"]]}
    out.update({
        "converged": bool(r.converged), "reason": r.reason, "energy": float(r.energy),
        "max_edge_strain": float(r.max_edge_strain),
        "sector_angle_deg": centre_angle_sum(x, sheet.faces, sheet.centre),
        "K_fit_L2": K * float(sheet.lbar) ** 2,
        "height_over_width": hgt / wid, "height": hgt, "width": wid,
        "mode_start": "/".join(kept["starts"]), "waves": int(kept["waves"]) if n > 4 else 0,
        "modes": mode_rows, "distinct_modes": r.modes,
        "vertices": x, "faces": sheet.faces, "axis": ax, "time_s": time.perf_counter() - t0,
    })
    if n > 4 and modes:
        out["energy_margin_rel"] = float(r.energy_margin)
        out["wave_margin_rel"] = float(r.wave_margin)
    return out


# ================================================================== items
#: mesh levels per corner (mm). The saddle-like corners' rest shapes cost 10-50x a Bi3's
#: (Newton from the wavy start needs 60-200 iterations), so they get fewer levels.
LEVELS_REST = {
    "full": {2: (6.5, 3.25, 1.625), 3: (6.5, 3.25, 1.625), 4: (6.5, 3.25, 1.625),
             5: (6.5, 3.25), 6: (6.5, 3.25), 7: (6.5,), 8: (6.5,)},
    "quick": {2: (6.5, 3.25), 3: (6.5, 3.25), 4: (6.5, 3.25), 5: (6.5,), 6: (6.5,)},
}


def item1(T: Table, hs, details, figs, log, quick=False):
    """Rest shapes Bi2..Bi8 (levels per n: LEVELS_REST)."""
    lv = LEVELS_REST["quick" if quick else "full"]
    ns = tuple(n for n in (2, 3, 4, 5, 6, 7, 8) if lv.get(n))
    res = {n: [] for n in ns}
    for n in ns:
        for h in lv[n]:
            # the mode search (other saddle wave numbers) on the coarsest level only
            r = rest_item(n, h, modes=(n > 4 and h == lv[n][0] and not quick))
            res[n].append(r)
            log(f"  Bi{n} h={h:g}: converged={r['converged']} E={r['energy']:.4g} N mm "
                f"sector={r['sector_angle_deg']:.2f} K_fit*L^2={r['K_fit_L2']:.3g} "
                f"H/W={r['height_over_width']:.3f} waves={r['waves']} ({r['time_s']:.1f} s)")
    for n in ns:
        rs = res[n]
        conv = all(r["converged"] for r in rs)
        tag = "" if conv else " (rest shape NOT converged at some level: " + \
            "; ".join(f"h={r['h']:g}: {r['reason']}" for r in rs if not r["converged"]) + ")"
        T.add("1", f"Bi{n} sector angle at the centre, solved 3D shape", f"{n * 90}",
              richardson([r["h"] for r in rs], [r["sector_angle_deg"] for r in rs]), unit="deg", note=tag,
              fmt="{:.2f}")
        sign = {True: "+", False: "-"}
        K = richardson([r["h"] for r in rs], [r["K_fit_L2"] for r in rs])
        kval = K["value"]
        if n == 4:
            paper = "0 (flat)"
        else:
            paper = "> 0 (cone)" if n < 4 else "< 0 (saddle)"
        T.add("1", f"Bi{n} Gaussian curvature away from centre, K·L̄² (quadric fit r ≤ L̄/2)", paper, K,
              fmt="{:+.3g}", note=("sign " + (sign[kval > 0] if abs(kval) > 1e-6 else "0")) + tag)
        T.add("1", f"Bi{n} height / width", "— (pictures only)",
              richardson([r["h"] for r in rs], [r["height_over_width"] for r in rs]), fmt="{:.3f}")
        T.add("1", f"Bi{n} rest-shape energy", "—", richardson([r["h"] for r in rs], [r["energy"] for r in rs]),
              unit="N·mm")
        if n > 4:
            last = rs[-1]
            T.add("1", f"Bi{n} lowest-energy mode (waves around the centre)", "— (saddle-like)",
                  f"{last['waves']}-wave (start {last['mode_start']})")
            for x in rs:
                if "energy_margin_rel" not in x:
                    continue
                starts = ", ".join(f"{m['start']}→{m['waves']}w E={m['energy']:.4g}"
                                   f"{'' if m['converged'] else ' (not converged: ' + m['reason'] + ')'}"
                                   f" [{m['iterations']} it]" for m in x["modes"])
                nd = len(x["distinct_modes"])
                for key, what in (("energy_margin_rel", "next distinct converged state"),
                                  ("wave_margin_rel", "lowest converged state with another wave number")):
                    v = x[key]
                    T.add("1", f"Bi{n} energy margin over the {what}, (E2 − E1)/E1", "—",
                          f"{v:.3g}" if math.isfinite(v) else
                          ("none: no start converged" if nd == 0 else
                           "none: every converged start reached the same state" if nd == 1 else
                           "none: all converged states have the same wave number"),
                          note=f"h={x['h']:g}, {nd} distinct converged state(s); starts: {starts}")
                    T.rows[-1]["h_mm"] = f"{x['h']:g}"
    details["rest_shapes"] = {f"Bi{n}": [{k: v for k, v in r.items() if k not in ("vertices", "faces", "axis")}
                                        for r in res[n]] for n in ns}
    figs["rest"] = {n: res[n][-1] for n in ns}
    return res


# ================================================================== plots
def plot_rest_shapes(rest: dict, path: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ns = sorted(rest)
    fig = plt.figure(figsize=(4 * ((len(ns) + 1) // 2), 8))
    for i, n in enumerate(ns):
        r = rest[n]
        x, f, ax_ = r["vertices"], r["faces"], r["axis"]
        e1, e2, a = local_frame(ax_ if n < 4 else np.array([0, 0, 1.0]) if abs(ax_[2]) > 0.9 else ax_)
        P = np.stack([x @ e1, x @ e2, x @ a], axis=1)
        P -= P.mean(0)
        ax = fig.add_subplot(2, (len(ns) + 1) // 2, i + 1, projection="3d")
        ax.plot_trisurf(P[:, 0], P[:, 1], f, P[:, 2], cmap="viridis", linewidth=0, antialiased=False)
        lim = np.abs(P).max()
        ax.set_xlim(-lim, lim)
        ax.set_ylim(-lim, lim)
        ax.set_zlim(-lim, lim)
        ax.set_title(f"Bi{n} (h = {r['h']:g} mm): {n * 90}°, H/W={r['height_over_width']:.2f}"
                     + (f", {r['waves']}-wave" if n > 4 else ""), fontsize=9)
        ax.set_axis_off()
    fig.suptitle("Self-morphed rest shapes (woven, finest level), colour = height along the axis")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":  # python -m pipelines.paper.rest_shapes [--quick] [--out DIR]: item 1 alone
    from .run import run_item

    run_item("1")
