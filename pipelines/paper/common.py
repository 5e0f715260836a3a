"""Constants and general notes shared by the paper scripts."""

from __future__ import annotations

from pathlib import Path


#: the repository root
ROOT = Path(__file__).resolve().parents[2]
MYLAR = {"E": 4900.0, "nu": 0.38}
#: moduli of the paper's other materials (typical handbook values; the paper does not
#: list them): birch plywood/veneer ~ 10 GPa along the grain, stainless steel 193 GPa
MATERIALS = {"Mylar": (4900.0, 0.38), "wood": (10000.0, 0.30), "steel": (193000.0, 0.29)}
#: the items in table order
ITEM_ORDER = {"1": 0, "2": 1, "col": 2, "bc": 3, "3": 4, "4": 5, "5": 6, "6": 7, "7": 8}
#: the discussion beside the table (hand-written Markdown, linked from paper_table.md)
DISCUSSION_FILE = "paper_discussion.md"
