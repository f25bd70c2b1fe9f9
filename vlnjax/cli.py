"""The command-line boundary every ``python -m experiments.<tool>`` goes through.

    def main(argv=None) -> int:
        return cli.run_main(_main, argv)

``run_main`` runs the tool and turns whatever escapes it into one ``error:`` line on stderr and an exit status:

    0    success
    2    bad input: a bad option, config, file, path or checkpoint (``ValueError`` and its subclasses
         ``R2RFormatError``, ``ConfigError``, ``PathError``, ``CheckpointError``; ``OSError``; argparse usage errors)
    3    a loss became NaN/Inf during training (``FloatingPointError``: ``train.NonFiniteError``)
    1    anything else: an unexpected error, most likely a bug; the line names the exception and where it happened
    130  interrupted (Ctrl-C)

No Python traceback is printed unless ``--debug`` is on the command line or ``VLNJAX_DEBUG=1`` is set (then the
traceback comes before the ``error:`` line). :class:`ArgumentParser` adds ``--debug`` to every tool and prints
its usage errors as one line; the ``type=`` helpers below validate numeric options (finite, in range) with a
message naming the option.
"""

from __future__ import annotations

import argparse
import contextvars
import dataclasses
import math
import os
import sys
import traceback
from pathlib import Path
from typing import Callable, Sequence

from vlnjax import fileio

EXIT_BAD_INPUT = 2
EXIT_NONFINITE = 3
EXIT_INTERNAL = 1
EXIT_INTERRUPTED = 130
DEBUG_ENV = "VLNJAX_DEBUG"


# whether the tool that run_main is running was given --debug (library code asks ``debug_enabled()``)
_DEBUG = contextvars.ContextVar("vlnjax_debug", default=False)


def debug_enabled(argv: Sequence[str] = ()) -> bool:
    """``--debug`` in ``argv``, ``VLNJAX_DEBUG=1``, or (no ``argv``) inside a ``run_main`` given ``--debug``."""
    return ("--debug" in argv or _DEBUG.get()
            or os.environ.get(DEBUG_ENV, "").strip().lower() not in ("", "0", "false", "no"))


def _one_line(text: str, limit: int = 2000) -> str:
    s = " ".join(str(text).split())
    return s if len(s) <= limit else s[: limit - 3] + "..."


def _where(exc: BaseException) -> str:
    """``file:line in function`` of the innermost frame of the traceback (for unexpected errors)."""
    tb = traceback.extract_tb(exc.__traceback__)
    if not tb:
        return ""
    f = tb[-1]
    return f" (at {Path(f.filename).name}:{f.lineno} in {f.name})"


def describe(exc: BaseException) -> tuple[int, str]:
    """(exit status, the text after ``error:``) of an exception that reached the boundary."""
    if isinstance(exc, FloatingPointError):
        return EXIT_NONFINITE, _one_line(exc)
    if isinstance(exc, OSError):
        # OSError str() is "[Errno 21] Is a directory: 'x'"; say it as "x: Is a directory"
        name = exc.filename if exc.filename is not None else ""
        what = exc.strerror or str(exc)
        extra = f" -> {exc.filename2}" if getattr(exc, "filename2", None) else ""
        return EXIT_BAD_INPUT, _one_line(f"{name}{extra}: {what}" if name else what)
    if isinstance(exc, ValueError):
        return EXIT_BAD_INPUT, _one_line(exc) or type(exc).__name__
    if isinstance(exc, ModuleNotFoundError) and exc.name and not exc.name.startswith(("vlnjax", "experiments")):
        return EXIT_INTERNAL, (f"a required package is missing: {_one_line(exc)}{_where(exc)}. Install vlnjax with "
                               f"its requirements: pip install -e .")
    msg = _one_line(exc)
    return EXIT_INTERNAL, (f"unexpected {type(exc).__name__}{': ' + msg if msg else ''}{_where(exc)}. This is "
                           f"probably a bug in vlnjax: rerun with --debug (or {DEBUG_ENV}=1) for the traceback and "
                           f"report it")


def run_main(main: Callable[[list[str]], int | None], argv: Sequence[str] | None = None) -> int:
    """Run ``main(argv)`` (``argv`` default ``sys.argv[1:]``) and return its exit status, reporting errors as
    described in the module docstring. ``main`` returns its exit status (an int), or None or any other value (a tool
    whose ``main`` returns its results, e.g. quickstart's rows) for 0. Never raises: ``SystemExit`` codes are
    returned."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = debug_enabled(argv)
    token = _DEBUG.set(debug)
    try:
        rc = main(argv)
        return rc if isinstance(rc, int) and not isinstance(rc, bool) else 0
    except SystemExit as e:  # argparse (--help, usage errors) and explicit exits
        if e.code is None:
            return 0
        if isinstance(e.code, int):
            return e.code
        print(f"error: {e.code}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        print("error: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as e:  # noqa: BLE001 - this is the boundary
        if debug:
            traceback.print_exc()
        code, msg = describe(e)
        sys.stdout.flush()
        print(f"error: {msg}", file=sys.stderr)
        return code
    finally:
        _DEBUG.reset(token)


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` with ``--debug`` and one-line usage errors (``error: ...``, exit status 2)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.add_argument("--debug", action="store_true",
                          help=f"print the Python traceback of an error (also {DEBUG_ENV}=1)")

    def error(self, message: str):
        sys.stdout.flush()
        print(f"error: {_one_line(message)} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


# ----------------------------------------------------------------------------- argparse type= helpers


def number(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False, hi_open: bool = False,
           integer: bool = False) -> Callable[[str], float | int]:
    """An argparse ``type=``: a finite number (an integer if ``integer``) in [lo, hi] (open ends with ``lo_open`` /
    ``hi_open``). Argparse names the option in its message: ``argument --success-radius: must be ...``."""
    if integer:
        kind = "an integer"
    else:
        kind = "a finite number"
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {hi:g}")
    want = kind + (" " + " and ".join(parts) if parts else "")

    def parse(text: str):
        try:
            v = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {want}, got {text!r}") from None
        if not integer and not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be {want}, got {text!r}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise argparse.ArgumentTypeError(f"must be {want}, got {text!r}")
        if hi is not None and (v >= hi if hi_open else v > hi):
            raise argparse.ArgumentTypeError(f"must be {want}, got {text!r}")
        return v

    parse.__name__ = "integer" if integer else "number"
    return parse


positive_float = number(0, lo_open=True)
nonneg_float = number(0)
positive_int = number(1, integer=True)
nonneg_int = number(0, integer=True)
fraction = number(0, 1)


def _path_type(check: Callable[[str], Path]) -> Callable[[str], str]:
    def parse(text: str) -> str:
        try:
            check(text)
        except fileio.PathError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
        return text

    parse.__name__ = "path"
    return parse


def nonempty(text: str) -> str:
    """An argparse ``type=`` for a path that must not be empty (``--workdir ''``)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("must not be empty")
    return text


nonempty.__name__ = "path"
output_file = _path_type(lambda t: fileio.check_output_file(t, "output file"))
output_dir = _path_type(lambda t: fileio.check_output_dir(t, "output folder"))


_TRUE, _FALSE = ("1", "true", "yes", "on"), ("0", "false", "no", "off")


def _typed(prog: str, key: str, text: str, like):
    """``text`` as a value of the type of ``like`` (bool / int / float / str)."""
    if isinstance(like, bool):
        if text.lower() not in _TRUE + _FALSE:
            raise ValueError(f"{prog}: {key}={text!r} is not a bool (true / false / 1 / 0)")
        return text.lower() in _TRUE
    try:
        return type(like)(text) if isinstance(like, (int, float)) else text
    except ValueError:
        raise ValueError(f"{prog}: {key}={text!r} is not a valid {type(like).__name__}") from None


def _default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else ""


def _show(v) -> str:
    return ",".join(map(str, v)) if isinstance(v, tuple) else str(v).lower() if isinstance(v, bool) else str(v)


def dataclass_overrides(cls, argv: Sequence[str], prog: str, doc: str = "") -> dict:
    """``key=value`` arguments -> keyword arguments for the dataclass ``cls``, typed by each field's default (bool:
    true/false/1/0; tuples: comma-separated, items typed by the default's first item). Unknown keys, arguments
    without ``=`` and values of the wrong type are a ``ValueError`` naming ``prog``, the key and the value.
    ``-h`` / ``--help`` prints ``doc`` (the tool's docstring) and every key with its default, and exits 0;
    ``--debug`` is left to ``run_main``."""
    fields = {f.name: f for f in dataclasses.fields(cls)}
    if "-h" in argv or "--help" in argv:
        print(f"usage: python -m experiments.{prog} [key=value ...] [--debug]\n")
        if doc.strip():
            print(doc.strip() + "\n")
        print("keys (default):")
        for name, f in fields.items():
            print(f"  {name}={_show(_default(f))}")
        raise SystemExit(0)
    kw = {}
    for a in argv:
        if a == "--debug":
            continue
        if "=" not in a:
            raise ValueError(f"{prog}: expected key=value, got {a!r} (keys: {', '.join(fields)})")
        k, v = a.split("=", 1)
        if k not in fields:
            raise ValueError(f"{prog}: unknown key {k!r} (keys: {', '.join(fields)})")
        f = fields[k]
        default = _default(f)
        if isinstance(default, tuple):
            kw[k] = tuple(_typed(prog, k, x, default[0]) if default else x for x in v.split(",") if x)
        else:
            kw[k] = _typed(prog, k, v, default)
    return kw
