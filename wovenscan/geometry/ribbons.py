"""Ribbon layout of a corner: ribbons, their paths in the development, crossings, pins.

Group ``s`` crosses seam ``s`` (between patch ``s`` and ``s+1``, 0-based). Ribbon ``k``
of group ``s`` has centreline position ``c_k`` (mm from the centre, along the seam). In
patch ``s`` it runs along ``v`` at ``u = c_k``; in patch ``s+1`` it runs along ``u`` at
``v = c_k``. In the *two-patch development* of seam ``s`` (patch ``s`` in its own frame,
patch ``s+1`` mapped by ``(u', v') -> (v', -u')``, a rotation by -90 deg about the
centre) the ribbon is the straight strip ``u in [start_k, end_k]``.

Plain weave: in patch ``p`` the ribbon ``k`` of group ``p`` (along ``v``) lies on top of
ribbon ``j`` of group ``p-1`` (along ``u``) iff ``j + k`` is even. Along every ribbon the
over/under sequence then alternates, also across its seam.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .corner import Corner


def ribbon_offsets(corner: Corner) -> np.ndarray:
    """``(n+1,)`` first global ribbon id of every group (ids are ``offset[s] + k``)."""
    return np.concatenate([[0], np.cumsum([g.count for g in corner.groups])]).astype(np.int64)


def top_is_v_runner(j, k) -> np.ndarray:
    """Plain-weave parity in a patch: True where the ribbon running along ``v`` (group p,
    index k) is on top of the one along ``u`` (group p-1, index j)."""
    return (np.asarray(j) + np.asarray(k)) % 2 == 0


def to_two_patch(uv, second: bool) -> np.ndarray:
    """Map patch coordinates into the two-patch development of a seam.

    ``second=False``: patch s (identity); ``second=True``: patch s+1,
    ``(u', v') -> (v', -u')``.
    """
    uv = np.asarray(uv, dtype=np.float64)
    if not second:
        return uv.copy()
    return np.stack([uv[..., 1], -uv[..., 0]], axis=-1)


@dataclass(frozen=True, eq=False)
class RibbonLayout:
    """All ribbons and crossings of a corner.

    Attributes
    ----------
    ribbon_group, ribbon_index : (r,) int
        Group (= seam) and index of each global ribbon id.
    ribbon_edges : (r, 2) float
        Start and end of each ribbon across its seam (mm from the centre).
    ribbon_patches : (r, 2) int
        The two patches the ribbon runs through (s, s+1).
    ribbon_length_needed : (r,) float
        ``L_{s,2} + L_{s+1,1}``: the length the ribbon spans in its two patches (mm).
    crossings : dict of arrays
        ``patch, j (index along u-runner group p-1), k (index of v-runner group p),
        top (global id on top), bottom, u, v (centre of the crossing square, patch frame),
        external (bool: on the outer row/column of the patch)``.
    """

    ribbon_group: np.ndarray
    ribbon_index: np.ndarray
    ribbon_edges: np.ndarray
    ribbon_patches: np.ndarray
    ribbon_length_needed: np.ndarray
    crossings: dict

    @property
    def n_ribbons(self) -> int:
        return len(self.ribbon_group)

    def centreline(self, rid: int) -> dict:
        """Centreline of ribbon ``rid``: polylines in both patch frames and in the
        two-patch development (where it is one straight segment)."""
        s = int(self.ribbon_group[rid])
        c = float(self.ribbon_edges[rid].mean())
        p0, p1 = (int(x) for x in self.ribbon_patches[rid])
        b0 = self._b[p0]
        a1 = self._a[p1]
        first = np.array([[c, b0], [c, 0.0]])
        second = np.array([[0.0, c], [a1, c]])
        return {"group": s, "patches": (p0, p1), "in_first": first, "in_second": second,
                "two_patch": np.concatenate([to_two_patch(first, False),
                                             to_two_patch(second, True)[1:]])}


def ribbon_layout(corner: Corner) -> RibbonLayout:
    """Ribbons, their crossings with plain-weave parity, and external crossings."""
    n = corner.n
    off = ribbon_offsets(corner)
    grp = np.repeat(np.arange(n), [g.count for g in corner.groups])
    idx = np.concatenate([np.arange(g.count) for g in corner.groups])
    edges = np.concatenate([g.edges() for g in corner.groups])
    patches = np.stack([grp, (grp + 1) % n], axis=1)
    a, b = corner.lengths[:, 0], corner.lengths[:, 1]
    need = b[patches[:, 0]] + a[patches[:, 1]]
    cols = {k: [] for k in ("patch", "j", "k", "top", "bottom", "u", "v", "external")}
    for p in range(n):  # n <= 8 patches: a loop over patches, arrays inside
        gu, gv = corner.groups[(p - 1) % n], corner.groups[p]  # along-u group, along-v group
        J, K = np.meshgrid(np.arange(gu.count), np.arange(gv.count), indexing="ij")
        J, K = J.ravel(), K.ravel()
        rid_u = off[(p - 1) % n] + J
        rid_v = off[p] + K
        vtop = top_is_v_runner(J, K)
        cols["patch"].append(np.full(len(J), p))
        cols["j"].append(J)
        cols["k"].append(K)
        cols["top"].append(np.where(vtop, rid_v, rid_u))
        cols["bottom"].append(np.where(vtop, rid_u, rid_v))
        cols["u"].append(gv.centres()[K])
        cols["v"].append(gu.centres()[J])
        cols["external"].append((J == gu.count - 1) | (K == gv.count - 1))
    crossings = {k: np.concatenate(v) for k, v in cols.items()}
    lay = RibbonLayout(ribbon_group=grp, ribbon_index=idx, ribbon_edges=edges,
                       ribbon_patches=patches, ribbon_length_needed=need, crossings=crossings)
    object.__setattr__(lay, "_a", a.copy())
    object.__setattr__(lay, "_b", b.copy())
    return lay


# ------------------------------------------------------------------ woven section regions
#: default width of the single-layer band about a cut ribbon line, as a fraction of the
#: ribbon width: half a ribbon width, a quarter of each neighbouring ribbon. A modelling
#: choice, not a measurement: it is the band that the line hinge of a rotation-free
#: discretisation stands for at the coarsest mesh that resolves the ribbon centrelines
#: (h = w/2: k = D|e|²/(A₁+A₂) over two h×h/2 triangles is D|e|/h, a band of width h),
#: held fixed under refinement instead of shrinking with h.
BAND_WIDTH_RIBBON_FRACTION = 0.5
#: default radius of the region a split pin bonds (mm): an assumed 6 mm footprint of the
#: pin's head and legs -- the paper gives no size.
DEFAULT_PIN_RADIUS = 3.0


def section_band_areas(corner: Corner, band_width: float, pin_radius: float = 0.0,
                       n_pins=None) -> dict:
    """Analytic areas of the woven section's regions per patch (mm²).

    Patch ``p`` (``a × b``, u along seam ``p``) has bands of width ``band_width`` about
    the ``count − 1`` lines between the ribbons of each dense group (gap 0) and half
    bands along its two seams (``u = 0`` and ``v = 0``); the union of the u-bands
    (total width ``W_u``) and v-bands (``W_v``) covers ``W_u b + W_v a − W_u W_v``.
    Pins are discs of ``π r²`` each, ``n_pins`` per patch (default: the external
    crossings, ``count_u + count_v − 1``).

    Returns
    -------
    dict
        ``band (n,)``, ``pin (n,)``, ``patch (n,)`` areas and the fractions
        ``band_fraction``, ``pin_fraction`` of the whole corner.
    """
    n = corner.n
    a, b = corner.lengths[:, 0], corner.lengths[:, 1]
    gv = [corner.groups[p] for p in range(n)]             # along v, lines u = const
    gu = [corner.groups[(p - 1) % n] for p in range(n)]   # along u, lines v = const

    def width(g):
        inner = (g.count - 1) if g.gap <= 0 else 0
        return inner * band_width + 0.5 * band_width

    Wu = np.array([width(g) for g in gv])
    Wv = np.array([width(g) for g in gu])
    band = Wu * b + Wv * a - Wu * Wv
    if n_pins is None:
        n_pins = np.array([gv[p].count + gu[p].count - 1 for p in range(n)])
    pin = np.broadcast_to(np.asarray(n_pins, float), (n,)) * np.pi * pin_radius ** 2
    patch = a * b
    return {"band": band, "pin": pin, "patch": patch, "band_fraction": float(band.sum() / patch.sum()),
            "pin_fraction": float(pin.sum() / patch.sum())}
