"""The metasurface design space: which squares of an ``N x M`` grid are joined.

The paper joins "the sixteen individual squares with straight lines along the x and y
axes, where we do not allow the lines to intersect or the squares to be isolated" and
counts 99 designs "composed of Bi3 half-columns with rectangular cross-sections". A
design here is a partition of the ``N x M`` grid of designable squares into pieces; each
piece becomes one rectangular half-column. The rule is spelled out by options:

- ``shapes="runs"``: every piece is a straight run (1 x k or k x 1): lines along x or y,
  never crossing or turning. ``shapes="rectangles"``: any k x l rectangle (parallel lines
  merged into a block).
- ``min_size``: smallest piece (2 = "no square isolated"; 1 allows single squares).
- ``symmetry``: count all designs (``"none"``), or classes under the mirror symmetries
  that keep the x and y loading axes (``"d2"``: identity, flip x, flip y, turn 180 deg),
  or under all symmetries of the square (``"d4"``, square grids only).

Counts for the 4 x 4 grid (:func:`design_counts`): runs, min 2: 434 (151 up to D2, 76
up to D4); rectangles, min 2: 1208 (397, 201); with single squares allowed 50128 /
70878; see ``pipelines/results/meshing_designs.md``. Further readings tried (runs plus
2 x 2 blocks: 849; pieces with one side <= 2: 1183; runs of length 2-3: 184; of length
2 only: 36; each also up to D2/D4) do not give 99 either. None of the readings gives
the paper's 99; we use ``shapes="runs", min_size=2,
symmetry="none"`` (434) as the default reading, since the paper's text describes
straight, non-intersecting lines and no isolated squares and says nothing about
symmetry.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..validation import check_choice


@dataclass(frozen=True, eq=False)
class DesignSet:
    """Enumerated designs.

    Attributes
    ----------
    labels : (d, N, M) int
        Piece label of every square (0..pieces-1, numbered in reading order).
    rules : dict
        The options used.
    count : int
        Number of designs (after the symmetry reduction).
    count_all : int
        Number of designs before the symmetry reduction.
    """

    labels: np.ndarray
    rules: dict
    count: int
    count_all: int

    def pattern(self, index: int, *, spacing: int = 1, border: int = 1) -> np.ndarray:
        """The metasurface pattern (0/1 array for :func:`~wovenscan.geometry.metasurface`)
        of design ``index``: designable squares every ``spacing + 1`` squares with a
        substrate border; joined squares raise the substrate squares between them too."""
        lab = self.labels[index]
        N, M = lab.shape
        st = spacing + 1
        P = np.zeros(((N - 1) * st + 1 + 2 * border, (M - 1) * st + 1 + 2 * border), dtype=int)
        for k in range(lab.max() + 1):
            ii, jj = np.nonzero(lab == k)
            P[border + ii.min() * st: border + ii.max() * st + 1,
              border + jj.min() * st: border + jj.max() * st + 1] = 1
        return P


def _pieces(shapes: str, max_n: int, max_m: int, min_size: int):
    out = []
    for a in range(1, max_n + 1):
        for b in range(1, max_m + 1):
            if a * b < min_size:
                continue
            if shapes == "runs" and a > 1 and b > 1:
                continue
            out.append((a, b))
    return out


def _enumerate(N: int, M: int, pieces) -> list:
    """All partitions of the N x M grid into pieces (exact cover on bit masks, always
    covering the first empty cell in reading order)."""
    full = (1 << (N * M)) - 1
    at = [[] for _ in range(N * M)]          # placements whose first cell is c
    for i in range(N):
        for j in range(M):
            for a, b in pieces:
                if i + a > N or j + b > M:
                    continue
                mask = 0
                for di in range(a):
                    for dj in range(b):
                        mask |= 1 << ((i + di) * M + j + dj)
                at[i * M + j].append(mask)
    found = []
    stack = []

    def rec(used):
        if used == full:
            found.append(list(stack))
            return
        free = ~used & full
        c = (free & -free).bit_length() - 1
        for mask in at[c]:
            if not mask & used:
                stack.append(mask)
                rec(used | mask)
                stack.pop()

    rec(0)
    out = []
    for masks in found:
        lab = np.empty(N * M, dtype=np.int64)
        for k, mask in enumerate(masks):
            bits = [b for b in range(N * M) if mask >> b & 1]
            lab[bits] = k
        out.append(lab.reshape(N, M))
    return out


def _canonical(lab: np.ndarray) -> bytes:
    """Relabel pieces in reading order (so equal partitions compare equal)."""
    flat = lab.ravel()
    _, first = np.unique(flat, return_index=True)
    order = np.argsort(first)
    remap = np.empty(flat.max() + 1, dtype=np.int64)
    remap[np.unique(flat)[order]] = np.arange(len(order))
    return remap[flat].astype(np.int8).tobytes()


def _images(lab: np.ndarray, symmetry: str):
    yield lab
    if symmetry == "none":
        return
    yield lab[::-1, :]
    yield lab[:, ::-1]
    yield lab[::-1, ::-1]
    if symmetry == "d4":
        t = lab.T
        yield t
        yield t[::-1, :]
        yield t[:, ::-1]
        yield t[::-1, ::-1]


def enumerate_designs(N: int = 4, M: int = 4, *, shapes: str = "runs", min_size: int = 2,
                      symmetry: str = "none") -> DesignSet:
    """Enumerate metasurface designs under explicit rules (see the module docstring).

    Parameters
    ----------
    N, M : int
        Rows and columns of designable squares (small: the count grows fast).
    shapes : {"runs", "rectangles"}
    min_size : int
        Smallest number of squares per piece (2: no isolated squares).
    symmetry : {"none", "d2", "d4"}
    """
    shapes = check_choice(shapes, ("runs", "rectangles"), "shapes")
    symmetry = check_choice(symmetry, ("none", "d2", "d4"), "symmetry")
    for v, nm in ((N, "N"), (M, "M")):
        if int(v) != v or not 1 <= v <= 6:
            raise InputError(f"{nm}: expected an integer grid size 1..6, got {v!r}")
    if int(min_size) != min_size or min_size < 1:
        raise InputError(f"min_size: expected a positive integer, got {min_size!r}")
    if symmetry == "d4" and N != M:
        raise InputError(f"symmetry: 'd4' needs a square grid, got {N} x {M}; use 'd2'")
    N, M = int(N), int(M)
    all_designs = _enumerate(N, M, _pieces(shapes, N, M, int(min_size)))
    if symmetry == "none":
        keep = all_designs
    else:
        seen, keep = set(), []
        for lab in all_designs:
            keys = [_canonical(im) for im in _images(lab, symmetry)]
            if any(k in seen for k in keys):
                continue
            seen.add(keys[0])
            keep.append(lab)
    labels = np.array(keep, dtype=np.int64).reshape(-1, N, M)
    return DesignSet(labels=labels, count=len(keep), count_all=len(all_designs),
                     rules={"N": N, "M": M, "shapes": shapes, "min_size": int(min_size),
                            "symmetry": symmetry})


def design_counts(N: int = 4, M: int = 4, *, min_sizes=(2,)) -> list:
    """Counts of the documented readings: list of dicts (rules + count). ``min_sizes``
    (1 included) makes it slow: 10^5 designs for 4 x 4."""
    rows = []
    for shapes in ("runs", "rectangles"):
        for min_size in min_sizes:
            for symmetry in ("none", "d2", "d4") if N == M else ("none", "d2"):
                d = enumerate_designs(N, M, shapes=shapes, min_size=min_size, symmetry=symmetry)
                rows.append({**d.rules, "count": d.count})
    return rows
