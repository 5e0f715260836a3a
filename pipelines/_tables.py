"""Writing a benchmark's results: one CSV of every field and one Markdown table.

Shared by the benchmark scripts under ``pipelines/`` (results go to ``pipelines/results/``).
"""

from __future__ import annotations

import csv
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"


def write_results(name: str, rows: list, preamble: list, columns: list) -> Path:
    """Write ``results/<name>.csv`` (every key of ``rows``) and ``results/<name>.md``.

    Parameters
    ----------
    name : str
        File stem.
    rows : list of dict
    preamble : list of str
        Markdown lines before the table (title, command, machine).
    columns : list of (header, callable)
        One table column each: its header and a function of a row giving the cell text.

    Returns the Markdown file's path.
    """
    RESULTS.mkdir(parents=True, exist_ok=True)
    keys = list(dict.fromkeys(k for r in rows for k in r))
    with open(RESULTS / f"{name}.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, keys)
        w.writeheader()
        w.writerows(rows)
    lines = list(preamble) + ["| " + " | ".join(h for h, _ in columns) + " |",
                              "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(str(cell(r)) for _, cell in columns) + " |" for r in rows]
    path = RESULTS / f"{name}.md"
    path.write_text("\n".join(lines) + "\n")
    return path
