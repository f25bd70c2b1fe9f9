"""Training curves from a run's ``metrics.jsonl`` (matplotlib, Agg backend; no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from vlnjax import fileio
from vlnjax.train import logger as logger_lib

LOSS_KEYS = ("loss", "loss_action", "loss_progress", "loss_room", "loss_rl")


def training_curves(workdirs, out_png, labels=None, title: str = "training curves"):
    """One figure: loss terms (left) and val SR / SPL (right) against iteration for each run.

    ``workdirs``: run folders with metrics.jsonl. Multi-seed runs show the seed mean with a min-max band.
    Returns the PNG path.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    workdirs = [Path(w) for w in workdirs]
    labels = labels or [w.name for w in workdirs]
    fig, (ax_l, ax_r) = plt.subplots(1, 2, figsize=(11, 4))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (w, lab) in enumerate(zip(workdirs, labels)):
        recs = logger_lib.read_jsonl(w / "metrics.jsonl")
        c = colours[i % len(colours)]
        train = [r for r in recs if r.get("kind") == "train"]
        for j, key in enumerate(k for k in LOSS_KEYS if any(k in r for r in train)):
            its = np.array([r["iteration"] for r in train if key in r])
            ys = np.array([r[key] for r in train if key in r])
            ax_l.plot(its, ys, color=c, ls=["-", "--", ":", "-.", (0, (1, 3))][j % 5], label=f"{lab} {key}")
        for split, ls in (("val_seen", "--"), ("val_unseen", "-")):
            ev = [r for r in recs if r.get("kind") == f"eval/{split}"]
            for key, marker in (("SR", "o"), ("SPL", "s")):
                if not ev or key not in ev[0]:
                    continue
                its = np.array([r["iteration"] for r in ev])
                ys = np.array([r[key] for r in ev])
                ax_r.plot(its, ys, color=c, ls=ls, marker=marker, ms=3, label=f"{lab} {split} {key}")
                per = [r.get("per_seed", {}).get(key) for r in ev]
                if all(p is not None for p in per):
                    lo, hi = np.min(per, axis=1), np.max(per, axis=1)
                    ax_r.fill_between(its, lo, hi, color=c, alpha=0.15)
    ax_l.set(xlabel="iteration", ylabel="loss", title="training loss terms")
    ax_r.set(xlabel="iteration", ylabel="rate", ylim=(0, 1), title="validation SR / SPL")
    for ax in (ax_l, ax_r):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    out_png = fileio.save_figure(fig, out_png, "training-curves plot", dpi=110)
    plt.close(fig)
    return out_png
