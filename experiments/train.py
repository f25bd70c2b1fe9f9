"""Train a learned VLN agent.

    python -m experiments.train --config smna_room_ht [key=value ...] [--workdir runs/smna_room_ht]

``key=value`` overrides any ``TrainConfig`` field (``batch_size=32``, ``forcing=mixed``, ``seeds=0,1,2``,
``rl=true``, ``blank_language=true``) or a model field (``model.hidden=128``, ``model.room_head=img``).
Named configs: see ``--list``. Real R2R: ``r2r_connectivity=DIR r2r_tasks=R2R_train.json,R2R_val_seen.json,
R2R_val_unseen.json [r2r_features=feats.tsv]``.

Writes ``workdir/{config.json, vocab.json, metrics.jsonl, tb/, checkpoints/{latest,best}/, results/<split>.json,
final_metrics.json}``; rerunning the same command resumes from ``checkpoints/latest`` (verified against the
checksums written with it; a damaged newest checkpoint falls back to the previous one, saying so). Exit status 2 on
a bad config, input or checkpoint (one ``error:`` line; ``--debug`` for the traceback), 3 when a loss became NaN/Inf
(the last good checkpoint is kept).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from vlnjax import cli, fileio
from vlnjax.report import tables as tables_lib
from vlnjax.train import configs, train


def parse_args(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.train", description=__doc__.split("\n\n")[0],
                           formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--config", default="follower", help="named config (see --list)")
    p.add_argument("overrides", nargs="*", metavar="key=value", help="config overrides")
    p.add_argument("--workdir", default=None, type=cli.nonempty, help="run folder (default runs/<config name>)")
    p.add_argument("--no-resume", action="store_true", help="start over: delete the workdir's old checkpoints")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--stop-after", type=cli.positive_int, default=None, help=argparse.SUPPRESS)  # simulate a crash
    p.add_argument("--list", action="store_true", help="list the named configs and exit")
    return p.parse_intermixed_args(argv)  # key=value overrides may come before or after the options


def main(argv=None) -> int:
    return cli.run_main(_main, argv)


def _main(argv) -> int:
    args = parse_args(argv)
    if args.list:
        for name, c in configs.CONFIGS.items():
            print(f"{name:24s} model={c.model} dataset={c.dataset} forcing={c.forcing} rl={c.rl} "
                  f"{dict(c.model_kwargs) if c.model_kwargs else ''}")
        return 0
    cfg = configs.get_config(args.config, args.overrides)
    train.check_config(cfg)  # every config error before the workdir is made
    workdir = fileio.make_dirs(args.workdir or Path("runs") / cfg.name, "workdir (--workdir)")
    print(f"config {cfg.name}: model {cfg.model} {dict(cfg.model_kwargs)}, seeds {list(cfg.seeds)}, workdir {workdir}")
    out = train.train_and_evaluate(cfg, workdir, stop_after=args.stop_after, progress=not args.no_progress,
                                   resume=not args.no_resume)
    if out["interrupted"]:
        print(f"stopped after iteration {out['iterations']} (--stop-after); rerun to resume")
        return 0
    if out["final_eval"]:
        print()
        print(tables_lib.markdown_table({s: r.mean for s, r in out["final_eval"].items()}))
        print(f"\nbest checkpoint: {cfg.select_split} SPL {out['best_spl']:.4f} (selected on {cfg.select_split}; "
              f"best.json); wrote {workdir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
