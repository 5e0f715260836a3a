"""The bundled Bi3 woven sample's initial and unloaded scans as a curvature + damage
scene (no solver) in a temporary folder named like the sample, so that its datasets
are the committed baseline's. Test helper, not a test module."""

from __future__ import annotations

import shutil
from pathlib import Path

SAMPLE = Path(__file__).resolve().parents[1] / "data" / "samples" / "bi3_woven"

SCENE = """
name = "bi3_woven"
[prototype]
corner = "Bi3"
woven = true
{ribbons}
[[scans]]
name = "initial"
file = "initial.ply"
state = "initial"
unit = "mm"

[[scans]]
name = "unloaded"
file = "unloaded.ply"
state = "unloaded"
unit = "mm"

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
