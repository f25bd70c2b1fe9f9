"""Shared pieces of the R2R file readers: the error type, message helpers, JSON loading, split names."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any, Sequence

from vlnjax import fileio

_MAX_LISTED = 10  # how many offending items an error message lists


class R2RFormatError(ValueError):
    """Bad R2R input: the message names the file, the entry, the field and the value."""


# ----------------------------------------------------------------------------- helpers


def _short(value: Any, n: int = 80) -> str:
    s = repr(value)
    return s if len(s) <= n else s[: n - 3] + "..."


def _listing(items: Sequence[Any], n: int = _MAX_LISTED) -> str:
    shown = ", ".join(str(x) for x in items[:n])
    more = f" ... and {len(items) - n} more" if len(items) > n else ""
    return shown + more


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def entry_id(path, i: int, item: Any, fields: Sequence[str], id_field: str, seen: dict, id_ok, expected: str,
             show=repr, dup_note: str = "") -> tuple[str, Any]:
    """Check entry ``i`` of a JSON list file: an object holding ``fields``, whose ``id_field`` passes ``id_ok`` and
    is not a duplicate (``seen``: id -> first entry index, updated). Returns (``where``, the id): ``where`` names
    the file, the entry and its id for the caller's further messages (``show`` formats the id there)."""
    where = f"{path}: entry {i}"
    if not isinstance(item, dict):
        raise R2RFormatError(f"{where}: expected an object, got {_short(item)}")
    if id_field in item and id_ok(item[id_field]):  # name the id in a missing-field message too
        where = f"{where} ({id_field} {show(item[id_field])})"
    for field in fields:
        if field not in item:
            raise R2RFormatError(f"{where}: missing field {field!r}")
    key = item[id_field]
    if not id_ok(key):
        raise R2RFormatError(f"{where}: field {id_field!r}: expected {expected}, got {_short(key)}")
    where = f"{path}: entry {i} ({id_field} {show(key)})"
    if key in seen:
        raise R2RFormatError(f"{where}: field {id_field!r}: duplicate of entry {seen[key]}{dup_note}")
    seen[key] = i
    return where, key


def nonempty_str(x: Any) -> bool:
    return isinstance(x, str) and bool(x)


def _load_json(path: str | os.PathLike, what: str) -> Any:
    """Parse a JSON input file; every failure is an ``R2RFormatError`` naming the file (see ``fileio.read_json``:
    missing, a folder, a FIFO or other non-regular file, not UTF-8, malformed, nested too deeply)."""
    return fileio.read_json(path, what, error=R2RFormatError)


def split_name(path: str | os.PathLike) -> str:
    """``R2R_val_seen.json`` -> ``val_seen``; any other file name -> its stem."""
    stem = Path(path).stem
    m = re.fullmatch(r"R2R_(.+)", stem)
    return m.group(1) if m else stem


