"""Batch execution: local process pool, Dask LocalCluster, failures reported per folder."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from wovenscan.cli import main
from wovenscan.pipeline.executor import batch, find_scene_folders, run_tasks

FD_SCENE = """
[prototype]
corner = "Bi3"
woven = {woven}

[force_displacement]
file = "fd.csv"
displacement_column = "{col}"
force_column = "force"
displacement_unit = "mm"
force_unit = "N"

[analyses]
wanted = ["force_displacement"]
"""


def fd_scene(folder: Path, k: float, b: float, *, col="disp", woven="true") -> Path:
    """A force-displacement-only scene: ellipse loop of semi-axes 10 mm and b N."""
    folder.mkdir(parents=True)
    th = np.linspace(0, 4 * np.pi, 801)
    d = 10 * (1 - np.cos(th))
    f = k * d + b * np.sin(th)
    (folder / "fd.csv").write_text("disp,force\n" + "\n".join(f"{x:.9f},{y:.9f}" for x, y in zip(d, f)) + "\n")
    (folder / "scene.toml").write_text(FD_SCENE.format(col=col, woven=woven))
    return folder


def three_folders(root: Path) -> list[Path]:
    return [fd_scene(root / "a_bi3", 1.0, 2.0), fd_scene(root / "b_broken", 1.0, 2.0, col="Disp_mm"),
            fd_scene(root / "c_cont", 2.0, 5.0, woven="false")]


def _sqrt(x):
    return math.sqrt(x)


def test_run_tasks_in_process_keeps_order_and_records_errors():
    out = run_tasks(_sqrt, [4.0, -1.0, 9.0], workers=0)
    assert [o.ok for o in out] == [True, False, True]
    assert [o.value for o in out] == [2.0, None, 3.0]
    assert out[1].error == "ValueError: math domain error"
    assert run_tasks(_sqrt, [], workers=2) == []


def test_run_tasks_process_pool():
    out = run_tasks(_sqrt, [float(i * i) for i in range(6)] + [-4.0], workers=2)
    assert [o.value for o in out[:6]] == [float(i) for i in range(6)]
    assert not out[6].ok and "math domain error" in out[6].error


def test_cli_batch_three_folders_one_broken(tmp_path, capsys):
    folders = three_folders(tmp_path)
    code = main(["batch", str(tmp_path), "-j", "2", "--no-pictures", "--no-progress"])
    cap = capsys.readouterr()
    assert code == 1
    assert (folders[0] / "results" / "report.html").is_file()
    assert (folders[2] / "results" / "report.html").is_file()
    assert not (folders[1] / "results").exists()
    failed = [ln for ln in cap.err.splitlines() if ln.startswith("FAILED")]
    assert len(failed) == 1
    assert failed[0].startswith(f"FAILED  {folders[1]}: stage force_displacement failed: ")
    assert "no column 'Disp_mm'" in failed[0]
    assert "2 of 3 folder(s) processed" in cap.out and "1 failed" in cap.out
    # the good folders' metrics are right: ellipse loops, area pi*a*b per cycle
    m = json.loads((folders[2] / "results" / "metrics.json").read_text())
    fd = m["metrics"]["force_displacement"]
    assert fd["n_cycles"] == 2
    assert fd["energy_dissipated"] == pytest.approx(np.pi * 10 * 5.0, rel=1e-3)


def test_find_scene_folders_skips_results_and_hidden(tmp_path):
    folders = three_folders(tmp_path)
    (tmp_path / "a_bi3" / "results").mkdir()
    (tmp_path / "a_bi3" / "results" / "scene.toml").write_text("")
    (tmp_path / ".hidden").mkdir()
    (tmp_path / ".hidden" / "scene.toml").write_text("")
    assert find_scene_folders([tmp_path]) == folders
    assert find_scene_folders([folders[0]]) == [folders[0]]


def test_dask_path_gives_same_metrics_as_local(tmp_path, capsys):
    distributed = pytest.importorskip("dask.distributed")
    local_root, dask_root = tmp_path / "local", tmp_path / "dask"
    three_folders(local_root)
    shutil.copytree(local_root, dask_root)
    local = batch([local_root], workers=0, pictures=False)
    cli_root = tmp_path / "cli"
    shutil.copytree(local_root, cli_root)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        remote = batch([dask_root], scheduler=cluster.scheduler_address, pictures=False)
        # the CLI's --scheduler sends the same tasks to the cluster
        assert main(["batch", str(cli_root), "--scheduler", cluster.scheduler_address,
                     "--no-pictures", "--no-progress"]) == 1
    assert (cli_root / "a_bi3" / "results" / "metrics.json").is_file()
    assert json.loads((cli_root / "c_cont" / "results" / "metrics.json").read_text())["metrics"] == \
        local.ok[1].value["metrics"]["metrics"]
    assert [Path(o.item).name for o in remote.outcomes] == [Path(o.item).name for o in local.outcomes]
    assert [o.ok for o in remote.outcomes] == [True, False, True], [o.error for o in remote.outcomes]
    assert remote.failed[0].error == local.failed[0].error.replace(str(local_root), str(dask_root))
    for a, b in zip(local.ok, remote.ok):
        ma, mb = a.value["metrics"], b.value["metrics"]
        assert ma["metrics"] == mb["metrics"]
        assert ma["provenance"]["inputs"] == mb["provenance"]["inputs"]
        assert [s["key"] for s in ma["provenance"]["stages"].values()] == \
            [s["key"] for s in mb["provenance"]["stages"].values()]


def test_unreachable_scheduler_is_a_clear_error(tmp_path):
    pytest.importorskip("dask.distributed")
    from wovenscan.errors import PipelineError

    fd_scene(tmp_path / "a", 1.0, 2.0)
    with pytest.raises(PipelineError, match=r"^batch: cannot connect to the Dask scheduler "
                                            r"'tcp://127\.0\.0\.1:9'"):
        run_tasks(_sqrt, [1.0], scheduler="tcp://127.0.0.1:9", connect_timeout=2)


# ---- scheduling: longest first, warm workers, cost estimates -------------------------
from wovenscan.pipeline.executor import LocalPool, estimate_folder, lpt_order  # noqa: E402

_RAN: list = []


def _record(x):
    _RAN.append(x)
    return x * 2


def _started_at(item):
    import time

    return item, time.time()


def _imported(_):
    import sys

    return "wovenscan.curvature" in sys.modules, "wovenscan.solver" in sys.modules


def test_lpt_order_longest_first_ties_stable():
    assert lpt_order([1.0, 5.0, 3.0, 5.0]) == [1, 3, 2, 0]
    assert lpt_order([]) == []
    assert lpt_order([None, float("nan"), 2.0]) == [2, 0, 1]  # unknown costs last


def test_lpt_makespan_beats_given_order_on_two_workers():
    """Graham's example: given order [1, 1, 2] on 2 workers gives makespan 3, LPT 2."""
    def makespan(costs, order, m=2):
        load = [0.0] * m
        for i in order:
            k = load.index(min(load))
            load[k] += costs[i]
        return max(load)

    costs = [1.0, 1.0, 2.0]
    assert makespan(costs, range(3)) == 3.0
    assert makespan(costs, lpt_order(costs)) == 2.0


def test_run_tasks_runs_longest_first_and_returns_in_item_order():
    _RAN.clear()
    out = run_tasks(_record, [1, 2, 3, 4], workers=0, costs=[0.1, 9.0, 3.0, 5.0])
    assert _RAN == [2, 4, 3, 1]
    assert [o.value for o in out] == [2, 4, 6, 8]
    from wovenscan.errors import InputError

    with pytest.raises(InputError, match=r"^costs: expected 4 values \(one per item\), got 2$"):
        run_tasks(_record, [1, 2, 3, 4], workers=0, costs=[1, 2])


def test_warm_pool_imports_once_and_hands_out_longest_first():
    with LocalPool(1, modules=("wovenscan.curvature",)) as pool:
        pool.warm()
        (ok,) = run_tasks(_imported, [0], pool=pool)
        assert ok.value == (True, False)  # warmed what it was asked to, nothing more
        out = run_tasks(_started_at, ["a", "b", "c"], pool=pool, costs=[1.0, 3.0, 2.0])
    started = [o.value[0] for o in sorted(out, key=lambda o: o.value[1])]
    assert started == ["b", "c", "a"]
    assert [o.item for o in out] == ["a", "b", "c"]


def test_dask_hands_out_longest_first(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    _RAN.clear()
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:
        out = run_tasks(_record, [1, 2, 3, 4, 5], scheduler=cluster.scheduler_address,
                        costs=[1.0, 5.0, 2.0, 4.0, 3.0])
    assert _RAN == [2, 4, 5, 3, 1]
    assert [o.value for o in out] == [2, 4, 6, 8, 10]


def test_estimate_folder_ranks_and_uses_recorded_times(tmp_path):
    fd = fd_scene(tmp_path / "fd", 1.0, 2.0)
    bi = {}
    for n in (3, 5):
        f = tmp_path / f"bi{n}"
        f.mkdir()
        (f / "scene.toml").write_text(f'[prototype]\ncorner = "Bi{n}"\n\n[analyses]\n'
                                      f'wanted = ["stiffness"]\n')
        bi[n] = estimate_folder(f)
    e_fd = estimate_folder(fd)
    assert bi[5].cost > bi[3].cost > e_fd.cost > 0
    assert "wovenscan.solver" in bi[5].modules and "wovenscan.solver" not in e_fd.modules
    assert e_fd.source == "model" and e_fd.stages == ["force_displacement", "report"]
    r = batch([fd], workers=0, pictures=False)
    secs = r.ok[0].value["metrics"]["provenance"]["stages"]["force_displacement"]["seconds"]
    again = estimate_folder(fd, pictures=False)  # everything cached: nothing to run
    assert again.stages == [] and again.cost == pytest.approx(0.5)
    forced = estimate_folder(fd, force=True, pictures=False)
    assert forced.source == "mixed"  # recorded stage time + the report's model
    assert forced.cost == pytest.approx(0.5 + secs + 1.0)
    assert estimate_folder(tmp_path / "missing").source == "unplanned"


def test_cli_batch_order_reaches_the_executor(tmp_path, monkeypatch, capsys):
    import wovenscan.pipeline.executor as ex

    seen = {}

    def fake_batch(roots, **kw):
        seen.update(kw)
        return ex.BatchResult([], 0.0)

    monkeypatch.setattr(ex, "batch", fake_batch)
    for flag, want in ((["--order", "given"], "given"), ([], "longest-first")):
        seen.clear()
        assert main(["batch", str(tmp_path), "--no-progress", *flag]) == 0
        assert seen["order"] == want
    capsys.readouterr()
    assert main(["batch", str(tmp_path), "--order", "random"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1  # one line; argparse's quoting of the choices differs between Pythons
    assert err[0].startswith("error: wovenscan batch: argument --order: invalid choice: 'random'")
