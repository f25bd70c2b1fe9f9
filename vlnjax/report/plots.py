"""Training curves from runs' ``metrics.jsonl`` (matplotlib's Agg canvas; no display needed).

    series(records, kind, key)            -> (iterations, seed mean, seed min, seed max): the data of one curve
    curve_panels(runs, panels, path, ...) -> PNG: one panel per (kind, key), one line per run (seed band)
    training_curves(workdirs, path, ...)  -> PNG: loss terms, val SR, val SPL of a few runs (train, quickstart)

Every study figure (``experiments.results``, ``experiments.room_aux``, the quickstart) draws through
``curve_panels``; what a figure shows is ``series`` of the logged keys (``vlnjax.train.logger``: kind "train" rows
carry ``loss`` and the loss terms ``action``, ``progress``, ``room``, ``rl_policy`` ...; kind "eval/<split>" rows
the official metrics), which the tests check directly.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from vlnjax import fileio
from vlnjax.train import logger as logger_lib

LOSS_KEYS = ("loss", "action", "progress", "room", "rl_policy", "rl_value", "rl_entropy")  # the logged train keys
SPLIT_STYLE = {"val_seen": dict(ls="--", marker="o"), "val_unseen": dict(ls="-", marker="s")}


def series(records, kind: str, key: str):
    """(iterations, mean, min, max) over seeds of ``key`` in the ``kind`` rows of one run's metrics.jsonl records
    (min = max = mean with one seed); empty arrays if the run never logged it."""
    its, mean, lo, hi = [], [], [], []
    for r in records:
        if r.get("kind") != kind or r.get(key) is None:
            continue
        vals = [v for v in ((r.get("per_seed") or {}).get(key) or [r[key]]) if v is not None]
        if not vals:
            continue
        its.append(r["iteration"])
        mean.append(float(np.mean(vals)))
        lo.append(float(np.min(vals)))
        hi.append(float(np.max(vals)))
    return tuple(np.asarray(x) for x in (its, mean, lo, hi))


def read_runs(workdirs, labels=None) -> dict:
    """{label: metrics.jsonl records} of run folders (a folder without a metrics.jsonl is left out, with a warning
    on stderr)."""
    workdirs = [Path(w) for w in workdirs]
    labels = labels or [w.name for w in workdirs]
    for w in workdirs:
        if not (w / "metrics.jsonl").exists():
            print(f"warning: {w} has no metrics.jsonl: left out of the plot", file=sys.stderr)
    return {lab: logger_lib.read_jsonl(w / "metrics.jsonl") for w, lab in zip(workdirs, labels)
            if (w / "metrics.jsonl").exists()}


def curve_panels(runs: dict, panels, path, colours: dict | None = None, title: str = "", ncols: int = 3,
                 rate_percent: bool = True) -> Path:
    """One panel per ``(kind, key, panel title)`` of ``panels``; in each, one line per run of ``runs`` ({label:
    records}) with its seed band. ``kind`` may be a tuple of kinds (e.g. both validation splits), drawn with the
    split's line style and marker (``SPLIT_STYLE``). Evaluation rates are drawn in percent. Returns the PNG path."""
    n = len(panels)
    rows = -(-n // ncols)
    fig = Figure(figsize=(4.2 * min(n, ncols), 3.4 * rows))
    FigureCanvasAgg(fig)
    palette = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:gray",
               "tab:olive", "tab:cyan"]
    colours = colours or {lab: palette[i % len(palette)] for i, lab in enumerate(runs)}
    for i, (kinds, key, ptitle) in enumerate(panels):
        ax = fig.add_subplot(rows, min(n, ncols), i + 1)
        kinds = (kinds,) if isinstance(kinds, str) else tuple(kinds)
        for lab, recs in runs.items():
            for kind in kinds:
                its, m, lo, hi = series(recs, kind, key)
                if len(its) == 0:
                    continue
                scale = 100.0 if (rate_percent and kind.startswith("eval") and key != "NE") else 1.0
                style = SPLIT_STYLE.get(kind.split("/")[-1], dict(ls="-", marker="o"))
                name = lab if len(kinds) == 1 else f"{lab} {kind.split('/')[-1]}"
                ax.plot(its, scale * m, color=colours[lab], ms=3, label=name,
                        ls=style["ls"], marker=style["marker"] if len(its) < 30 else None)
                if (hi > lo).any():
                    ax.fill_between(its, scale * lo, scale * hi, color=colours[lab], alpha=0.15, linewidth=0)
        ax.set_title(ptitle, fontsize=10)
        ax.set_xlabel("iteration", fontsize=8)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
        if ax.lines:
            ax.legend(fontsize=6)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fileio.save_figure(fig, path, "plot", dpi=110)


def training_curves(workdirs, out_png, labels=None, title: str = "training curves") -> Path:
    """Loss terms (every logged one, one panel), val SR and val SPL (val_seen dashed with circles, val_unseen solid
    with squares; seed mean and min-max band) of a few runs. Returns the PNG path."""
    runs = read_runs(workdirs, labels)
    return curve_panels(runs, training_panels(runs), out_png, title=title, ncols=4)


def training_panels(runs: dict) -> list:
    """The panels of ``training_curves``: each loss term some run logged, then SR and SPL of both val splits."""
    losses = [k for k in LOSS_KEYS if any(len(series(r, "train", k)[0]) for r in runs.values())]
    evals = ("eval/val_seen", "eval/val_unseen")
    return [("train", k, f"train {k}") for k in losses] + [(evals, "SR", "SR (%)"), (evals, "SPL", "SPL (%)")]
