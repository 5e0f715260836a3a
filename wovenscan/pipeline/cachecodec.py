"""Stage results as plain data: a JSON tree plus an NPZ of its arrays (no pickle).

A cache entry must never be able to run code when it is read (a shared or downloaded
scan folder carries its cache), so stage outputs are stored as data only:

- JSON scalars (``None``, bool, int, float incl. NaN/inf, str) as themselves;
- lists, tuples, dicts (any encodable keys), :class:`pathlib.Path`, numpy scalars as
  tagged JSON objects (``{"$": "tuple", "v": [...]}``);
- numpy arrays of numeric or bool dtype in the NPZ (``np.load(allow_pickle=False)``),
  referenced from the tree by name;
- dataclass instances by class name and field values. On reading, the class must be a
  dataclass defined in a ``wovenscan`` module (importing the project's own modules
  runs only the project's code), and it is rebuilt field by field without calling its
  ``__init__`` (as pickle would), so the value read is the value written.

Anything else (object arrays, arbitrary classes) cannot be encoded: :class:`CodecError`.
"""

from __future__ import annotations

import dataclasses
import importlib
import io
import json
import numbers
from pathlib import Path, PurePath

import numpy as np

#: dtype kinds an array may have in the NPZ (bool, int, uint, float, complex)
_ARRAY_KINDS = "biufc"
#: deepest nesting accepted (guards the decoder's recursion against crafted input)
_MAX_DEPTH = 64


class CodecError(ValueError):
    """A value that cannot be stored as plain data, or a tree that is not valid."""


def encode(obj) -> tuple[str, bytes]:
    """``(json_text, npz_bytes)`` for ``obj``.

    Raises
    ------
    CodecError
        ``obj`` holds something that is not plain data (see the module docstring).
    """
    arrays: dict = {}  # name -> array, and ("id", id(array)) -> its name
    tree = _enc(obj, arrays, 0)
    buf = io.BytesIO()
    np.savez(buf, allow_pickle=False, **{k: v for k, v in arrays.items() if isinstance(k, str)})
    return json.dumps(tree, separators=(",", ":"), allow_nan=True), buf.getvalue()


def decode(json_text: str, npz_bytes: bytes):
    """The value :func:`encode` stored. Never unpickles and imports only ``wovenscan``.

    Raises
    ------
    CodecError
        Malformed tree, unknown tag, missing array, a class outside ``wovenscan`` or not
        a dataclass, or fields that differ from the class's.
    """
    try:
        tree = json.loads(json_text)
        with np.load(io.BytesIO(npz_bytes), allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except CodecError:
        raise
    except Exception as exc:  # malformed JSON / NPZ, object arrays (pickle refused)
        raise CodecError(f"unreadable entry ({type(exc).__name__}: {exc})") from None
    return _dec(tree, arrays, 0)


def _enc(obj, arrays: dict, depth: int):
    if depth > _MAX_DEPTH:
        raise CodecError(f"nesting deeper than {_MAX_DEPTH}")
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.generic):
        if obj.dtype.kind not in _ARRAY_KINDS:
            raise CodecError(f"numpy scalar of dtype {obj.dtype} is not plain data")
        return {"$": "npscalar", "dtype": obj.dtype.str, "v": _enc(obj.item(), arrays, depth + 1)}
    if isinstance(obj, numbers.Integral):
        return int(obj)
    if isinstance(obj, float):
        return float(obj)
    if isinstance(obj, complex):
        return {"$": "complex", "v": [obj.real, obj.imag]}
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in _ARRAY_KINDS:
            raise CodecError(f"array of dtype {obj.dtype} is not plain data")
        name = arrays.setdefault(("id", id(obj)), f"a{len(arrays) // 2}")  # shared: once
        arrays[name] = np.ascontiguousarray(obj)
        return {"$": "nd", "k": name}
    if isinstance(obj, PurePath):
        return {"$": "path", "v": str(obj)}
    if isinstance(obj, (list, tuple)):
        tag = "tuple" if isinstance(obj, tuple) else "list"
        return {"$": tag, "v": [_enc(v, arrays, depth + 1) for v in obj]}
    if isinstance(obj, dict):
        return {"$": "dict", "v": [[_enc(k, arrays, depth + 1), _enc(v, arrays, depth + 1)]
                                   for k, v in obj.items()]}
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        cls = type(obj)
        if not cls.__module__.startswith("wovenscan."):
            raise CodecError(f"{cls.__module__}.{cls.__qualname__} is not a wovenscan dataclass")
        return {"$": "dc", "cls": f"{cls.__module__}:{cls.__qualname__}",
                "v": {f.name: _enc(getattr(obj, f.name), arrays, depth + 1)
                      for f in dataclasses.fields(obj)}}
    raise CodecError(f"{type(obj).__module__}.{type(obj).__qualname__} is not plain data")


def _dataclass(name) -> type:
    if not isinstance(name, str) or ":" not in name:
        raise CodecError(f"bad class name {str(name)[:80]!r}")
    mod, _, qual = name.partition(":")
    if mod != "wovenscan" and not mod.startswith("wovenscan."):
        raise CodecError(f"class {name[:80]!r} is not in wovenscan")
    try:
        obj = importlib.import_module(mod)
        for part in qual.split("."):
            obj = getattr(obj, part)
    except (ImportError, AttributeError, ValueError):
        raise CodecError(f"class {name[:80]!r} not found") from None
    if not (isinstance(obj, type) and dataclasses.is_dataclass(obj)):
        raise CodecError(f"{name[:80]!r} is not a dataclass")
    return obj


def _dec(t, arrays: dict, depth: int):
    if depth > _MAX_DEPTH:
        raise CodecError(f"nesting deeper than {_MAX_DEPTH}")
    if t is None or isinstance(t, (bool, int, float, str)):
        return t
    if not isinstance(t, dict) or "$" not in t:
        raise CodecError(f"untagged {type(t).__name__} in the tree")
    tag, v = t["$"], t.get("v")
    if tag == "nd":
        if t.get("k") not in arrays:
            raise CodecError(f"array {str(t.get('k'))[:40]!r} missing from the NPZ")
        return arrays[t["k"]]
    if tag in ("list", "tuple") and isinstance(v, list):
        items = [_dec(x, arrays, depth + 1) for x in v]
        return tuple(items) if tag == "tuple" else items
    if tag == "dict" and isinstance(v, list):
        if not all(isinstance(kv, list) and len(kv) == 2 for kv in v):
            raise CodecError("dict entries must be [key, value] pairs")
        return {_hashable(_dec(k, arrays, depth + 1)): _dec(x, arrays, depth + 1) for k, x in v}
    if tag == "path" and isinstance(v, str):
        return Path(v)
    if tag == "complex" and isinstance(v, list) and len(v) == 2:
        return complex(float(v[0]), float(v[1]))
    if tag == "npscalar":
        try:
            dt = np.dtype(str(t.get("dtype")))
        except TypeError:
            raise CodecError("bad numpy scalar dtype") from None
        if dt.kind not in _ARRAY_KINDS:
            raise CodecError(f"numpy scalar of dtype {dt} is not plain data")
        return dt.type(_dec(v, arrays, depth + 1))
    if tag == "dc" and isinstance(v, dict):
        cls = _dataclass(t.get("cls"))
        names = [f.name for f in dataclasses.fields(cls)]
        if sorted(names) != sorted(v):
            raise CodecError(f"{cls.__qualname__}: stored fields differ from the class's")
        obj = cls.__new__(cls)
        for k in names:  # frozen dataclasses too: set the fields as pickle would
            object.__setattr__(obj, k, _dec(v[k], arrays, depth + 1))
        return obj
    raise CodecError(f"unknown tag {str(tag)[:40]!r}")


def _hashable(k):
    try:
        hash(k)
    except TypeError:
        raise CodecError("unhashable dict key") from None
    return k
