"""Orbax checkpoints of a run: ``workdir/checkpoints/{latest,best}/<iteration>/`` plus JSON beside them.

    workdir/config.json        the TrainConfig (``TrainConfig.to_json``)
    workdir/vocab.json         the vocabulary the model was built for (tokenizer.Vocab.save)
    checkpoints/latest/<it>/   the TrainState after ``it`` iterations (saved every ``checkpoint_every`` and at the end;
                               the two newest are kept, so a damaged newest one has a fallback)
    checkpoints/best/<it>/     the TrainState with the best SPL so far (mean over seeds) on the config's select_split
                               (val_seen unless asked); workdir/best.json says which iteration, split and value

Each checkpoint holds ``state`` (the whole TrainState pytree: params, optimizer state, step, key, NaN flags, with
the leading seed axis) and ``meta`` (JSON: iteration, best SPL, eval metrics, and ``arrays``: the SHA-256, shape
and dtype of every array of ``state``). Writes are atomic (Orbax commits a step only when complete), so an
interrupted run loses at most the work since its last checkpoint.

Every restore is verified (``Checkpoints.restore``): a step folder that is empty or incomplete, an unreadable
(truncated, emptied, deleted) data or metadata file, an array whose shape differs from the model the config builds,
or an array whose bytes differ from the checksum written with it is a :class:`CheckpointError` naming the
checkpoint, its step, and the file or the first bad array. ``Checkpoints.restore_latest_good`` (training resume)
falls back to the newest checkpoint that verifies, says so, and moves the unusable ones to
``checkpoints/unusable/``. Checkpoints written before checksums existed restore with a note that they are not
verified.

Damage visible in the files (an empty file, malformed JSON metadata, a missing array-data folder) is found before
Orbax is asked. Damage only a read finds (a truncated data file) fails inside Orbax, which reads the arrays
concurrently on a private event loop and closes that loop at the first error; TensorStore then completes the reads
still in flight, and each completion's callback (``loop.call_soon_threadsafe`` from a TensorStore thread) raises
"Event loop is closed" as an unraisable exception, and the read coroutines it abandoned raise again when they are
finalised: dozens to hundreds of tracebacks on stderr, from run to run a different number, after the real error.
Once a restore has failed, ``_ignore_abandoned_reads`` filters exactly those (that exception from that frame, and
exceptions of Orbax's own coroutines being finalised; nothing else) out of ``sys.unraisablehook``, and asyncio's
"Task exception was never retrieved" log records of Orbax's read tasks (the form the same left-overs take when a task
is collected before its loop is gone) out of the ``asyncio`` logger; with ``--debug`` / ``VLNJAX_DEBUG=1`` nothing is
filtered.
"""

from __future__ import annotations

import hashlib
import inspect
import json
import logging
import re
import shutil
import sys
import traceback
from pathlib import Path
from typing import Any, Callable

import jax
import numpy as np
import orbax.checkpoint as ocp

from vlnjax import cli, fileio
from vlnjax.env.language import tokenizer
from vlnjax.train import configs as configs_lib

KINDS = ("latest", "best")
KEEP = {"latest": 2, "best": 1}  # steps kept per kind: the previous latest is the fallback of a damaged newest one
MANIFEST_KEY = "arrays"
UNUSABLE = "unusable"  # checkpoints/unusable/<kind>-<step>: where restore_latest_good moves damaged checkpoints
# JSON files Orbax writes in a step folder (checked by name when a restore fails, to say which one is damaged)
_JSON_FILES = ("_CHECKPOINT_METADATA", "state/_METADATA", "state/_sharding", "state/array_metadatas/process_0",
               "meta/metadata")


class CheckpointError(ValueError):
    """A checkpoint that cannot be used (missing, empty, truncated, corrupt, written by another model); the message
    names the checkpoint folder, its step and the file or array at fault."""


# ----------------------------------------------------------------------------- checksums


def _key_name(k) -> str:
    for attr in ("name", "key", "idx"):
        if hasattr(k, attr):
            return str(getattr(k, attr))
    return str(k)


def leaf_names(tree) -> list[tuple[str, Any]]:
    """[(``"params/decoder/lstm/kernel"``, leaf), ...] in pytree order."""
    flat, _ = jax.tree_util.tree_flatten_with_path(tree)
    return [("/".join(_key_name(k) for k in path), leaf) for path, leaf in flat]


def _host_array(x) -> np.ndarray:
    if isinstance(x, jax.Array) and jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
        x = jax.random.key_data(x)
    a = np.asarray(jax.device_get(x))
    return np.ascontiguousarray(a).reshape(a.shape)  # ascontiguousarray alone makes a 0-d leaf 1-d


def array_manifest(state) -> dict[str, dict]:
    """{array name: {"sha256", "shape", "dtype"}} of every leaf of ``state`` (copied to the host)."""
    out = {}
    for name, leaf in leaf_names(state):
        a = _host_array(leaf)
        out[name] = {"sha256": hashlib.sha256(a.tobytes()).hexdigest(), "shape": list(a.shape), "dtype": str(a.dtype)}
    return out


def _describe(shape, dtype) -> str:
    return f"{list(shape)} {dtype}"


def check_shapes(template, manifest: dict, where: str) -> None:
    """``CheckpointError`` naming the first array whose shape/dtype in ``template`` (the model the config builds)
    differs from the checkpoint's ``manifest``, or that only one of them has."""
    names = leaf_names(template)
    have = {n for n, _ in names}
    for name, leaf in names:
        rec = manifest.get(name)
        if rec is None:
            raise CheckpointError(f"{where}: the model has an array {name!r} that the checkpoint does not: it was "
                                  f"written by another model (was config.json edited?)")
        if list(leaf.shape) != list(rec["shape"]) or str(np.dtype(leaf.dtype)) != rec["dtype"]:
            raise CheckpointError(
                f"{where}: array {name!r} is {_describe(rec['shape'], rec['dtype'])} in the checkpoint but "
                f"{_describe(leaf.shape, np.dtype(leaf.dtype))} in the model built from the config: the checkpoint was "
                f"written by another model config (was config.json edited, e.g. model.hidden?)")
    extra = [n for n in manifest if n not in have]
    if extra:
        raise CheckpointError(f"{where}: the checkpoint has array(s) the model does not: {', '.join(extra[:5])}: it "
                              f"was written by another model (was config.json edited?)")


def verify_arrays(state, manifest: dict, where: str) -> None:
    """``CheckpointError`` naming the first array of ``state`` whose SHA-256 differs from ``manifest``."""
    for name, leaf in leaf_names(state):
        rec = manifest.get(name)
        if rec is None:
            raise CheckpointError(f"{where}: array {name!r} has no checksum in the checkpoint's meta")
        got = hashlib.sha256(_host_array(leaf).tobytes()).hexdigest()
        if got != rec["sha256"]:
            raise CheckpointError(
                f"{where}: array {name!r} does not match the checksum written with it (SHA-256 {got[:12]}..., "
                f"expected {rec['sha256'][:12]}...): the checkpoint's files are corrupt")


# ----------------------------------------------------------------------------- diagnosis


def _root_cause(e: BaseException, limit: int = 300) -> str:
    while True:
        nxt = e.__cause__ or e.__context__
        if nxt is None or not str(nxt):
            break
        e = nxt
    line = (str(e).strip().splitlines() or [type(e).__name__])[0]
    return line if len(line) <= limit else line[: limit - 3] + "..."


_ORBAX_DIR = Path(ocp.__file__).resolve().parent


def _is_abandoned_read(u) -> bool:
    """Whether an unraisable exception (``sys.UnraisableHookArgs``) is left-over work of an Orbax restore that
    already failed: a TensorStore read completing for the closed loop ("Event loop is closed" raised by asyncio's
    ``call_soon_threadsafe`` called from outside Python, i.e. the TensorStore thread, no object attached), or one of
    Orbax's abandoned read coroutines raising as it is finalised."""
    obj = u.object
    if inspect.iscoroutine(obj):
        return _ORBAX_DIR in Path(obj.cr_code.co_filename).resolve().parents
    if u.exc_type is not RuntimeError or str(u.exc_value) != "Event loop is closed" or obj is not None:
        return False
    frames = traceback.extract_tb(u.exc_traceback)
    return (bool(frames) and frames[0].name == "call_soon_threadsafe"
            and Path(frames[0].filename).parts[-2:] == ("asyncio", "base_events.py"))


class _AbandonedReadFilter:
    """``sys.unraisablehook`` that drops abandoned reads (``_is_abandoned_read``), counted, and passes everything
    else to the hook it replaced."""

    def __init__(self, previous):
        self.previous = previous
        self.dropped = 0

    def __call__(self, u):
        if _is_abandoned_read(u):
            self.dropped += 1
            return
        self.previous(u)


# asyncio's own report of a Task garbage-collected with its exception unread: "Task exception was never retrieved",
# then "future: <Task finished name=... coro=<NAME() done, defined at FILE:LINE> exception=...>"
_UNRETRIEVED = re.compile(r"^Task exception was never retrieved\nfuture: <Task \w+ name='[^']*' "
                          r"coro=<[\w.]+\(\) \w+, defined at (?P<file>[^>]+?):\d+>")


class _AbandonedTaskFilter(logging.Filter):
    """``logging.Filter`` for the ``asyncio`` logger: drops the "Task exception was never retrieved" records of
    Orbax's own read tasks (a failed restore abandons them; when they are collected while their loop still exists,
    asyncio logs each with its traceback instead of raising it as unraisable); every other record passes."""

    def filter(self, record: logging.LogRecord) -> bool:
        m = _UNRETRIEVED.match(record.getMessage())
        return not (m and _ORBAX_DIR in Path(m["file"]).resolve().parents)


def _ignore_abandoned_reads() -> None:
    """After a failed Orbax restore (see the module docstring); idempotent; not with --debug / VLNJAX_DEBUG=1."""
    if cli.debug_enabled():
        return
    log = logging.getLogger("asyncio")
    if not any(isinstance(f, _AbandonedTaskFilter) for f in log.filters):
        log.addFilter(_AbandonedTaskFilter())
    if not isinstance(sys.unraisablehook, _AbandonedReadFilter):
        sys.unraisablehook = _AbandonedReadFilter(sys.unraisablehook)


def step_problem(step_dir: Path) -> str | None:
    """Why a step folder is not a checkpoint at all (before Orbax is asked), or None."""
    if not step_dir.exists():
        return "does not exist"
    if not step_dir.is_dir():
        return "is not a folder"
    if not any(step_dir.iterdir()):
        return "is an empty folder, not a checkpoint (an interrupted copy, or made by hand?)"
    missing = [p for p in ("state", "meta") if not (step_dir / p).is_dir()]
    if missing:
        return f"is incomplete: it has no {' or '.join(m + '/' for m in missing)} folder"
    return None


def diagnose(step_dir: Path) -> tuple[str, str] | None:
    """(the part at fault, ``"meta"`` or ``"arrays"``; which file of a step folder is damaged and how: empty,
    malformed JSON, missing array data), or None. Checked before Orbax reads the step (cheap: file sizes and a few
    small JSON files)."""

    def part(rel: str) -> str:
        return "meta" if rel.startswith("meta/") else "arrays"

    empty = sorted(str(p.relative_to(step_dir)) for p in step_dir.rglob("*") if p.is_file() and p.stat().st_size == 0
                   and p.name != "commit_success.txt")
    if empty:
        more = f" (and {len(empty) - 1} more)" if len(empty) > 1 else ""
        return part(empty[0]), f"file {empty[0]} is empty (0 bytes){more}"
    for rel in _JSON_FILES:
        p = step_dir / rel
        if p.is_file():
            try:
                json.loads(p.read_text(encoding="utf-8"))
            except (ValueError, RecursionError) as e:
                return part(rel), f"metadata file {rel} is not valid JSON (truncated?): {e}"
    state = step_dir / "state"
    if (state / "manifest.ocdbt").exists() and not any(state.glob("ocdbt.process_*")):
        return "arrays", "its array data folder state/ocdbt.process_0/ is missing"
    return None


# ----------------------------------------------------------------------------- the manager


class Checkpoints:
    def __init__(self, workdir, log: Callable[[str], None] | None = None):
        self.workdir = Path(workdir).resolve()
        self.root = self.workdir / "checkpoints"
        self._managers = {}
        self._log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))

    def _mngr(self, kind: str) -> ocp.CheckpointManager:
        if kind not in KINDS:
            raise ValueError(f"checkpoint kind must be one of {KINDS}, got {kind!r}")
        if kind not in self._managers:
            self._managers[kind] = ocp.CheckpointManager(
                self.root / kind, options=ocp.CheckpointManagerOptions(max_to_keep=KEEP[kind], create=True))
        return self._managers[kind]

    def _reset(self, kind: str) -> None:
        m = self._managers.pop(kind, None)
        if m is not None:
            m.close()

    def steps(self, kind: str = "latest") -> list[int]:
        """Every step folder of ``kind``, oldest first (usable or not)."""
        d = self.root / kind
        if not d.is_dir():
            return []
        return sorted(int(p.name) for p in d.iterdir() if p.is_dir() and p.name.isdigit())

    def latest_step(self, kind: str = "latest"):
        s = self.steps(kind)
        return s[-1] if s else None

    def save(self, kind: str, state, meta: dict) -> Path:
        step = int(meta["iteration"])
        m = self._mngr(kind)
        meta = dict(meta, **{MANIFEST_KEY: array_manifest(state)})
        m.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta)),
               force=True)
        m.wait_until_finished()
        return self.root / kind / str(step)

    def restore(self, kind: str, template, step=None, hint: bool = True):
        """(state, meta) of a verified checkpoint (the newest step by default); ``template`` gives the pytree
        structure, shapes and shardings. Raises ``CheckpointError`` (see the module docstring; ``hint``: name the
        other checkpoints of ``kind`` in it)."""
        step = self.latest_step(kind) if step is None else int(step)
        if step is None:
            raise CheckpointError(f"{self.root / kind}: no checkpoint")
        d = self.root / kind / str(step)
        where = f"checkpoint {d} (step {step})"
        problem = step_problem(d)
        if problem:
            raise CheckpointError(f"{where} {problem}{self._others(kind, step, hint)}")
        damage = diagnose(d)  # before Orbax: a damaged file is named without a failed (noisy) concurrent read
        if damage:
            raise CheckpointError(f"{where}: cannot read its {damage[0]}: {damage[1]}{self._others(kind, step, hint)}")
        m = self._mngr(kind)
        try:
            meta = dict(m.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore())).meta)
        except Exception as e:  # noqa: BLE001 - any Orbax/TensorStore failure is a damaged checkpoint
            _ignore_abandoned_reads()
            raise CheckpointError(f"{where}: cannot read its meta: {_root_cause(e)}"
                                  f"{self._others(kind, step, hint)}") from e
        manifest = meta.pop(MANIFEST_KEY, None)
        if manifest:
            check_shapes(template, manifest, where)
        try:
            state = m.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(template))).state
        except Exception as e:  # noqa: BLE001
            _ignore_abandoned_reads()
            raise CheckpointError(f"{where}: cannot read its arrays: {_root_cause(e)} (a damaged or truncated file)"
                                  f"{self._others(kind, step, hint)}") from e
        if manifest:
            verify_arrays(state, manifest, where)
        else:
            self._log(f"note: {where} has no array checksums (written by an older vlnjax): restored unverified")
        return state, meta

    def restore_latest_good(self, kind: str, template):
        """(state, meta) of the newest checkpoint of ``kind`` that verifies. Newer unusable ones are reported and
        moved to ``checkpoints/unusable/``; if none verifies, ``CheckpointError`` listing why each failed."""
        failures = []
        for step in reversed(self.steps(kind)):
            try:
                state, meta = self.restore(kind, template, step, hint=False)
            except CheckpointError as e:
                failures.append((step, str(e)))
                continue
            for bad, msg in failures:
                dst = self._move_aside(kind, bad)
                self._log(f"warning: {msg}. Resuming from the previous good checkpoint, step {step}, instead; "
                          f"the unusable one was moved to {dst}")
            return state, meta
        if not failures:
            raise CheckpointError(f"{self.root / kind}: no checkpoint")
        raise CheckpointError("no usable checkpoint to resume from: " + "; ".join(m for _, m in failures)
                              + ". Start over with --no-resume (deletes the checkpoints) or use another --workdir")

    def _others(self, kind: str, step: int, hint: bool = True) -> str:
        others = [s for s in self.steps(kind) if s != step]
        if not others or not hint:
            return ""
        return (f". Other {kind} checkpoints: {', '.join(map(str, others))} (pass e.g. --checkpoint "
                f"{self.root / kind / str(others[-1])})")

    def _move_aside(self, kind: str, step: int) -> Path:
        self._reset(kind)
        src = self.root / kind / str(step)
        dst = self.root / UNUSABLE / f"{kind}-{step}"
        k = 1
        while dst.exists():
            k += 1
            dst = self.root / UNUSABLE / f"{kind}-{step}.{k}"
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(src), str(dst))
        return dst

    def path(self, kind: str, step=None) -> Path:
        step = self.latest_step(kind) if step is None else step
        return self.root / kind / str(step)

    def close(self):
        for m in self._managers.values():
            m.close()
        self._managers = {}


def write_json(path, obj) -> None:
    fileio.write_json(path, obj, indent=1, sort_keys=True)


def save_run_files(workdir, cfg: configs_lib.TrainConfig, vocab) -> None:
    workdir = Path(workdir)
    write_json(workdir / "config.json", cfg.to_dict())
    vocab.save(workdir / "vocab.json")


def load_vocab(workdir) -> tokenizer.Vocab:
    """The run's ``vocab.json``; a missing or damaged one is a ``CheckpointError`` saying what it is for."""
    try:
        return tokenizer.Vocab.load(Path(workdir) / "vocab.json")
    except (ValueError, FileNotFoundError) as e:
        raise CheckpointError(f"{e}. It is the vocabulary the checkpoints of {workdir} were trained with (the token "
                              f"ids of the model): restore it, or start over with --no-resume / another --workdir") \
            from None


def locate(path) -> tuple[Path, str, int | None]:
    """Resolve a ``--checkpoint`` argument: a workdir, ``checkpoints/<kind>`` or ``checkpoints/<kind>/<step>``.

    Returns (workdir, kind, step or None for the newest). A workdir means its best checkpoint if there is one,
    else its latest.
    """
    if str(path).strip() == "":
        raise CheckpointError("empty --checkpoint path: give a training workdir or a checkpoints/<kind>[/<step>] "
                              "folder")
    p = Path(path).resolve()
    if not p.exists():
        raise CheckpointError(f"checkpoint path {p} does not exist")
    if p.name.isdigit() and p.parent.name in KINDS:
        return p.parent.parent.parent, p.parent.name, int(p.name)
    if p.name in KINDS and p.parent.name == "checkpoints":
        return p.parent.parent, p.name, None
    if (p / "checkpoints").is_dir():
        ck = Checkpoints(p)
        kind = "best" if ck.latest_step("best") is not None else "latest"
        if ck.latest_step(kind) is None:
            raise CheckpointError(f"{p}: the workdir has no checkpoint under {p / 'checkpoints'}")
        return p, kind, None
    raise CheckpointError(
        f"{p}: not a training workdir (no checkpoints/ folder) or a checkpoints/<latest|best>[/<step>] path")
