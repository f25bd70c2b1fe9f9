"""Pretrain the view CNN of ``features="cnn"`` on object recognition in the pretraining houses (no VLN house, no room
label, no instruction), score it on the held-out pretraining houses and export its weights.

    python -m experiments.pretrain_cnn                       # the default config -> the cache (~/.cache/vlnjax/cnn-<key>)
    python -m experiments.pretrain_cnn --export vlnjax/env/perception/weights/view_cnn.msgpack   # the bundled weights
    python -m experiments.pretrain_cnn steps=50 train_houses=2 heldout_houses=1 --workdir runs/cnn_smoke

Rerunning resumes from the newest good Orbax checkpoint in ``--workdir``; the run is deterministic for its config
(``seed``), so the export reproduces the bundled file's SHA-256 on the same software. Overrides: any ``CnnConfig``
field (``vlnjax/env/perception/cnn_features.py``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from vlnjax import cli, fileio
from vlnjax.env.perception import cnn_features as CF
from vlnjax.train import configs as configs_lib
from vlnjax.train import pretrain_cnn


def apply_overrides(cfg: CF.CnnConfig, overrides) -> CF.CnnConfig:
    """``key=value`` strings -> a new CnnConfig (errors name the key and the value)."""
    kw = cli.dataclass_overrides(CF.CnnConfig, overrides, "pretrain_cnn")
    try:
        return dataclasses.replace(cfg, **kw)
    except ValueError as e:
        raise configs_lib.ConfigError(str(e)) from None


def main(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.pretrain_cnn", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--workdir", type=cli.output_dir, default=None, help="run folder (default: the cache's cnn-<key>)")
    p.add_argument("--export", type=cli.output_file, default=None,
                   help="also write the weights (+ .json) here, e.g. the bundled vlnjax/env/perception/weights/...")
    p.add_argument("overrides", nargs="*", help="CnnConfig overrides key=value")
    args = p.parse_args(argv)
    cfg = apply_overrides(CF.CnnConfig(), args.overrides)
    workdir = Path(args.workdir) if args.workdir else CF.run_dir(cfg)
    meta = pretrain_cnn.run(cfg, workdir)
    m = meta["heldout"]
    print(f"view CNN {cfg.key()} ({meta['mflop_per_view']:.1f} MFLOP/view), {meta['steps']} steps in "
          f"{meta['train_seconds']:.0f} s; held-out pretraining houses, {m['views']} views:")
    print(f"  per-label accuracy {100 * m['per_label_accuracy']:.1f}% (majority {100 * m['per_label_majority']:.1f}%), "
          f"exact set {100 * m['exact_set_accuracy']:.1f}% (majority {100 * m['exact_set_majority']:.1f}%), "
          f"micro F1 {100 * m['micro_f1']:.1f}%, top-1 visible {100 * m['top1_visible']:.1f}% "
          f"(majority {100 * m['top1_majority']:.1f}%)")
    print(f"weights: {workdir / CF.PARAMS_FILE} (sha256 {meta['sha256']})")
    if args.export:
        dst = Path(args.export)
        fileio.make_dirs(dst.parent, "export folder")
        src = workdir / CF.PARAMS_FILE
        fileio.write_bytes(dst, src.read_bytes(), "CNN weights")
        meta["command"] = "python -m experiments.pretrain_cnn " + " ".join(args.overrides) + f" --export {args.export}"
        fileio.write_json(dst.with_suffix(".json"), meta, "CNN weights meta", indent=1)
        CF.read_params(dst)  # checks the copy's SHA-256
        print(f"exported {dst}")
    return meta


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
