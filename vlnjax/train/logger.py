"""Run metrics: ``workdir/metrics.jsonl`` (one JSON object per line) and TensorBoard (``workdir/tb``).

Each line is ``{"iteration": int, "kind": "train" | "eval/<split>", <metric>: float, ...}`` (+ ``"per_seed"``
lists when several seeds train together). On resume from iteration k, lines with iteration > k (written after
the checkpoint the run restarts from) are dropped and TensorBoard purges the same steps, so the logs of an
interrupted and resumed run read as one.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from vlnjax import fileio


def _clean(v):
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, int):
        return v
    f = float(v)
    return f if math.isfinite(f) else None


def read_jsonl(path) -> list[dict]:
    """The records of a metrics log ([] if there is none). A line that is not JSON (torn by a crash mid-write) is
    left out with a warning on stderr naming the file and line."""
    path = Path(path)
    if not path.exists():
        return []
    out = []
    for k, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if line:
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError as e:
                print(f"warning: {path}: line {k} is not JSON (torn by an interrupted run?), left out: {e}",
                      file=sys.stderr)
    return out


class MetricsLogger:
    def __init__(self, workdir, resume_from: int | None = None, tensorboard: bool = True):
        self.workdir = Path(workdir)
        self.workdir.mkdir(parents=True, exist_ok=True)
        self.path = self.workdir / "metrics.jsonl"
        if resume_from is not None:
            keep = [r for r in read_jsonl(self.path) if r.get("iteration", 0) <= resume_from]
            fileio.write_text(self.path, "".join(json.dumps(r) + "\n" for r in keep), "metrics log")
        elif self.path.exists():
            self.path.unlink()
        self._f = open(self.path, "a", encoding="utf-8")
        self._tb = None
        if tensorboard:
            from tensorboardX import SummaryWriter  # a declared requirement: missing, it is an error, not a skip

            kw = {} if resume_from is None else {"purge_step": resume_from + 1}
            self._tb = SummaryWriter(str(self.workdir / "tb"), **kw)

    def write(self, iteration: int, kind: str, scalars: dict, per_seed: dict | None = None) -> None:
        rec = {"iteration": int(iteration), "kind": kind, **_clean(scalars)}
        if per_seed:
            rec["per_seed"] = _clean(per_seed)
        self._f.write(json.dumps(rec) + "\n")
        self._f.flush()
        if self._tb is not None:
            for k, v in scalars.items():
                if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v)):
                    self._tb.add_scalar(f"{kind}/{k}", float(v), int(iteration))

    def close(self) -> None:
        self._f.close()
        if self._tb is not None:
            self._tb.close()
