"""Metric regression: baseline format, drift table, exit codes, the committed baselines."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from wovenscan.cli import main
from wovenscan.curvature import regress
from wovenscan.errors import RegressionError

REPO = Path(__file__).resolve().parents[1]
BASELINES = REPO / "data" / "baselines"


def baseline_doc():
    return regress.make_baseline({"bi3": {"h_abs_top5_mean": 0.05, "p_norm": 0.4}},
                                 rtol={"h_abs_top5_mean": 0.02, "p_norm": 0.0},
                                 atol={"p_norm": 0.05})


def write(tmp_path, name, obj):
    p = tmp_path / name
    p.write_text(json.dumps(obj) if not isinstance(obj, str) else obj)
    return p


def test_compare_within_and_beyond_tolerance(tmp_path):
    b = write(tmp_path, "base.json", baseline_doc())
    ok = write(tmp_path, "ok.json", {"datasets": {"bi3": {"h_abs_top5_mean": 0.0509, "p_norm": 0.44,
                                                           "extra": 1.0}}})
    rep = regress.compare(b, ok)
    assert rep.passed
    st = {r.metric: r.status for r in rep.rows}
    assert st == {"h_abs_top5_mean": "ok", "p_norm": "ok", "extra": "new"}
    row = next(r for r in rep.rows if r.metric == "h_abs_top5_mean")
    assert row.rel_drift == pytest.approx(0.018) and row.abs_drift == pytest.approx(0.0009)
    bad = write(tmp_path, "bad.json", {"datasets": {"bi3": {"metrics": {"h_abs_top5_mean": {"value": 0.0511}}}}})
    rep = regress.compare(b, bad)
    assert not rep.passed
    st = {r.metric: r.status for r in rep.rows}
    assert st == {"h_abs_top5_mean": "drift", "p_norm": "missing"}
    table = rep.table()
    assert "DRIFT" in table and "MISSING" in table and table.endswith("2 metric(s), 2 failed: FAIL")


def test_single_result_file_and_folder(tmp_path):
    b = write(tmp_path, "base.json", baseline_doc())
    d = tmp_path / "res" / "bi3"
    d.mkdir(parents=True)
    (d / "curvature.json").write_text(json.dumps({"h_abs_top5_mean": 0.05, "method": "quadric"}))
    (d / "damage.json").write_text(json.dumps({"p_norm": 0.4, "meaningful": True}))
    assert regress.compare(b, tmp_path / "res").passed
    single = write(tmp_path, "one.json", {"dataset": "bi3", "h_abs_top5_mean": 0.05, "p_norm": 0.39})
    assert regress.compare(b, single).passed


@pytest.mark.parametrize("content,message", [
    ("{not json", r"malformed JSON in baseline file \(line 1: "),
    ({"datasets": {}}, r"not a baseline file \(expected \"format\": \"wovenscan-metrics-baseline\"\)"),
    ({"format": "wovenscan-metrics-baseline", "datasets": {"a": {"metrics": {"m": 3}}}},
     r"a\.m: expected \{\"value\": x"),
    ({"format": "wovenscan-metrics-baseline", "datasets": {"a": {"metrics": {"m": {"value": "x"}}}}},
     r"a\.m\.value: expected a number, got 'x'"),
    ({"format": "wovenscan-metrics-baseline", "datasets": {"a": {"metrics": {"m": {"value": 1, "rtl": 1}}}}},
     r"a\.m: unknown key\(s\) rtl"),
])
def test_malformed_baseline(tmp_path, content, message):
    b = write(tmp_path, "base.json", content)
    with pytest.raises(RegressionError, match=message):
        regress.load_baseline(b)


def test_cli_exit_codes(tmp_path, capsys):
    b = write(tmp_path, "base.json", baseline_doc())
    ok = write(tmp_path, "ok.json", {"datasets": {"bi3": {"h_abs_top5_mean": 0.05, "p_norm": 0.4}}})
    bad = write(tmp_path, "bad.json", {"datasets": {"bi3": {"h_abs_top5_mean": 0.06, "p_norm": 0.4}}})
    assert main(["regress", str(b), str(ok), "--json", str(tmp_path / "rep.json")]) == 0
    assert json.loads((tmp_path / "rep.json").read_text())["passed"] is True
    assert main(["regress", str(b), str(bad)]) == 1
    out = capsys.readouterr().out
    assert "h_abs_top5_mean" in out and "+20%" in out and "FAIL" in out
    assert main(["regress", str(b), str(tmp_path / "nope.json")]) == 2
    assert capsys.readouterr().err.strip() == f"error: {tmp_path / 'nope.json'}: results file not found"
    # a new baseline from results keeps the old tolerances
    assert main(["regress", str(b), str(bad), "--write-baseline", str(tmp_path / "new.json")]) == 1
    assert main(["regress", str(tmp_path / "new.json"), str(bad)]) == 0
    nb = regress.load_baseline(tmp_path / "new.json")
    assert nb["bi3"]["p_norm"].atol == 0.05 and nb["bi3"]["h_abs_top5_mean"].rtol == 0.02


def test_committed_analytic_baseline_still_holds():
    """Re-run the analytic suite and compare with data/baselines/curvature_analytic.json."""
    path = BASELINES / "curvature_analytic.json"
    base = regress.load_baseline(path)
    assert set(base) == {s[0] for s in regress.ANALYTIC_SUITE}
    res, _ = regress.analytic_suite_results()
    rep = regress.compare(base, res)
    assert rep.passed, rep.table()
    # and the baseline itself is close to the analytic truth (robust estimator, 0.1 % noise;
    # at 8000 nodes the top 5% of noisy values sit ~2 std(H) ~ 8% above the mean on the
    # constant-|H| cylinder, hence the wider band for |H|^5%)
    for name, mets in res.items():
        if name.endswith("cotan") or name.startswith("saddle"):
            continue
        assert mets["h_abs_top5_mean"] == pytest.approx(mets["true_h_abs_top5_mean"], rel=0.12)
        assert mets["h_abs_median"] == pytest.approx(mets["true_h_abs_median"], rel=0.02)


def _samples_unchanged(base_path):
    """(True, "") when every sample scan still has the SHA-256 its baseline records."""
    import re

    from wovenscan.files import file_hash

    doc = json.loads(base_path.read_text())
    for name, entry in doc["datasets"].items():
        m = re.match(r"(\S+) sha256=([0-9a-f]{64})", entry.get("source", ""))
        if not m:
            continue
        f = REPO / "data" / m.group(1)
        if not f.is_file() or file_hash(f) != m.group(2):
            return False, f"{f} changed since {base_path.name} was written (regenerate it, see data/baselines/README.md)"
    return True, ""


@pytest.mark.slow
def test_committed_samples_baseline_still_holds():
    path = BASELINES / "curvature_samples.json"
    ok, why = _samples_unchanged(path)
    if not ok:
        pytest.skip(why)
    res, _ = regress.samples_results(REPO / "data" / "samples")
    rep = regress.compare(path, res)
    assert rep.passed, rep.table()


def test_samples_baseline_is_well_formed():
    base = regress.load_baseline(BASELINES / "curvature_samples.json")
    assert any(k.endswith("/damage") for k in base) and any(k.endswith("/initial") for k in base)
    for name, specs in base.items():
        if name.endswith("/initial"):
            # |H|_yield recorded matches the definition sigma_y / (E h) for some h = t or 2t
            hy = specs["h_yield"].value
            assert hy == pytest.approx(98.0 / (4900.0 * 0.1905)) or hy == pytest.approx(98.0 / (4900.0 * 0.381))


def test_subset_compares_only_present_datasets(tmp_path, capsys):
    doc = regress.make_baseline({"a": {"m": 1.0}, "b": {"m": 2.0}})
    b = write(tmp_path, "base.json", doc)
    r = write(tmp_path, "r.json", {"dataset": "a", "m": 1.0})
    assert not regress.compare(b, r).passed  # dataset b missing
    assert regress.compare(b, r, subset=True).passed
    assert main(["regress", "--subset", str(b), str(r)]) == 0
    other = write(tmp_path, "o.json", {"dataset": "zzz", "m": 1.0})
    capsys.readouterr()
    assert main(["regress", "--subset", str(b), str(other)]) == 2
    assert "none of its datasets (zzz) is in the baseline" in capsys.readouterr().err
