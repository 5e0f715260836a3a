"""The bundled Bi3 woven sample's initial and unloaded scans as a curvature + damage
scene (no solver) in a temporary folder named like the sample, so that its datasets
are the committed baseline's. Test helper, not a test module."""

from __future__ import annotations

import shutil
from pathlib import Path

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "samples" / "bi3_woven"

def scan_tables(*scans) -> str:
    """The ``[[scans]]`` tables of a test manifest (mm), separated by blank lines: one
    ``(name, file, state)`` or ``(name, file, state, displacement)`` per scan."""
    tables = []
    for name, file, state, *disp in scans:
        rows = [f'name = "{name}"', f'file = "{file}"', f'state = "{state}"']
        rows += [f"displacement = {disp[0]}"] if disp else []
        tables.append("[[scans]]\n" + "\n".join(rows + ['unit = "mm"']) + "\n")
    return "\n".join(tables)


#: the initial and unloaded scans of the curvature / damage scenes
TWO_SCANS = scan_tables(("initial", "initial.ply", "initial"), ("unloaded", "unloaded.ply", "unloaded"))

SCENE = """
name = "bi3_woven"
[prototype]
corner = "Bi3"
woven = true
{ribbons}
""" + TWO_SCANS + """
[analyses]
wanted = ["curvature", "damage"]
"""


def curvature_scene(tmp_path, ribbons: str = "", truth: bool = False) -> Path:
    """``tmp_path/bi3_woven`` with the two scans and a scene.toml (``ribbons``: an extra
    ``[prototype.ribbons]`` table; ``truth``: a ``truth/`` folder as simulated scans have)."""
    folder = tmp_path / "bi3_woven"
    folder.mkdir()
    for f in ("initial.ply", "unloaded.ply"):
        shutil.copy(SAMPLE / f, folder / f)
    (folder / "scene.toml").write_text(SCENE.format(ribbons=ribbons))
    if truth:
        (folder / "truth").mkdir()
    return folder
