"""Item 6: metasurfaces, bending stiffness about x and y of Surface I and the enumerated designs."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from wovenscan.geometry import assembly_mesh
from wovenscan.solver import linear_solve, make_supports, sheet_model

from .convergence import richardson
from .table import Table


# ================================================================== item 6: metasurfaces
#: mesh of the design search: one 65 mm ribbon per patch side (a homogenised weave: the
#: whole patch is the two-layer overlap, ribbon lines on the patch edges) on a 32.5 mm grid,
#: and its uniform refinement (16.25 mm) for the error estimate; Surface I is also solved
#: with two 32.5 mm ribbons per side at h = 16.25 mm (the ribbon-model sensitivity)
META_RIBBON, META_H = 65.0, 32.5
#: number of bins of the bending-mode curves across the span
META_BINS = 36


def _target_curves():
    """Target bending modes (Fig. 4c, our reading of its pictures): xi in [0, 1] across
    the span, deflection normalised to 1 at its maximum.

    - "II": flexible about y with the smooth three-point-bending curve of a simply
      supported beam (3 xi - 4 xi^3 for xi <= 1/2, mirrored), almost rigid about x;
    - "III": flexible about y with a piecewise mode, a flat middle third
      (min(1, 3 xi, 3 (1 - xi))), almost rigid about x.
    """
    xi = (np.arange(META_BINS) + 0.5) / META_BINS
    s = np.minimum(xi, 1 - xi)
    return xi, {"II (smooth, flexible about y, rigid about x)": 3 * s - 4 * s ** 3,
                "III (flat middle third, flexible about y, rigid about x)": np.minimum(1.0, 3 * s)}


def _mode_curve(x0, w, axis, L):
    """Mean deflection (along -z) of all nodes in each of META_BINS bins across the span."""
    b = np.clip((x0[:, axis] / L * META_BINS).astype(int), 0, META_BINS - 1)
    cnt = np.bincount(b, minlength=META_BINS)
    return np.bincount(b, weights=w, minlength=META_BINS) / np.maximum(cnt, 1)


def metasurface_bending(sheet, *, woven: bool = True) -> dict:
    """Bending stiffness of a metasurface about x and about y (linear, unit load).

    Bending about y (span along x): every substrate node (z = 0) on the edges x = 0 and
    x = L_x fixed in z (the paper's "nodes fixed in the z direction"), plus x, y at the
    corner (0, 0) and x at (0, L_y) against in-plane rigid motion (the edge x = L_x
    slides: simply supported); a unit load along -z spread equally over the top-most
    node of every row of the centreline x = L_x / 2 (the paper's "uniformly distributed
    centerline load"); K = P^2 / (f . u). Bending about x: the same with x and y swapped.
    The analysis is linearised about the designed geometry (flat substrate, box
    half-columns) with the material tangent (``prestress=False``): see the table notes.
    """
    x = sheet.vertices
    n = len(x)
    L = x.max(0)
    tol = 1e-6
    model = sheet_model(sheet, woven=woven, x=x)
    out = {"n_vertices": int(n)}
    for ax in (0, 1):
        o = 1 - ax
        about = "xy"[o]
        flat = np.abs(x[:, 2]) < tol
        e0 = np.flatnonzero(flat & (np.abs(x[:, ax]) < tol))
        e1 = np.flatnonzero(flat & (np.abs(x[:, ax] - L[ax]) < tol))
        a = int(e0[np.argmin(x[e0, o])])
        b = int(e0[np.argmax(x[e0, o])])
        fix = [(int(i), 2) for i in np.r_[e0, e1]] + [(a, ax), (a, o), (b, ax)]
        sup = make_supports(n, fix=fix)
        xc = 0.5 * L[ax]
        dline = np.abs(x[:, ax] - xc)
        line = np.flatnonzero(dline < dline.min() + tol)
        key = np.round(x[line, o], 6)
        order = np.lexsort((-x[line, 2], key))
        first = np.r_[True, key[order][1:] != key[order][:-1]]
        top = line[order][first]
        f = np.zeros(3 * n)
        f[3 * top + 2] = -1.0 / len(top)
        lin = linear_solve(model, sup, f, prestress=False)
        w = -lin.u.reshape(-1, 3)[:, 2]
        out[about] = {"k0": 1.0 / float(f @ lin.u), "e_stretch": float(lin.e_stretch),
                      "curve": _mode_curve(x, w, ax, L[ax]).tolist(), "load_nodes": int(len(top))}
    return out


def metasurface_task(item: dict) -> dict:
    """One metasurface evaluation (module level so the batch executor can pickle it):
    ``item`` = {"pattern": 0/1 rows, "ribbon": mm, "h": mm, "refine": k}."""
    from wovenscan.geometry import refine

    t0 = time.perf_counter()
    P = np.asarray(item["pattern"], dtype=int)
    sheet = assembly_mesh("metasurface", pattern=P, h=item["h"], woven=True, ribbon_width=item["ribbon"])
    for _ in range(int(item.get("refine", 0))):
        sheet = refine(sheet)
    r = metasurface_bending(sheet)
    r["h"] = item["h"] / 2 ** int(item.get("refine", 0))
    r["ribbon"] = item["ribbon"]
    r["time_s"] = time.perf_counter() - t0
    return r


def metasurface_score(r: dict, target: np.ndarray) -> float:
    """Deviation of a simulated pair of bending modes from a target: both curves scaled
    by the largest deflection about y (the flexible direction), then
    sqrt(mean((w_y - T)^2) + mean(w_x^2)) -- the shape error about y plus the residual
    flexibility about x (the target is rigid about x). 0 = perfect match."""
    wy = np.asarray(r["y"]["curve"])
    wx = np.asarray(r["x"]["curve"])
    s = np.abs(wy).max()
    return float(np.sqrt(np.mean((wy / s - target) ** 2) + np.mean((wx / s) ** 2)))


def _pattern_str(P) -> str:
    return "/".join("".join(str(int(v)) for v in row) for row in np.asarray(P))


def item6(T: Table, hs, details, log, quick=False):
    """Metasurfaces: bending stiffness about x and y of Surface I and of the enumerated
    designs; ranking by similarity of the bending modes to the Fig. 4c targets, run
    through the batch executor (``wovenscan.pipeline.executor.run_tasks``)."""
    from wovenscan.geometry.assembly import SURFACE_I
    from wovenscan.geometry.designs import enumerate_designs
    from wovenscan.pipeline.executor import run_tasks

    xi, targets = _target_curves()
    ds = enumerate_designs(4, 4, shapes="runs", min_size=2, symmetry="d2")
    n_eval = ds.count if not quick else min(ds.count, 12)
    items = [{"pattern": ds.pattern(i).tolist(), "ribbon": META_RIBBON, "h": META_H, "refine": 0}
             for i in range(n_eval)]
    surf = {"pattern": SURFACE_I.tolist(), "ribbon": META_RIBBON, "h": META_H, "refine": 0}
    t0 = time.perf_counter()
    outs = run_tasks(metasurface_task, [surf] + items, workers=2, progress=False)
    t_batch = time.perf_counter() - t0
    failed = [o for o in outs if not o.ok]
    log(f"  metasurfaces: {len(outs)} tasks through run_tasks (2 workers) in {t_batch:.0f} s, "
        f"{len(failed)} failed")
    res = [o.value if o.ok else None for o in outs]
    rs = res[0]
    # refined level (h/2) for Surface I and the three best designs per target: error estimate
    ranking = {}
    for tname, tgt in targets.items():
        sc = [(metasurface_score(r, tgt), i) for i, r in enumerate(res[1:]) if r is not None]
        sc.sort()
        ranking[tname] = sc
    top = sorted({i for sc in ranking.values() for _, i in sc[:3]})
    fine_items = [dict(surf, refine=1)] + [dict(items[i], refine=1) for i in top] + \
        [{"pattern": SURFACE_I.tolist(), "ribbon": META_RIBBON / 2, "h": META_H / 2, "refine": 0}]
    t1 = time.perf_counter()
    fouts = run_tasks(metasurface_task, fine_items, workers=2, progress=False)
    log(f"  metasurfaces: {len(fine_items)} refined tasks in {time.perf_counter() - t1:.0f} s")
    fres = [o.value if o.ok else None for o in fouts]
    fine = {i: fres[1 + k] for k, i in enumerate(top)}
    hh = [META_H, META_H / 2]
    for about in ("x", "y"):
        vals = [rs[about]["k0"]] + ([fres[0][about]["k0"]] if fres[0] else [])
        T.add("6", f"Surface I bending stiffness about {about} (centreline load, edges simply supported)",
              "flexible about x and y (Fig. 4c(i))", richardson(hh[:len(vals)], vals), unit="N/mm",
              note=f"E_stretch {100 * rs[about]['e_stretch']:.2g} %")
    if fres[-1] is not None:
        T.add("6", "Surface I K about y, ribbon model 2 x 32.5 mm per side at h = 16.25 (vs 1 x 65 mm)", "—",
              fres[-1]["y"]["k0"], unit="N/mm")
        T.rows[-1]["h_mm"] = f"{META_H / 2:g}"
    T.add("6", "designs evaluated (4 x 4 runs of >= 2 squares, up to the x/y mirrors)", "99 (paper's reading)",
          f"{len(res) - 1 - sum(r is None for r in res[1:])} of {ds.count} ({ds.count_all} before the mirror "
          f"reduction)")
    kx = np.array([r["x"]["k0"] for r in res[1:] if r is not None])
    ky = np.array([r["y"]["k0"] for r in res[1:] if r is not None])
    T.add("6", "range of K_x/K_y over the designs (about x / about y)", "tailorable (Fig. 4c)",
          f"{(kx / ky).min():.3g} .. {(kx / ky).max():.3g}")
    for tname, sc in ranking.items():
        best_s, bi = sc[0]
        rb, fb = res[1 + bi], fine.get(bi)
        conv = richardson(hh, [best_s, metasurface_score(fb, targets[tname])]) if fb else best_s
        T.add("6", f"best design for target {tname}: mode deviation", "— (Fig. 4c: Surface II / III)", conv,
              fmt="{:.3f}", note=f"design {bi}: {_pattern_str(items[bi]['pattern'])}; K_x/K_y = "
              f"{rb['x']['k0'] / rb['y']['k0']:.3g}; runners-up: " + ", ".join(
                  f"{j} ({s:.3f})" for s, j in sc[1:3]) + "; Surface I: "
              f"{metasurface_score(rs, targets[tname]):.3f}")
        same = all(fine.get(j) for _, j in sc[:3])
        if same:
            fs = sorted((metasurface_score(fine[j], targets[tname]), j) for _, j in sc[:3])
            T.add("6", f"target {tname}: top-3 order unchanged at h = {META_H / 2:g}", "—",
                  "yes" if [j for _, j in fs] == [j for _, j in sc[:3]] else
                  "no: " + ", ".join(f"{j} ({s:.3f})" for s, j in fs))
    T.notes.append(" ".join((
        "Item 6 (metasurfaces): Surface I and every design of `enumerate_designs(4, 4, shapes='runs', "
        "min_size=2, symmetry='d2')` (mirror images in x or y have the same bending responses and scores, since "
        "the supports, loads and targets are mirror-symmetric) as `assembly_mesh('metasurface', pattern=...)` "
        f"(9 x 9 squares of 130 mm, half-columns 65 mm high), evaluated in one batch of "
        f"`wovenscan.pipeline.executor.run_tasks` (2 local workers, {t_batch:.0f} s). Model: woven sections, "
        f"one {META_RIBBON:g} mm ribbon per patch side on a {META_H:g} mm grid (a homogenised weave, chosen for "
        "cost: 1.9e3 nodes instead of 4e4 for the 13 mm ribbons at 6.5 mm), linear analysis about the designed "
        "geometry with the material tangent: the substrate squares are flat and stress-free there, only the "
        "half-column folds differ from a self-morphed state (not computed for cost). "
        + metasurface_bending.__doc__.split("\n\n")[1].replace("\n", " ").replace("    ", " ")
        + " Score: " + metasurface_score.__doc__.split(":", 1)[1].replace("\n", " ").replace("    ", " ")
        + " Targets: " + _target_curves.__doc__.split("pictures):", 1)[1]).split()))
    details["metasurfaces"] = {"surface_I": rs, "surface_I_fine": fres[0], "surface_I_ribbon_32.5": fres[-1],
                               "designs": [{"index": i, "pattern": _pattern_str(it["pattern"]),
                                            **({k: v for k, v in r.items()} if r else {"failed": True})}
                                           for i, (it, r) in enumerate(zip(items, res[1:]))],
                               "fine": {str(i): fine[i] for i in fine},
                               "ranking": {t: [(s, i) for s, i in sc[:10]] for t, sc in ranking.items()},
                               "batch_time_s": t_batch, "failed": [str(o.error) for o in failed]}
    return ranking


def plot_metasurfaces(ms: dict, path: Path):
    """Best design per Fig. 4c target: its pattern and its bending modes (about y and x,
    scaled by the largest deflection about y) against the target; Surface I in grey."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xi, targets = _target_curves()
    ranking = ms.get("ranking") or {}
    designs = {int(d["index"]): d for d in ms.get("designs", []) if not d.get("failed")}
    names = [t for t in targets if ranking.get(t)]
    if not names:
        return
    fig, axs = plt.subplots(2, len(names), figsize=(5 * len(names), 7), squeeze=False)
    si = ms["surface_I"]
    for j, t in enumerate(names):
        score, bi = ranking[t][0]
        d = designs[int(bi)]
        P = np.array([[int(c) for c in row] for row in d["pattern"].split("/")])
        axs[0, j].imshow(P, cmap="Greys", origin="lower")
        axs[0, j].set_title(f"target {t.split(' ')[0]}: best design {bi} (deviation {score:.3f} at h = {META_H:g} mm)\n"
                            f"K_x/K_y = {d['x']['k0'] / d['y']['k0']:.3g}; 1 = half-column", fontsize=9)
        axs[0, j].set_xlabel("x (squares)")
        axs[0, j].set_ylabel("y (squares)")
        ax = axs[1, j]
        for r, c, lab in ((d, None, "design"), (si, "0.6", "Surface I")):
            sc = max(np.abs(r["y"]["curve"]))
            ax.plot(xi, -np.asarray(r["y"]["curve"]) / sc, "-" if c is None else ":", color=c or "C0",
                    label=f"{lab}: about y")
            ax.plot(xi, -np.asarray(r["x"]["curve"]) / sc, "--" if c is None else "-.", color=c or "C3",
                    label=f"{lab}: about x")
        ax.plot(xi, -targets[t], "k-", lw=2, alpha=0.4, label="target about y (about x: 0)")
        ax.set_xlabel("position across the span ξ")
        ax.set_ylabel("deflection / max deflection about y")
        ax.legend(fontsize=7)
    fig.suptitle("Metasurface search: simulated bending modes vs the Fig. 4c targets (linear, unit centreline load)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":  # python -m pipelines.paper.metasurfaces [--quick] [--out DIR]: item 6 alone
    from .run import run_item

    run_item("6")
