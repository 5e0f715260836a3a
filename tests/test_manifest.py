"""scene.toml: the documented example, validation errors (exact text), the TOML writer,
the starter manifest (init) and the folder check."""

from __future__ import annotations

import math
import textwrap
import tomllib
from pathlib import Path

import numpy as np
import pytest

from wovenscan.errors import ManifestError
from wovenscan.io import Scan, read_manifest, write_scan
from wovenscan.io import manifest as manifest_mod
from wovenscan.io.manifest import Material, Ribbons
from wovenscan.io.scene import check_scene, guess_displacement, guess_state, starter_manifest
from wovenscan.io.toml_writer import dumps_toml


def documented_example() -> str:
    """The example scene.toml of the module docstring (also in README)."""
    doc = manifest_mod.__doc__
    block = doc.split("::\n", 1)[1]
    lines = []
    for ln in block.splitlines():
        if ln and not ln.startswith("    "):
            break
        lines.append(ln)
    return textwrap.dedent("\n".join(lines))


def _write(folder: Path, text: str, files=("initial.ply",)) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for f in files:
        (folder / f).write_bytes(b"ply\n")
    (folder / "scene.toml").write_text(textwrap.dedent(text))
    return folder


def test_documented_example_is_valid(tmp_path):
    files = ("initial.ply", "loaded_10mm.ply", "after.ply", "force.csv")
    _write(tmp_path, documented_example(), files)
    m = read_manifest(tmp_path)
    assert m.name == "bi3_woven" and m.folder == tmp_path.resolve()
    assert m.prototype.corner == "Bi3" and m.prototype.n == 3 and m.prototype.assembly is None
    assert m.prototype.patch_lengths == [[65.0, 65.0]] * 3
    assert m.prototype.ribbons == Ribbons(count=5, width=13.0, thickness=0.1905, gap=0.0, length=135.0)
    assert m.prototype.material == Material(E=4900.0, nu=0.38, sigma_y=98.0)
    assert m.prototype.thickness == 0.1905
    assert [(s.name, s.state, s.displacement, s.unit) for s in m.scans] == [
        ("initial", "initial", None, "mm"), ("loaded_10mm", "loaded", 10.0, "m"), ("after", "unloaded", None, "m")]
    assert all(s.file.is_absolute() and s.file.is_file() for s in m.scans)
    fd = m.force_displacement
    assert (fd.displacement_column, fd.force_column, fd.displacement_unit, fd.force_unit) == (
        "displacement", "force", "mm", "N")
    assert m.analyses == ["validation", "curvature", "damage", "stiffness", "force_displacement"]
    assert m.options["curvature_radius"] == 5.0 and m.options["load"] == "axial" and m.options["seed"] == 0
    assert set(m.options) == set(manifest_mod.OPTIONS)  # the example documents every option
    assert m.options["load_cases"] == ["axial", "bending"] and m.options["max_levels"] == 2
    d = m.as_dict()
    assert d["scans"][0]["file"] == str(tmp_path.resolve() / "initial.ply")


def test_defaults_and_assembly_given_as_corner(tmp_path):
    _write(tmp_path, '[prototype]\ncorner = "column8"\nwoven = false\n', files=())
    (tmp_path / "b").mkdir()
    _write(tmp_path / "b", '[prototype]\ncorner = "bi4"\npatch_lengths = 60\n', files=())
    assert read_manifest(tmp_path / "b").prototype.patch_lengths == 60.0
    m = read_manifest(tmp_path / "scene.toml")
    assert m.prototype.corner is None and m.prototype.assembly == "column8"
    assert m.prototype.patch_lengths is None
    assert m.prototype.ribbons == Ribbons() and m.prototype.material == Material()
    assert math.isclose(m.prototype.thickness, 2 * 0.1905)
    assert m.scans == [] and m.analyses == [] and m.force_displacement is None


@pytest.mark.parametrize("text,msg", [
    ('[prototype]\ncorner = "Bi3"\nwoven = true\n[prototype.ribbons]\ncount = 5\nwidht = 13\n',
     r"\[prototype\.ribbons\]: unknown key 'widht' \(did you mean 'width'\?\); valid keys: count, width, "
     r"thickness, gap, length$"),
    ('[prototype]\ncorner = "Bi3"\n[[scans]]\nfile = "initial.ply"\nsatte = "initial"\n',
     r"\[\[scans\]\] #1: unknown key 'satte' \(did you mean 'state'\?\)"),
    ('[prototyp]\ncorner = "Bi3"\n', r"top level: unknown key 'prototyp' \(did you mean 'prototype'\?\)"),
    ('[prototype]\nconer = "Bi3"\n', r"\[prototype\]: unknown key 'coner' \(did you mean 'corner'\?\)"),
    ('[prototype]\ncorner = "Bi3"\n[prototype.material]\nsigma_Y = 90\n',
     r"\[prototype\.material\]: unknown key 'sigma_Y' \(did you mean 'sigma_y'\?\)"),
    ('[prototype]\ncorner = "Bi3"\n[analyses]\ncurvature_radus = 3.0\n',
     r"\[analyses\]: unknown key 'curvature_radus' \(did you mean 'curvature_radius'\?\)"),
])
def test_misspelled_key_suggests_close_match(tmp_path, text, msg):
    _write(tmp_path, text)
    with pytest.raises(ManifestError, match=rf"^{tmp_path / 'scene.toml'}: {msg}"):
        read_manifest(tmp_path)


@pytest.mark.parametrize("text,msg", [
    ('[prototype]\ncorner = "Bi9"\n', r"\[prototype\]: corner 'Bi9' must be Bi2\.\.Bi8 or a known assembly name"),
    ('[prototype]\ncorner = "colum8"\n', r"corner 'colum8' must be Bi2\.\.Bi8 or a known assembly name "
                                         r"\(did you mean 'column8'\?\)"),
    ('[prototype]\nassembly = "elbo"\n', r"unknown assembly 'elbo' \(did you mean 'elbow'\?\)"),
    ('[prototype]\nwoven = true\n', r"\[prototype\]: give corner = \"Bi2\"\.\.\"Bi8\" or assembly = NAME$"),
    ('[prototype]\ncorner = "Bi3"\nassembly = "arm"\n', r"give either corner \('Bi3'\) or assembly \('arm'\), not both"),
    ('name = "x"\n', r"missing table \[prototype\]"),
    ('[prototype]\ncorner = "Bi3"\n[prototype.ribbons]\nwidth = -1\n',
     r"\[prototype\.ribbons\]: width must be positive \(mm\), got -1$"),
    ('[prototype]\ncorner = "Bi3"\n[prototype.material]\nnu = 0.5\n', r"nu must lie in \(-1, 0\.5\), got 0\.5"),
    ('[prototype]\ncorner = "Bi3"\npatch_lengths = [65, 65, 65]\n',
     r"patch_lengths must be one positive number or 3 rows \[L_i1, L_i2\] of positive numbers \(mm\), "
     r"got \[65, 65, 65\]$"),
    ('[prototype]\ncorner = "Bi3"\npatch_lengths = [[65, 65], [65, 0], [65, 65]]\n',
     r"patch_lengths must be one positive number or 3 rows"),
    ('[prototype]\ncorner = "Bi4"\npatch_lengths = [[65, 65], [65, 65]]\n',
     r"patch_lengths has 2 rows; Bi4 needs 4 rows \[L_i1, L_i2\]$"),
    ('[prototype]\ncorner = "Bi3"\n[[scans]]\nfile = "initial.ply"\nstate = "loded"\n',
     r"\[\[scans\]\] #1 \('initial'\): unknown state 'loded' \(did you mean 'loaded'\?\); "
     r"use one of initial, loaded, unloaded$"),
    ('[prototype]\ncorner = "Bi3"\n[[scans]]\nfile = "initial.ply"\nstate = "initial"\nunit = "mmm"\n',
     r"\[\[scans\]\] #1 \('initial'\): unit: unknown unit 'mmm' \(did you mean 'mm'\?\)"),
    ('[prototype]\ncorner = "Bi3"\n[[scans]]\nfile = "initial.ply"\n', r"\[\[scans\]\] #1 \('initial'\): missing key 'state'"),
    ('[prototype]\ncorner = "Bi3"\n[[scans]]\nfile = "initial.ply"\nstate = "initial"\n'
     '[[scans]]\nfile = "initial.ply"\nstate = "loaded"\n', r"scan name 'initial' used twice"),
    ('[prototype]\ncorner = "Bi3"\n[analyses]\nwanted = ["curvture"]\n',
     r"unknown analysis 'curvture' \(did you mean 'curvature'\?\)"),
    ('[prototype]\ncorner = "Bi3"\n[[scans]]\nfile = "initial.ply"\nstate = "initial"\n'
     '[analyses]\nwanted = ["damage"]\n', r"analysis 'damage' needs an 'initial' and an 'unloaded' scan"),
    ('[prototype]\ncorner = "Bi3"\n[analyses]\nwanted = ["force_displacement"]\n',
     r"analysis 'force_displacement' needs a \[force_displacement\] table"),
    ('[prototype]\ncorner = "Bi3"\n[force_displacement]\nfile = "initial.ply"\ndisplacement_column = "d"\n'
     'force_column = "f"\nforce_unit = "kNm"\n', r"unknown force unit 'kNm' \(did you mean 'kN'\?\)"),
    ('[prototype\ncorner = "Bi3"\n', r"invalid TOML"),
])
def test_invalid_values(tmp_path, text, msg):
    _write(tmp_path, text)
    with pytest.raises(ManifestError, match=rf"^{tmp_path / 'scene.toml'}: .*{msg}"):
        read_manifest(tmp_path)


def test_stage_prefixed_options_pass_through(tmp_path):
    _write(tmp_path, '[prototype]\ncorner = "Bi4"\n[analyses]\nregister_max_iterations = 50\n'
                     'preprocess_voxel = 0.5\nh = 4\n', files=())
    m = read_manifest(tmp_path)
    assert m.options == {"h": 4.0, "register_max_iterations": 50, "preprocess_voxel": 0.5}


def test_scan_listed_but_missing(tmp_path):
    _write(tmp_path, '[prototype]\ncorner = "Bi3"\n[[scans]]\nname = "load1"\nfile = "loaded.ply"\n'
                     'state = "loaded"\ndisplacement = 5.0\n', files=())
    with pytest.raises(ManifestError, match=rf"^{tmp_path / 'scene.toml'}: \[\[scans\]\] #1 \('load1'\): "
                                            rf"scan file 'loaded\.ply' not found \(looked for "
                                            rf"{tmp_path.resolve() / 'loaded.ply'}\)$"):
        read_manifest(tmp_path)
    m = read_manifest(tmp_path, check_files=False)
    assert m.scans[0].displacement == 5.0


def test_missing_manifest_says_how_to_make_one(tmp_path):
    with pytest.raises(ManifestError, match=rf"^{tmp_path / 'scene.toml'}: not found \(write a starter "
                                            rf"manifest with 'wovenscan init {tmp_path}'\)$"):
        read_manifest(tmp_path)


def test_toml_writer_round_trips_through_tomllib():
    doc = {"name": 'a "quoted" \\ name\twith\ncontrol', "n": 3, "x": 0.1, "big": 1e300, "neg": -2.5e-12,
           "whole": 2.0, "t": True, "f": False, "inf": math.inf, "lst": [1, 2.5, "s", False],
           "table": {"k": "v", "sub": {"deep": 1}}, "arr": [{"a": 1}, {"a": 2, "b": [0.5]}],
           "odd key": 1}
    text = dumps_toml(doc, comments={"n": "a count", "arr[1].a": "second", "table": "tbl"}, header="hi\nthere")
    back = tomllib.loads(text)
    assert back == doc
    assert "# hi\n# there\n" in text and "n = 3  # a count" in text and "[table]  # tbl" in text


def test_guess_state_and_displacement():
    assert [guess_state(n) for n in ("initial", "scan_before", "loaded_5mm", "after_unloading",
                                     "unloaded", "bunny")] == [
        "initial", "initial", "loaded", "unloaded", "unloaded", None]
    assert guess_displacement("loaded_12.5mm") == 12.5 and guess_displacement("load_2p5mm") == 2.5
    assert guess_displacement("initial") is None


def _folder(tmp_path, rng):
    d = tmp_path / "Bi5_continuous"
    d.mkdir()
    s = Scan(points=rng.random((30, 3)) * 0.1)  # metres-sized, no stated unit: csv/xyz keep none
    np.savetxt(d / "initial.xyz", s.points)
    np.savetxt(d / "loaded_10mm.xyz", s.points)
    write_scan(s, d / "after.ply")
    (d / "curve.csv").write_text("time,Displacement [mm],Force [kN]\n0,0,0\n1,1,0.5\n2,2,1.0\n")
    (d / "photo.png").write_bytes(b"\x89PNG")  # no intrinsics: not a depth scan
    return d


def test_starter_manifest_is_valid_and_guesses(tmp_path, rng):
    d = _folder(tmp_path, rng)
    draft = starter_manifest(d)
    (d / "scene.toml").write_text(draft.text)
    m = read_manifest(d)
    assert m.prototype.corner == "Bi5" and m.prototype.woven is False
    got = {(s.name, s.state, s.displacement, s.unit) for s in m.scans}
    assert got == {("initial", "initial", None, "m"), ("loaded_10mm", "loaded", 10.0, "m"),
                   ("after", "unloaded", None, "mm")}
    fd = m.force_displacement
    assert (fd.file.name, fd.displacement_column, fd.force_column, fd.displacement_unit, fd.force_unit) == (
        "curve.csv", "Displacement [mm]", "Force [kN]", "mm", "kN")
    assert m.analyses == ["validation", "curvature", "damage", "stiffness", "force_displacement"]
    assert "guessed from the bounding box" in draft.text
    assert any("photo.png" in n for n in draft.notes)


def test_check_scene_counts_and_collects_problems(tmp_path, rng):
    d = _folder(tmp_path, rng)
    (d / "scene.toml").write_text(starter_manifest(d).text)
    chk = check_scene(d)
    assert chk.ok and [f.n_points for f in chk.files] == [30, 30, 30, 3]
    # break a scan and the force column name: both reported, manifest still read
    (d / "after.ply").write_bytes((d / "after.ply").read_bytes()[:-4])
    text = (d / "scene.toml").read_text().replace('force_column = "Force [kN]"', 'force_column = "Force kN"')
    (d / "scene.toml").write_text(text)
    chk = check_scene(d)
    assert not chk.ok
    assert chk.problems[0].endswith("after.ply: truncated PLY file: element 'vertex' declares 30 rows "
                                    "but the file ends after 29 (bytes missing)")
    assert chk.problems[1].endswith("curve.csv: force_column 'Force kN' is not a column "
                                    "(did you mean 'Force [kN]'?); columns: time, Displacement [mm], Force [kN]")


def test_init_skips_obj_textures_and_entry_reads_in_mm(tmp_path, rng):
    import cv2

    d = tmp_path / "column8_woven"
    d.mkdir()
    (d / "m.mtl").write_text("newmtl a\nmap_Kd tex.png\n")
    cv2.imwrite(str(d / "tex.png"), np.zeros((4, 4, 3), np.uint8))
    (d / "initial.obj").write_text("# unit cm\nmtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\n"
                                   "vt 0 1\nusemtl a\nf 1/1 2/2 3/3\n")
    draft = starter_manifest(d)
    (d / "scene.toml").write_text(draft.text)
    m = read_manifest(d)
    assert m.prototype.assembly == "column8" and [s.file.name for s in m.scans] == ["initial.obj"]
    assert not any("tex.png" in n for n in draft.notes)
    s = m.scans[0].read()
    assert m.scans[0].unit == "cm" and s.points[1].tolist() == [10.0, 0.0, 0.0] and s.colors is not None


def test_check_reports_incompatible_patch_lengths(tmp_path):
    pytest.importorskip("wovenscan.geometry.corner")
    _write(tmp_path, '[prototype]\ncorner = "Bi3"\npatch_lengths = [[65, 60], [65, 65], [65, 65]]\n', files=())
    chk = check_scene(tmp_path)
    assert not chk.ok
    assert chk.problems == [f"{tmp_path / 'scene.toml'}: [prototype] patch_lengths: incompatible seam of Bi3: "
                            "S3 (P3-P1): L_{3,1} = 65 mm but L_{1,2} = 60 mm (the compatibility condition "
                            "needs L_{i,1} = L_{i+1,2})"]
    (tmp_path / "scene.toml").write_text('[prototype]\ncorner = "Bi3"\npatch_lengths = [[65, 70], [60, 65], [70, 60]]\n')
    assert check_scene(tmp_path).ok
