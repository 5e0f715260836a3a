"""The Bi_n corner family: patch side lengths, the compatibility system, ribbon groups.

Conventions (0-based in code, 1-based in messages as in the paper)
------------------------------------------------------------------
A Bi_n corner has patches ``P_1..P_n`` around one centre vertex. Patch ``i`` is the
rectangle ``[0, L_{i,1}] x [0, L_{i,2}]`` in its own development frame ``(u, v)`` with the
centre at the origin. Its side on the ``u`` axis (length ``L_{i,1}``) is the seam it
shares with patch ``i+1`` (that patch's side on its ``v`` axis, length ``L_{i+1,2}``), so
the **compatibility condition** is ``L_{i,1} = L_{i+1,2}`` (indices mod n). Seam ``S_i``
is the seam between ``P_i`` and ``P_{i+1}``; in code ``lengths[i, 0] = L_{i+1,1}`` and
``lengths[i, 1] = L_{i+1,2}`` (0-based row ``i`` is the paper's patch ``i+1``).

Every seam is crossed by one **ribbon group** (parallel ribbons perpendicular to the seam)
that runs straight through the two patches sharing it: in patch ``i`` group ``i`` runs
along ``v`` (its ribbons sit at ``u`` positions), in patch ``i+1`` it runs along ``u``.
So patch ``i`` hosts groups ``i`` (along ``v``) and ``i-1`` (along ``u``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..catalog import register_prototype_check
from ..errors import CompatibilityError, GeometryError, InputError
from ..materials import MYLAR_THICKNESS, RIBBON_COUNT, RIBBON_LENGTH, RIBBON_WIDTH
from ..tolerances import TOL
from ..validation import check_positive

#: the paper's prototype ribbons (Mylar): 135 x 13 x 0.1905 mm, five per group
DEFAULT_RIBBON_LENGTH = RIBBON_LENGTH
DEFAULT_RIBBON_WIDTH = RIBBON_WIDTH
DEFAULT_RIBBON_THICKNESS = MYLAR_THICKNESS
DEFAULT_RIBBON_COUNT = RIBBON_COUNT
#: patch side of the prototypes: five 13 mm ribbons side by side (dense weave)
DEFAULT_PATCH_SIDE = DEFAULT_RIBBON_COUNT * DEFAULT_RIBBON_WIDTH

N_MIN, N_MAX = 2, 8


def check_n(n) -> int:
    """Return ``int(n)`` or raise :class:`InputError` unless ``2 <= n <= 8``."""
    try:
        ni = int(n)
    except (TypeError, ValueError):
        raise InputError(f"n: expected an integer number of patches, got {n!r}") from None
    if ni != n or not N_MIN <= ni <= N_MAX:
        raise InputError(f"n: a Bi_n corner needs {N_MIN} <= n <= {N_MAX} patches, got {n!r}")
    return ni


@dataclass(frozen=True)
class RibbonGroup:
    """One group of parallel ribbons crossing a seam.

    Attributes
    ----------
    count : int
        Number of parallel ribbons.
    width : float
        Ribbon width (mm).
    gap : float
        Spacing between neighbouring parallel ribbons (mm); 0 for a dense weave.
    thickness : float
        Ribbon thickness t (mm).
    length : float
        Ribbon length (mm), recorded (a ribbon must span its two patches).
    """

    count: int = DEFAULT_RIBBON_COUNT
    width: float = DEFAULT_RIBBON_WIDTH
    gap: float = 0.0
    thickness: float = DEFAULT_RIBBON_THICKNESS
    length: float = DEFAULT_RIBBON_LENGTH

    def __post_init__(self):
        c = self.count
        if isinstance(c, bool) or int(c) != c or int(c) < 1:
            raise InputError(f"ribbons.count: must be a positive integer, got {c!r}")
        object.__setattr__(self, "count", int(c))
        object.__setattr__(self, "width", check_positive(self.width, "ribbons.width"))
        object.__setattr__(self, "gap", check_positive(self.gap, "ribbons.gap", allow_zero=True))
        object.__setattr__(self, "thickness", check_positive(self.thickness, "ribbons.thickness"))
        object.__setattr__(self, "length", check_positive(self.length, "ribbons.length"))

    @property
    def span(self) -> float:
        """Width covered by the group: ``count*width + (count-1)*gap`` (mm)."""
        return self.count * self.width + (self.count - 1) * self.gap

    @property
    def pitch(self) -> float:
        return self.width + self.gap

    def edges(self) -> np.ndarray:
        """``(count, 2)`` start and end position of every ribbon, measured from the centre."""
        start = np.arange(self.count, dtype=np.float64) * self.pitch
        return np.stack([start, start + self.width], axis=1)

    def centres(self) -> np.ndarray:
        """``(count,)`` centreline positions (mm from the centre)."""
        return np.arange(self.count, dtype=np.float64) * self.pitch + 0.5 * self.width

    def as_dict(self) -> dict:
        return {"count": self.count, "width": self.width, "gap": self.gap,
                "thickness": self.thickness, "length": self.length}


def as_ribbon_group(spec, name: str = "ribbons") -> RibbonGroup:
    """Coerce a :class:`RibbonGroup`, a mapping or any object with ribbon attributes
    (such as the manifest's ``Ribbons``) into a :class:`RibbonGroup`."""
    if isinstance(spec, RibbonGroup):
        return spec
    keys = ("count", "width", "gap", "thickness", "length")
    if isinstance(spec, dict):
        unknown = sorted(set(spec) - set(keys))
        if unknown:
            raise InputError(f"{name}: unknown key(s) {', '.join(map(repr, unknown))}; "
                             f"use {', '.join(keys)}")
        kw = dict(spec)
    else:
        kw = {k: getattr(spec, k) for k in keys if hasattr(spec, k)}
        if not kw:
            raise InputError(f"{name}: expected a RibbonGroup, a dict or an object with "
                             f"count/width/gap/thickness/length, got {type(spec).__name__}")
    return RibbonGroup(**kw)


@dataclass(frozen=True, eq=False)
class CompatibilitySolution:
    """Result of :func:`solve_compatibility`.

    Attributes
    ----------
    lengths : (n, 2) float
        ``lengths[i, 0] = L_{i+1,1}``, ``lengths[i, 1] = L_{i+1,2}`` (mm).
    source : (n, 2) str
        Where each length came from: ``"given"``, ``"seam"`` (copied from the other side of
        its seam) or ``"default"`` (neither side given: the default side length).
    seam_lengths : (n,) float
        Length of seam ``S_{i+1}`` (between patch i+1 and i+2).
    """

    lengths: np.ndarray
    source: np.ndarray
    seam_lengths: np.ndarray

    @property
    def n(self) -> int:
        return len(self.lengths)


def _parse_lengths(n: int, patch_lengths) -> np.ndarray:
    """``(n, 2)`` float array with NaN for unknown entries."""
    L = np.full((n, 2), np.nan)
    if patch_lengths is None:
        return L
    if isinstance(patch_lengths, dict):
        for key, val in patch_lengths.items():
            try:
                i, j = (int(x) for x in key)
            except (TypeError, ValueError):
                raise InputError(f"patch_lengths: keys must be (i, j) pairs (1-based, as in "
                                 f"L_{{i,j}}), got {key!r}") from None
            if not (1 <= i <= n and j in (1, 2)):
                raise InputError(f"patch_lengths: key {key!r} is out of range for Bi{n} "
                                 f"(i = 1..{n}, j = 1 or 2)")
            L[i - 1, j - 1] = np.nan if val is None else check_positive(val, f"patch_lengths[{key!r}]")
        return L
    if np.isscalar(patch_lengths):
        L[:] = check_positive(patch_lengths, "patch_lengths")
        return L
    try:
        arr = np.array([[np.nan if x is None else x for x in np.atleast_1d(row)]
                        for row in patch_lengths], dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"patch_lengths: cannot be read as numbers ({exc})") from None
    if arr.shape != (n, 2):
        raise InputError(f"patch_lengths: expected shape ({n}, 2) for Bi{n} "
                         f"(rows [L_i1, L_i2]), got {arr.shape}")
    bad = np.isfinite(arr) & (arr <= 0) | np.isinf(arr)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise InputError(f"patch_lengths: L_{{{i + 1},{j + 1}}} must be a finite positive "
                         f"length, got {arr[i, j]!r}")
    return arr


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def solve_compatibility(n, patch_lengths=None, *, default: float | None = DEFAULT_PATCH_SIDE,
                        rtol: float | None = None) -> CompatibilitySolution:
    """Fill in patch side lengths from the compatibility system ``L_{i,1} = L_{i+1,2}``.

    Every length appears in exactly one seam equation, so each seam is solved on its own:
    a seam with one side given copies it to the other, a seam with both sides given is
    checked, a seam with neither side given takes ``default`` (or is reported when
    ``default`` is None). Nothing is ever adjusted silently: all conflicting seams are
    named in one :class:`CompatibilityError`.

    Parameters
    ----------
    n : int
        Number of patches (2..8).
    patch_lengths : None, float, (n, 2) array_like or dict
        Known lengths: an array with rows ``[L_{i,1}, L_{i,2}]`` (NaN/None = unknown), a
        scalar (all sides equal) or a dict ``{(i, j): L}`` with 1-based ``i, j``.
    default : float or None
        Length of a seam with neither side given (mm); None makes that an error.
    rtol : float, optional
        Relative tolerance of the seam equality (default ``TOL.compat_rtol``).

    Returns
    -------
    CompatibilitySolution
    """
    n = check_n(n)
    rtol = TOL.compat_rtol if rtol is None else float(rtol)
    L = _parse_lengths(n, patch_lengths)
    a = L[:, 0]                      # L_{i,1}: seam i, patch i's side
    b = np.roll(L[:, 1], -1)         # L_{i+1,2}: seam i, patch i+1's side
    ka, kb = np.isfinite(a), np.isfinite(b)
    conflict = ka & kb & (np.abs(a - b) > rtol * np.maximum(np.abs(a), np.abs(b)))
    if conflict.any():
        parts = []
        for s in np.flatnonzero(conflict):
            i, j = s + 1, (s + 1) % n + 1
            parts.append(f"S{i} (P{i}-P{j}): L_{{{i},1}} = {_fmt(a[s])} mm but "
                         f"L_{{{j},2}} = {_fmt(b[s])} mm")
        raise CompatibilityError(
            f"patch_lengths: incompatible seam{'s' if len(parts) > 1 else ''} of Bi{n}: "
            + "; ".join(parts) + " (the compatibility condition needs L_{i,1} = L_{i+1,2})")
    seam = np.where(ka, a, b)
    src_a = np.where(ka, "given", np.where(kb, "seam", "default")).astype(object)
    src_b = np.where(kb, "given", np.where(ka, "seam", "default")).astype(object)
    missing = ~(ka | kb)
    if missing.any():
        if default is None:
            names = ", ".join(f"S{s + 1} (L_{{{s + 1},1}} = L_{{{(s + 1) % n + 1},2}})"
                              for s in np.flatnonzero(missing))
            raise CompatibilityError(f"patch_lengths: Bi{n} is underdetermined: no length "
                                     f"given for seam(s) {names}")
        seam = np.where(missing, check_positive(default, "default"), seam)
    lengths = np.stack([seam, np.roll(seam, 1)], axis=1)
    source = np.stack([src_a, np.roll(src_b, 1)], axis=1)
    return CompatibilitySolution(lengths=lengths, source=source, seam_lengths=seam.copy())


@dataclass(frozen=True, eq=False)
class Corner:
    """A Bi_n corner: patch side lengths and one ribbon group per seam.

    Build one with :meth:`Corner.build` (which solves the compatibility system);
    the constructor checks the condition and raises :class:`CompatibilityError`.

    Attributes
    ----------
    n : int
        Number of patches (2..8).
    lengths : (n, 2) float
        ``lengths[i] = [L_{i+1,1}, L_{i+1,2}]`` (mm).
    groups : tuple of RibbonGroup
        ``groups[s]`` crosses seam ``s`` (between patch ``s`` and ``s+1``, 0-based).
    woven : bool
        False for the continuous counterpart (same geometry, shell thickness 2t).
    source : (n, 2) str or None
        Provenance of each length (see :class:`CompatibilitySolution`).
    """

    n: int
    lengths: np.ndarray
    groups: tuple
    woven: bool = True
    source: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        n = check_n(self.n)
        object.__setattr__(self, "n", n)
        L = np.array(self.lengths, dtype=np.float64)
        if L.shape != (n, 2):
            raise InputError(f"Corner.lengths: expected shape ({n}, 2), got {L.shape}")
        sol = solve_compatibility(n, L, default=None)  # raises on any conflict
        object.__setattr__(self, "lengths", sol.lengths)
        groups = tuple(as_ribbon_group(g, f"ribbons[{s}]") for s, g in enumerate(self.groups))
        if len(groups) != n:
            raise InputError(f"Corner.groups: expected {n} ribbon groups (one per seam), "
                             f"got {len(groups)}")
        object.__setattr__(self, "groups", groups)
        for s, g in enumerate(groups):
            Ls = sol.seam_lengths[s]
            if g.span > Ls * (1 + TOL.compat_rtol):
                i, j = s + 1, (s + 1) % n + 1
                raise GeometryError(
                    f"ribbons: group {s + 1} ({g.count} x {_fmt(g.width)} mm, gap {_fmt(g.gap)} mm, "
                    f"span {_fmt(g.span)} mm) does not fit seam S{i} (P{i}-P{j}) of length "
                    f"{_fmt(Ls)} mm")

    # ------------------------------------------------------------------ construction
    @classmethod
    def build(cls, n, *, patch_lengths=None, ribbons=None, woven: bool = True,
              default: float | None = DEFAULT_PATCH_SIDE) -> "Corner":
        """Solve the compatibility system and attach ribbon groups.

        Parameters
        ----------
        n : int
            2..8.
        patch_lengths : see :func:`solve_compatibility`
        ribbons : None, RibbonGroup-like, or a sequence of n of them (one per seam)
            None: the prototype's five ribbons per group, 0.1905 mm thick, no gap, their
            width chosen so the group fills its seam (13 mm on a 65 mm seam).
        woven : bool
        default : float or None
            Length of seams given on neither side (mm).
        """
        sol = solve_compatibility(n, patch_lengths, default=default)
        n = sol.n
        if ribbons is None:
            groups = tuple(RibbonGroup(width=float(Ls) / DEFAULT_RIBBON_COUNT)
                           for Ls in sol.seam_lengths)
        elif isinstance(ribbons, (list, tuple)):
            groups = tuple(as_ribbon_group(g, f"ribbons[{s}]") for s, g in enumerate(ribbons))
        else:
            g = as_ribbon_group(ribbons)
            groups = (g,) * n
        return cls(n=n, lengths=sol.lengths, groups=groups, woven=bool(woven), source=sol.source)

    # ------------------------------------------------------------------ derived values
    @property
    def name(self) -> str:
        return f"Bi{self.n}"

    @property
    def seam_lengths(self) -> np.ndarray:
        """``(n,)`` length of seam ``s`` (between patch s and s+1, 0-based), mm."""
        return self.lengths[:, 0].copy()

    @property
    def lbar(self) -> float:
        """Mean of all patch side lengths (mm)."""
        return float(self.lengths.mean())

    @property
    def sector_angle(self) -> float:
        """Total angle at the centre, ``n*pi/2`` (rad)."""
        return self.n * math.pi / 2

    @property
    def angle_defect(self) -> float:
        """Concentrated Gaussian curvature at the centre, ``2*pi - n*pi/2`` (rad)."""
        return 2 * math.pi - self.sector_angle

    @property
    def thickness(self) -> float:
        """Ribbon thickness t (mm) (of group 0)."""
        return self.groups[0].thickness

    @property
    def shell_thickness(self) -> float:
        """Thickness of the material layer: t (woven ribbons) or 2t (continuous shell)."""
        return self.thickness if self.woven else 2 * self.thickness

    def patch_areas(self) -> np.ndarray:
        """``(n,)`` patch areas ``L_{i,1} * L_{i,2}`` (mm^2)."""
        return self.lengths[:, 0] * self.lengths[:, 1]

    def summary(self) -> dict:
        return {"n": self.n, "name": self.name, "woven": self.woven, "lbar": self.lbar,
                "patch_lengths": self.lengths.tolist(),
                "sector_angle_deg": math.degrees(self.sector_angle),
                "angle_defect_deg": math.degrees(self.angle_defect),
                "ribbon_groups": [g.as_dict() for g in self.groups],
                "thickness": self.thickness, "shell_thickness": self.shell_thickness}


def _check_patch_lengths(prototype) -> bool:
    """Manifest check (:data:`wovenscan.catalog.PROTOTYPE_CHECKS`): a corner's given patch
    sides satisfy the compatibility condition; False where there is nothing to check."""
    if prototype.corner is None or prototype.patch_lengths is None:
        return False
    solve_compatibility(prototype.n, prototype.patch_lengths)
    return True


register_prototype_check("patch lengths", _check_patch_lengths)
