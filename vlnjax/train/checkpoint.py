"""Orbax checkpoints of a run: ``workdir/checkpoints/{latest,best}/<iteration>/`` plus JSON beside them.

    workdir/config.json        the TrainConfig (``TrainConfig.to_json``)
    workdir/vocab.json         the vocabulary the model was built for (tokenizer.Vocab.save)
    checkpoints/latest/<it>/   the TrainState after ``it`` iterations (saved every ``checkpoint_every`` and at the end)
    checkpoints/best/<it>/     the TrainState with the best val_unseen SPL so far (mean over seeds)

Each checkpoint holds ``state`` (the whole TrainState pytree: params, optimizer state, step, key, NaN flags, with
the leading seed axis) and ``meta`` (JSON: iteration, best SPL, eval metrics). Writes are atomic (Orbax
commits a step only when complete), so an interrupted run loses at most the work since its last checkpoint.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import orbax.checkpoint as ocp

from vlnjax.train import configs as configs_lib

KINDS = ("latest", "best")


class Checkpoints:
    def __init__(self, workdir):
        self.workdir = Path(workdir).resolve()
        self.root = self.workdir / "checkpoints"
        self._managers = {}

    def _mngr(self, kind: str) -> ocp.CheckpointManager:
        if kind not in KINDS:
            raise ValueError(f"checkpoint kind must be one of {KINDS}, got {kind!r}")
        if kind not in self._managers:
            self._managers[kind] = ocp.CheckpointManager(
                self.root / kind, options=ocp.CheckpointManagerOptions(max_to_keep=1, create=True))
        return self._managers[kind]

    def latest_step(self, kind: str = "latest"):
        if not (self.root / kind).exists():
            return None
        return self._mngr(kind).latest_step()

    def save(self, kind: str, state, meta: dict) -> Path:
        step = int(meta["iteration"])
        m = self._mngr(kind)
        m.save(step, args=ocp.args.Composite(state=ocp.args.StandardSave(state), meta=ocp.args.JsonSave(meta)),
               force=True)
        m.wait_until_finished()
        return self.root / kind / str(step)

    def restore(self, kind: str, template, step=None):
        """(state, meta) of a checkpoint (the latest step by default); ``template`` gives the pytree structure."""
        m = self._mngr(kind)
        step = m.latest_step() if step is None else step
        if step is None:
            raise FileNotFoundError(f"{self.root / kind}: no checkpoint")
        r = m.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(template),
                                                    meta=ocp.args.JsonRestore()))
        return r.state, dict(r.meta)

    def path(self, kind: str, step=None) -> Path:
        step = self.latest_step(kind) if step is None else step
        return self.root / kind / str(step)

    def close(self):
        for m in self._managers.values():
            m.close()
        self._managers = {}


def write_json(path, obj) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(obj, indent=1, sort_keys=True) + "\n")
    os.replace(tmp, path)


def save_run_files(workdir, cfg: configs_lib.TrainConfig, vocab) -> None:
    workdir = Path(workdir)
    write_json(workdir / "config.json", cfg.to_dict())
    vocab.save(workdir / "vocab.json")


def locate(path) -> tuple[Path, str, int | None]:
    """Resolve a ``--checkpoint`` argument: a workdir, ``checkpoints/<kind>`` or ``checkpoints/<kind>/<step>``.

    Returns (workdir, kind, step or None for the newest). A workdir means its best checkpoint if there is one,
    else its latest.
    """
    p = Path(path).resolve()
    if not p.exists():
        raise FileNotFoundError(f"checkpoint path {p} does not exist")
    if p.name.isdigit() and p.parent.name in KINDS:
        return p.parent.parent.parent, p.parent.name, int(p.name)
    if p.name in KINDS and p.parent.name == "checkpoints":
        return p.parent.parent, p.name, None
    if (p / "checkpoints").is_dir():
        ck = Checkpoints(p)
        try:
            kind = "best" if ck.latest_step("best") is not None else "latest"
            if ck.latest_step(kind) is None:
                raise FileNotFoundError(f"{p}: the workdir has no checkpoint under {p / 'checkpoints'}")
        finally:
            ck.close()
        return p, kind, None
    raise FileNotFoundError(
        f"{p}: not a training workdir (no checkpoints/ folder) or a checkpoints/<latest|best>[/<step>] path")
