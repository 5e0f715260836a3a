"""Squared point-to-segment distance by projection: the edge part of the brute-force
point-to-mesh truths of the distance tests and of ``pipelines/bench_distance.py``.
Test helper, not a test module."""

from __future__ import annotations

import numpy as np


def segment_d2(p, s0, s1):
    """``|p - s|^2`` for the closest point s of each segment ``[s0, s1]`` (broadcast, ``(..., 3)``)."""
    d = s1 - s0
    L2 = np.einsum("...i,...i->...", d, d)
    with np.errstate(invalid="ignore", divide="ignore"):
        t = np.einsum("...i,...i->...", p - s0, d) / L2
    t = np.where(L2 > 0, np.clip(t, 0, 1), 0.0)
    r = p - s0 - t[..., None] * d
    return np.einsum("...i,...i->...", r, r)
