"""Stage graph, plan, cache and atomic results — with cheap substitute stage bodies.

The stage *mechanism* (plan, keys, reuse, invalidation, atomic results, failure naming
the stage) is tested here with light stage implementations substituted for the
preprocess/curvature/damage bodies, so the tests are fast and independent of the
estimators; ``test_pipeline_process.py`` runs the real stages end to end.
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

import numpy as np
import pytest

from wovenscan.errors import PipelineError
from wovenscan.io import Scan, read_manifest, write_scan
from wovenscan.pipeline.graph import StageOutput
from wovenscan.pipeline.scene import format_plan, process
from wovenscan.pipeline.stages import STAGES, plan_nodes

from _sample_scene import scan_tables

MOD = __name__


# ---- substitute stage bodies (module level: resolved by "module:function") ----------
def fake_preprocess(inputs, params, ctx):
    return StageOutput(value=inputs["scan"].value, metrics={"n": inputs["scan"].value.n_points})


def fake_curvature(inputs, params, ctx):
    pts = inputs["scan"].value.points
    r = np.linalg.norm(pts - pts.mean(0), axis=1)
    h = 1.0 / r.clip(1e-9)
    return StageOutput(value={"top5": float(np.sort(h)[-max(1, len(h) // 20):].mean())},
                       metrics={"h_abs_top5_mean": float(np.sort(h)[-max(1, len(h) // 20):].mean()),
                                "units": {"h_abs_top5_mean": "1/mm"}},
                       artifacts={"fields": {"points": pts, "faces": None,
                                             "scalars": {"h_abs": h}}})


def fake_damage(inputs, params, ctx):
    a, b = inputs["initial"].value["top5"], inputs["unloaded"].value["top5"]
    return StageOutput(value=abs(b - a) / a, metrics={"p_norm": abs(b - a) / a},
                       warnings=["substitute damage"])


def raising_curvature(inputs, params, ctx):
    raise ValueError("boom inside the stage")


def registry(**impls):
    reg = dict(STAGES)
    base = {"preprocess": f"{MOD}:fake_preprocess", "curvature": f"{MOD}:fake_curvature",
            "damage": f"{MOD}:fake_damage"}
    base.update(impls)
    for k, v in base.items():
        reg[k] = dataclasses.replace(STAGES[k], impl=v)
    return reg


def sphere_cap(n, radius, seed):
    rng = np.random.default_rng(seed)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    v = v[v[:, 2] > 0.2]
    return radius * v


SCENE = """
[prototype]
corner = "Bi3"
woven = true

""" + scan_tables(("initial", "initial.ply", "initial"), ("loaded", "loaded.ply", "loaded", 10.0),
                  ("unloaded", "unloaded.ply", "unloaded")) + """
[force_displacement]
file = "fd.csv"
displacement_column = "disp"
force_column = "force"

[analyses]
wanted = {wanted}
"""


def make_scene(folder: Path, wanted=("curvature", "damage", "force_displacement")) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(["initial", "loaded", "unloaded"]):
        write_scan(Scan(points=sphere_cap(800, 40.0 + 5 * i, seed=i)), folder / f"{name}.ply")
    th = np.linspace(0, 2 * np.pi, 400)
    d = 10 * (1 - np.cos(th))
    f = 1.5 * d + 2.0 * np.sin(th)
    lines = ["disp,force"] + [f"{a:.6f},{b:.6f}" for a, b in zip(d, f)]
    (folder / "fd.csv").write_text("\n".join(lines) + "\n")
    (folder / "scene.toml").write_text(SCENE.replace("{wanted}", str(list(wanted)).replace("'", '"')))
    return folder


def tree_bytes(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_plan_contains_only_what_analyses_need(tmp_path):
    folder = make_scene(tmp_path / "s", wanted=("curvature",))
    m = read_manifest(folder)
    ids = [n.id for n in plan_nodes(m)]
    assert ids == ["load[initial]", "preprocess[initial]", "curvature[initial]",
                   "load[loaded]", "preprocess[loaded]", "curvature[loaded]",
                   "load[unloaded]", "preprocess[unloaded]", "curvature[unloaded]", "report"]
    val = dataclasses.replace(m, analyses=["validation"])
    ids = [n.id for n in plan_nodes(val)]
    assert "rest_shape" in ids and not any(i.startswith(("stiffness", "curvature")) for i in ids)
    # validation covers the initial and unloaded scans, not the loaded one
    assert {i for i in ids if i.startswith("deviation")} == {"deviation[initial]",
                                                             "deviation[unloaded]"}
    stiff = dataclasses.replace(m, analyses=["stiffness"])
    ids = [n.id for n in plan_nodes(stiff)]
    assert ids == ["rest_shape", "stiffness[axial]", "report"]
    fd = dataclasses.replace(m, analyses=["force_displacement"])
    assert [n.id for n in plan_nodes(fd)] == ["force_displacement", "report"]
    dmg = dataclasses.replace(m, analyses=["damage"])
    ids = [n.id for n in plan_nodes(dmg)]
    assert "curvature[loaded]" not in ids and ids[-2:] == ["damage[unloaded]", "report"]


def test_second_run_is_noop_and_touching_one_scan_recomputes_only_dependants(tmp_path):
    folder = make_scene(tmp_path / "s")
    reg = registry()
    r1 = process(folder, stages=reg, pictures=False)
    all_ids = [e.id for e in r1.plan]
    assert sorted(r1.computed) == sorted(all_ids)
    assert (folder / "results" / "metrics.json").is_file()
    assert (folder / "results" / "report.html").is_file()
    before = tree_bytes(folder / "results")

    r2 = process(folder, stages=reg, pictures=False)
    assert r2.computed == [] and r2.noop
    assert sorted(r2.reused) == sorted(all_ids)
    assert all(e.cached for e in r2.plan)
    assert tree_bytes(folder / "results") == before  # nothing rewritten
    assert r2.metrics["metrics"]["damage[unloaded]"]["p_norm"] == \
        r1.metrics["metrics"]["damage[unloaded]"]["p_norm"]

    # change the unloaded scan's content: only its chain, damage and the report rerun
    write_scan(Scan(points=sphere_cap(800, 70.0, seed=9)), folder / "unloaded.ply")
    dry = process(folder, stages=reg, pictures=False, dry_run=True)
    to_run = {e.id for e in dry.plan if not e.cached}
    expected = {"load[unloaded]", "preprocess[unloaded]", "curvature[unloaded]",
                "damage[unloaded]", "report"}
    assert to_run == expected
    assert "cached" in format_plan(dry) and "5 of 12 stage(s) to run" in format_plan(dry)
    r3 = process(folder, stages=reg, pictures=False)
    assert set(r3.computed) == expected
    assert r3.metrics["metrics"]["damage[unloaded]"]["p_norm"] != \
        r1.metrics["metrics"]["damage[unloaded]"]["p_norm"]
    # touching the file without changing its bytes recomputes nothing (content hashes)
    p = folder / "initial.ply"
    p.write_bytes(p.read_bytes())
    assert process(folder, stages=reg, pictures=False).computed == []


def test_metrics_provenance(tmp_path):
    folder = make_scene(tmp_path / "s")
    r = process(folder, stages=registry(), pictures=False)
    doc = r.metrics
    prov = doc["provenance"]
    import wovenscan
    assert prov["package_version"] == wovenscan.__version__
    assert prov["inputs"]["initial.ply"] == hashlib.sha256((folder / "initial.ply").read_bytes()).hexdigest()
    assert prov["inputs"]["fd.csv"] == hashlib.sha256((folder / "fd.csv").read_bytes()).hexdigest()
    assert set(prov["stages"]) == {e.id for e in r.plan} - {"report"}
    fd = doc["metrics"]["force_displacement"]
    assert fd["units"]["k0"] == "N/mm"
    # ellipse loop of semi-axes 10 mm and 2 N: enclosed area pi*a*b
    assert fd["energy_dissipated"] == pytest.approx(np.pi * 10 * 2.0, rel=1e-3)
    assert any("substitute damage" in w for w in doc["warnings"])
    html = (folder / "results" / "report.html").read_text()
    assert "plots/force_displacement.png" in html and "<table>" in html
    assert (folder / "results" / "plots" / "force_displacement.png").is_file()
    assert (folder / "results" / "nodes" / "curvature_initial.ply").is_file()
    assert (folder / "results" / "nodes" / "curvature_initial.vtp").is_file()
    for f in doc["files"]:  # every listed file exists, linked relative to the folder
        assert (folder / "results" / f).is_file(), f


def test_failed_stage_leaves_previous_results_byte_identical(tmp_path):
    folder = make_scene(tmp_path / "s")
    process(folder, stages=registry(), pictures=False)
    before = tree_bytes(folder / "results")
    write_scan(Scan(points=sphere_cap(800, 80.0, seed=5)), folder / "unloaded.ply")
    reg = registry(curvature=f"{MOD}:raising_curvature")
    with pytest.raises(PipelineError, match=r"^stage curvature\[initial\] failed: ValueError: "
                                            r"boom inside the stage$"):
        process(folder, stages=reg, pictures=False, force=True)
    assert tree_bytes(folder / "results") == before
    leftovers = [p.name for p in folder.iterdir() if p.name.startswith(".results")]
    assert leftovers == []


def test_interrupted_report_leaves_previous_results(tmp_path, monkeypatch):
    folder = make_scene(tmp_path / "s")
    process(folder, stages=registry(), pictures=False)
    before = tree_bytes(folder / "results")
    write_scan(Scan(points=sphere_cap(800, 90.0, seed=6)), folder / "initial.ply")

    import wovenscan.pipeline.report as rep
    real = rep.atomic_folder

    def dying(path):  # the results were written into the temp folder, then the run dies
        cm = real(path)

        class Wrapped:
            def __enter__(self):
                return cm.__enter__()

            def __exit__(self, *exc):
                cm.__exit__(KeyboardInterrupt, KeyboardInterrupt(), None)
                raise KeyboardInterrupt
        return Wrapped()

    monkeypatch.setattr(rep, "atomic_folder", dying)
    with pytest.raises(KeyboardInterrupt):
        process(folder, stages=registry(), pictures=False)
    assert tree_bytes(folder / "results") == before
    assert [p.name for p in folder.iterdir() if p.name.startswith(".results")] == []
    monkeypatch.setattr(rep, "atomic_folder", real)
    # the stages that did finish are cached: only the report reruns now
    r = process(folder, stages=registry(), pictures=False)
    assert r.computed == ["report"]


def test_missing_scan_file_names_stage(tmp_path):
    folder = make_scene(tmp_path / "s", wanted=("curvature",))
    m = read_manifest(folder)
    (folder / "loaded.ply").unlink()
    with pytest.raises(PipelineError, match=r"^stage load\[loaded\]: input file .*loaded\.ply not found$"):
        process(folder, manifest=m, stages=registry(), pictures=False)


# ---- cache keys include the source code each stage depends on ----------------------
def _edited(monkeypatch, fragment: str):
    """Pretend every source file whose path contains ``fragment`` was edited (its hash
    changes); real files are untouched."""
    import wovenscan.pipeline.codehash as ch

    real = ch.source_hash
    monkeypatch.setattr(ch, "source_hash", lambda p: real(p) + ("#edited" if fragment in
                                                              Path(p).as_posix() else ""))


def _keys(folder):
    from wovenscan.pipeline.graph import Cache, compute_keys

    nodes = plan_nodes(read_manifest(folder))
    compute_keys(nodes, Cache(folder / "cache"))
    return {n.id: n.key for n in nodes}


ALL = ("validation", "curvature", "damage", "stiffness", "force_displacement")


def test_editing_the_solver_changes_only_model_keys(tmp_path, monkeypatch):
    folder = make_scene(tmp_path / "s", wanted=ALL)
    before = _keys(folder)
    assert _keys(folder) == before  # deterministic
    _edited(monkeypatch, "wovenscan/solver/")
    after = _keys(folder)
    changed = {k for k in before if before[k] != after[k]}
    # the rest shape, everything fed by it (register, deviation, stiffness) and the report
    assert changed == {"rest_shape", "stiffness[axial]", "register[initial]",
                       "register[unloaded]", "deviation[initial]", "deviation[unloaded]",
                       "report"}


def test_editing_curvature_code_changes_curvature_not_solver_keys(tmp_path, monkeypatch):
    folder = make_scene(tmp_path / "s", wanted=ALL)
    before = _keys(folder)
    _edited(monkeypatch, "wovenscan/curvature/")
    after = _keys(folder)
    changed = {k for k in before if before[k] != after[k]}
    assert changed == {"curvature[initial]", "curvature[loaded]", "curvature[unloaded]",
                       "damage[unloaded]", "report"}


def test_load_does_not_depend_on_registration_code_in_the_same_module(tmp_path, monkeypatch):
    # load and preprocess live in one module; only preprocess imports the registration
    folder = make_scene(tmp_path / "s", wanted=("curvature",))
    before = _keys(folder)
    _edited(monkeypatch, "wovenscan/registration/preprocess")
    after = _keys(folder)
    assert before["load[initial]"] == after["load[initial]"]
    assert before["preprocess[initial]"] != after["preprocess[initial]"]


def test_edited_module_recomputes_only_dependants_on_the_next_run(tmp_path, monkeypatch):
    folder = make_scene(tmp_path / "s")
    reg = registry()
    process(folder, stages=reg, pictures=False)
    assert process(folder, stages=reg, pictures=False).noop
    _edited(monkeypatch, "wovenscan/forcedisp/analysis.py")
    r = process(folder, stages=reg, pictures=False)
    assert sorted(r.computed) == ["force_displacement", "report"]
    # the forcedisp edit stays in place; the solver's code reaches no stage of this scene
    _edited(monkeypatch, "wovenscan/solver/")
    assert process(folder, stages=reg, pictures=False).noop


def test_stage_times_recorded_in_provenance(tmp_path):
    folder = make_scene(tmp_path / "s")
    r = process(folder, stages=registry(), pictures=False)
    st = r.metrics["provenance"]["stages"]
    for nid, secs in r.seconds.items():
        if nid != "report":
            assert st[nid]["seconds"] == pytest.approx(secs) and "seconds_cached_run" not in st[nid]
    # a run that reuses every stage but rewrites the report reports the cached times
    write_scan(Scan(points=sphere_cap(800, 60.0, seed=11)), folder / "loaded.ply")
    r2 = process(folder, stages=registry(), pictures=False)
    st2 = r2.metrics["provenance"]["stages"]
    assert st2["curvature[initial]"]["seconds"] == pytest.approx(st["curvature[initial]"]["seconds"])
    assert st2["curvature[initial]"]["seconds_cached_run"] is True
    assert st2["curvature[loaded]"]["seconds"] == pytest.approx(r2.seconds["curvature[loaded]"])
    assert "seconds (when computed)" in (folder / "results" / "report.html").read_text()
