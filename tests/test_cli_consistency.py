"""One argument order (REFERENCE SCAN) for register and deviation, clear errors for a
swapped or unregistered pair, a summary line from register, help text on every option."""

from __future__ import annotations

import argparse

import numpy as np
import pytest
import trimesh

from wovenscan.cli import build_parser, main
from wovenscan.io import Scan, write_scan


@pytest.fixture()
def pair(tmp_path):
    """A sphere mesh reference (R = 30 mm) and a point-cloud scan of it, moved 200 mm."""
    ref = trimesh.creation.icosphere(3)
    rng = np.random.default_rng(3)
    pts = trimesh.sample.sample_surface(trimesh.creation.icosphere(4), 3000, seed=3)[0] * 30.0
    pts = pts + rng.normal(0, 0.01, pts.shape)
    write_scan(Scan(points=ref.vertices * 30.0, faces=ref.faces), tmp_path / "ref.ply")
    write_scan(Scan(points=pts), tmp_path / "scan.ply")
    write_scan(Scan(points=pts + [200.0, 0, 0]), tmp_path / "far.ply")
    return tmp_path


@pytest.mark.parametrize("command", ["register", "deviation"])
def test_swapped_pair_is_named(pair, capsys, command):
    extra = ["--lbar", "30"] if command == "deviation" else []
    rc = main([command, str(pair / "scan.ply"), str(pair / "ref.ply"), "--out", str(pair / "o"),
               "--unit", "mm", *extra])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1
    assert "is a point cloud and SCAN" in err and "are they swapped?" in err
    assert f"`wovenscan {command} REFERENCE SCAN`" in err


def test_deviation_of_an_unregistered_scan_says_so(pair, capsys):
    rc = main(["deviation", str(pair / "ref.ply"), str(pair / "far.ply"), "--out", str(pair / "o"),
               "--lbar", "30", "--unit", "mm", "--coverage-radius", "2"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "does not lie on REFERENCE" in err and "was it registered?" in err


def test_register_prints_its_summary(pair, capsys):
    rc = main(["register", str(pair / "ref.ply"), str(pair / "far.ply"), "--out", str(pair / "r"),
               "--unit", "mm", "--ref-unit", "mm"])
    out = capsys.readouterr().out
    assert rc == 0
    assert out.startswith(f"registered {pair / 'far.ply'} onto {pair / 'ref.ply'}: RMSE ")
    assert "fitness" in out and "transform.json" in out


def _actions(parser, prefix=""):
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sub in a.choices.items():
                yield from _actions(sub, f"{prefix}{name} ")
        else:
            yield prefix, a


def test_every_option_has_help_text():
    missing = [f"{cmd}{'/'.join(a.option_strings) or a.dest}" for cmd, a in _actions(build_parser())
               if a.help in (None, "") and not isinstance(a, argparse._HelpAction)]
    assert missing == []
