"""Files in and out, safely: checked input paths, checked output paths, atomic writes.

Every reader of a user-given file goes through :func:`require_file` (or :func:`read_json`): a missing path, a
folder, or a non-regular file (a FIFO, a device, a socket: opening one for reading can block forever) is refused
with a message naming the path. Every writer of an output file goes through :func:`atomic_open` (or
:func:`write_text` / :func:`write_json` / :func:`save_figure`): the content goes to a temporary file in the same
folder, which replaces the target by ``os.replace`` only once it is complete, so a crash or a full disk never
leaves half a file behind. :func:`check_output_file` / :func:`make_dirs` check (or create) output locations
before the slow work starts, so a bad ``--out`` fails in a second, not after an hour.

Errors are :class:`PathError` (a ``ValueError``; readers may ask for their own subclass, e.g. ``R2RFormatError``)
whose message names the path, what it was meant to be, and what to do.
"""

from __future__ import annotations

import contextlib
import json
import os
import stat
import tempfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np


def default_cache_dir() -> Path:
    """Where generated data is cached (datasets, feature tables, detector tables, the view CNN): ``$VLNJAX_CACHE``,
    else ``~/.cache/vlnjax``."""
    return Path(os.environ.get("VLNJAX_CACHE", Path.home() / ".cache" / "vlnjax"))


class PathError(ValueError):
    """A path that cannot be used as asked; the message names it and says what to do."""


def _kind(st: os.stat_result) -> str:
    m = st.st_mode
    for test, name in ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket"),
                       (stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device")):
        if test(m):
            return name
    return "not a regular file"


def require_file(path: str | os.PathLike, what: str = "file", error: type[ValueError] = PathError) -> Path:
    """``path`` as a Path if it is an existing, readable regular file; else ``error`` naming it.

    Non-regular files are refused before they are opened (a FIFO would block the reader)."""
    if str(path) == "":
        raise error(f"empty path given for the {what}")
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise error(f"{p}: {what} does not exist") from None
    except NotADirectoryError:
        raise error(f"{p}: {what} does not exist (a parent of it is a file)") from None
    except OSError as e:
        raise error(f"{p}: cannot access the {what}: {e.strerror}") from None
    if stat.S_ISDIR(st.st_mode):
        raise error(f"{p}: expected a {what}, found a folder")
    if not stat.S_ISREG(st.st_mode):
        raise error(f"{p}: the {what} is {_kind(st)}, not a regular file (reading it could block forever); copy the "
                    f"data to a regular file first")
    if not os.access(p, os.R_OK):
        raise error(f"{p}: the {what} is not readable (permission denied)")
    return p


def require_dir(path: str | os.PathLike, what: str = "folder", error: type[ValueError] = PathError) -> Path:
    if str(path) == "":
        raise error(f"empty path given for the {what}")
    p = Path(path)
    if not p.exists():
        raise error(f"{p}: {what} does not exist")
    if not p.is_dir():
        raise error(f"{p}: expected a {what}, found a file")
    return p


def read_text(path: str | os.PathLike, what: str = "file", error: type[ValueError] = PathError) -> str:
    p = require_file(path, what, error)
    try:
        return p.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise error(f"{p}: {what} is not UTF-8 text ({e})") from None
    except OSError as e:
        raise error(f"{p}: cannot read the {what}: {e.strerror}") from None


def read_json(path: str | os.PathLike, what: str = "JSON file", error: type[ValueError] = PathError) -> Any:
    """Parse a JSON file; every failure (missing, not a regular file, not UTF-8, malformed, nested too deeply
    for the parser) is an ``error`` naming the file."""
    p = require_file(path, what, error)
    text = read_text(p, what, error)
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise error(f"{p}: malformed JSON ({what}): {e.msg} at line {e.lineno} column {e.colno}") from None
    except RecursionError:
        raise error(f"{p}: malformed {what}: JSON nested too deeply to parse (no R2R or vlnjax file nests like "
                    f"this; is it the right file?)") from None


def read_jsonl(path: str | os.PathLike, what: str = "JSONL file", error: type[ValueError] = PathError) -> list:
    """One JSON value per non-empty line; a malformed line is an ``error`` naming the file and the line."""
    p = require_file(path, what, error)
    out = []
    for k, line in enumerate(read_text(p, what, error).splitlines(), 1):
        if line.strip():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as e:
                raise error(f"{p}: malformed JSON on line {k} ({what}): {e.msg} at column {e.colno}") from None
    return out


# ----------------------------------------------------------------------------- output locations


def _nearest_existing(p: Path) -> Path:
    q = p
    while not q.exists() and q != q.parent:
        q = q.parent
    return q


def _check_creatable(folder: Path, what: str, shown: Path | None = None) -> None:
    """Raise PathError (naming ``shown``, default ``folder``) unless ``folder`` exists or could be created: no file in
    the way, writable."""
    shown = folder if shown is None else shown
    anc = _nearest_existing(folder if str(folder) else Path("."))
    if not anc.is_dir():
        raise PathError(f"{shown}: cannot create the {what}: {anc} is a file, not a folder; choose another path")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise PathError(f"{shown}: cannot create the {what}: {anc} is not writable; choose another path")


def check_output_file(path: str | os.PathLike, what: str = "output file") -> Path:
    """Check, without writing, that ``path`` can be written as a file: not empty, not a folder, no file in the way
    of its folder, writable. Returns it as a Path."""
    if str(path).strip() == "":
        raise PathError(f"empty path given for the {what}")
    p = Path(path)
    if p.is_dir():
        raise PathError(f"{p}: the {what} is a folder; give a file name (e.g. {p / 'out.json'})")
    if p.exists() and not p.is_file():
        raise PathError(f"{p}: the {what} exists and is not a regular file; choose another path")
    if p.exists() and not os.access(p, os.W_OK):
        raise PathError(f"{p}: the {what} is not writable (permission denied); choose another path")
    _check_creatable(p.parent, what, shown=p)
    return p


def check_output_dir(path: str | os.PathLike, what: str = "output folder") -> Path:
    """Check, without creating anything, that ``path`` is (or can be made) a writable folder."""
    if str(path).strip() == "":
        raise PathError(f"empty path given for the {what}")
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise PathError(f"{p}: the {what} is a file, not a folder; choose another path")
    _check_creatable(p, what)
    return p


def make_dirs(path: str | os.PathLike, what: str = "output folder") -> Path:
    """``mkdir -p`` with errors that name the path and the reason."""
    p = check_output_dir(path, what)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise PathError(f"{p}: cannot create the {what}: {e.strerror}; choose another path") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise PathError(f"{p}: the {what} is not writable; choose another path")
    return p


# ----------------------------------------------------------------------------- atomic writes


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike, mode: str = "w", what: str = "output file", **kw) -> Iterator[Any]:
    """Open a temporary file beside ``path`` for writing; on success it replaces ``path`` (``os.replace``), on an
    exception it is removed and ``path`` is left as it was. ``mode``: "w" or "wb"; ``kw`` go to ``open``
    (text mode defaults to UTF-8)."""
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open: mode must be 'w' or 'wb', got {mode!r}")
    p = check_output_file(path, what)
    make_dirs(p.parent, f"folder of the {what}")
    if "b" not in mode:
        kw.setdefault("encoding", "utf-8")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    except OSError as e:
        raise PathError(f"{p}: cannot write the {what}: {e.strerror}; choose another path") from None
    try:
        with os.fdopen(fd, mode, **kw) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, p)
    except OSError as e:
        _unlink(tmp)
        raise PathError(f"{p}: cannot write the {what}: {e.strerror}") from None
    except BaseException:
        _unlink(tmp)
        raise


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def _unlink(path) -> None:
    with contextlib.suppress(OSError):
        os.unlink(path)


def write_text(path: str | os.PathLike, text: str, what: str = "output file") -> Path:
    with atomic_open(path, "w", what) as f:
        f.write(text)
    return Path(path)


def write_bytes(path: str | os.PathLike, data: bytes, what: str = "output file") -> Path:
    with atomic_open(path, "wb", what) as f:
        f.write(data)
    return Path(path)


def write_json(path: str | os.PathLike, obj: Any, what: str = "JSON file", newline: bool = True, **dumps_kw) -> Path:
    """``json.dumps(obj, **dumps_kw)`` written atomically (serialised first: a non-JSON value leaves no file)."""
    text = json.dumps(obj, **dumps_kw) + ("\n" if newline else "")
    return write_text(path, text, what)


def save_npz(path: str | os.PathLike, arrays: dict[str, Any], what: str = "array file") -> Path:
    """``np.savez(**arrays)`` written atomically: an interrupted write never leaves a half file."""
    with atomic_open(path, "wb", what) as f:
        np.savez(f, **arrays)
    return Path(path)


def save_figure(fig, path: str | os.PathLike, what: str = "figure", **savefig_kw) -> Path:
    """``fig.savefig`` written atomically (the format from the file suffix, e.g. .png / .pdf / .svg)."""
    p = Path(path)
    fmt = savefig_kw.pop("format", None) or (p.suffix[1:] or "png")
    with atomic_open(p, "wb", what) as f:
        fig.savefig(f, format=fmt, **savefig_kw)
    return p
