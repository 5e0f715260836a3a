"""Force–displacement analysis of a test machine's record (paper Fig. 2c).

Reads the CSV a universal testing machine writes (named columns, units from the scene
manifest), splits it into load cycles (loading / unloading branches between turning
points of the displacement), and reports per cycle

- ``K_0``: slope of the least-squares line through the loading branch within the linear
  range ``Δ - Δ_start ≤ linear_range`` (10 mm by default, DESIGN.md), with its R²;
- the peak force and the displacement where it occurs;
- the energy dissipated: the area enclosed by the loading and unloading branches,
  ``∮ F dΔ`` (N·mm = mJ), computed with the trapezoidal rule;
- the permanent set: the displacement (from the first loading start) at which the force
  on unloading has fallen to ``zero_force_rel × peak force``;

and compares repeated cycles with the first one. Units: mm, N, N/mm, N·mm.
"""

from __future__ import annotations

import csv
import threading
import warnings as _warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ForceDisplacementError
from ..files import atomic_path
from ..units import scale_to_mm
from ..validation import check_positive, did_you_mean

#: newtons per force unit
N_PER_UNIT = {"N": 1.0, "kN": 1000.0, "mN": 1e-3, "lbf": 4.4482216152605}

_FORCE_ALIASES = {"n": "N", "newton": "N", "newtons": "N", "kn": "kN", "kilonewton": "kN",
                  "mn": "mN", "millinewton": "mN", "lbf": "lbf", "lb": "lbf", "pound": "lbf"}

#: units of every number in :meth:`ForceDisplacementResult.to_dict`
UNITS = {"k0": "N/mm", "k0_intercept": "N", "r2": "1", "linear_range": "mm",
         "peak_force": "N", "peak_displacement": "mm", "energy_dissipated": "N*mm",
         "energy_loading": "N*mm", "energy_returned": "N*mm", "permanent_set": "mm",
         "displacement": "mm", "force": "N"}


def normalize_force_unit(unit: str, name: str = "force_unit") -> str:
    """Return the canonical force unit (``N``, ``kN``, ``mN``, ``lbf``)."""
    u = _FORCE_ALIASES.get(str(unit).strip().lower())
    if u is None:
        raise ForceDisplacementError(
            f"{name}: unknown force unit {unit!r}{did_you_mean(str(unit), N_PER_UNIT)}; "
            f"use one of {', '.join(N_PER_UNIT)}")
    return u


@dataclass(frozen=True)
class ForceDisplacementData:
    """A force–displacement record in mm and N.

    Attributes
    ----------
    displacement : (n,) float
        mm.
    force : (n,) float
        N.
    source : Path or None
    displacement_unit, force_unit : str
        Units of the source columns (converted on read).
    """

    displacement: np.ndarray
    force: np.ndarray
    source: Path | None = None
    displacement_unit: str = "mm"
    force_unit: str = "N"


def read_force_displacement_csv(path, displacement_column: str, force_column: str, *,
                                displacement_unit: str = "mm", force_unit: str = "N",
                                delimiter: str | None = None) -> ForceDisplacementData:
    """Read a test machine's CSV file (header row with column names).

    Lines starting with ``#`` are comments. The delimiter is sniffed (``,``, ``;``,
    tab) unless given. Rows whose two columns are empty are skipped; any other
    non-numeric cell is an error naming the file, row and column.

    Parameters
    ----------
    path : path-like
    displacement_column, force_column : str
        Header names of the two columns.
    displacement_unit : str
        A length unit (``mm``, ``cm``, ``m``, ``in``).
    force_unit : str
        ``N``, ``kN``, ``mN`` or ``lbf``.

    Returns
    -------
    ForceDisplacementData
    """
    path = Path(path)
    try:
        mm = scale_to_mm(displacement_unit)
    except Exception as exc:  # UnitError: keep its text, add the file
        raise ForceDisplacementError(f"{path}: displacement_unit: {exc}") from None
    fu = normalize_force_unit(force_unit, f"{path}: force_unit")
    if not path.is_file():
        raise ForceDisplacementError(f"{path}: force-displacement file not found")
    text = path.read_text(encoding="utf-8-sig", errors="replace")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ForceDisplacementError(f"{path}: empty force-displacement file")
    if delimiter is None:
        head = lines[0]
        delimiter = max([",", ";", "\t"], key=head.count)
        if head.count(delimiter) == 0:
            delimiter = ","
    rows = list(csv.reader(lines, delimiter=delimiter))
    header = [h.strip() for h in rows[0]]
    if len(header) < 2:  # not a table: say so without echoing the line (any file's content)
        raise ForceDisplacementError(f"{path}: the first line is not a header of delimited "
                                     f"columns (1 column with ',', ';' or tab)")
    cols = {}
    for want, label in ((displacement_column, "displacement_column"), (force_column, "force_column")):
        if want not in header:
            raise ForceDisplacementError(
                f"{path}: {label}: no column {want!r}{did_you_mean(want, header)}; "
                f"columns are {', '.join(repr(h) for h in header)}")
        cols[label] = header.index(want)
    data = []
    for i, row in enumerate(rows[1:], start=2):
        cells = []
        for label in ("displacement_column", "force_column"):
            j = cols[label]
            cells.append(row[j].strip() if j < len(row) else "")
        if not cells[0] and not cells[1]:
            continue
        try:
            data.append((float(cells[0]), float(cells[1])))
        except ValueError:
            raise ForceDisplacementError(
                f"{path}: data row {i}: non-numeric value in column {displacement_column!r} "
                f"or {force_column!r}") from None
    if len(data) < 3:
        raise ForceDisplacementError(f"{path}: only {len(data)} data row(s); need at least 3")
    arr = np.array(data, dtype=np.float64)
    if not np.isfinite(arr).all():
        bad = int(np.flatnonzero(~np.isfinite(arr).all(1))[0])
        raise ForceDisplacementError(f"{path}: non-finite value in data row {bad + 2}")
    return ForceDisplacementData(displacement=arr[:, 0] * mm, force=arr[:, 1] * N_PER_UNIT[fu],
                                 source=path, displacement_unit=displacement_unit, force_unit=fu)


@dataclass(frozen=True)
class CycleResult:
    """One load cycle: a loading branch and (if present) the unloading branch after it.

    Index ranges are half-open sample ranges ``[start, stop)`` into the record.
    Energies are in N·mm; NaN where the cycle has no unloading branch.
    """

    index: int
    loading: tuple
    unloading: tuple | None
    k0: float
    k0_intercept: float
    r2: float
    n_fit: int
    peak_force: float
    peak_displacement: float
    energy_loading: float
    energy_returned: float
    energy_dissipated: float
    permanent_set: float

    def to_dict(self) -> dict:
        return {"index": self.index, "loading": list(self.loading),
                "unloading": None if self.unloading is None else list(self.unloading),
                "k0": self.k0, "k0_intercept": self.k0_intercept, "r2": self.r2,
                "n_fit": self.n_fit, "peak_force": self.peak_force,
                "peak_displacement": self.peak_displacement,
                "energy_loading": self.energy_loading, "energy_returned": self.energy_returned,
                "energy_dissipated": self.energy_dissipated, "permanent_set": self.permanent_set}


@dataclass(frozen=True)
class ForceDisplacementResult:
    """Force–displacement metrics (mm, N, N/mm, N·mm).

    Attributes
    ----------
    k0, k0_intercept, r2 : float
        Line fit ``F = k0 Δ + k0_intercept`` on the first loading branch within the
        linear range, and its coefficient of determination.
    linear_range : float
        Width (mm) of the fitted range from the start of loading.
    peak_force, peak_displacement : float
        Largest force over the record and the displacement where it occurs.
    energy_dissipated : float
        First cycle's enclosed area (NaN without an unloading branch).
    permanent_set : float
        First cycle's permanent set (NaN without an unloading branch).
    cycles : list of CycleResult
    comparison : dict
        Each later cycle's k0, peak force and energy relative to the first cycle.
    sign_flipped : bool
        True when the record was negated (compression recorded as negative values).
    displacement, force : (n,) float
        The record analysed (after any sign flip).
    warnings : list of str
    parameters : dict
    """

    k0: float
    k0_intercept: float
    r2: float
    linear_range: float
    peak_force: float
    peak_displacement: float
    energy_dissipated: float
    permanent_set: float
    cycles: list
    comparison: dict
    sign_flipped: bool
    displacement: np.ndarray = field(repr=False)
    force: np.ndarray = field(repr=False)
    warnings: list = field(default_factory=list)
    parameters: dict = field(default_factory=dict)

    @property
    def n_cycles(self) -> int:
        return len(self.cycles)

    def to_dict(self) -> dict:
        """JSON-ready metrics (no raw arrays) with a ``units`` map."""
        return {"k0": self.k0, "k0_intercept": self.k0_intercept, "r2": self.r2,
                "linear_range": self.linear_range, "peak_force": self.peak_force,
                "peak_displacement": self.peak_displacement,
                "energy_dissipated": self.energy_dissipated,
                "permanent_set": self.permanent_set, "n_cycles": self.n_cycles,
                "n_samples": int(len(self.displacement)),
                "cycles": [c.to_dict() for c in self.cycles], "comparison": self.comparison,
                "sign_flipped": self.sign_flipped, "warnings": list(self.warnings),
                "parameters": dict(self.parameters), "units": dict(UNITS)}


def turning_points(displacement, *, threshold: float) -> np.ndarray:
    """Indices of the alternating extrema of a displacement record (zig-zag filter).

    A reversal counts only once the displacement has moved back by more than
    ``threshold`` (mm) from the running extreme, so sensor noise does not split
    branches. The first and last samples are included.

    Parameters
    ----------
    displacement : (n,) float
    threshold : float

    Returns
    -------
    idx : (k,) int
        Increasing sample indices ``[0, e_1, ..., n-1]``.
    """
    d = np.asarray(displacement, dtype=np.float64)
    n = len(d)
    out = [0]
    direction = 0  # +1 rising, -1 falling, 0 unknown
    ext_i = 0
    for i in range(1, n):  # O(n) scan over samples, not per node/element
        v = d[i]
        if direction == 0:
            if v - d[0] > threshold:
                direction, ext_i = 1, int(np.argmax(d[: i + 1]))
            elif d[0] - v > threshold:
                direction, ext_i = -1, int(np.argmin(d[: i + 1]))
            continue
        if direction > 0:
            if v >= d[ext_i]:
                ext_i = i
            elif d[ext_i] - v > threshold:
                out.append(ext_i)
                direction, ext_i = -1, i
        else:
            if v <= d[ext_i]:
                ext_i = i
            elif v - d[ext_i] > threshold:
                out.append(ext_i)
                direction, ext_i = 1, i
    if out[-1] != n - 1:
        out.append(n - 1)
    return np.array(sorted(set(out)), dtype=np.int64)


def _line_fit(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    A = np.column_stack([x, np.ones_like(x)])
    (k, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - (k * x + b)
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum(res ** 2)) / ss_tot if ss_tot > 0 else float("nan")
    return float(k), float(b), r2


def _trapz(y: np.ndarray, x: np.ndarray) -> float:
    if len(x) < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def _crossing(du: np.ndarray, fu: np.ndarray, j: int, level: float) -> float:
    """Displacement where F falls to ``level`` between samples j-1 and j (linear)."""
    if j == 0 or fu[j - 1] == fu[j]:
        return float(du[j])
    t = (fu[j - 1] - level) / (fu[j - 1] - fu[j])
    return float(du[j - 1] + t * (du[j] - du[j - 1]))


def _zero_force_displacement(du: np.ndarray, fu: np.ndarray, j: int, zero: float) -> float:
    """Where the unloading branch reaches F = 0.

    ``j`` is the first sample with ``F <= zero`` (the noise threshold). The threshold
    crossing is extrapolated to F = 0 along the secant from the crossing of
    ``5 * zero``, so an elastic branch that returns through the origin has no set.
    """
    d_t = _crossing(du, fu, j, zero)
    if zero <= 0:
        return d_t
    above = np.flatnonzero(fu[:j] >= 5 * zero)
    if not above.size:
        return d_t
    k = int(above[-1]) + 1
    d_a = _crossing(du, fu, k, 5 * zero) if k < len(du) else float(du[k - 1])
    if d_a == d_t:
        return d_t
    slope = 4 * zero / (d_a - d_t)  # dF/dΔ along the unloading branch
    if slope <= 0:
        return d_t
    return float(np.clip(d_t - zero / slope, du.min(), d_t))


def analyse_force_displacement(displacement, force, *, linear_range: float = 10.0,
                               turn_threshold: float | None = None,
                               zero_force_rel: float = 0.02,
                               min_fit_points: int = 3) -> ForceDisplacementResult:
    """Analyse a force–displacement record (see module docstring).

    Parameters
    ----------
    displacement : (n,) float
        mm; compression may be recorded as negative (the record is then negated).
    force : (n,) float
        N.
    linear_range : float
        K_0 is fitted to loading samples with ``Δ - Δ_start ≤ linear_range`` (mm).
    turn_threshold : float, optional
        Reversal threshold (mm) of the branch splitter; default 2% of the
        displacement range.
    zero_force_rel : float
        The unloading force counts as zero below ``zero_force_rel × peak force``.
    min_fit_points : int
        Fewest samples for the K_0 fit.

    Returns
    -------
    ForceDisplacementResult
    """
    d, f = _validated_record(displacement, force, min_fit_points)
    linear_range = check_positive(linear_range, "linear_range")
    check_positive(zero_force_rel, "zero_force_rel", allow_zero=True)
    warn: list[str] = []
    span = float(d.max() - d.min())
    if span <= 0:
        raise ForceDisplacementError("force-displacement record: displacement never changes")
    # orientation: the loading direction is the one in which the extreme displacement lies
    sign_flipped = abs(d.min() - d[0]) > abs(d.max() - d[0])
    if sign_flipped:
        d, f = -d, -f
    thr = 0.02 * span if turn_threshold is None else check_positive(turn_threshold, "turn_threshold")
    branches = _branches(d, thr)
    d_ref = float(d[branches[0][0]])
    cycles: list[CycleResult] = []
    i = 0
    while i < len(branches):
        a, b, rising = branches[i]
        if not rising:
            i += 1
            continue
        unl = branches[i + 1] if i + 1 < len(branches) and not branches[i + 1][2] else None
        cycles.append(_cycle(d, f, (a, b), unl, len(cycles) + 1, d_ref, thr, linear_range,
                             zero_force_rel, min_fit_points, warn))
        i += 2 if unl is not None else 1
    first = cycles[0]
    comparison = _comparison(cycles)
    if first.r2 < 0.95:
        warn.append(f"K_0 fit R²={first.r2:.3f} < 0.95: the record is not linear within "
                    f"{linear_range:g} mm")
    ip = int(np.argmax(f))
    for w in warn:
        _warnings.warn(w, stacklevel=2)
    return ForceDisplacementResult(
        k0=first.k0, k0_intercept=first.k0_intercept, r2=first.r2, linear_range=linear_range,
        peak_force=float(f[ip]), peak_displacement=float(d[ip]),
        energy_dissipated=first.energy_dissipated, permanent_set=first.permanent_set,
        cycles=cycles, comparison=comparison, sign_flipped=bool(sign_flipped),
        displacement=d, force=f, warnings=warn,
        parameters={"linear_range": linear_range, "turn_threshold": thr,
                    "zero_force_rel": zero_force_rel, "min_fit_points": min_fit_points})


def _validated_record(displacement, force, min_fit_points: int):
    """The record as two float64 vectors of one length, finite, with enough samples."""
    d = np.array(displacement, dtype=np.float64).reshape(-1)
    f = np.array(force, dtype=np.float64).reshape(-1)
    if d.shape != f.shape:
        raise ForceDisplacementError(
            f"displacement and force: lengths differ ({len(d)} vs {len(f)})")
    if len(d) < min_fit_points:
        raise ForceDisplacementError(f"force-displacement record: only {len(d)} samples; "
                                     f"need at least {min_fit_points}")
    if not (np.isfinite(d).all() and np.isfinite(f).all()):
        raise ForceDisplacementError("force-displacement record: non-finite values")
    return d, f


def _branches(d: np.ndarray, thr: float) -> list:
    """``(start, stop, rising)`` of the branches between turning points, from the first
    loading (rising) branch on."""
    tp = turning_points(d, threshold=thr)
    # branches between successive turning points; rising = loading
    branches = [(int(a), int(b) + 1, d[b] > d[a]) for a, b in zip(tp[:-1], tp[1:])]
    # drop a leading falling branch (e.g. the crosshead backing off before the test)
    while branches and not branches[0][2]:
        branches.pop(0)
    if not branches:
        raise ForceDisplacementError("force-displacement record: no loading branch found")
    return branches


def _cycle(d, f, loading, unl, index: int, d_ref: float, thr: float, linear_range: float,
           zero_force_rel: float, min_fit_points: int, warn: list) -> CycleResult:
    """One load cycle: K_0 fit on its loading branch, peak, energies and permanent set
    from its unloading branch (``unl``, None where the record ends loaded)."""
    a, b = loading
    dl, fl = d[a:b], f[a:b]
    sel = (dl - dl[0]) <= linear_range + 1e-12 * max(1.0, abs(dl[0]))
    if sel.sum() < min_fit_points:
        raise ForceDisplacementError(
            f"force-displacement record: cycle {index} has only {int(sel.sum())} "
            f"loading samples within linear_range={linear_range:g} mm; need {min_fit_points}")
    k, b0, r2 = _line_fit(dl[sel], fl[sel])
    if dl[-1] - dl[0] < linear_range:
        warn.append(f"cycle {index}: loading spans only {dl[-1] - dl[0]:.3g} mm, "
                    f"less than linear_range={linear_range:g} mm")
    stop = unl[1] if unl is not None else b
    seg_d, seg_f = d[a:stop], f[a:stop]
    ip = int(np.argmax(seg_f))
    peak_f, peak_d = float(seg_f[ip]), float(seg_d[ip])
    e_load = _trapz(fl, dl)
    if unl is not None:
        du, fu = d[unl[0]:unl[1]], f[unl[0]:unl[1]]
        e_ret = -_trapz(fu, du)
        e_diss = e_load - e_ret
        zero = zero_force_rel * peak_f
        below = np.flatnonzero(fu <= zero)
        if below.size:
            j = int(below[0])
            d0 = _zero_force_displacement(du, fu, j, zero)
        else:
            d0 = float(du[-1])
            if du[-1] - d_ref > thr:
                warn.append(f"cycle {index}: unloading ends at F={fu[-1]:.3g} N "
                            f"above the zero-force threshold; permanent set is an upper bound")
        pset = max(d0 - d_ref, 0.0)
    else:
        e_ret = e_diss = pset = float("nan")
    return CycleResult(index=index, loading=(a, b),
                       unloading=None if unl is None else (unl[0], unl[1]),
                       k0=k, k0_intercept=b0, r2=r2, n_fit=int(sel.sum()),
                       peak_force=peak_f, peak_displacement=peak_d,
                       energy_loading=e_load, energy_returned=e_ret,
                       energy_dissipated=e_diss, permanent_set=pset)


def _comparison(cycles: list) -> dict:
    """Ratios of every cycle's K_0, peak force and dissipated energy to the first's."""
    first = cycles[0]
    comparison = {}
    if len(cycles) > 1:
        def rel(key):
            ref = getattr(first, key)
            return [float(getattr(c, key) / ref) if ref else float("nan") for c in cycles]
        comparison = {"k0_ratio": rel("k0"), "peak_force_ratio": rel("peak_force"),
                      "energy_dissipated_ratio": rel("energy_dissipated")}
        finite = [abs(x - 1.0) for key in comparison for x in comparison[key] if np.isfinite(x)]
        comparison["max_relative_change"] = float(max(finite)) if finite else float("nan")
    return comparison


#: matplotlib (its mathtext parser in particular) is not thread-safe: one plot at a time
_PLOT_LOCK = threading.Lock()


def plot_force_displacement(result: ForceDisplacementResult, path, *, title: str = "",
                            label: str = "", simulated=None) -> Path:
    """Plot the record by cycle with the K_0 line and the linear range (PNG, atomic).

    Loading branches are solid, unloading dashed, one colour per cycle (paper Fig. 2c).
    ``simulated`` = (displacement (k,), force (k,)) overlays the simulated path's curve.
    Safe to call from several threads (Dask workers): plots are drawn one at a time.
    """
    with _PLOT_LOCK:
        return _plot(result, path, title=title, label=label, simulated=simulated)


def _plot(result: ForceDisplacementResult, path, *, title: str, label: str, simulated=None) -> Path:
    # the object-oriented API (no pyplot state): safe in threads (Dask workers)
    import matplotlib as mpl
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    d, f = result.displacement, result.force
    fig = Figure(figsize=(6.0, 4.2), dpi=120)
    FigureCanvasAgg(fig)
    ax = fig.add_subplot(1, 1, 1)
    colors = mpl.rcParams["axes.prop_cycle"].by_key()["color"]
    for c in result.cycles:
        col = colors[(c.index - 1) % len(colors)]
        a, b = c.loading
        ax.plot(d[a:b], f[a:b], "-", color=col, lw=1.6,
                label=f"{label + ' ' if label else ''}cycle {c.index}")
        if c.unloading is not None:
            ua, ub = c.unloading
            ax.plot(d[ua:ub], f[ua:ub], "--", color=col, lw=1.2)
    c1 = result.cycles[0]
    x0 = d[c1.loading[0]]
    xs = np.array([x0, x0 + result.linear_range])
    ax.plot(xs, result.k0 * xs + result.k0_intercept, "k:", lw=1.5,
            label=f"K$_0$ = {result.k0:.3g} N/mm (R$^2$ = {result.r2:.3f})")
    ax.axvspan(xs[0], xs[1], color="0.9", zorder=0)
    if np.isfinite(result.permanent_set) and result.permanent_set > 0:
        ax.plot([x0 + result.permanent_set], [0.0], "kv", ms=7,
                label=f"permanent set {result.permanent_set:.3g} mm")
    ax.set_xlabel("Displacement Δ (mm)")
    if simulated is not None:
        ax.plot(np.asarray(simulated[0], float), np.asarray(simulated[1], float), "-", color="0.35", lw=1.0,
                marker=".", ms=3, label="simulated path")
    ax.set_ylabel("Force F (N)")
    if title:
        ax.set_title(title)
    ax.grid(True, lw=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    return path


def analyse_force_displacement_file(path, displacement_column: str, force_column: str, *,
                                    displacement_unit: str = "mm", force_unit: str = "N",
                                    **kwargs) -> ForceDisplacementResult:
    """Read a CSV with :func:`read_force_displacement_csv` and analyse it."""
    data = read_force_displacement_csv(path, displacement_column, force_column,
                                       displacement_unit=displacement_unit,
                                       force_unit=force_unit)
    return analyse_force_displacement(data.displacement, data.force, **kwargs)


__all__ = ["ForceDisplacementData", "ForceDisplacementResult", "CycleResult",
           "read_force_displacement_csv", "analyse_force_displacement",
           "analyse_force_displacement_file", "plot_force_displacement", "turning_points",
           "normalize_force_unit", "N_PER_UNIT", "UNITS"]

