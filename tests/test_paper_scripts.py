"""pipelines/paper/: the table writer and the one-script-per-item layout."""

import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipelines.paper.common import DISCUSSION_FILE, ITEM_ORDER  # noqa: E402
from pipelines.paper.table import Table  # noqa: E402

PAPER = ROOT / "pipelines" / "paper"


def test_table_links_the_discussion_and_never_overwrites_it(tmp_path):
    T = Table()
    T.add("2", "Bi3 K_0", "—", {"value": 2.0, "error": 0.1, "h": 3.25, "levels": [(6.5, 1.9), (3.25, 2.0)]})
    T.notes.append("a note")
    T.write(tmp_path, "# title", "mode")
    md = (tmp_path / "paper_table.md").read_text()
    assert f"]({DISCUSSION_FILE})" in md and "- a note" in md
    committed = (ROOT / "pipelines" / "results" / DISCUSSION_FILE).read_text()
    assert (tmp_path / DISCUSSION_FILE).read_text() == committed
    (tmp_path / DISCUSSION_FILE).write_text("mine")
    T.write(tmp_path, "# title", "mode")
    assert (tmp_path / DISCUSSION_FILE).read_text() == "mine"


def test_every_item_has_its_own_script():
    keys = {}
    for p in PAPER.glob("*.py"):
        m = re.search(r'run_item\("([^"]+)"\)', p.read_text())
        if m:
            keys[m.group(1)] = p.name
    assert set(keys) == set(ITEM_ORDER)


@pytest.mark.parametrize("path", sorted(PAPER.glob("*.py")), ids=lambda p: p.name)
def test_scripts_stay_short(path):
    assert len(path.read_text().splitlines()) <= 300
