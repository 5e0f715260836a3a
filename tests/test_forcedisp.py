"""Force–displacement analysis against closed-form synthetic records."""

from __future__ import annotations

import numpy as np
import pytest

from wovenscan.errors import ForceDisplacementError
from wovenscan.forcedisp.analysis import (
    analyse_force_displacement,
    analyse_force_displacement_file,
    plot_force_displacement,
    read_force_displacement_csv,
    turning_points,
)


def bilinear_cycle(k=2.5, knee=10.0, soft=0.2, peak=30.0, n=601):
    """Linear up to the knee, softer after it; unload along the same path (elastic)."""
    up = np.linspace(0.0, peak, n)
    f_up = np.where(up <= knee, k * up, k * knee + soft * k * (up - knee))
    return np.concatenate([up, up[::-1][1:]]), np.concatenate([f_up, f_up[::-1][1:]])


def test_k0_is_slope_within_linear_range_only():
    d, f = bilinear_cycle(k=2.5)
    r = analyse_force_displacement(d, f)
    assert r.k0 == pytest.approx(2.5, rel=1e-12)
    assert r.r2 == pytest.approx(1.0, abs=1e-12)
    assert r.n_cycles == 1
    # a slope fitted over the whole loading branch would be much lower: the range matters
    with pytest.warns(UserWarning, match=r"K_0 fit R²=0\.85\d < 0\.95"):
        r_all = analyse_force_displacement(d, f, linear_range=30.0)
    assert r_all.k0 < 0.8 * 2.5 and r_all.r2 < 0.99
    # elastic cycle: loading and unloading coincide, no energy dissipated, no set
    assert r.energy_dissipated == pytest.approx(0.0, abs=1e-9)
    assert r.permanent_set == pytest.approx(0.0, abs=1e-9)
    assert r.peak_force == pytest.approx(2.5 * 10 + 0.5 * 20)
    assert r.peak_displacement == pytest.approx(30.0)


def test_k0_with_noise_and_r2():
    rng = np.random.default_rng(3)
    d, f = bilinear_cycle(k=4.0, n=2001)
    sigma = 0.05
    r = analyse_force_displacement(d, f + rng.normal(0, sigma, f.shape))
    # standard error of an OLS slope over ~667 uniformly spaced points on [0, 10]
    x = d[: 2001][d[:2001] <= 10]
    se = sigma / np.sqrt(np.sum((x - x.mean()) ** 2))
    assert abs(r.k0 - 4.0) < 5 * se
    assert 0.999 < r.r2 < 1.0


def ellipse_cycles(a=15.0, b=3.0, k=1.2, n_cycles=3, n=1000):
    th = np.linspace(0.0, 2 * np.pi * n_cycles, n * n_cycles + 1)
    d = a * (1 - np.cos(th))
    f = k * d + b * np.sin(th)
    return d, f


def test_ellipse_loop_energy_is_pi_a_b_every_cycle():
    a, b = 15.0, 3.0
    d, f = ellipse_cycles(a, b)
    r = analyse_force_displacement(d, f)
    assert r.n_cycles == 3
    for c in r.cycles:
        assert c.energy_dissipated == pytest.approx(np.pi * a * b, rel=1e-4)
        assert c.unloading is not None
    assert r.comparison["max_relative_change"] < 1e-3
    assert r.comparison["energy_dissipated_ratio"] == pytest.approx([1.0, 1.0, 1.0], rel=1e-4)


def test_repeated_cycles_compared_detects_degradation():
    a, b = 15.0, 3.0
    d1, f1 = ellipse_cycles(a, b, n_cycles=1)
    d2, f2 = ellipse_cycles(a, 0.5 * b, k=0.6, n_cycles=1)  # second cycle: half the loop
    d = np.concatenate([d1, d2[1:]])
    f = np.concatenate([f1, f2[1:]])
    r = analyse_force_displacement(d, f)
    assert r.n_cycles == 2
    assert r.comparison["energy_dissipated_ratio"][1] == pytest.approx(0.5, rel=1e-3)
    assert r.comparison["max_relative_change"] >= 0.5 - 1e-3


def test_permanent_set_and_dissipated_energy_closed_form():
    k, peak, s = 3.0, 30.0, 20.0  # the paper's continuous corner: set of 20 mm
    up = np.linspace(0, peak, 301)
    ku = k * peak / (peak - s)  # unloading line F = ku (d - s) reaching F = 0 at d = s
    down = np.linspace(peak, 0, 301)[1:]
    f_down = np.clip(ku * (down - s), 0.0, None)
    d = np.concatenate([up, down])
    f = np.concatenate([k * up, f_down])
    r = analyse_force_displacement(d, f, zero_force_rel=1e-9)
    assert r.permanent_set == pytest.approx(s, abs=1e-6)
    # enclosed area: loading triangle minus unloading triangle = k*peak*s/2
    assert r.energy_dissipated == pytest.approx(k * peak * s / 2, rel=1e-9)
    assert r.cycles[0].energy_returned == pytest.approx(k * peak * (peak - s) / 2, rel=1e-9)


def test_compression_recorded_negative_is_flipped():
    d, f = bilinear_cycle(k=2.5)
    r = analyse_force_displacement(-d, -f)
    assert r.sign_flipped
    assert r.k0 == pytest.approx(2.5, rel=1e-12)


def test_turning_points_ignore_noise_below_threshold():
    rng = np.random.default_rng(0)
    d, _ = ellipse_cycles(n_cycles=2)
    noisy = d + rng.normal(0, 0.05, d.shape)
    tp = turning_points(noisy, threshold=0.6)
    assert len(tp) == 5  # start, peak, valley, peak, end
    assert np.allclose(d[tp[1:-1]], [30, 0, 30], atol=0.5)


def test_loading_only_record_has_no_energy():
    up = np.linspace(0, 20, 201)
    r = analyse_force_displacement(up, 2 * up)
    assert r.n_cycles == 1 and r.cycles[0].unloading is None
    assert np.isnan(r.energy_dissipated) and np.isnan(r.permanent_set)
    assert r.k0 == pytest.approx(2.0)


def test_csv_units_and_columns(tmp_path):
    d, f = bilinear_cycle(k=2.5)
    p = tmp_path / "fd.csv"
    lines = ["# machine export", "Time (s);Extension (cm);Load (kN)"]
    lines += [f"{i * 0.1:.1f};{di / 10:.9f};{fi / 1000:.12f}" for i, (di, fi) in enumerate(zip(d, f))]
    p.write_text("\n".join(lines) + "\n")
    data = read_force_displacement_csv(p, "Extension (cm)", "Load (kN)",
                                       displacement_unit="cm", force_unit="kN")
    assert np.allclose(data.displacement, d, atol=1e-7)
    assert np.allclose(data.force, f, atol=1e-8)
    r = analyse_force_displacement_file(p, "Extension (cm)", "Load (kN)",
                                        displacement_unit="cm", force_unit="kN")
    assert r.k0 == pytest.approx(2.5, rel=1e-6)


def test_csv_errors_name_file_and_problem(tmp_path):
    p = tmp_path / "fd.csv"
    p.write_text("disp,force\n0,0\n1,2\n2,4\n3,x\n")
    with pytest.raises(ForceDisplacementError,
                       match=r"fd\.csv: displacement_column: no column 'Disp' \(did you mean 'disp'\?\); "
                             r"columns are 'disp', 'force'$"):
        read_force_displacement_csv(p, "Disp", "force")
    with pytest.raises(ForceDisplacementError, match=r"fd\.csv: data row 5: non-numeric value"):
        read_force_displacement_csv(p, "disp", "force")
    with pytest.raises(ForceDisplacementError, match=r"force_unit: unknown force unit 'kgf'"):
        read_force_displacement_csv(p, "disp", "force", force_unit="kgf")
    with pytest.raises(ForceDisplacementError, match=r"fd\.csv: displacement_unit: .*unknown unit 'furlong'"):
        read_force_displacement_csv(p, "disp", "force", displacement_unit="furlong")
    with pytest.raises(ForceDisplacementError, match=r"missing\.csv: force-displacement file not found$"):
        read_force_displacement_csv(tmp_path / "missing.csv", "disp", "force")


def test_bad_records():
    with pytest.raises(ForceDisplacementError, match="lengths differ"):
        analyse_force_displacement(np.arange(5.0), np.arange(4.0))
    with pytest.raises(ForceDisplacementError, match="displacement never changes"):
        analyse_force_displacement(np.zeros(5), np.arange(5.0))
    with pytest.raises(ForceDisplacementError, match="non-finite"):
        analyse_force_displacement(np.array([0, 1, np.nan]), np.arange(3.0))


def test_plot_writes_png(tmp_path):
    d, f = ellipse_cycles(n_cycles=2)
    r = analyse_force_displacement(d, f)
    out = plot_force_displacement(r, tmp_path / "fd.png", title="Bi3 woven")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


# ---- the bundled samples' records: the analysis recovers their recorded truth --------
import json  # noqa: E402
from pathlib import Path  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[1] / "data" / "samples"
SAMPLE_NAMES = sorted(p.parent.parent.name for p in SAMPLES.glob("*/truth/force_displacement.json"))


@pytest.mark.parametrize("name", SAMPLE_NAMES)
def test_bundled_sample_record_recovers_its_truth(name):
    """K_0 within 4 standard errors of the least-squares slope given the recorded noise σ
    (se = σ / sqrt(Σ (Δ - mean Δ)²) over the fitted samples); cycles and permanent set."""
    folder = SAMPLES / name
    truth = json.loads((folder / "truth" / "force_displacement.json").read_text())
    assert "simulated" in truth["k0_source"]  # the record comes from the sample's model
    data = read_force_displacement_csv(folder / "force_displacement.csv",
                                       "Displacement (mm)", "Force (N)")
    r = analyse_force_displacement(data.displacement, data.force,
                                   linear_range=truth["linear_range_mm"])
    d = data.displacement
    first_turn = int(np.argmax(d))  # the first loading branch ends at the first peak
    fit = d[:first_turn + 1][d[:first_turn + 1] - d[0] <= truth["linear_range_mm"] + 1e-9]
    se = truth["noise_sigma_N"] / np.sqrt(((fit - fit.mean()) ** 2).sum())
    assert abs(r.k0 - truth["k0_N_per_mm"]) <= 4 * se
    assert r.n_cycles == truth["cycles"]
    assert r.r2 > 0.99
    # permanent set: where the unloading force falls to zero_force_rel x peak (2 %); the
    # spring-back reaches that level within (level + 4σ) / slope of the true set, plus
    # one sample spacing
    spacing = float(np.median(np.abs(np.diff(d))))
    slope = truth["unloading_slope_at_set_N_per_mm"]
    tol = (0.02 * truth["peak_force_N"] + 4 * truth["noise_sigma_N"]) / slope + spacing
    assert abs(r.permanent_set - truth["permanent_set_mm"]) <= tol
