"""pipelines/make_samples.py: the test-machine record made from a simulated path."""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from wovenscan.pipeline.forcedisp import analyse_force_displacement

_PATH = Path(__file__).resolve().parents[1] / "pipelines" / "make_samples.py"
_spec = importlib.util.spec_from_file_location("make_samples", _PATH)
ms = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("make_samples", ms)  # dataclasses look their module up there
_spec.loader.exec_module(ms)


def _bilinear_path():
    """Elastic-plastic path: 3 N/mm to 12 mm, plateau to 30 mm, elastic unloading at
    3 N/mm to zero force at 18 mm, then no contact (F = 0) back to 0: set 18 mm."""
    d_up = np.linspace(0.0, 30.0, 31)
    f_up = np.minimum(3.0 * d_up, 36.0)
    d_dn = np.linspace(30.0, 0.0, 31)[1:]
    f_dn = np.clip(36.0 - 3.0 * (30.0 - d_dn), 0.0, None)
    return np.concatenate([d_up, d_dn]), np.concatenate([f_up, f_dn])


def test_record_truth_is_the_paths_closed_form():
    rec, truth = ms.fd_record(*_bilinear_path(), seed=4)
    assert truth["k0"] == pytest.approx(3.0, rel=1e-12)
    assert truth["permanent_set_mm"] == pytest.approx(18.0, abs=1e-9)
    assert truth["unloading_slope_at_set"] == pytest.approx(3.0, rel=1e-9)
    assert truth["peak_force_N"] == pytest.approx(36.0)
    assert truth["noise_sigma_N"] == pytest.approx(ms.FD_NOISE_REL * 36.0)
    t, d, f = rec.T
    assert np.allclose(np.diff(d[:301]), 0.1) and d.max() == pytest.approx(30.0)
    # the noise is the seeded Gaussian of the stated sigma (4-sigma band on its std)
    up = f[:301] - np.minimum(3.0 * d[:301], 36.0)
    assert abs(up.std() / truth["noise_sigma_N"] - 1) < 4 / np.sqrt(2 * len(up))


def test_record_analysis_recovers_the_truth():
    rec, truth = ms.fd_record(*_bilinear_path(), seed=1)
    r = analyse_force_displacement(rec[:, 1], rec[:, 2], linear_range=ms.FD_LINEAR)
    assert r.k0 == pytest.approx(truth["k0"], rel=0.01)
    assert r.n_cycles == 1
    assert r.permanent_set == pytest.approx(truth["permanent_set_mm"], abs=0.5)
