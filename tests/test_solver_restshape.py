"""rest_shape multi-start: k-wave saddle starts, distinct modes and energy margins.

Truths used: the geometry's k-wave saddle embeddings are built with exactly k waves
(so the wave counter must return k on them), the default re-embedding must reproduce
the geometry's own start bit for bit, the kept state must be the lowest-energy
converged candidate, and margins are non-negative by construction of the ordering.
"""

import numpy as np
import pytest

from wovenscan.errors import SolverError
from wovenscan.geometry import corner_mesh
from wovenscan.geometry.embed import cone_curve, embed_polar
from wovenscan.solver import rest_shape
from wovenscan.solver.corner_analysis import _distinct_modes, _wave_number, _wave_starts


@pytest.fixture(scope="module")
def bi5():
    return corner_mesh(5, h=6.5)


@pytest.mark.parametrize("k", [2, 3, 4])
def test_wave_counter_reads_the_embedding_wave_number(bi5, k):
    X = embed_polar(np.asarray(bi5.meta["vertex_r"]), np.asarray(bi5.meta["vertex_theta"]),
                    cone_curve(5, saddle_k=k, amplitude=0.0))
    assert _wave_number(bi5, X) == k


def test_wave_starts_skip_own_and_impossible_k(bi5):
    starts = dict(_wave_starts(bi5, (1, 2, 3), seed=0))
    assert set(starts) == {"saddle k=1", "saddle k=3"}   # k=2 is the sheet's own start
    assert isinstance(starts["saddle k=1"], str) and "cannot carry" in starts["saddle k=1"]
    X3 = starts["saddle k=3"]
    assert X3.shape == bi5.vertices.shape
    # the same re-embedding with the sheet's own k reproduces its start exactly
    e = bi5.meta["embedding"]
    X2 = embed_polar(np.asarray(bi5.meta["vertex_r"]), np.asarray(bi5.meta["vertex_theta"]),
                     cone_curve(5, saddle_k=e["k"], seed=0))
    assert np.array_equal(X2, bi5.vertices)


def test_waves_need_a_saddle_corner():
    with pytest.raises(SolverError, match="waves"):
        rest_shape(corner_mesh(3, h=6.5), waves=(2,))


def test_candidates_report_labels_and_stop_reasons(bi5):
    r = rest_shape(bi5, n_starts=1, waves=(1, 3), max_iter=2)
    labels = [c["label"] for c in r.candidates]
    assert labels == ["embedding", "saddle k=1", "saddle k=3"]
    skipped = r.candidates[1]
    assert skipped["reason"].startswith("skipped:") and not skipped["converged"]
    for c in (r.candidates[0], r.candidates[2]):
        assert not c["converged"] and "2 Newton iterations" in c["reason"]
        assert np.isfinite(c["energy"])
    # nothing converged: the lowest-energy attempt is kept, flagged
    assert not r.converged and r.modes == [] and np.isnan(r.energy_margin)
    assert r.energy == pytest.approx(min(r.candidates[0]["energy"], r.candidates[2]["energy"]))


def test_distinct_modes_grouping():
    c = [{"label": "a", "energy": 10.0, "converged": True, "waves": 2},
         {"label": "b", "energy": 10.0 * (1 + 1e-9), "converged": True, "waves": 2},
         {"label": "c", "energy": 12.0, "converged": True, "waves": 3},
         {"label": "d", "energy": 11.0, "converged": True, "waves": 2},
         {"label": "e", "energy": 5.0, "converged": False, "waves": 1}]
    m = _distinct_modes(c)
    assert [x["energy"] for x in m] == [10.0, 11.0, 12.0]
    assert m[0]["starts"] == ["a", "b"] and [x["waves"] for x in m] == [2, 2, 3]


@pytest.mark.slow
def test_bi5_multistart_keeps_lowest_converged_state(bi5):
    r = rest_shape(bi5, n_starts=1, waves=(2, 3, 4))
    conv = [c for c in r.candidates if c["converged"]]
    assert r.converged and len(conv) >= 2
    assert r.energy <= min(c["energy"] for c in conv) * (1 + 1e-9)
    assert r.modes[0]["energy"] == pytest.approx(r.energy, rel=1e-9)
    assert all(a["energy"] <= b["energy"] for a, b in zip(r.modes, r.modes[1:]))
    assert np.isnan(r.energy_margin) or r.energy_margin > 0
    assert r.modes[0]["waves"] >= 2          # saddle-like: at least two waves
