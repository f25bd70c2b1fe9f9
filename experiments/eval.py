"""Evaluate a trained agent checkpoint on a split: leaderboard results JSON + the R2R metrics table.

    python -m experiments.eval --checkpoint runs/smna/checkpoints/best --split val_unseen [--out results.json]

``--checkpoint``: a training workdir (its best checkpoint, else the latest), ``<workdir>/checkpoints/<best|latest>``
or ``.../<iteration>``. The data are rebuilt from the saved ``config.json`` (and ``vocab.json``). The results file
is scored by ``r2r.score_results`` from disk, i.e. the same code as ``experiments.r2r_eval``; with several seeds in
one checkpoint, ``--seed-index`` picks the model (default 0). ``--decode`` names the decoding strategy
(``vlnjax.train.decode.DECODERS``: greedy, beam, progress) and ``-o key=value`` sets its options, e.g.

    python -m experiments.eval --checkpoint runs/smna --decode beam -o beam_width=8 -o progress_weight=0.5
    python -m experiments.eval --checkpoint runs/smna --decode progress -o threshold=0.1

The decoder's per-episode extras are averaged into the printed / ``--metrics-out`` metrics (beam search:
``TL_explored``, the length the search walks, besides ``TL`` of the chosen path; progress inference:
``backtracks``; greedy with a room head: ``room_acc``). Exit status 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import jax

from vlnjax.env import r2r
from vlnjax.report import tables as tables_lib
from vlnjax.train import checkpoint as ckpt_lib
from vlnjax.train import configs, train
from vlnjax.train import decode as decode_lib
from vlnjax.train import evaluate as eval_lib


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="python -m experiments.eval", description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", required=True, help="workdir, checkpoints/<best|latest>, or a step folder")
    p.add_argument("--split", nargs="+", default=["val_unseen"], help="split(s) to decode")
    p.add_argument("--out", default=None, help="results JSON (default <workdir>/results/<split>_<decode>.json); "
                                               "with several splits, {split} in the name is replaced")
    p.add_argument("--decode", default="greedy", choices=sorted(decode_lib.DECODERS), help="decoding strategy")
    p.add_argument("options", nargs="*", metavar="key=value",
                   help="decoder options, e.g. beam_width=8 progress_weight=0.5 (beam), threshold=0.1 (progress)")
    p.add_argument("-o", "--decode-option", action="append", default=[], help=argparse.SUPPRESS)  # deprecated
    p.add_argument("--seed-index", type=int, default=0, help="which seed's model (multi-seed checkpoints)")
    p.add_argument("--batch-size", type=int, default=None, help="episodes per decoding batch (default: config)")
    p.add_argument("--metrics-out", default=None, help="also write the metrics JSON here")
    return p.parse_args(argv)


def evaluate(args) -> int:


    options = decode_lib.parse_options(  # bad options fail before loading
        args.decode, configs.cli_overrides(args.options, args.decode_option, flag="-o"))
    cfg, data, fns, agent_cfg, state, meta = train.load_run(args.checkpoint)
    workdir = ckpt_lib.locate(args.checkpoint)[0]
    s = args.seed_index
    if not 0 <= s < cfg.num_seeds:
        print(f"error: --seed-index {s} out of range: the checkpoint holds {cfg.num_seeds} seed(s) {list(cfg.seeds)}",
              file=sys.stderr)
        return 2
    params = jax.tree_util.tree_map(lambda x: x[s : s + 1], state.params)
    policy, env = train.policy_and_env(cfg, fns, agent_cfg)
    eval_fn = eval_lib.make_eval_fn(policy, env, args.decode, **options)
    world = train.make_world(cfg, data, agent_cfg)
    print(f"checkpoint {args.checkpoint}: config {cfg.name!r}, iteration {meta.get('iteration')}, seed {cfg.seeds[s]}, "
          f"decode {args.decode}{' ' + str(options) if options else ''}")
    per_split = {}
    for split in args.split:
        if split not in data.splits:
            print(f"error: unknown split {split!r}; the data have {sorted(data.splits)}", file=sys.stderr)
            return 2
        arrays = data.arrays(split, cfg.blank_language)
        traj, traj_len, extras = eval_lib.decode_split(eval_fn, params, world, arrays,
                                                       args.batch_size or cfg.eval_batch_size, (cfg.seeds[s],),
                                                       return_extras=True)
        if args.out:
            out = Path(args.out.replace("{split}", split) if len(args.split) > 1 else args.out)
        else:
            out = workdir / "results" / f"{split}_{args.decode}.json"
        eval_lib.write_results(out, data, split, traj[0], traj_len[0])
        scored, report = eval_lib.score_results_file(out, data, split)
        for e in eval_lib.summarize_extras(extras, data.split(split).goal_known):
            scored[split].update(e)
        per_split.update(scored)
        print(f"  {split}: wrote {out} ({data.split(split).size} trajectories; {report['scored'][split]} scored)")
    print()
    print(tables_lib.markdown_table(per_split))
    for split, d in per_split.items():
        extra = {k: v for k, v in d.items() if k in ("TL_explored", "backtracks", "room_acc", "logprob", "score")}
        if extra:
            print(f"  {split}: " + ", ".join(f"{k} {v:.4g}" for k, v in extra.items()))
    if args.metrics_out:
        tables_lib.write_metrics_json(args.metrics_out, per_split)
        print(f"\nwrote {args.metrics_out}")
    return 0


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        return evaluate(args)
    except (r2r.R2RFormatError, FileNotFoundError, ValueError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
