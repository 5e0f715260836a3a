"""A tiny TOML writer (the standard library only reads TOML).

Supports what scene manifests need: strings, booleans, ints, floats (``inf``/``nan``
included), lists of those, tables (nested dicts) and arrays of tables (lists of dicts),
with optional end-of-line comments. Its output is checked against :mod:`tomllib` in the
tests.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_key(key: str) -> str:
    key = str(key)
    return key if _BARE.match(key) else toml_string(key)


def toml_string(s: str) -> str:
    out = []
    for ch in str(s):
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif ch == "\r":
            out.append("\\r")
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def toml_value(v) -> str:
    """TOML text of one value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        r = repr(v)
        return r if ("." in r or "e" in r or "n" in r) else r + ".0"
    if isinstance(v, (str, Path)):
        return toml_string(str(v))
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if hasattr(v, "item") and not isinstance(v, dict):  # numpy scalar
        return toml_value(v.item())
    raise TypeError(f"cannot write {type(v).__name__} as a TOML value")


def _is_table_array(v) -> bool:
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def dumps_toml(doc: dict, comments: dict | None = None, header: str = "") -> str:
    """TOML text of ``doc``.

    Parameters
    ----------
    doc : dict
        Nested dicts become ``[tables]``, lists of dicts ``[[arrays of tables]]``.
    comments : dict, optional
        ``"table.key"`` (or ``"table[i].key"`` for arrays of tables, ``"table"`` for a
        table header) -> comment written at the end of that line.
    header : str
        Comment lines written first (each prefixed with ``# ``).
    """
    comments = comments or {}
    lines: list[str] = [f"# {ln}".rstrip() for ln in header.splitlines()]

    def cm(path: str) -> str:
        c = comments.get(path)
        return f"  # {c}" if c else ""

    def emit(table: dict, prefix: str, label: str):
        scalars = [(k, v) for k, v in table.items()
                   if not isinstance(v, dict) and not _is_table_array(v) and v is not None]
        for k, v in scalars:
            lines.append(f"{toml_key(k)} = {toml_value(v)}{cm(label + k)}")
        for k, v in table.items():
            name = f"{prefix}{toml_key(k)}"
            if isinstance(v, dict):
                lines.append("")
                lines.append(f"[{name}]{cm(label + k)}")
                emit(v, name + ".", label + k + ".")
            elif _is_table_array(v):
                for i, item in enumerate(v):
                    lines.append("")
                    lines.append(f"[[{name}]]{cm(f'{label}{k}[{i}]')}")
                    emit(item, name + ".", f"{label}{k}[{i}].")

    emit(doc, "", "")
    return "\n".join(lines).lstrip("\n") + "\n"
