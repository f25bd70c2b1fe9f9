"""Quickstart: build the embedded synthetic benchmark, print its statistics, evaluate agents.

    python -m experiments.quickstart [--config small] [--out runs/quickstart]

Prints a Markdown table of the official R2R metrics on val_seen / val_unseen for the random baseline,
the shortest-path oracle (SR = SPL = 1 by construction: a check of the metric pipeline) and a
Self-Monitoring agent with the room-classification head (``ht``), trained here (a few minutes on a
laptop CPU at the default size; more iterations and the reference sizes on a GPU). Saves the
training curves as a PNG. ``--iterations 0`` skips training.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import jax

from vlnjax import cli, fileio
from vlnjax.agents import baselines
from vlnjax.env.world import dataset
from vlnjax.report import plots
from vlnjax.report import tables as tables_lib
from vlnjax.train import configs, train
from vlnjax.train import data as data_lib
from vlnjax.train import evaluate as eval_lib


def main(argv=None):
    p = cli.ArgumentParser(prog="python -m experiments.quickstart", description=__doc__,
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--config", default="small", choices=sorted(dataset.CONFIGS), help="dataset config")
    p.add_argument("--seed", type=cli.nonneg_int, default=0)
    p.add_argument("--out", default="runs/quickstart", type=cli.output_dir, help="where results.md / results.json go")
    p.add_argument("--iterations", type=cli.nonneg_int, default=None,
                   help="agent training iterations (default: 1000 on CPU, "
                   "3000 on GPU; 0 = baselines only)")
    p.add_argument("overrides", nargs="*", help="TrainConfig overrides for the agent, e.g. model.hidden=256")
    args = p.parse_args(argv)
    gpu = jax.devices()[0].platform != "cpu"
    iters = args.iterations if args.iterations is not None else (3000 if gpu else 1000)

    t0 = time.time()
    ds = dataset.build(args.config, progress=True)
    print(f"## Benchmark `{args.config}` (built/loaded in {time.time() - t0:.1f} s, device {jax.devices()[0].platform})\n")
    print(dataset.stats_markdown(ds.stats()))
    print()

    data = data_lib.from_synthetic(ds)
    rows = {}
    for name, (label, policy, env) in baselines.BASELINES.items():
        for split in ("val_seen", "val_unseen"):  # per instruction, like the trained agents
            res = eval_lib.evaluate(policy, None, env, data, split, seeds=(args.seed,))
            rows[f"{name} / {split}"] = res.mean
    out = Path(args.out)
    if iters > 0:
        # Small on CPU so it trains in minutes; the reference sizes (hidden 512) are the config defaults.
        size = [] if gpu else ["model.hidden=128", "model.word_embed=64", "model.img_proj=128", "model.room_hidden=64"]
        cfg = configs.get_config("smna_room_ht", [f"dataset={args.config}", f"iterations={iters}",
                                                  f"eval_every={max(iters // 4, 1)}", f"log_every={max(iters // 40, 1)}",
                                                  f"checkpoint_every={max(iters // 4, 1)}", f"seeds={args.seed}",
                                                  *size, *args.overrides])
        t1 = time.time()
        res = train.train_and_evaluate(cfg, out / "smna_room_ht", data=data, resume=False)
        for split, r in res["final_eval"].items():
            rows[f"SMNA + room head (ht) / {split}"] = r.mean
        png = plots.training_curves([out / "smna_room_ht"], out / "training_curves.png", ["SMNA+room(ht)"],
                                    title=f"SMNA + room head on {args.config}")
        print(f"trained {iters} iterations in {time.time() - t1:.0f} s; curves: {png}")
    table = tables_lib.markdown_table(rows)
    print("## Results\n")
    print(table)
    fileio.write_text(out / "results.md", table + "\n", "results table")
    fileio.write_json(out / "results.json", rows, "results JSON", indent=1)
    print(f"\nwrote {out / 'results.md'} in {time.time() - t0:.1f} s total")
    return rows


if __name__ == "__main__":
    sys.exit(cli.run_main(main))
