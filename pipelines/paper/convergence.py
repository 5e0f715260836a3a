"""Mesh-convergence helper shared by the paper scripts: Richardson estimates and the
convergence plot."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np


# ================================================================== convergence helpers
def richardson(hs, values, *, assumed_order: float = 1.0) -> dict:
    """Richardson estimate of the discretisation error of the finest level.

    ``Q(h) = Q* + C h^p``: with levels h_k = h_0 / 2^k the last difference
    ``d = Q(h_{-2}) - Q(h_{-1})`` gives the error of the finest level
    ``e = |d| / (2^p - 1)``. With three or more levels the observed order
    ``p = log2(d_{-2} / d_{-1})`` is used when both differences have the same sign and
    it lies in [0.5, 4]; otherwise (two levels, or non-monotone convergence) the
    conservative ``assumed_order`` (1) is used and, for non-monotone sequences, the
    error is the larger of the last two differences.

    Returns
    -------
    dict
        ``value`` (finest), ``error`` (estimated |Q(h_fine) - Q*|), ``order``,
        ``order_source`` ("observed", "assumed" or "non-monotone"), ``extrapolated``,
        ``h`` (finest), ``levels`` [(h, Q)].
    """
    hs = [float(h) for h in hs]
    v = [float(x) for x in values]
    out = {"h": hs[-1], "value": v[-1], "levels": list(zip(hs, v))}
    if len(v) < 2 or not all(math.isfinite(x) for x in v):
        out.update(error=float("nan"), order=float("nan"), order_source="single level",
                   extrapolated=float("nan"))
        return out
    d2 = v[-2] - v[-1]
    p, src = assumed_order, "assumed"
    err = None
    if len(v) >= 3:
        d1 = v[-3] - v[-2]
        if d1 * d2 > 0 and abs(d2) > 0:
            p_obs = math.log2(d1 / d2)
            if 0.5 <= p_obs <= 4.0:
                p, src = p_obs, "observed"
        elif d1 * d2 < 0:
            src = "non-monotone"
            err = max(abs(d1), abs(d2))
    if err is None:
        err = abs(d2) / (2.0 ** p - 1.0)
    out.update(error=float(err), order=float(p), order_source=src,
               extrapolated=float(v[-1] - d2 / (2.0 ** p - 1.0)))
    return out


def plot_convergence(levels: list, path: Path, keys):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not keys:
        return
    fig, axs = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.6))
    axs = np.atleast_1d(axs)
    for ax, key in zip(axs, keys):
        for q in sorted({r["quantity"] for r in levels if key in r["quantity"]}):
            pts = sorted((r["h"], r["value"]) for r in levels if r["quantity"] == q)
            ax.plot([p[0] for p in pts], [p[1] for p in pts], "o-", label=q.replace(key, "").strip())
        ax.set_xscale("log", base=2)
        ax.invert_xaxis()
        ax.set_xlabel("h (mm)")
        ax.set_title(key, fontsize=9)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


