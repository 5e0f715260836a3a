"""The package frame: CLI error path, validation helpers (exact error text), atomic files."""

from __future__ import annotations

import numpy as np
import pytest

import wovenscan
from wovenscan.cli import main
from wovenscan.errors import InputError, UnitError, WovenscanError
from wovenscan.files import atomic_path, write_text_atomic
from wovenscan.units import guess_unit, normalize_unit, scale_to_mm
from wovenscan.validation import as_faces, as_points, check_choice, check_positive


def test_version(capsys):
    assert main(["--version"]) == 0
    assert wovenscan.__version__ in capsys.readouterr().out


def test_unknown_command_is_one_line_exit_2(capsys):
    assert main(["no-such-command"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("error:") and "\n" not in err


def test_as_points_errors():
    with pytest.raises(InputError, match=r"^pts: expected shape \(n, 3\), got \(4, 2\)$"):
        as_points(np.zeros((4, 2)), "pts")
    with pytest.raises(InputError, match=r"^pts: zero points$"):
        as_points(np.zeros((0, 3)), "pts")
    bad = np.zeros((5, 3))
    bad[3, 1] = np.nan
    with pytest.raises(InputError, match=r"^pts: 1 non-finite row\(s\) \(NaN first at row 3\)$"):
        as_points(bad, "pts")
    bad[3, 1] = np.inf
    with pytest.raises(InputError, match=r"inf first at row 3"):
        as_points(bad, "pts")


def test_as_points_copies():
    a = np.ones((3, 3))
    b = as_points(a)
    b[0, 0] = 5
    assert a[0, 0] == 1


def test_as_faces_out_of_range():
    with pytest.raises(InputError, match=r"^faces: face 1 has a vertex index out of range \(indices 0\.\.7, 4 vertices\)$"):
        as_faces([[0, 1, 2], [1, 2, 7]], 4)


def test_check_helpers():
    assert check_positive("2.5", "h") == 2.5
    with pytest.raises(InputError, match=r"^h: must be a finite positive number, got -1$"):
        check_positive(-1, "h")
    with pytest.raises(InputError, match=r"did you mean 'axial'\?"):
        check_choice("axail", ["axial", "bending"], "--load")


def test_units():
    assert scale_to_mm("m") == 1000.0 and scale_to_mm("Inches") == 25.4
    with pytest.raises(UnitError, match=r"^unit: unknown unit 'furlong'; use one of mm, cm, m, in$"):
        normalize_unit("furlong")
    with pytest.raises(UnitError, match=r"did you mean 'mm'\?"):
        normalize_unit("mmm")
    assert guess_unit(np.array([[0, 0, 0], [0.1, 0.1, 0.1]])) == "m"
    assert guess_unit(np.array([[0, 0, 0], [65, 65, 40]])) == "mm"


def test_atomic_write_keeps_old_on_failure(tmp_path):
    p = tmp_path / "a.json"
    write_text_atomic(p, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(p) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed")
    assert p.read_text() == "old"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["a.json"]


def test_error_hierarchy():
    assert issubclass(InputError, WovenscanError) and issubclass(InputError, ValueError)


def test_atomic_write_gives_umask_permissions(tmp_path):
    import os

    mask = os.umask(0o022)
    try:
        p = write_text_atomic(tmp_path / "r.json", "{}")
    finally:
        os.umask(mask)
    assert (p.stat().st_mode & 0o777) == 0o644
