"""The paper table: rows with their convergence levels and notes, and its Markdown/CSV writer."""

from __future__ import annotations

import csv
import math
from pathlib import Path

from wovenscan.files import write_text_atomic

from .common import DISCUSSION_FILE, ROOT


# ================================================================== table
class Table:
    def __init__(self):
        self.rows = []
        self.levels = []
        self.notes = []

    def add(self, item, quantity, paper, conv_or_value, *, unit="", note="", fmt="{:.4g}"):
        if isinstance(conv_or_value, dict):
            c = conv_or_value
            val, err, h = c["value"], c["error"], c["h"]
            for hh, vv in c["levels"]:
                self.levels.append({"item": item, "quantity": quantity, "h": hh, "value": vv})
            order = c.get("order_source", "")
            if order == "observed":
                order = f"p = {c['order']:.2f} (observed)"
        else:
            val, err, h, order = conv_or_value, float("nan"), float("nan"), ""
        self.rows.append({"item": item, "quantity": quantity, "paper": paper,
                          "wovenscan": val if isinstance(val, str) else fmt.format(val),
                          "h_mm": "" if not math.isfinite(h) else f"{h:g}",
                          "disc_error": "" if not math.isfinite(err) else f"{err:.2g}",
                          "order": order, "unit": unit, "note": note})

    def print(self):
        w = [6, 52, 12, 14, 8, 10]
        hdr = ["item", "quantity", "paper", "wovenscan", "h (mm)", "disc. err"]
        print(" | ".join(s.ljust(k) for s, k in zip(hdr, w)))
        for r in self.rows:
            print(" | ".join(str(s).ljust(k) for s, k in zip(
                [r["item"], r["quantity"], r["paper"], r["wovenscan"], r["h_mm"], r["disc_error"]], w)))

    def merge_previous(self, out: Path, items_run: set, general_notes):
        """Keep the rows (and convergence levels, notes) of items not run this time."""
        prev = out / "paper_table.csv"
        if not prev.exists():
            return []
        with open(prev, newline="") as fh:
            old = [r for r in csv.DictReader(fh) if r["item"] not in items_run]
        lv = out / "paper_convergence.csv"
        if lv.exists():
            with open(lv, newline="") as fh:
                keep = [r for r in csv.DictReader(fh) if r["item"] not in items_run]
            self.levels = [{"item": r["item"], "quantity": r["quantity"], "h": float(r["h"]),
                            "value": float(r["value"])} for r in keep] + self.levels
        md = out / "paper_table.md"
        modes = []
        if md.exists():
            txt = md.read_text()
            import re

            computed = {r["item"] for r in old if r["wovenscan"] != "not computed"}
            own = {n.split(":")[0] for n in self.notes}
            heads = {g[:40] for g in general_notes}
            if "## Notes" in txt:
                for line in txt.split("## Notes", 1)[1].splitlines():
                    note = line[2:]
                    if not line.startswith("- ") or note in general_notes or line.startswith("- Run time") \
                            or note in self.notes or note[:40] in heads:  # (an older version of a general note)
                        continue
                    words = note.split()
                    item = words[1] if len(words) > 1 and words[0] == "Item" else None
                    if item in items_run or (item in computed and re.match(r"Item \S+ \([^)]*\) not computed:", note)):
                        continue  # this run's own notes replace them / the item has results now
                    if note.split(":")[0] in own:
                        continue  # an older version of a note this run wrote
                    self.notes.append(note)
            for line in txt.splitlines():
                if line.startswith("Mode: "):
                    modes.append(line)
        order = {"1": 0, "2": 1, "col": 2, "bc": 3, "3": 4, "4": 5, "5": 6, "6": 7, "7": 8}
        self.rows = sorted(old + self.rows, key=lambda r: order.get(r["item"], 99))
        return [m for m in modes]

    def write(self, out: Path, header: str, mode: str, previous_modes=()):
        out.mkdir(parents=True, exist_ok=True)
        with open(out / "paper_table.csv", "w", newline="") as fh:
            wr = csv.DictWriter(fh, fieldnames=list(self.rows[0]))
            wr.writeheader()
            wr.writerows(self.rows)
        with open(out / "paper_convergence.csv", "w", newline="") as fh:
            wr = csv.DictWriter(fh, fieldnames=["item", "quantity", "h", "value"])
            wr.writeheader()
            wr.writerows(self.levels)
        prev = [m for m in previous_modes if m != f"Mode: `{mode}`." and not m.startswith("Runs in order")]
        order = ["Runs in order (`--only`): each run's items replace the rows an earlier run made for them; "
                 "without `--quick` an item uses all its mesh levels."] if prev else []
        lines = [header, ""] + order + prev + [f"Mode: `{mode}`.", "",
                 "| item | quantity | paper | wovenscan | mesh h used (mm) | estimated discretisation error | order | note |",
                 "|---|---|---|---|---|---|---|---|"]
        for r in self.rows:
            q = r["quantity"] + (f" ({r['unit']})" if r["unit"] else "")
            lines.append(f"| {r['item']} | {q} | {r['paper']} | {r['wovenscan']} | {r['h_mm']} | "
                         f"{r['disc_error']} | {r['order']} | {r.get('note', '')} |")
        lines += ["", "## Where wovenscan differs from the paper, and why", "",
                  f"The discussion is kept beside this table, in [{DISCUSSION_FILE}]({DISCUSSION_FILE}) "
                  "(written by hand; the scripts never rewrite it)."]
        lines += ["", "## Notes", ""] + [f"- {s}" for s in self.notes]
        write_text_atomic(out / "paper_table.md", "\n".join(lines) + "\n")
        disc = out / DISCUSSION_FILE
        if not disc.exists():  # a run into another folder gets a copy of the committed discussion
            write_text_atomic(disc, (ROOT / "pipelines" / "results" / DISCUSSION_FILE).read_text())



